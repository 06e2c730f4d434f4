"""Per-clip kinematics computed once per job and passed to stages 2 and 3 (``pipeline.body.kinematics.ClipKinematics``).

Unroll and the knee-crossing detector take a clip's kinematics as an optional argument and compute them when it is
not given. These tests check that passing them changes nothing (bit for bit, on clips with and without a leading
T-pose, where the stages use the pose from frame 1 on), that the stages really use what they are given (so a job
that passes them computes them once), and that ``pipeline.jobs.pair.prepare_pair`` equals the stages run without them.
"""

from __future__ import annotations

import warnings
from dataclasses import fields, replace

import numpy as np
import pytest
from shared_data import DATA, SAMPLES

from pipeline.body.kinematics import (
    ClipKinematics,
    Pose,
    clip_kinematics,
    forward_kinematics,
    local_rotations,
    pose_steps_deg,
)
from pipeline.body.motion import Motion
from pipeline.config import Config, load_config
from pipeline.io.bvh import read_bvh
from pipeline.jobs.options import unroll_options
from pipeline.jobs.pair import landmark_stage, prepare_pair
from pipeline.landmarks.knee_crossings import LandmarkOptions, detect_knee_crossings
from pipeline.unroll.curve import JointCurve, UnrollOptions, unroll
from pipeline.unroll.pair_lift import unroll_pair

CLIPS = [SAMPLES / "walk_6steps.bvh", SAMPLES / "walk_30fps.bvh", SAMPLES / "walk_turning.bvh"]
REAL = [DATA / "cmu" / "131_01.bvh", DATA / "bandai-namco" / "dataset-1_walk_normal_002.bvh"]
CLIPS += [p for p in REAL if p.is_file()]


def _read(path) -> Motion:
    return read_bvh(path)


def _same(x, y) -> bool:
    """Bitwise equality of two values of a JointCurve / LandmarkResult field (arrays, dicts of arrays, others)."""
    if isinstance(x, np.ndarray):
        return x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()
    if isinstance(x, dict):
        return x.keys() == y.keys() and all(_same(x[k], y[k]) for k in x)
    return x == y


def _assert_same_curve(a: JointCurve, b: JointCurve) -> None:
    for f in fields(JointCurve):
        assert _same(getattr(a, f.name), getattr(b, f.name)), f.name


def test_clip_kinematics_are_the_three_functions_bit_for_bit() -> None:
    m = _read(SAMPLES / "walk_30fps.bvh")
    k = clip_kinematics(m)
    assert k.rotations.tobytes() == local_rotations(m).tobytes()
    assert k.steps_deg.tobytes() == pose_steps_deg(m).tobytes()
    pose = forward_kinematics(m)
    assert k.pose.positions.tobytes() == pose.positions.tobytes()
    assert k.pose.rotations.tobytes() == pose.rotations.tobytes()


@pytest.mark.parametrize("path", CLIPS, ids=lambda p: p.stem)
def test_pose_from_frame_1_is_the_pose_of_the_trimmed_clip_bit_for_bit(path) -> None:
    # What unroll and the detector rely on after dropping a T-pose frame: forward kinematics works frame by frame.
    m = _read(path)
    tail = forward_kinematics(m.with_values(m.values[1:]))
    sliced = clip_kinematics(m).pose_from(1)
    assert sliced.positions.tobytes() == np.ascontiguousarray(tail.positions).tobytes()
    assert sliced.rotations.tobytes() == np.ascontiguousarray(tail.rotations).tobytes()


