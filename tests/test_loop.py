"""``loop`` (issue #19) on synthetic walks: the seam closed and the raw one not, the exact length, the feet, the
root path repeated, the projection's change, bad input, the CLI and ``job.kind: loop``."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from pipeline.cli.main import main
from pipeline.config import Config
from pipeline.io.bvh import format_bvh, read_bvh
from pipeline.loop import NoCycleError, loop_clip
from pipeline.run_config import run_config
from pipeline.synth.gait import GaitParams, generate


def _walk(**kw):
    params = {"n_steps": 8, "fps": 60.0, "start_frames": 20, "stop_frames": 20, **kw}
    m, _ = generate(GaitParams(**params))
    return m


def _drifting(m):
    """The walk with a slow drift (a tiring walker: the trunk leans on, the arms hang lower): no two cycles alike."""
    v = m.values.copy()
    ramp = np.linspace(0.0, 1.0, m.n_frames)
    sk = m.skeleton
    for name, channel, deg in (("Spine", "Xrotation", 25.0), ("Spine1", "Xrotation", 15.0),
                               ("LeftArm", "Zrotation", 20.0), ("RightArm", "Zrotation", -20.0)):
        v[:, sk.channel_index(sk.index(name), channel)] += deg * ramp
    return m.with_values(v)


@pytest.fixture(scope="module")
def periodic():
    return loop_clip(_walk())


@pytest.fixture(scope="module")
def drifting():
    return loop_clip(_drifting(_walk()))


def test_seam_closed_where_the_raw_cut_jumps(drifting):
    seam = drifting.record["seam"]
    assert seam["closed"] <= 1.5 * seam["median_step"]
    assert seam["raw"] >= 3.0 * seam["closed"]
    assert seam["raw"] >= 2.0 * seam["median_step"]


def test_periodic_walk_seam_is_a_normal_step(periodic):
    seam = periodic.record["seam"]
    assert 0.2 * seam["median_step"] <= seam["closed"] <= 1.5 * seam["median_step"]


def test_exact_length_and_no_duplicated_frame(periodic, tmp_path):
    sp = periodic.record["span"]
    n = sp["end_frame"] - sp["frames"][0]
    assert periodic.motion.n_frames == n == periodic.span.n_frames
    assert sp["frames"][1] == sp["end_frame"] - 1
    path = tmp_path / "c.bvh"
    path.write_text(format_bvh(periodic.motion, 6))
    back = read_bvh(path)
    assert back.n_frames == n
    # The last frame is not the first again: the loop's next frame is.
    assert not np.allclose(back.values[-1], back.values[0], atol=1e-3)
    # One cycle of a 110 steps/min walk at 60 fps: 2 steps of 0.545 s.
    assert abs(n - 2 * 60.0 * 60.0 / 110.0) <= 3


def test_projection_change_smaller_when_nearly_closed(periodic, drifting):
    p, d = periodic.record["projection"], drifting.record["projection"]
    assert p["srv_change_l2"] > 0 and d["srv_change_l2"] > 0
    assert p["srv_change_l2"] < 0.3 * d["srv_change_l2"]
    assert 0 < p["curve_change_l2_rad"] < 0.3 * d["curve_change_l2_rad"]
    assert p["max_channel_change_deg"] < d["max_channel_change_deg"]
    assert d["gap_max_deg"] > 3.0


def test_feet_slide_no_more_than_the_input(drifting):
    feet = drifting.record["feet"]
    assert feet["cycle_sliding_m_s"] <= feet["input_sliding_m_s"]
    seam = [v for v in feet["seam_planted_speed_m_s"].values() if v is not None]
    assert seam, "a foot is planted across the seam (the cycle starts near a contact)"
    assert max(seam) < 0.01
    assert drifting.record["contacts"]["mode"] == "preserve"
    assert drifting.record["contacts"]["solved_legs"] == ["left", "right"]


def _root_path(motion):
    from pipeline.body.kinematics import forward_kinematics

    return forward_kinematics(motion).positions[:, 0]


def test_travel_repeated_three_times_walks_on(periodic):
    L = periodic.motion.n_frames
    p = _root_path(periodic.repeated)[:, [0, 2]]
    assert len(p) == 3 * L
    step = np.linalg.norm(np.diff(p, axis=0), axis=1)
    typical = np.median(step)
    for k in (L, 2 * L):
        assert step[k - 1] <= 1.5 * typical
        assert step[k - 1] >= 0.5 * typical
    travel = np.linalg.norm(periodic.record["root"]["travel_per_cycle"])
    assert travel == pytest.approx(130.0, rel=0.05)  # the generator's stride, cm
    assert np.linalg.norm(p[-1] - p[0]) > 2.5 * travel


def test_turning_walk_turns_the_same_every_cycle():
    res = loop_clip(_walk(turn_rate_deg_per_step=4.0, n_steps=10))
    assert res.record["root"]["turn_per_cycle_deg"] == pytest.approx(8.0, abs=1.5)
    p = _root_path(res.repeated)[:, [0, 2]]
    step = np.linalg.norm(np.diff(p, axis=0), axis=1)
    L = res.motion.n_frames
    assert max(step[L - 1], step[2 * L - 1]) <= 1.5 * np.median(step)
    # The body turns with the path: in the world frame (no heading taken out) the pose flows across the seams.
    from pipeline.loop.seam import pose_change, relative_positions

    rel = relative_positions(res.repeated, 0, np.zeros(res.repeated.n_frames))
    change = pose_change(rel[:-1], rel[1:])
    assert max(change[L - 1], change[2 * L - 1]) <= 1.5 * np.median(change)


def test_in_place_stays_put():
    res = loop_clip(_walk(), root="in-place")
    p = _root_path(res.motion)[:, [0, 2]]
    assert res.record["root"]["travel_per_cycle"] == [0.0, 0.0, 0.0]
    assert np.ptp(p, axis=0).max() < 15.0  # no travel left (the generator's hips do not sway; the real walks' do)
    step = np.linalg.norm(np.diff(np.vstack([p, p[:1]]), axis=0), axis=1)
    assert step[-1] <= 2.0 * np.median(step) + 1e-6
    assert res.record["seam"]["closed"] <= 1.5 * res.record["seam"]["median_step"]


def test_two_cycles_are_twice_as_long(periodic):
    two = loop_clip(_walk(), cycles=2)
    assert abs(two.motion.n_frames - 2 * periodic.motion.n_frames) <= 3
    assert two.record["span"]["cycles"] == 2


def test_clip_without_a_cycle_is_a_clear_error():
    with pytest.raises(NoCycleError, match="no gait cycle"):
        loop_clip(_walk(n_steps=2))
    with pytest.raises(NoCycleError, match="crossings"):
        loop_clip(_walk(n_steps=8), cycles=20)


def test_cli_writes_the_cycle_and_its_sidecar(tmp_path):
    clip = tmp_path / "walk.bvh"
    clip.write_text(format_bvh(_walk(), 5))
    out = tmp_path / "o" / "cycle.bvh"
    r = CliRunner().invoke(main, ["loop", str(clip), "-o", str(out), "--in-place", "--usd", str(tmp_path / "c.usda")])
    assert r.exit_code == 0, r.output
    meta = json.loads((tmp_path / "o" / "cycle.bvh.json").read_text())
    assert meta["kind"] == "loop" and meta["root"]["mode"] == "in-place"
    assert meta["config"]["loop"]["cycles"] == 1
    assert read_bvh(out).n_frames == meta["frames_out"] == meta["span"]["end_frame"] - meta["span"]["frames"][0]
    assert (tmp_path / "c.usda").read_text().startswith("#usda")
    assert "seam" in r.output and "unroll" in r.output
    # the printed line is the job's LoopSummary, which says what the sidecar says
    sp = meta["span"]
    assert (f"cycle: frames {sp['frames'][0]}-{sp['frames'][1]} ({sp['s'][0]:.3f}-{sp['s'][1]:.3f} s, "
            f"{meta['frames_out']} frames, {sp['cycles']} cycle(s)); seam {meta['seam']['raw_ratio']:.2f}x") in r.output
    quiet = CliRunner().invoke(main, ["loop", str(clip), "-o", str(tmp_path / "q.bvh"), "-q"])
    assert quiet.exit_code == 0 and "[elastic-mocap]" not in quiet.output
    bad = tmp_path / "short.bvh"
    bad.write_text(format_bvh(_walk(n_steps=2), 5))
    r = CliRunner().invoke(main, ["loop", str(bad), "-o", str(tmp_path / "x.bvh")])
    assert r.exit_code == 1 and "no gait cycle" in r.output
    assert not (tmp_path / "x.bvh").exists()
    r = CliRunner().invoke(main, ["loop", str(clip), "-o", str(clip)])
    assert r.exit_code == 1 and "input" in r.output


def test_run_config_loop_job(tmp_path):
    clip = tmp_path / "walk.bvh"
    clip.write_text(format_bvh(_walk(), 5))
    cfg = tmp_path / "loop.yaml"
    cfg.write_text("loop:\n  cycles: 2\n  root: in-place\njob:\n  kind: loop\n  clip: walk.bvh\n  output: out/c.bvh\n")
    written = run_config(cfg)
    assert [p.name for p in written] == ["c.bvh", "c.bvh.json"]
    meta = json.loads((tmp_path / "out" / "c.bvh.json").read_text())
    assert meta["span"]["cycles"] == 2 and meta["root"]["mode"] == "in-place"


def test_loop_section_does_not_change_other_sidecars():
    assert "loop" not in Config().model_dump()


def test_bench_quick_prints_its_figures():
    import os
    import re
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    env = dict(os.environ)
    env.setdefault("NUMBA_CACHE_DIR", str(repo / ".numba_cache"))
    res = subprocess.run([sys.executable, str(repo / "bench" / "loop.py"), "--quick"], cwd=repo, env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    out = res.stdout
    m = re.search(r"loop_job \(API\) warm: ([\d.]+) s .* target ([\d.]+)", out)
    assert m and float(m.group(2)) == pytest.approx(float(m.group(1)), abs=0.006)
    assert float(m.group(1)) < 5.0
    assert len(re.findall(r"elastic-mocap loop process warm", out)) == 2
    assert re.search(r"cycle of \d+ frames", out)


def test_cycle_keeps_away_from_an_obstacle_step():
    from pipeline.landmarks.events import detect_events

    # Step 2 of 10 lifts the foot high (an obstacle): the cycle is a later one, with the candidates around the
    # lift refused, saying so.
    m = _walk(n_steps=10, obstacle_step=2)
    lifts = [e.frame for e in detect_events(m).of_kind("clearance")]
    assert len(lifts) == 1
    res = loop_clip(m)
    a, b = res.record["span"]["frames"]
    assert a > lifts[0] + 12
    assert sum("near a clearance" in c.get("refused", "") for c in res.span.candidates) >= 2
    # With the obstacle in the middle of a 6-step walk, no cycle is clean: a clear error.
    with pytest.raises(NoCycleError, match="near a clearance"):
        loop_clip(_walk(n_steps=6, obstacle_step=3))


@pytest.mark.parametrize("d", [1, 3, 70])
def test_close_span_any_dimension(d):
    from pipeline.loop.closing import close_span

    rng = np.random.default_rng(d)
    L = 80
    t = np.arange(L + 1) / L
    amp = rng.uniform(0.2, 1.0, d)
    c = amp * np.sin(2 * np.pi * t[:, None] + rng.uniform(0, 6, d))  # periodic: c[L] == c[0]
    same = close_span(c)
    assert same.srv_change < 1e-9 and same.max_change < 1e-9
    np.testing.assert_allclose(same.values, c[:-1], atol=1e-9)
    gap = rng.normal(0.0, 0.05, d)
    opened = c + t[:, None] * gap  # a drift: the end misses the start by ``gap``
    res = close_span(opened)
    np.testing.assert_allclose(res.gap, gap, atol=1e-12)
    assert res.values.shape == (L, d)
    seam = np.linalg.norm(res.values[0] - res.values[-1])
    steps = np.linalg.norm(np.diff(res.values, axis=0), axis=1)
    assert seam <= 1.2 * steps.max()  # the last frame flows into the first
    # The change is of the gap's size, not more: the curve moves by about the gap spread over the cycle.
    assert res.max_change <= 1.0 * np.abs(gap).max() + 1e-12
    assert res.srv_change > 0


def test_close_span_refuses_a_curve_that_goes_nowhere_back():
    from pipeline.loop.closing import close_span

    line = np.linspace(0.0, 1.0, 30)[:, None] * np.array([1.0, 2.0])  # straight out, never back
    with pytest.raises(ValueError, match="cannot close"):
        close_span(line)


def test_the_checks_given_precomputed_contacts_and_kinematics_equal_their_own():
    """The loop computes the repeated cycle's contacts and FK once for both checks; given them, contact_quality
    and seam_foot_speeds give exactly what they compute themselves."""
    from pipeline.body.kinematics import forward_kinematics
    from pipeline.contacts.detect import detect_contacts
    from pipeline.loop.seam import seam_foot_speeds
    from pipeline.metrics.clip import contact_quality

    m, _ = generate(GaitParams(n_steps=6, fps=60))
    contacts = detect_contacts(m, "Y")
    pose = forward_kinematics(m)
    given = contact_quality(m, meters_per_unit=0.01, contacts=contacts, positions=pose.positions)
    assert json.dumps(given, sort_keys=True) == json.dumps(contact_quality(m, meters_per_unit=0.01), sort_keys=True)
    own = seam_foot_speeds(m, 60, 0.01)
    assert seam_foot_speeds(m, 60, 0.01, contacts=contacts, positions=pose.positions) == own


def test_an_in_place_cycle_starts_at_the_origin_unless_asked_otherwise(tmp_path):
    """Issue #26: `loop --in-place` puts the root's first frame at the ground plane's origin (x, z = 0);
    `loop.origin: false` keeps where the cycle starts in the clip."""
    from click.testing import CliRunner

    from pipeline.cli.main import main
    from pipeline.io.bvh import read_bvh

    def first_root_xz(*extra: str) -> tuple[float, float]:
        out = tmp_path / "c.bvh"
        r = CliRunner().invoke(main, ["loop", "sample_bvh/walk_6steps.bvh", "-o", str(out), "--in-place", "-q",
                                      *extra])
        assert r.exit_code == 0, r.output
        m = read_bvh(out)
        return tuple(float(m.values[0, m.skeleton.channel_index(0, f"{ax}position")]) for ax in "XZ")

    assert first_root_xz() == pytest.approx((0.0, 0.0), abs=1e-6)
    cfg = tmp_path / "keep.yaml"
    cfg.write_text("loop:\n  origin: false\n")
    x, z = first_root_xz("--config", str(cfg))
    assert abs(x) + abs(z) > 10.0  # the cycle starts 0.8 m into the sample walk


def test_loop_view_plays_the_clip_and_the_cycle_three_times(tmp_path):
    """Issue #26: `loop --view PAGE` writes, with the cycle's files, a page of the input and the cycle played
    three times (3 x the cycle's frames), which is how its seams show in use."""
    import json
    import re

    from click.testing import CliRunner

    from pipeline.cli.main import main
    from pipeline.io.bvh import read_bvh

    out, page = tmp_path / "c.bvh", tmp_path / "c.html"
    r = CliRunner().invoke(main, ["loop", "sample_bvh/walk_6steps.bvh", "-o", str(out), "--view", str(page), "-q"])
    assert r.exit_code == 0, r.output
    m = re.search(r'<script id="player-data" type="application/json">(.*?)</script>', page.read_text(), re.S)
    clips = json.loads(m.group(1).replace("<\\/", "</"))["clips"]
    assert [c["n_frames"] for c in clips] == [read_bvh("sample_bvh/walk_6steps.bvh").n_frames,
                                              3 * read_bvh(out).n_frames]
    bad = tmp_path / "c.txt"
    r = CliRunner().invoke(main, ["loop", "sample_bvh/walk_6steps.bvh", "-o", str(tmp_path / "d.bvh"), "--view",
                                  str(bad)])
    assert r.exit_code == 1 and not (tmp_path / "d.bvh").exists()
