"""Stage 3 (pipeline/landmarks.py, knee_crossings.py, landmark_selection.py, manual_landmarks.py, landmark_plot.py;
knees from pipeline/body/semantics.py): knee crossings against analytic truth and real clips; selection; files."""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from shared_data import DATA, SAMPLES, needs_data

from pipeline.body.kinematics import forward_kinematics
from pipeline.body.motion import Joint, Motion, Skeleton
from pipeline.body.semantics import LandmarkError, NoKneesError, find_knees
from pipeline.io.bvh import read_bvh
from pipeline.landmarks import (
    ClipTooShort,
    LandmarkCountMismatch,
    LandmarkResult,
    LandmarkWarning,
    RejectedEvent,
)
from pipeline.landmarks.knee_crossings import LandmarkOptions, classify_crossings, detect_knee_crossings
from pipeline.landmarks.manual import landmarks_for, load_manual_landmarks, manual_result
from pipeline.landmarks.selection import select_landmarks
from pipeline.synth.gait import GaitParams, generate
from pipeline.viz.knee_crossings import plot_landmarks

#: Shortest plausible gait cycle (seconds between two left-knee-forward crossings) for the real walks.
MIN_GAIT_PERIOD_S = 0.5


def _skeleton(names: list[str]) -> Skeleton:
    joints = [Joint(names[0], -1, (0.0, 0.0, 0.0), ("Zrotation", "Xrotation", "Yrotation"))]
    joints += [Joint(n, 0, (0.0, -1.0, 0.0), ("Zrotation", "Xrotation", "Yrotation")) for n in names[1:]]
    return Skeleton(tuple(joints))


# ---------------------------------------------------------------------------------------------------------------
# Knee names


@pytest.mark.parametrize("left,right,extra", [
    ("LeftKnee", "RightKnee", ["LeftHip", "RightHip"]),
    ("LeftLeg", "RightLeg", ["LeftUpLeg", "RightUpLeg"]),
    ("mixamorig:LeftLeg", "mixamorig:RightLeg", ["mixamorig:LeftUpLeg", "mixamorig:RightUpLeg"]),
    ("LowerLeg_L", "LowerLeg_R", ["UpperLeg_L", "UpperLeg_R"]),
    ("L_Knee", "R_Knee", ["L_Hip", "R_Hip"]),
    ("LeftLowerLeg", "RightLowerLeg", ["LeftUpperLeg", "RightUpperLeg"]),
    ("Bip01 L Calf", "Bip01 R Calf", ["Bip01 L Thigh", "Bip01 R Thigh"]),
    ("shin.L", "shin.R", ["thigh.L", "thigh.R"]),
])
def test_knee_patterns(left, right, extra):
    names = ["Hips"] + extra + [right, left, "Spine"]
    sk = _skeleton(names)
    lk, rk = find_knees(sk)
    assert sk.joints[lk].name == left and sk.joints[rk].name == right


def test_knee_prefers_knee_over_leg_and_accepts_overrides():
    sk = _skeleton(["Hips", "LeftLeg", "RightLeg", "LeftKnee", "RightKnee"])
    lk, rk = find_knees(sk)
    assert (sk.joints[lk].name, sk.joints[rk].name) == ("LeftKnee", "RightKnee")
    lk, rk = find_knees(sk, "LeftLeg", "RightLeg")
    assert (sk.joints[lk].name, sk.joints[rk].name) == ("LeftLeg", "RightLeg")
    with pytest.raises(NoKneesError, match="no joint named 'Nope'"):
        find_knees(sk, left="Nope")


def test_no_knees_error_lists_what_it_looked_for():
    sk = _skeleton(["root", "a", "b"])
    with pytest.raises(NoKneesError) as exc:
        find_knees(sk, source="robot.bvh")
    msg = str(exc.value)
    first_line = msg.splitlines()[0]
    for needle in ("robot.bvh", "LeftKnee", "LeftLeg", "mixamorig:LeftLeg", "LowerLeg_L", "root, a, b",
                   "left_knee"):
        assert needle in first_line
    assert isinstance(exc.value, ValueError)
    m = generate(GaitParams(fps=30.0, n_steps=2))[0]
    renamed = Skeleton(tuple(replace(j, name=f"bone{i}", original_name=f"bone{i}")
                             for i, j in enumerate(m.skeleton.joints)))
    with pytest.raises(NoKneesError, match="no left knee"):
        detect_knee_crossings(Motion(renamed, m.values, m.frame_time_s, source="renamed.bvh"))


