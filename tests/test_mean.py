"""The elastic Karcher mean (pipeline/mean): a family of synthetic walks, identical clips, convergence, left-out
clips, bad inputs. Short clips (30 fps, 4-6 steps) and few iterations, in this process (``executor="serial"``)."""

from __future__ import annotations

import shutil
import warnings
from dataclasses import replace

import numpy as np
import pytest
from mean_family import family_params, write_family

from pipeline.body.kinematics import forward_kinematics
from pipeline.config import Config
from pipeline.landmarks.knee_crossings import LandmarkOptions, detect_knee_crossings
from pipeline.mean import MeanError, mean_clips
from pipeline.metrics.clip import contact_quality
from pipeline.synth.gait import generate, write_clip


def crossings_s(motion) -> np.ndarray:
    """Knee-crossing times (s), by the landmark detector (independent of the mean code)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return np.asarray(detect_knee_crossings(motion, LandmarkOptions.from_config(Config().landmarks)).events_s)


def cadence_and_stride(motion) -> tuple[float, float]:
    """Steps per minute from the knee crossings (the left knee passing the right one forwards: one per gait
    cycle of two steps) and root travel (cm) per gait cycle between the first and the last crossing."""
    t = crossings_s(motion)
    steps = 2 * (t.size - 1)
    cadence = 60.0 * steps / (t[-1] - t[0])
    hips = forward_kinematics(motion).positions[:, 0][:, [0, 2]]
    f = t / motion.frame_time_s
    p0, p1 = (np.array([np.interp(x, np.arange(len(hips)), hips[:, c]) for c in range(2)]) for x in (f[0], f[-1]))
    return cadence, float(np.linalg.norm(p1 - p0)) / (steps / 2.0)


@pytest.fixture(scope="module")
def family(tmp_path_factory):
    folder = tmp_path_factory.mktemp("family")
    motions = write_family(folder, family_params())
    res = mean_clips(folder, executor="serial", max_iter=8, tol=1e-2)
    return folder, motions, res


def test_family_mean_has_the_family_cadence_stride_and_timing(family):
    _, motions, res = family
    measured = np.array([cadence_and_stride(m) for m in motions])
    cadence, stride = cadence_and_stride(res.motion)
    assert abs(cadence / measured[:, 0].mean() - 1) < 0.02, (cadence, measured[:, 0])
    assert abs(stride / measured[:, 1].mean() - 1) < 0.02, (stride, measured[:, 1])
    # The spread is real: the mean is not simply one of the clips.
    assert np.ptp(measured[:, 0]) / measured[:, 0].mean() > 0.04
    # Knee crossings at the family's mean times (seconds since the clip's start), within a frame.
    t = np.array([crossings_s(m) for m in motions])
    tm = crossings_s(res.motion)
    assert tm.size == t.shape[1]
    assert np.max(np.abs(tm - t.mean(axis=0))) < 1.0 / 30.0, (tm, t.mean(axis=0))
    # It walks: its planted feet stay put (the family's slide well under 1 mm/s; 2 cm/s would show).
    assert contact_quality(res.motion)["foot_sliding_m_s"] < 0.02
    # The mean lasts the mean duration.
    dur = (res.motion.n_frames - 1) * res.motion.frame_time_s
    assert abs(dur - np.mean([m.duration_s for m in motions])) <= 0.5 / 30.0


def test_energy_non_increasing_and_stops_on_tolerance(family):
    _, _, res = family
    k = res.karcher
    assert np.all(np.diff(k.energies) <= 0), k.energies
    assert k.energies[-1] < k.energies[0]
    assert k.stop == "tolerance", (k.stop, k.changes)
    assert k.iterations < 8 and k.last_change < 1e-2
    assert k.iterations >= 1 and k.changes[0] > 1e-2  # it did move from the starting clip


def test_mean_of_identical_clips_is_that_clip(tmp_path):
    m, truth = generate(family_params(1)[0])
    for i in range(3):
        write_clip(tmp_path / f"same_{i}.bvh", m, truth)
    res = mean_clips(tmp_path, executor="serial", max_iter=3)
    assert res.motion.n_frames == m.n_frames
    from pipeline.io.bvh import read_bvh

    clip = read_bvh(tmp_path / "same_0.bvh")
    pa, pb = forward_kinematics(res.motion).positions, forward_kinematics(clip).positions
    assert np.max(np.abs(pa - pb)) < 1e-6, np.max(np.abs(pa - pb))
    assert res.karcher.energies[0] < 1e-12
    assert all(r["energy"]["total"] < 1e-12 for r in res.karcher.alignments)


def test_other_skeleton_and_unreadable_clips_are_left_out(tmp_path):
    write_family(tmp_path, family_params(2))
    text = (tmp_path / "walk_00.bvh").read_text()
    (tmp_path / "other.bvh").write_text(text.replace("LeftArm", "LeftUpperArm"))
    (tmp_path / "broken.bvh").write_text("HIERARCHY\nROOT Hips\n{\n")
    res = mean_clips(tmp_path, executor="serial", max_iter=1)
    assert res.names == ["walk_00.bvh", "walk_01.bvh"]
    reasons = {e.name: e.reason for e in res.left_out}
    assert "another skeleton" in reasons["other.bvh"] and "LeftUpperArm" in reasons["other.bvh"]
    assert reasons["broken.bvh"].startswith("unreadable")


def test_bad_inputs_give_clear_errors(tmp_path):
    with pytest.raises(MeanError, match="no \\*.bvh"):
        mean_clips(tmp_path, executor="serial")
    write_family(tmp_path, family_params(1))
    with pytest.raises(MeanError, match="at least 2 clips"):
        mean_clips(tmp_path, executor="serial")
    with pytest.raises(MeanError, match="not a folder"):
        mean_clips(tmp_path / "missing", executor="serial")
    shutil.copy(tmp_path / "walk_00.bvh", tmp_path / "walk_01.bvh")
    with pytest.raises(MeanError, match="not one of the clips"):
        mean_clips(tmp_path, executor="serial", reference=tmp_path / "nope.bvh")


def test_common_steps_average_step_with_step(tmp_path):
    params = family_params(3, seed=9)
    params[2] = replace(params[2], n_steps=8)  # two more steps than the others
    motions = write_family(tmp_path, params)
    counts = [crossings_s(m).size for m in motions]
    assert counts[2] > counts[0] == counts[1]
    whole = mean_clips(tmp_path, executor="serial", max_iter=2)
    cut = mean_clips(tmp_path, executor="serial", max_iter=4, common_steps=True)
    assert crossings_s(cut.motion).size == counts[0]
    # Cut to the common cycles, every clip plays at about its own speed; whole, the longer take is squeezed.
    from pipeline.mean.outputs import summary_rows

    def speeds(res):
        return {r["clip"]: (r["slope_min"], r["slope_max"]) for r in summary_rows(res)}

    lo, hi = speeds(whole)["walk_02.bvh"]
    assert hi > 1.4
    assert all(1 / 2.5 < lo < hi < 2.5 for lo, hi in speeds(cut).values()), speeds(cut)
    assert cut.settings["crops"]["walk_02.bvh"][1] < motions[2].n_frames - 1
    cadence, _ = cadence_and_stride(cut.motion)
    assert abs(cadence / np.mean([cadence_and_stride(m)[0] for m in motions]) - 1) < 0.03


def test_contacts_preserve_pins_the_planted_feet(family):
    folder, _, res = family
    pinned = mean_clips(folder, executor="serial", max_iter=8, tol=1e-2, contacts="preserve")
    before = contact_quality(res.motion)["foot_sliding_m_s"]
    after = contact_quality(pinned.motion)["foot_sliding_m_s"]
    assert before > 1e-3 and after < 0.1 * before, (before, after)
    assert pinned.contacts["solved_legs"] == ["left", "right"]
    assert np.array_equal(pinned.estimate.motion.values, res.motion.values)  # the iteration is the same
