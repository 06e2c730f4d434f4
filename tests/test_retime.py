"""Retiming: slerp sampling, the Euler filter on output, warp tables, cropping."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from pipeline.motion import Joint, Motion, Skeleton
from pipeline.retime import (
    crop_frames,
    retime,
    sample_motion,
    warp_table,
    warp_table_bytes,
)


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


def test_fractional_frames_are_slerped():
    m = _motion("ZXY")
    s = np.linspace(0, m.n_frames - 1, 57) ** 1.0
    s = (s / s[-1]) ** 1.3 * (m.n_frames - 1)
    out = sample_motion(m, s)
    key = Rotation.from_euler("ZXY", m.values[:, 3:6], degrees=True)
    expect = Slerp(np.arange(m.n_frames), key)(s)
    got = Rotation.from_euler("ZXY", out[:, 3:6], degrees=True)
    assert np.max((expect.inv() * got).magnitude()) < 1e-9
    np.testing.assert_allclose(out[:, 0], np.interp(s, np.arange(m.n_frames), m.values[:, 0]))
    # A single-axis joint is interpolated linearly (exact for one axis).
    np.testing.assert_allclose(out[:, 9], np.interp(s, np.arange(m.n_frames), m.values[:, 9]))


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