@needs_data
def test_real_skeletons_knees():
    expect = {"cmu/131_01.bvh": "LeftKnee", "bandai-namco/dataset-1_walk_normal_001.bvh": "LowerLeg_L",
              "edge-cases/test_freebvh.bvh": "mixamorig:LeftLeg", "edge-cases/test_mocapbank.bvh": "LeftKnee"}
    for rel, name in expect.items():
        sk = read_bvh(DATA / rel).skeleton
        lk, rk = find_knees(sk)
        assert sk.joints[lk].name == name
        assert sk.joints[rk].name == name.replace("Left", "Right").replace("_L", "_R")


# ---------------------------------------------------------------------------------------------------------------
# Synthetic clips: analytic truth


SYNTH_CASES = {
    "straight-30": dict(fps=30.0, n_steps=8),
    "straight-120": dict(fps=120.0, n_steps=8),
    "turning-30": dict(fps=30.0, n_steps=8, turn_rate_deg_per_step=15.0, heading_deg=40.0),
    "turning-120-right": dict(fps=120.0, n_steps=8, turn_rate_deg_per_step=-20.0, heading_deg=-150.0),
    "limp-30": dict(fps=30.0, n_steps=8, limp=0.8),
    "limp-120-right": dict(fps=120.0, n_steps=8, limp=0.6, limp_side="right"),
    "start-stop-30": dict(fps=30.0, n_steps=6, start_frames=60, stop_frames=60),
    "start-stop-120-tpose": dict(fps=120.0, n_steps=6, start_frames=150, stop_frames=150, tpose_frame=True),
    "fast-obstacle-30": dict(fps=30.0, n_steps=8, cadence=135.0, stride_length=160.0, obstacle_step=3),
    "jitter-60": dict(fps=60.0, n_steps=8, jitter_deg=2.0, seed=3),
}


def _check_against_truth(name: str, motion: Motion, truth: dict) -> float:
    r = detect_knee_crossings(motion)
    tr = np.asarray(truth["knee_crossings_frame"])
    assert r.n_events == tr.size, (name, r.events_frame, tr, r.rejected)
    err = np.abs(r.events_frame - tr)
    assert err.max() < 0.5, (name, err)
    # No event while standing: every event lies inside the walk.
    assert np.all(r.events_frame > truth["walk_start_frame"]) and np.all(r.events_frame < truth["walk_end_frame"])
    assert np.allclose(r.events_s, r.events_frame * motion.frame_time_s)
    return float(err.max())


@pytest.mark.parametrize("case", sorted(SYNTH_CASES))
def test_synthetic_crossings_match_the_analytic_truth(case):
    motion, truth = generate(GaitParams(**SYNTH_CASES[case]))
    assert len(truth["knee_crossings_frame"]) >= 3
    _check_against_truth(case, motion, truth)


def test_committed_samples_match_their_sidecars():
    paths = sorted(SAMPLES.glob("*.bvh"))
    if not paths:
        pytest.skip("no committed samples in sample_bvh/ (the generated cases above cover the same ground)")
    for p in paths:
        truth = json.loads(Path(str(p) + ".json").read_text())
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _check_against_truth(p.name, read_bvh(p), truth)


def test_standing_clip_has_no_event():
    motion, truth = generate(GaitParams(fps=30.0, n_steps=4, start_frames=60, stop_frames=60))
    stand = motion.with_values(motion.values[: int(truth["walk_start_frame"])])
    assert stand.n_frames >= 50
    with pytest.warns(LandmarkWarning, match="no joint moves horizontally"):  # standing: the hips never move
        r = detect_knee_crossings(stand)
    assert r.n_events == 0


