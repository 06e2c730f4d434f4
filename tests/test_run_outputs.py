"""The one-job path's outputs: warp tables in file frames, all-or-nothing writes, units and up axes, root travel."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.body.kinematics import forward_kinematics
from pipeline.body.motion import Joint, Motion, Skeleton
from pipeline.body.semantics import locomotion_joint
from pipeline.body.units import guess_unit
from pipeline.config import load_config
from pipeline.io.usd import usd_bytes
from pipeline.jobs.retime_blend import blend_job, retime_job, write_outputs
from pipeline.synth.gait import GaitParams, generate


def _walk(**kw) -> Motion:
    base = dict(n_steps=6, fps=30.0, start_frames=8, stop_frames=8, jitter_deg=0.2, seed=1)
    base.update(kw)
    return generate(GaitParams(**base))[0]


@pytest.fixture(scope="module")
def pair():
    return _walk(), _walk(cadence=95.0, fps=60.0, seed=2)


def _written_table(res, tmp_path) -> dict:
    """The warp table as ``write_outputs`` writes it (JSON)."""
    warp = tmp_path / "w.json"
    write_outputs(res, tmp_path / "o.bvh", warp_path=warp)
    return json.loads(warp.read_text())


def test_cropped_warp_table_is_numbered_in_a_file_frames(pair, tmp_path):
    a, b = pair
    res = retime_job(a, b, load_config(), start_s=1.0, end_s=2.0)
    table = _written_table(res, tmp_path)
    assert table["a_frame"][0] == 30 and table["a_frame"][-1] == 60
    assert table["a_time_s"][0] == pytest.approx(1.0)
    assert len(table["b_frame"]) == res.motion.n_frames == 31


def test_dropped_tpose_frame_shifts_the_table_back_to_file_frames(tmp_path):
    a, b = _walk(tpose_frame=True), _walk(cadence=95.0, fps=60.0, seed=2, tpose_frame=True)
    res = retime_job(a, b, load_config(None, {"unroll": {"tpose": "drop"}, "match": {"ends": "fixed"}}))
    table = _written_table(res, tmp_path)
    assert res.record["first_frame"] == {"a": 1, "b": 1}
    assert table["a_frame"][0] == 1 and table["a_frame"][-1] == a.n_frames - 1
    assert min(table["b_frame"]) >= 1.0  # B's file frame 0 (its T-pose) is never shown


def test_failed_write_leaves_no_outputs(pair, tmp_path):
    a, b = pair
    res = retime_job(a, b, load_config())
    blocker = tmp_path / "afile"
    blocker.write_text("not a folder")
    with pytest.raises(ValueError, match="afile is a file, not a folder"):
        write_outputs(res, tmp_path / "out.bvh", warp_path=blocker / "w.csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_binary_usd_keeps_the_configured_unit(pair, tmp_path):
    from pxr import Usd, UsdGeom

    a, b = pair
    res = retime_job(a, b, load_config(None, {"export": {"meters_per_unit": 0.02}}), usd=True)
    write_outputs(res, tmp_path / "o.bvh", usd_path=tmp_path / "o.usdc")
    stage = Usd.Stage.Open(str(tmp_path / "o.usdc"))
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.02)


def test_unit_guess_and_usd_follow_the_up_axis():
    # A 170-unit chain standing along Z: centimetres when Z is up; no height at all along Y.
    sk = Skeleton((Joint("Hips", -1, (0.0, 0.0, 90.0), ("Zrotation", "Xrotation", "Yrotation")),
                   Joint("Head", 0, (0.0, 0.0, 80.0), ("Zrotation", "Xrotation", "Yrotation")),
                   Joint("Foot", 0, (0.0, 0.0, -90.0), ())))
    m = Motion(sk, np.zeros((3, 6)), 1 / 30)
    assert guess_unit(m, "Z") == ("cm", 0.01)
    with pytest.raises(ValueError):
        guess_unit(m, "Y")
    text = usd_bytes(m, up_axis="Z").decode()
    assert 'upAxis = "Z"' in text and "metersPerUnit = 0.01" in text


def test_blend_at_tau_one_travels_like_b(pair):
    # Same skeleton: B's stride must not be rescaled, so the blend at tau = 1 covers B's horizontal travel.
    a, b = pair
    out = blend_job(a, b, load_config(), tau=1.0, method="linear").motion

    def travel(m: Motion) -> float:
        p = forward_kinematics(m).positions[:, locomotion_joint(m)]
        return float(np.linalg.norm(p[-1, [0, 2]] - p[0, [0, 2]]))

    assert travel(out) == pytest.approx(travel(b), rel=1e-3)


def _zeros(x: np.ndarray) -> np.ndarray:
    """Subframe zeros of a sampled signal (linear interpolation between frames of opposite sign)."""
    i = np.flatnonzero(np.sign(x[:-1]) * np.sign(x[1:]) < 0)
    return i + x[i] / (x[i] - x[i + 1])


def test_knee_signal_channel_joins_the_matched_curves_only():
    from pipeline.jobs.pair import prepare_pair

    a, truth = generate(GaitParams(n_steps=6, fps=60.0, start_frames=8, stop_frames=8, jitter_deg=0.2, seed=1))
    b = _walk(cadence=95.0, seed=2)
    off = prepare_pair(a, b, load_config())
    on = prepare_pair(a, b, load_config(None, {"match": {"knee_signal_weight": 30.0}}))
    for c_off, c_on in zip((off.ca, off.cb), (on.ca, on.cb), strict=True):
        assert c_on.matching_values.shape[1] == c_off.matching_values.shape[1] + 1
        np.testing.assert_array_equal(c_on.matching_values[:, :-1], c_off.matching_values)
        np.testing.assert_array_equal(c_on.values, c_off.values)  # blends and outputs see the joint angles only
    # The new column is 30 x the knee signal: its zeros are the model's knee crossings (synth's analytic truth,
    # found by root finding on the model, not by the landmark detector).
    col = on.ca.matching_values[:, -1]
    got = _zeros(col)
    want = np.asarray(truth["knee_crossings_frame"])
    assert got.size >= want.size
    nearest = np.array([got[np.argmin(np.abs(got - w))] for w in want])
    assert np.max(np.abs(nearest - want)) < 0.1
    assert 5.0 < np.max(np.abs(col)) < 30.0  # 30 x a signal of a fraction of a leg length


def test_knee_signal_weight_must_not_be_negative():
    from pipeline.config import ConfigError

    with pytest.raises(ConfigError, match="knee_signal_weight"):
        load_config(None, {"match": {"knee_signal_weight": -1.0}})


def test_knee_signal_without_knees_is_a_clear_error():
    from pipeline.body.semantics import LandmarkError
    from pipeline.jobs.options import unroll_options
    from pipeline.jobs.pair import with_knee_signal
    from pipeline.unroll.pair_lift import unroll_pair

    sk = Skeleton((Joint("root", -1, (0.0, 0.0, 0.0), ("Xposition", "Yposition", "Zposition", "Zrotation",
                                                            "Xrotation", "Yrotation")),
                   Joint("arm", 0, (0.0, 10.0, 0.0), ("Zrotation", "Xrotation", "Yrotation"))))
    t = np.linspace(0.0, 2.0, 61)[:, None]
    vals = np.hstack([100.0 * t, 0 * t, 0 * t, 0 * t, 0 * t, 0 * t, 30 * np.sin(3 * t), 0 * t, 0 * t])
    m = Motion(sk, vals, 1.0 / 30.0)
    cfg = load_config(None, {"match": {"knee_signal_weight": 5.0},
                             "landmarks": {"source": "none", "heading": "travel"}})
    ca, cb = unroll_pair(m, m, unroll_options(cfg))
    with pytest.raises(LandmarkError, match="knee_signal_weight 5 needs the knee signal"):
        with_knee_signal(m, m, ca, cb, cfg)


def test_knee_signal_from_the_pair_detection_equals_a_fresh_one(pair):
    from pipeline.jobs.options import unroll_options
    from pipeline.jobs.pair import detect_pair, with_knee_signal
    from pipeline.unroll.pair_lift import unroll_pair

    a, b = pair
    cfg = load_config(None, {"match": {"knee_signal_weight": 30.0}})
    ca, cb = unroll_pair(a, b, unroll_options(cfg))
    reused = with_knee_signal(a, b, ca, cb, cfg, detect_pair(a, b, cfg))
    fresh = with_knee_signal(a, b, ca, cb, cfg)
    for r, f in zip(reused, fresh, strict=True):
        np.testing.assert_array_equal(r.matching_values, f.matching_values)


def test_extra_files_are_checked_and_written_with_the_job(tmp_path):
    """``retime --plot/--view`` and ``blend --view`` hand their PNG and page to write_outputs, so that they are
    checked with the job's files before any write and written in the same all-or-nothing set."""
    from shared_data import SAMPLES

    from pipeline.io.safe_paths import OverwriteError

    a, b = SAMPLES / "walk_4steps.bvh", SAMPLES / "walk_fast.bvh"
    res = retime_job(a, b, load_config(None))
    out = tmp_path / "out.bvh"
    with pytest.raises(OverwriteError, match="refusing to write"):
        write_outputs(res, out, extra=[(tmp_path / "page.html", b"<html>"), (b, b"not a clip")])
    with pytest.raises(OverwriteError, match="twice"):
        write_outputs(res, out, extra=[(tmp_path / "out.bvh.json", b"{}")])
    assert sorted(tmp_path.iterdir()) == []  # refused before any write
    written = write_outputs(res, out, extra=[(tmp_path / "warp.png", b"\x89PNG"), (tmp_path / "p.html", b"<p>")])
    assert [p.name for p in written] == ["out.bvh", "out.bvh.json", "warp.png", "p.html"]
    assert (tmp_path / "warp.png").read_bytes() == b"\x89PNG" and (tmp_path / "p.html").read_bytes() == b"<p>"


def test_retime_cli_writes_its_plot_and_page_with_the_job(tmp_path):
    from cli_run import cli
    from shared_data import SAMPLES

    a, b = SAMPLES / "walk_4steps.bvh", SAMPLES / "walk_fast.bvh"
    res = cli("retime", "-r", a, b, "-o", tmp_path / "o.bvh", "--plot", tmp_path / "w.png", "--view",
              tmp_path / "o.html", "-q")
    assert res.stdout.split() == [str(tmp_path / n) for n in ("o.bvh", "o.bvh.json", "w.png", "o.html")]
    assert (tmp_path / "w.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "o.html").read_text().startswith("<!DOCTYPE html>")
