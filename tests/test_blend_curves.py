"""Curve-level blending: the four methods, anchoring, gamma_tau timing and root-motion integration."""

import numpy as np
import pytest

from pipeline.blend.curves import blend_curve, blend_root_motion, blended_timing


def _walk_curves(n=241, d=4, cycles=6, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, n)[:, None]
    ph = rng.uniform(0, np.pi, d)
    a = np.sin(2 * np.pi * cycles * t + ph) + 0.1 * t
    b = 1.3 * np.sin(2 * np.pi * cycles * t + ph + 0.2) + 0.05
    return a, b


@pytest.mark.parametrize("method", ["linear", "elastic", "elastic-reparam", "elastic-landmarks"])
def test_tau_ends_reproduce_inputs(method):
    a, b = _walk_curves()
    anchors = np.linspace(0, 1, 7)[1:-1]
    for anchoring in (True, False):
        out0 = blend_curve(method, 0.0, a, b, anchors, anchoring).values
        np.testing.assert_allclose(out0, a, atol=1e-12)
        out1 = blend_curve(method, 1.0, a, b, anchors, anchoring).values
        # Without anchoring the geodesic starts at the blended start: at tau = 1 that is B's start, so B comes back.
        np.testing.assert_allclose(out1, b, atol=1e-12)


def test_geodesic_matches_independent_srv_formula():
    a, b = _walk_curves(n=31, d=2)
    tau = 0.3
    h = 1 / 30
    va, vb = np.diff(a, axis=0) / h, np.diff(b, axis=0) / h
    qa = va / np.sqrt(np.linalg.norm(va, axis=1))[:, None]
    qb = vb / np.sqrt(np.linalg.norm(vb, axis=1))[:, None]
    q = (1 - tau) * qa + tau * qb
    expect = [a[0] * 0.7 + b[0] * 0.3]
    for k in range(30):
        expect.append(expect[-1] + h * np.linalg.norm(q[k]) * q[k])
    got = blend_curve("elastic", tau, a, b, anchoring=False)
    np.testing.assert_allclose(got.values, np.array(expect), atol=1e-12)
    assert got.zero_crossings == 0


def test_zero_crossing_reported():
    a = np.array([[0.0], [1.0], [2.0]])
    b = np.array([[0.0], [-1.0], [-2.0]])
    assert blend_curve("elastic", 0.5, a, b, anchoring=False).zero_crossings == 2
    # opposite up to rounding (the exact test |q| == 0 would miss these): still reported
    c = a * (1.0 + 1e-15)
    assert blend_curve("elastic", 0.5, c, b, anchoring=False).zero_crossings == 2


def test_anchoring_removes_drift_and_reports_corrections():
    a, b = _walk_curves(cycles=12)
    anchors = np.arange(1, 12) / 12
    free = blend_curve("elastic", 0.5, a, b, (), anchoring=False)
    anch = blend_curve("elastic", 0.5, a, b, anchors, anchoring=True)
    target_end = 0.5 * (a[-1] + b[-1])
    drift_free = np.linalg.norm(free.values[-1] - target_end)
    drift_anch = np.linalg.norm(anch.values[-1] - target_end)
    assert drift_anch < 1e-12 < drift_free
    assert anch.corrections.size == 12 and np.all(anch.corrections >= 0)
    # Continuity at every anchor: the segments join without a jump larger than one grid step allows.
    steps = np.linalg.norm(np.diff(anch.values, axis=0), axis=1)
    assert steps.max() < 5 * np.median(steps)


def test_timing_puts_landmarks_at_blended_times():
    grid = np.linspace(0, 1, 401)
    phi = grid + 0.08 * np.sin(2 * np.pi * grid)  # increasing, phi(0)=0, phi(1)=1
    tau, ta, tb, dt = 0.4, 2.0, 3.0, 1 / 120
    shown = blended_timing(grid, phi, tau, ta, tb, dt)
    total = 0.6 * ta + 0.4 * tb
    assert shown.size == round(total / dt) + 1
    theta_a = 0.3
    theta_b = np.interp(theta_a, grid, phi)
    # The output frame where A's time theta_a is shown sits at (1 - tau) theta_a + tau theta_b of the output.
    u = np.interp(theta_a, shown, np.arange(shown.size) * dt) / total
    assert abs(u - (0.6 * theta_a + 0.4 * theta_b)) < 1e-3
    ref = blended_timing(grid, phi, tau, ta, tb, dt, timing="reference")
    assert ref.size == round(ta / dt) + 1 and np.allclose(ref, np.linspace(0, 1, ref.size))
    with pytest.raises(ValueError):
        blended_timing(grid, phi, tau, ta, tb, dt, timing="sometimes")


def test_root_motion_ends():
    n = 200
    t = np.linspace(0, 1, n)
    h_a = 0.3 + 0.5 * t
    p_a = np.stack([np.cumsum(np.cos(h_a)) * 0.01, np.cumsum(np.sin(h_a)) * 0.01], axis=1)
    h_b = -1.0 + 1.2 * t**2
    p_b = np.stack([5 + np.cumsum(np.cos(h_b)) * 0.02, 2 + np.cumsum(np.sin(h_b)) * 0.02], axis=1)
    y_a, y_b = 0.9 + 0.01 * np.sin(20 * t), 1.0 + 0.02 * np.cos(20 * t)
    h, p, y = blend_root_motion(0.0, h_a, p_a, y_a, h_b, p_b, y_b)
    np.testing.assert_allclose(h, h_a, atol=1e-12)
    np.testing.assert_allclose(p, p_a, atol=1e-12)
    np.testing.assert_allclose(y, y_a)
    # tau = 1: B's path, rigidly moved to start at A's start position and heading.
    h, p, y = blend_root_motion(1.0, h_a, p_a, y_a, h_b, p_b, y_b)
    rot = h_a[0] - h_b[0]
    c, s = np.cos(rot), np.sin(rot)
    moved = (p_b - p_b[0]) @ np.array([[c, s], [-s, c]]) + p_a[0]
    np.testing.assert_allclose(p, moved, atol=1e-9)
    np.testing.assert_allclose(h, h_b + rot, atol=1e-12)
    np.testing.assert_allclose(y, y_b)


def test_bad_arguments():
    a, b = _walk_curves(n=20)
    with pytest.raises(ValueError, match="unknown blend method"):
        blend_curve("cubic", 0.5, a, b)
    with pytest.raises(ValueError, match="tau"):
        blend_curve("linear", 1.5, a, b)
    with pytest.raises(ValueError, match="same grid|share one grid"):
        blend_curve("elastic", 0.5, a, b[:-1])