def test_another_up_axis_gives_the_same_events():
    # The same walk in an X-up world: rotate everything by -90 degrees about Z (Y -> X). For the root's ZXY
    # channels that is an exact change of the first angle (no gimbal lock), R = R_Z(-90) R_root.
    motion, truth = generate(GaitParams(fps=30.0, n_steps=6, turn_rate_deg_per_step=10.0))
    R_fix = Rotation.from_euler("Z", -90, degrees=True)
    v = motion.values.copy()
    v[:, 0:3] = R_fix.apply(v[:, 0:3])
    R_root = Rotation.from_euler("ZXY", v[:, 3:6], degrees=True)
    v[:, 3:6] = (R_fix * R_root).as_euler("ZXY", degrees=True)
    xup = motion.with_values(v)
    px = forward_kinematics(xup).positions
    py = forward_kinematics(motion).positions
    assert np.allclose(px, R_fix.apply(py.reshape(-1, 3)).reshape(py.shape), atol=1e-9)
    ry = detect_knee_crossings(motion)
    rx = detect_knee_crossings(xup, LandmarkOptions(up_axis="X"))
    assert ry.n_events == len(truth["knee_crossings_frame"])
    assert np.allclose(ry.events_frame, rx.events_frame, atol=1e-6)
    # With the wrong up axis the facing direction is meaningless: the events do not survive.
    wrong = detect_knee_crossings(xup, LandmarkOptions(up_axis="Y"))
    assert wrong.n_events != ry.n_events or not np.allclose(wrong.events_frame, ry.events_frame, atol=0.5)


def test_in_place_clip_warns_about_the_gate():
    motion, truth = generate(GaitParams(fps=30.0, n_steps=6))
    v = motion.values.copy()
    v[:, [0, 2]] = v[:1, [0, 2]]  # the hips stay put (a treadmill walk)
    still = motion.with_values(v)
    with pytest.warns(LandmarkWarning, match="no joint moves horizontally"):
        r = detect_knee_crossings(still)
    assert r.n_events == 0 and r.rejected
    r = detect_knee_crossings(still, LandmarkOptions(min_speed_leg_per_s=0.0))
    tr = np.asarray(truth["knee_crossings_frame"])
    assert r.n_events == tr.size and np.abs(r.events_frame - tr).max() < 0.5


def test_travel_heading_on_a_straight_walk():
    motion, truth = generate(GaitParams(fps=30.0, n_steps=8, heading_deg=120.0))
    r = detect_knee_crossings(motion, LandmarkOptions(heading="travel"))
    tr = np.asarray(truth["knee_crossings_frame"])
    assert r.n_events == tr.size and np.abs(r.events_frame - tr).max() < 0.5


def test_tpose_frame_and_curve_frames():
    motion, truth = generate(GaitParams(fps=30.0, n_steps=6, tpose_frame=True))
    r = detect_knee_crossings(motion)
    assert r.first_frame == 1 and math.isnan(r.f[0]) and r.f.size == motion.n_frames
    tr = np.asarray(truth["knee_crossings_frame"])  # frame 0 = the T-pose frame, as in the motion
    assert np.abs(r.events_frame - tr).max() < 0.5
    from pipeline.unroll.curve import unroll

    with pytest.warns(UserWarning, match="T-pose"):
        curve = unroll(motion)
    assert np.array_equal(r.curve_frames(curve.first_frame, curve.n_frames), r.events_frame - 1)


# ---------------------------------------------------------------------------------------------------------------
# The rules, on hand-made signals


def _signal(t, leg=1.0, shift=0.0):
    """One gait cycle per second, |f| up to 0.3 leg; - to + crossings at t = k + shift."""
    return leg * 0.3 * np.sin(2 * np.pi * (t - shift))


def test_classify_keeps_one_event_per_cycle_at_subframe_positions():
    dt = 1 / 30
    t = np.arange(int(4.2 / dt)) * dt
    f = _signal(t, shift=0.009)  # crossings at 0.009 (no dip below -2% before it: rejected), 1.009, ... 4.009
    kept, rejected = classify_crossings(f, np.full(t.size, 1.0), 1.0, dt)
    expect = (np.arange(1, 5) + 0.009) / dt
    assert kept.size == 4
    # Linear interpolation of a sine near its zero: error well below a frame (here about 2e-4 frame).
    assert np.abs(kept - expect).max() < 0.01
    assert len(rejected) == 1 and "before" in rejected[0].reason and abs(rejected[0].time_s - 0.009) < 1e-3


