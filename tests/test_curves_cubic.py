"""Tests of pipeline.elastic.curves.resample(method="cubic") and cubic_spline_slopes.

Expected values come from scipy's CubicSpline (not-a-knot, the same end conditions), an independent
implementation, and from polynomials the spline must reproduce exactly.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from pipeline.elastic.curves import cubic_spline_slopes, resample
from pipeline.elastic.grids import uniform_knots


@pytest.mark.parametrize("m", [3, 4, 5, 17, 200])
@pytest.mark.parametrize("uniform", [True, False])
def test_cubic_resample_equals_scipy_not_a_knot_spline(m, uniform):
    rng = np.random.default_rng(m + 100 * uniform)
    y = rng.normal(size=(m, 4))
    knots = None if uniform else np.cumsum(rng.uniform(0.2, 1.8, size=m)) - 0.7
    t = uniform_knots(m - 1) if uniform else knots
    n = 3 * m + 2
    got = resample(y, n, knots, method="cubic")
    u = t[0] + uniform_knots(n - 1) * (t[-1] - t[0])
    want = CubicSpline(t, y, axis=0, bc_type="not-a-knot")(u)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-11)
    np.testing.assert_array_equal(got[[0, -1]], y[[0, -1]])


def test_cubic_spline_slopes_equal_scipy_derivative():
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.uniform(0.5, 1.5, size=30))
    y = rng.normal(size=(30, 3))
    want = CubicSpline(t, y, axis=0)(t, 1)
    np.testing.assert_allclose(cubic_spline_slopes(y, t), want, rtol=0, atol=1e-10)


def test_cubic_resample_reproduces_a_cubic_and_linear_keeps_the_polyline():
    t = np.linspace(0.0, 1.0, 11)
    poly = np.stack([1 - 2 * t + 3 * t**2 - 5 * t**3, 0.5 * t**3 + t], axis=1)
    u = np.linspace(0.0, 1.0, 41)
    want = np.stack([1 - 2 * u + 3 * u**2 - 5 * u**3, 0.5 * u**3 + u], axis=1)
    np.testing.assert_allclose(resample(poly, 41, method="cubic"), want, atol=1e-13)
    # Linear stays the piecewise-linear curve (the default): np.interp per column.
    lin = resample(poly, 41)
    np.testing.assert_allclose(lin, np.stack([np.interp(u, t, poly[:, k]) for k in range(2)], axis=1), atol=1e-15)
    assert np.abs(lin - want).max() > 1e-3  # and it is not the cubic


def test_cubic_resample_has_no_kinks_at_the_input_samples():
    """Upsampled by 4, the spline's SRV is close to continuous; the polyline's jumps at every input sample."""
    t = np.linspace(0.0, 1.0, 31)
    c = np.stack([np.sin(2 * np.pi * 2 * t), np.cos(2 * np.pi * 3 * t)], axis=1)
    for method, expect_jumps in (("linear", True), ("cubic", False)):
        v = np.diff(resample(c, 121, method=method), axis=0)
        second = np.linalg.norm(np.diff(v, axis=0), axis=1)  # |c''| h^2 at interior nodes
        at_samples, between = second[3::4], np.delete(second, np.s_[3::4])
        ratio = at_samples.mean() / between.mean()
        assert (ratio > 10.0) if expect_jumps else (0.5 < ratio < 2.0), (method, ratio)


def test_resample_rejects_an_unknown_method_and_leaves_its_input_alone():
    c = np.arange(12.0).reshape(6, 2)
    before = c.copy()
    with pytest.raises(ValueError, match="method"):
        resample(c, 10, method="quintic")
    resample(c, 10, method="cubic")
    np.testing.assert_array_equal(c, before)
