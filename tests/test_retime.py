"""Retiming: cubic and slerp sampling, the Euler filter on output, warp tables, cropping."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, RotationSpline, Slerp

from pipeline.blend.retime import (
    crop_frames,
    retime,
    sample_motion,
    warp_table,
    warp_table_bytes,
)
from pipeline.body.motion import Joint, Motion, Skeleton


def _motion(order="ZXY", frames=40, seed=1):
    rng = np.random.default_rng(seed)
    rot = [f"{a}rotation" for a in order]
    sk = Skeleton((
        Joint("Hips", -1, (0.0, 0.0, 0.0), ("Xposition", "Yposition", "Zposition", *rot)),
        Joint("Knee", 0, (0.0, -1.0, 0.0), tuple(rot)),
        Joint("Bend", 1, (0.0, -1.0, 0.0), ("Xrotation",)),
    ))
    t = np.linspace(0, 1, frames)[:, None]
    pos = np.hstack([t * 100, 90 + 2 * np.sin(8 * t), np.zeros_like(t)])
    ang = 170 * np.sin(2 * np.pi * t + rng.uniform(0, 6, 3))  # large: wraps and branch changes happen
    ang2 = 60 * np.sin(4 * np.pi * t + rng.uniform(0, 6, 3))
    bend = 40 * t
    return Motion(sk, np.hstack([pos, ang, ang2, bend]), 1 / 30)


@pytest.mark.parametrize("order", ["ZXY", "XYZ", "ZYX"])
def test_identity_warp_gives_clip_back(order):
    m = _motion(order)
    out = retime(m, np.arange(m.n_frames, dtype=float), m.frame_time_s)
    assert out.skeleton == m.skeleton and out.n_frames == m.n_frames
    np.testing.assert_allclose(out.values[:, :3], m.values[:, :3])
    for cols in (slice(3, 6), slice(6, 9)):
        r0 = Rotation.from_euler(order, m.values[:, cols], degrees=True)
        r1 = Rotation.from_euler(order, out.values[:, cols], degrees=True)
        assert np.max((r0.inv() * r1).magnitude()) < 1e-9
    # Output is continuous (no 360 jumps) even though the input wraps.
    assert np.max(np.abs(np.diff(out.values[:, 3:9], axis=0))) < 60


def test_fractional_frames_are_slerped_on_request():
    m = _motion("ZXY")
    s = np.linspace(0, m.n_frames - 1, 57) ** 1.0
    s = (s / s[-1]) ** 1.3 * (m.n_frames - 1)
    out = sample_motion(m, s, method="slerp")
    key = Rotation.from_euler("ZXY", m.values[:, 3:6], degrees=True)
    expect = Slerp(np.arange(m.n_frames), key)(s)
    got = Rotation.from_euler("ZXY", out[:, 3:6], degrees=True)
    assert np.max((expect.inv() * got).magnitude()) < 1e-9
    np.testing.assert_allclose(out[:, 0], np.interp(s, np.arange(m.n_frames), m.values[:, 0]))
    # A single-axis joint is interpolated linearly (exact for one axis).
    np.testing.assert_allclose(out[:, 9], np.interp(s, np.arange(m.n_frames), m.values[:, 9]))


def test_fractional_frames_follow_a_smooth_curve_through_the_frames():
    """The default cubic sampling: the stored rotations at integer frames, between them within a small angle of
    scipy's RotationSpline (another C^2 interpolant of the same keys), and no kink at the keys: played 4x slower,
    the angular velocity's change from one output step to the next stays far below slerp's at the keys."""
    m = _motion("ZXY", frames=60)
    key = Rotation.from_euler("ZXY", m.values[:, 6:9], degrees=True)
    at_keys = sample_motion(m, np.arange(m.n_frames, dtype=float))
    assert np.max((key.inv() * Rotation.from_euler("ZXY", at_keys[:, 6:9], degrees=True)).magnitude()) < 1e-9
    s = np.linspace(0, m.n_frames - 1, 4 * (m.n_frames - 1) + 1)
    got = Rotation.from_euler("ZXY", sample_motion(m, s)[:, 6:9], degrees=True)
    reference = RotationSpline(np.arange(m.n_frames), key)(s)
    assert np.degrees(np.max((reference.inv() * got).magnitude())) < 0.5

    def kink(values: np.ndarray) -> float:
        r = Rotation.from_euler("ZXY", values, degrees=True)
        omega = (r[:-1].inv() * r[1:]).as_rotvec()  # per output step, in the moving frame
        return float(np.max(np.linalg.norm(np.diff(omega, axis=0), axis=1)))

    slerped = sample_motion(m, s, method="slerp")[:, 6:9]
    assert kink(sample_motion(m, s)[:, 6:9]) < 0.3 * kink(slerped)
    # position channels: the spline through the samples of a smooth track stays on it between frames
    t = s / (m.n_frames - 1)
    np.testing.assert_allclose(sample_motion(m, s)[:, 1], 90 + 2 * np.sin(8 * t), atol=1e-3)


def test_retime_rate_and_bad_warp():
    m = _motion()
    out = retime(m, np.linspace(0, m.n_frames - 1, 100), 1 / 120)
    assert out.n_frames == 100 and out.frame_time_s == 1 / 120 and out.frame_time_literal is None
    with pytest.raises(ValueError, match="non-decreasing"):
        retime(m, np.array([0.0, 2.0, 1.0]), 1 / 30)


def test_warp_table_json_and_csv(tmp_path):
    table = warp_table(np.array([0.0, 0.5, 2.25]), 1 / 30, 1 / 60)
    assert table["b_time_s"] == [0.0, round(0.5 / 60, 9), round(2.25 / 60, 9)]
    js = json.loads(warp_table_bytes(table, tmp_path / "w.json"))
    assert js["b_frame"] == [0.0, 0.5, 2.25]
    csv = warp_table_bytes(table, tmp_path / "w.csv").decode().splitlines()
    assert csv[0] == "a_frame,a_time_s,b_frame,b_time_s" and csv[3].startswith("2,")


def test_crop():
    keep = crop_frames(100, 0.01, 0.2, 0.5)
    assert keep[0] == 20 and keep[-1] == 50
    with pytest.raises(ValueError, match="keep 0 frame"):
        crop_frames(100, 0.01, 5.0, 6.0)