def test_jitter_gives_one_event_and_is_reported():
    dt = 1 / 120
    t = np.arange(int(2.5 / dt)) * dt
    f = _signal(t)
    # A wobble inside the +-2% band just before the crossing at t = 1: - + - then up for good.
    k = int(round(1.0 / dt))
    f[k - 4:k] = [0.005, 0.008, -0.004, -0.002]
    kept, rejected = classify_crossings(f, np.full(t.size, 1.0), 1.0, dt)
    assert kept.size == 2
    assert abs(kept[0] - k) < 1e-9 and abs(kept[1] - 2 * k) < 1e-6  # the last crossing of the wobble
    assert [r.reason.split(":")[0] for r in rejected] == ["jitter"]


def test_small_swings_fail_hysteresis_and_standing_fails_the_gate():
    dt = 1 / 30
    t = np.arange(120) * dt
    small = 0.01 * np.sin(2 * np.pi * t)  # within +-2% of a unit leg
    kept, rejected = classify_crossings(small, np.full(t.size, 1.0), 1.0, dt)
    assert kept.size == 0 and rejected and all("hysteresis" in r.reason for r in rejected)
    kept, rejected = classify_crossings(_signal(t, shift=0.5), np.full(t.size, 0.05), 1.0, dt)
    assert kept.size == 0 and len(rejected) == 4 and all("speed gate" in r.reason for r in rejected)
    # The gate scales with the leg: the same speed passes for a shorter leg.
    kept, _ = classify_crossings(_signal(t, 0.3, shift=0.5), np.full(t.size, 0.05), 0.3, dt)
    assert kept.size == 4
    # A minimum period between events.
    kept, rejected = classify_crossings(_signal(t * 4, shift=0.5), np.full(t.size, 1.0), 1.0, dt,
                                        LandmarkOptions(min_period_s=0.3))
    assert np.all(np.diff(kept) * dt >= 0.3) and any("min_period_s" in r.reason for r in rejected)


# ---------------------------------------------------------------------------------------------------------------
# Real walks


def _readme_contacts() -> dict[str, int]:
    out = {}
    for readme in sorted(DATA.glob("*/README.md")):
        for line in readme.read_text().splitlines():
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if len(cells) >= 8 and cells[0].endswith(".bvh"):
                out[f"{readme.parent.name}/{cells[0]}"] = int(cells[7])
    return out


def _walks() -> list[str]:
    if not DATA.is_dir():
        return []
    return sorted(k for k in _readme_contacts() if not k.startswith("edge-cases/"))


# CMU 131_01 ("Michael Jackson styled" start-walk-stop): between 2 and 4.2 s the figure pivots 20 -> 105 -> 0
# degrees while its left foot glides without lifting, so the right leg swings twice without a left swing in
# between; only 3 left-knee-forward crossings exist (stable for facing smoothing 0 to 1 s). The README's 13
# contacts / 2 = 6.5 assumes alternating steps. Kept strict, so the day it passes someone looks again.
_COUNT_XFAIL = {"cmu/131_01.bvh": "MJ-style glide and pivot: 3 real left-over-right crossings, README expects 4.5-8.5"}


@needs_data
@pytest.mark.parametrize("rel", _walks())
def test_real_walk_counts(rel):
    contacts = _readme_contacts()[rel]
    m = read_bvh(DATA / rel)
    r = detect_knee_crossings(m)
    assert np.all(np.diff(r.events_frame) > 0)
    assert np.all(np.diff(r.events_s) >= MIN_GAIT_PERIOD_S), np.diff(r.events_s)
    if rel in _COUNT_XFAIL:
        assert abs(r.n_events - contacts / 2) > 2, "now within the README count: remove the xfail entry"
        pytest.xfail(_COUNT_XFAIL[rel])
    assert abs(r.n_events - contacts / 2) <= 2, (rel, r.n_events, contacts)