@pytest.mark.parametrize("path", CLIPS, ids=lambda p: p.stem)
@pytest.mark.parametrize("options", [
    UnrollOptions(),
    UnrollOptions(heading="travel", tpose="drop"),
    UnrollOptions(rotation="expmap", channels="lower_body", tpose="keep"),
], ids=["default", "travel-drop", "expmap-lower-keep"])
def test_unroll_with_passed_kinematics_equals_unroll_computing_them(path, options) -> None:
    m = _read(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        inside = unroll(m, options)
        passed = unroll(m, options, kinematics=clip_kinematics(m))
    _assert_same_curve(passed, inside)


@pytest.mark.parametrize("path", CLIPS, ids=lambda p: p.stem)
@pytest.mark.parametrize("options", [LandmarkOptions(), LandmarkOptions(heading="travel", tpose="keep")],
                         ids=["default", "travel-keep"])
def test_detection_with_passed_kinematics_equals_detection_computing_them(path, options) -> None:
    m = _read(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        inside = detect_knee_crossings(m, options)
        passed = detect_knee_crossings(m, options, kinematics=clip_kinematics(m))
    assert inside.n_events > 0
    for f in fields(type(inside)):
        x, y = getattr(passed, f.name), getattr(inside, f.name)
        assert _same(x, y), f.name


def test_unroll_pair_with_passed_kinematics_equals_unroll_pair_computing_them() -> None:
    a, b = _read(SAMPLES / "walk_6steps.bvh"), _read(SAMPLES / "walk_30fps.bvh")
    for options in (UnrollOptions(), UnrollOptions(rotation="expmap")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            inside = unroll_pair(a, b, options)
            passed = unroll_pair(a, b, options, (clip_kinematics(a), clip_kinematics(b)))
        for x, y in zip(passed, inside, strict=True):
            _assert_same_curve(x, y)


@pytest.mark.parametrize("config", [None, "configs/retime.yaml"])
def test_prepare_pair_equals_the_stages_without_passed_kinematics(config) -> None:
    # prepare_pair computes each clip's kinematics once and passes them to unroll and the landmark stage; the
    # result must be what the two stages give when each computes its own.
    cfg = load_config(config) if config else Config()
    a, b = _read(SAMPLES / "walk_6steps.bvh"), _read(SAMPLES / "walk_30fps.bvh")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = prepare_pair(a, b, cfg)
        ca, cb, la, lb, record = p.ca, p.cb, p.la, p.lb, p.record
        ca0, cb0 = unroll_pair(a, b, unroll_options(cfg))
        s = landmark_stage(a, b, ca0, cb0, cfg)
        ca0, cb0, la0, lb0, record0 = s.curve_a, s.curve_b, s.frames_a, s.frames_b, s.record
    assert (ca.first_frame, cb.first_frame) == (0, 1)  # walk_30fps starts with a T-pose: the pose from frame 1
    _assert_same_curve(ca, ca0)
    _assert_same_curve(cb, cb0)
    assert la.tobytes() == la0.tobytes() and lb.tobytes() == lb0.tobytes() and la.size >= 3
    assert record == record0


def _moved(k: ClipKinematics, shift: np.ndarray | None = None, scale: float = 1.0) -> ClipKinematics:
    return replace(k, pose=Pose(positions=k.pose.positions * scale + (0.0 if shift is None else shift),
                                rotations=k.pose.rotations))


def test_unroll_uses_the_pose_it_is_given() -> None:
    # The locomotion track comes from the given pose, not from a pose of its own: shift the given positions and
    # the track shifts by exactly that (the heading, from hip differences, cannot change).
    m = _read(SAMPLES / "walk_6steps.bvh")
    k = clip_kinematics(m)
    shift = np.array([100.0, 0.0, -50.0])
    plain = unroll(m, kinematics=k)
    moved = unroll(m, kinematics=_moved(k, shift))
    assert np.allclose(moved.locomotion_positions - plain.locomotion_positions, shift, rtol=0, atol=1e-9)
    assert np.allclose(moved.heading_rad, plain.heading_rad, rtol=0, atol=1e-12)
    assert moved.values.tobytes() == plain.values.tobytes()


def test_detection_uses_the_pose_it_is_given() -> None:
    # Positions twice as large: leg length, knee signal and speed double, the events (thresholds in leg lengths)
    # stay where they are.
    m = _read(SAMPLES / "walk_6steps.bvh")
    k = clip_kinematics(m)
    plain = detect_knee_crossings(m, kinematics=k)
    big = detect_knee_crossings(m, kinematics=_moved(k, scale=2.0))
    assert big.leg_length == pytest.approx(2.0 * plain.leg_length, rel=1e-12)
    assert np.allclose(big.f, 2.0 * plain.f, rtol=1e-9, atol=1e-9)
    assert np.allclose(big.speed, 2.0 * plain.speed, rtol=1e-9, atol=1e-9)
    assert plain.n_events >= 2
    assert np.allclose(big.events_frame, plain.events_frame, rtol=0, atol=1e-9)


def test_another_clips_kinematics_are_refused() -> None:
    a, b = _read(SAMPLES / "walk_6steps.bvh"), _read(SAMPLES / "walk_30fps.bvh")
    assert a.n_frames != b.n_frames
    wrong = clip_kinematics(b)
    with pytest.raises(ValueError, match="kinematics of .* frames"):
        unroll(a, kinematics=wrong)
    with pytest.raises(ValueError, match="kinematics of .* frames"):
        detect_knee_crossings(a, kinematics=wrong)