@needs_data
def test_cmu_131_01_no_event_while_standing():
    m = read_bvh(DATA / "cmu" / "131_01.bvh")
    r = detect_knee_crossings(m)
    # Standing phases found independently from the feet: before the first foot lift and after the last landing
    # (a foot is lifted when its lowest point, ankle or toe, is more than 10% of a leg length above the ground).
    sk = m.skeleton
    p = forward_kinematics(m).positions
    low = {s: np.minimum(p[:, sk.index(f"{s}Ankle"), 1], p[:, sk.index(f"{s}Toe"), 1]) for s in ("Left", "Right")}
    ground = np.percentile(np.concatenate(list(low.values())), 5)
    leg = r.leg_length
    lifted = (low["Left"] - ground > 0.1 * leg) | (low["Right"] - ground > 0.1 * leg)
    first_lift, last_lift = np.flatnonzero(lifted)[[0, -1]]
    assert first_lift * m.frame_time_s > 0.8 and (m.n_frames - last_lift) * m.frame_time_s > 1.0  # real phases
    assert r.n_events >= 3
    assert np.all(r.events_frame > first_lift) and np.all(r.events_frame < last_lift)


# ---------------------------------------------------------------------------------------------------------------
# Errors


def test_too_short_clips_give_a_clear_error():
    motion = generate(GaitParams(fps=30.0, n_steps=2))[0]
    short = Motion(motion.skeleton, motion.values[:8], motion.frame_time_s, source="short.bvh")
    with pytest.raises(ClipTooShort, match=r"short.bvh: 8 frames \(0.233 s\) is shorter than one step"):
        detect_knee_crossings(short)
    with pytest.raises(ValueError):
        detect_knee_crossings(Motion(motion.skeleton, motion.values[:2], motion.frame_time_s))


# ---------------------------------------------------------------------------------------------------------------
# Selection and manual files


def _result(frames, source="x.bvh", dt=1 / 30) -> LandmarkResult:
    fr = np.asarray(frames, dtype=float)
    return LandmarkResult(fr, fr * dt, [], np.zeros(0), np.zeros(0), np.zeros(0, bool), 1.0, dt, 100,
                          source=source)


def test_selection_modes():
    a, b = _result([5, 20, 35, 50], "a.bvh"), _result([7, 22, 37], "b.bvh")
    s = select_landmarks(a, b, "first:3")
    assert s.frames_a.tolist() == [5, 20, 35] and s.frames_b.tolist() == [7, 22, 37]
    with pytest.warns(LandmarkWarning, match=r"first:5 found only 3 .*4 in a.bvh, 3 in b.bvh"):
        s = select_landmarks(a, b, "first:5")
    assert s.n == 3
    with pytest.raises(LandmarkCountMismatch, match="4 in a.bvh and 3 in b.bvh"):
        select_landmarks(a, b, "all")
    assert select_landmarks(a, _result([1, 2, 3, 4]), "all").n == 4
    with pytest.warns(LandmarkWarning, match="common-prefix uses 3"):
        assert select_landmarks(a, b, "common-prefix").n == 3
    with pytest.raises(LandmarkError, match="expected 'first:K'"):
        select_landmarks(a, b, "first:0")


def test_manual_files_yaml_and_json(tmp_path):
    motion = generate(GaitParams(fps=30.0, n_steps=4))[0]
    motion_a = replace(motion, source=str(tmp_path / "walk_a.bvh"))
    motion_b = replace(motion, source=str(tmp_path / "walk_b.bvh"))
    y = tmp_path / "marks.yaml"
    y.write_text("clips:\n  walk_a.bvh: {frames: [12.5, 40, 71.25]}\n  walk_b:\n    seconds: [0.5, 1.5, 2.0]\n")
    man = load_manual_landmarks(y)
    ra, rb = manual_result(man, motion_a), manual_result(man, motion_b)
    assert ra.events_frame.tolist() == [12.5, 40.0, 71.25] and ra.method == "manual"
    assert np.allclose(rb.events_frame, [15.0, 45.0, 60.0])
    sel = select_landmarks(ra, rb, "all")
    assert sel.n == 3
    j = tmp_path / "marks.json"
    j.write_text(json.dumps({"walk_a": {"frames": [3, 4]}}))
    assert landmarks_for(motion_a, manual=j).events_frame.tolist() == [3.0, 4.0]
    # Knee detection and manual landmarks take the same selection path.
    detected = landmarks_for(motion_b)
    assert select_landmarks(ra, detected, "first:2").n == 2


@pytest.mark.parametrize("text,match", [
    ("clips:\n  a: {frames: [3, 2]}\n", "strictly increasing"),
    ("clips:\n  a: {frames: [1], seconds: [2]}\n", "exactly one"),
    ("clips:\n  a: {frame: [1]}\n", "unknown key"),
    ("clips:\n  a: {frames: [1, x]}\n", "list of numbers"),
    ("clips:\n  a: {frames: [-1]}\n", ">= 0"),
    ("clips: [1, 2]\n", "mapping"),
    ("clips: {a: {frames: [1]}}\nextra: 1\n", "unknown top-level"),
    ("clips: {a: [1, 2]\n", "not valid YAML"),
])
def test_manual_file_errors(tmp_path, text, match):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(LandmarkError, match=match) as exc:
        load_manual_landmarks(p)
    assert "bad.yaml" in str(exc.value)


def test_manual_lookup_errors(tmp_path):
    motion = generate(GaitParams(fps=30.0, n_steps=2))[0]
    p = tmp_path / "m.yaml"
    p.write_text("a: {frames: [1, 5000]}\n")
    man = load_manual_landmarks(p)
    with pytest.raises(LandmarkError, match="no landmarks for other.bvh; the file has a"):
        manual_result(man, replace(motion, source="other.bvh"))
    with pytest.raises(LandmarkError, match="past the clip's last frame"):
        manual_result(man, replace(motion, source="a.bvh"))


# ---------------------------------------------------------------------------------------------------------------
# Output


def test_plot_and_json(tmp_path):
    motion, _ = generate(GaitParams(fps=30.0, n_steps=6, start_frames=40))
    # Add a rejected candidate so that the plot draws one.
    r = detect_knee_crossings(motion)
    r.rejected.append(RejectedEvent(10.0, 10.0 * motion.frame_time_s, "example"))
    out = plot_landmarks(r, tmp_path / "sub" / "lm.png")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert sorted(x.name for x in out.parent.iterdir()) == ["lm.png"]  # no temporary file left behind
    d = json.loads(json.dumps(r.to_dict(signals=True)))
    assert d["events_frame"] == [float(x) for x in r.events_frame]
    assert d["knees"] == ["LeftLeg", "RightLeg"] and d["locomotion_joint"] == "Hips"
    assert len(d["f"]) == motion.n_frames and d["rejected"][-1]["reason"] == "example"


def test_gaussian_smooth_matches_scipy():
    from scipy.ndimage import gaussian_filter1d

    from pipeline.landmarks.knee_crossings import gaussian_smooth

    x = np.random.default_rng(4).normal(size=300).cumsum()
    for sigma in (0.3, 1.0, 3.0, 12.5):
        np.testing.assert_allclose(gaussian_smooth(x, sigma), gaussian_filter1d(x, sigma, mode="nearest"),
                                   rtol=0, atol=1e-12 * np.abs(x).max())


def test_the_speed_gate_warning_names_its_key_with_its_section_once(tmp_path):
    """An in-place clip (no joint moves horizontally): the `landmarks` command's warning names the config key as
    written in a config file (`landmarks.min_speed_leg_per_s`), once."""
    from click.testing import CliRunner

    from pipeline.cli.main import main
    from pipeline.io.bvh import write_bvh
    from pipeline.synth.gait import GaitParams, generate

    m, _ = generate(GaitParams(n_steps=4, fps=30.0))
    v = m.values.copy()
    sk = m.skeleton
    for ax in ("X", "Z"):
        v[:, sk.channel_index(0, f"{ax}position")] = v[0, sk.channel_index(0, f"{ax}position")]
    write_bvh(m.with_values(v), tmp_path / "in_place.bvh")
    r = CliRunner().invoke(main, ["landmarks", str(tmp_path / "in_place.bvh")])
    assert r.output.count("landmarks.min_speed_leg_per_s: 0") == 1, r.output
