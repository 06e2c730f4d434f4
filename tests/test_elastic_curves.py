"""Tests of pipeline.elastic.curves: merged pieces, the exact action, geodesics, warps, resampling."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.elastic.curves import (
    act,
    antiparallel_pieces,
    compose_warps,
    curve_from_q,
    distance_sq,
    inner,
    invert_warp,
    norm_sq,
    open_distance,
    open_geodesic,
    resample,
    warp_eval,
)
from pipeline.elastic.grids import merged_knots, pieces, uniform_knots
from pipeline.elastic.srv import srv
from pipeline.elastic.warp_cases import random_warp


def _curve(rng: np.random.Generator, n: int, d: int) -> np.ndarray:
    return np.cumsum(rng.normal(size=(n, d)), axis=0)


def _knots(rng: np.random.Generator, m: int) -> np.ndarray:
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.2, 3.0, size=m))])
    return t / t[-1]


def _pc_eval(knots: np.ndarray, values: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Evaluate a piecewise-constant function at points s (right-continuous, last piece closed)."""
    j = np.clip(np.searchsorted(knots, s, side="right") - 1, 0, len(values) - 1)
    return values[j]


def test_uniform_and_merged_knots() -> None:
    t = uniform_knots(10)
    assert t[0] == 0.0 and t[-1] == 1.0 and np.array_equal(t, np.arange(11) / 10)
    m = merged_knots(uniform_knots(2), uniform_knots(3))
    np.testing.assert_array_equal(m, [0.0, 1 / 3, 0.5, 2 / 3, 1.0])
    with pytest.raises(ValueError, match="same interval"):
        merged_knots(uniform_knots(2), np.array([0.0, 0.5, 0.9]))
    with pytest.raises(ValueError, match="positive integer"):
        uniform_knots(0)
    # endpoints within 1e-12 are taken as equal
    m2 = merged_knots(uniform_knots(2), np.array([0.0, 0.3, 1.0 - 1e-15]))
    np.testing.assert_array_equal(m2, [0.0, 0.3, 0.5, 1.0])
    _, lengths, (i0, i1) = pieces(uniform_knots(2), uniform_knots(3))
    np.testing.assert_allclose(lengths, [1 / 3, 1 / 6, 1 / 6, 1 / 3])
    assert list(i0) == [0, 0, 1, 1] and list(i1) == [0, 1, 1, 2]


def test_inner_and_norm_against_dense_midpoints() -> None:
    rng = np.random.default_rng(1)
    k0, k1 = _knots(rng, 7), _knots(rng, 11)
    q0, q1 = rng.normal(size=(7, 3)), rng.normal(size=(11, 3))
    # dense midpoint rule; a piecewise-constant integrand with J jumps has error <= J * h * max|f|
    n = 200_000
    s = (np.arange(n) + 0.5) / n
    f = np.sum(_pc_eval(k0, q0, s) * _pc_eval(k1, q1, s), axis=1)
    bound = (7 + 11) * np.max(np.abs(f)) / n
    assert abs(inner(q0, k0, q1, k1) - np.mean(f)) <= bound
    assert np.isclose(inner(q0, k0, q1, k1), inner(q1, k1, q0, k0), rtol=1e-14)
    assert np.isclose(norm_sq(q0, k0), inner(q0, k0, q0, k0), rtol=1e-14)
    assert np.isclose(distance_sq(q0, k0, q1, k1),
                      norm_sq(q0, k0) + norm_sq(q1, k1) - 2 * inner(q0, k0, q1, k1), rtol=1e-12)
    with pytest.raises(ValueError, match="different dimensions"):
        inner(q0, k0, q1[:, :2], k1)


def test_open_distance_on_different_grids_equals_refined_grid() -> None:
    # inserting a curve's own interpolated points refines its grid without changing its SRV function,
    # so the distance on merged pieces equals the plain distance on one common grid
    rng = np.random.default_rng(2)
    c0, c1 = _curve(rng, 9, 2), _curve(rng, 13, 2)
    t0, t1 = uniform_knots(8), uniform_knots(12)
    common = np.union1d(t0, t1)
    r0 = np.stack([np.interp(common, t0, c0[:, j]) for j in range(2)], axis=1)
    r1 = np.stack([np.interp(common, t1, c1[:, j]) for j in range(2)], axis=1)
    q0, q1 = srv(r0, common), srv(r1, common)
    expected = np.sqrt(np.sum(np.diff(common) * np.sum((q0 - q1) ** 2, axis=1)))
    assert np.isclose(open_distance(c0, c1), expected, rtol=1e-12)
    assert open_distance(c0, c0) == 0.0
    assert np.isclose(open_distance(c0, c1), open_distance(c1, c0), rtol=1e-14)
    # translation invariance
    assert np.isclose(open_distance(c0 + 5.0, c1 - 2.0), open_distance(c0, c1), rtol=1e-12)


@pytest.mark.parametrize("uniform", [True, False])
def test_geodesic_end_points_and_linear_distance(uniform: bool) -> None:
    rng = np.random.default_rng(3 if uniform else 4)
    c0, c1 = _curve(rng, 15, 3), _curve(rng, 22, 3)
    k0 = None if uniform else _knots(rng, 14)
    k1 = None if uniform else _knots(rng, 21)
    t0 = uniform_knots(14) if k0 is None else k0
    t1 = uniform_knots(21) if k1 is None else k1
    g0 = open_geodesic(c0, c1, 0.0, k0, k1)
    g1 = open_geodesic(c0, c1, 1.0, k0, k1)
    np.testing.assert_array_equal(g0.knots, np.union1d(t0, t1))
    e0 = np.stack([np.interp(g0.knots, t0, c0[:, j]) for j in range(3)], axis=1)
    e1 = np.stack([np.interp(g1.knots, t1, c1[:, j]) for j in range(3)], axis=1)
    assert np.max(np.abs(g0.curve - e0)) < 1e-12
    assert np.max(np.abs(g1.curve - e1)) < 1e-12
    assert g0.zero_crossings == () and g1.zero_crossings == ()
    total = open_distance(c0, c1, k0, k1)
    for tau in (0.1, 0.35, 0.5, 0.9):
        g = open_geodesic(c0, c1, tau, k0, k1)
        # the curve's SRV on the merged knots is the blended q (exact inverse)
        np.testing.assert_allclose(srv(g.curve, g.knots), g.q, rtol=1e-10, atol=1e-12)
        assert np.isclose(open_distance(c0, g.curve, k0, g.knots), tau * total, rtol=1e-10)
        assert np.isclose(open_distance(g.curve, c1, g.knots, k1), (1 - tau) * total, rtol=1e-10)
        np.testing.assert_allclose(g.curve[0], (1 - tau) * c0[0] + tau * c1[0], rtol=1e-15)


def test_geodesic_zero_crossings() -> None:
    rng = np.random.default_rng(5)
    c0 = _curve(rng, 8, 2)
    d1 = np.diff(c0, axis=0).copy()
    d1[3] = -d1[3]  # c1' = -c0' on segment 3
    d1[5] = -2.0 * d1[5]  # c1' = -2 c0' on segment 5: |q1| = sqrt(2) |q0|, the line hits 0 at 1/(1+sqrt 2)
    c1 = np.concatenate([c0[:1], c0[0] + np.cumsum(d1, axis=0)])
    g = open_geodesic(c0, c1, 0.5)
    assert [z.piece for z in g.zero_crossings] == [3]
    z = g.zero_crossings[0]
    assert np.isclose(z.t_start, 3 / 7) and np.isclose(z.t_end, 4 / 7) and np.isclose(z.tau, 0.5)
    assert np.max(np.abs(g.q[3])) < 1e-12 * np.max(np.abs(srv(c0)[3]))
    tau5 = 1.0 / (1.0 + np.sqrt(2.0))
    g5 = open_geodesic(c0, c1, tau5)
    assert [z.piece for z in g5.zero_crossings] == [5]
    assert np.isclose(g5.zero_crossings[0].tau, tau5, rtol=1e-12)
    # the curve stops on those segments
    assert np.allclose(g.curve[4], g.curve[3], atol=1e-14)
    ap = antiparallel_pieces(srv(c0), None, srv(c1), None)
    assert [z.piece for z in ap] == [3, 5]
    assert np.isclose(ap[1].tau, tau5, rtol=1e-12)
    # other taus: no vanishing piece
    assert open_geodesic(c0, c1, 0.2).zero_crossings == ()


# ---------------------------------------------------------------------------------------------------------------
# the action
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("uniform_phi", [True, False])
def test_act_against_dense_quadrature(uniform_phi: bool) -> None:
    rng = np.random.default_rng(6 if uniform_phi else 7)
    m1, n_phi, d = 9, 7, 3
    k1 = _knots(rng, m1)
    q1 = rng.normal(size=(m1, d))
    tphi = uniform_knots(n_phi - 1) if uniform_phi else _knots(rng, n_phi - 1)
    phi = random_warp(rng, n_phi, strength=1.2)
    kg, g = _knots(rng, 5), rng.normal(size=(5, d))  # another piecewise-constant function
    ka, va = act(q1, k1, tphi, phi)
    assert ka[0] == 0.0 and ka[-1] == 1.0 and np.all(np.diff(ka) > 0)
    # dense midpoint samples per phi piece: sqrt(phi') q1(phi(t)), paired with g(t). On a piece of width w
    # sampled at `per` midpoints, each jump of the integrand inside it costs at most (w / per) * 2 max|f|.
    per = 50_000
    total, bound = 0.0, 0.0
    for j in range(n_phi - 1):
        a, b = tphi[j], tphi[j + 1]
        slope = (phi[j + 1] - phi[j]) / (b - a)
        t = a + (np.arange(per) + 0.5) / per * (b - a)
        val = np.sqrt(slope) * _pc_eval(k1, q1, phi[j] + slope * (t - a))
        f = np.sum(val * _pc_eval(kg, g, t), axis=1)
        total += np.mean(f) * (b - a)
        jumps = np.sum((k1 > phi[j]) & (k1 < phi[j + 1])) + np.sum((kg > a) & (kg < b))
        bound += jumps * (b - a) / per * 2.0 * np.max(np.abs(f))
    assert abs(inner(va, ka, g, kg) - total) <= bound
    assert bound < 1e-3 * abs(total)
    # pointwise: act's value at sample points equals sqrt(phi') q1(phi(t)) exactly (away from the knots)
    t = np.sort(rng.uniform(0, 1, size=500))
    j = np.clip(np.searchsorted(tphi, t, side="right") - 1, 0, n_phi - 2)
    slope = np.diff(phi)[j] / np.diff(tphi)[j]
    expected = np.sqrt(slope)[:, None] * _pc_eval(k1, q1, np.interp(t, tphi, phi))
    np.testing.assert_allclose(_pc_eval(ka, va, t), expected, rtol=1e-14)


@pytest.mark.parametrize("d", [1, 3, 60])
def test_act_is_an_isometry_and_gives_the_warped_curve(d: int) -> None:
    rng = np.random.default_rng(10 + d)
    c1 = _curve(rng, 30, d)
    c1[7] = c1[6]
    q1 = srv(c1)
    q2 = rng.normal(size=(29, d))
    n0 = 41
    t0 = uniform_knots(n0 - 1)
    phi = random_warp(rng, n0, strength=1.5)
    ka, va = act(q1, None, t0, phi)
    kb, vb = act(q2, None, t0, phi)
    # ||q1 * phi|| = ||q1||, <q1 * phi, q2 * phi> = <q1, q2>  (reparametrisation invariance)
    assert np.isclose(norm_sq(va, ka), norm_sq(q1), rtol=1e-13)
    assert np.isclose(inner(va, ka, vb, kb), inner(q1, None, q2, None), rtol=1e-12, atol=1e-12)
    # the curve of q1 * phi is c1 o phi: compare at the knots of the result
    warped = curve_from_q(va, c1[0], ka)
    s = np.interp(ka, t0, phi)
    expected = np.stack([np.interp(s, uniform_knots(29), c1[:, j]) for j in range(d)], axis=1)
    assert np.max(np.abs(warped - expected)) < 1e-11


def test_act_identity_and_validation() -> None:
    rng = np.random.default_rng(12)
    q1 = rng.normal(size=(6, 2))
    ka, va = act(q1, None, uniform_knots(3), uniform_knots(3))
    np.testing.assert_allclose(ka, merged_knots(uniform_knots(6), uniform_knots(3)), rtol=1e-15)
    np.testing.assert_allclose(va, q1[[0, 1, 2, 3, 4, 5]], rtol=1e-14)
    with pytest.raises(ValueError, match="strictly increasing"):
        act(q1, None, uniform_knots(3), np.array([0.0, 0.5, 0.5, 1.0]))
    with pytest.raises(ValueError, match="map onto"):
        act(q1, None, uniform_knots(3), np.array([0.0, 0.2, 0.5, 0.9]))
    with pytest.raises(ValueError, match="NaN"):
        act(q1, None, uniform_knots(3), np.array([0.0, np.nan, 0.5, 1.0]))


# ---------------------------------------------------------------------------------------------------------------
# warps and resampling
# ---------------------------------------------------------------------------------------------------------------


def test_invert_and_compose_warps() -> None:
    rng = np.random.default_rng(13)
    t = uniform_knots(20)
    phi = random_warp(rng, 21, strength=1.3)
    inv = invert_warp(t, phi)
    # phi(phi^{-1}(t_k)) = t_k, and phi^{-1}(phi(t_k)) = t_k
    np.testing.assert_allclose(warp_eval(t, phi, inv), t, atol=1e-15)
    np.testing.assert_allclose(invert_warp(t, phi, phi), t, atol=1e-15)
    # an independent inverse: bisection on the piecewise-linear phi
    targets = rng.uniform(0, 1, size=50)
    lo, hi = np.zeros(50), np.ones(50)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        below = np.interp(mid, t, phi) < targets
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    np.testing.assert_allclose(invert_warp(t, phi, targets), 0.5 * (lo + hi), atol=1e-14)
    # composition with the identity, and phi^{-1} o phi on phi's own node grid
    np.testing.assert_allclose(compose_warps(t, phi, t, t), phi, atol=1e-15)
    np.testing.assert_allclose(compose_warps(t, phi, phi, t), t, atol=1e-15)
    psi = random_warp(rng, 31)
    tb = uniform_knots(30)
    expected = np.interp(np.interp(t, t, phi), tb, psi)
    np.testing.assert_allclose(compose_warps(t, phi, tb, psi), expected, atol=1e-15)
    with pytest.raises(ValueError, match="range"):
        invert_warp(t, phi, np.array([1.5]))
    with pytest.raises(ValueError, match="lie in"):
        warp_eval(t, phi, np.array([-0.1]))


def test_resample() -> None:
    rng = np.random.default_rng(14)
    line = np.outer(np.linspace(0, 1, 7), [2.0, -1.0, 3.0]) + 1.0
    r = resample(line, 23)
    np.testing.assert_allclose(r, np.outer(uniform_knots(22), [2.0, -1.0, 3.0]) + 1.0, atol=1e-14)
    c = _curve(rng, 11, 2)
    np.testing.assert_allclose(resample(c, 11), c, atol=1e-14)
    r = resample(c, 31)
    assert np.array_equal(r[0], c[0]) and np.array_equal(r[-1], c[-1])
    np.testing.assert_allclose(r[::3], c, atol=1e-13)  # 31 nodes contain the 11 original ones
    # resampling onto a superset grid keeps the SRV function (and so the distance to anything)
    other = _curve(rng, 5, 2)
    assert np.isclose(open_distance(resample(c, 31), other), open_distance(c, other), rtol=1e-11)
    t = _knots(rng, 10)
    rn = resample(c, 50, t)
    np.testing.assert_allclose(rn[:, 0], np.interp(uniform_knots(49), t, c[:, 0]), atol=1e-13)
    with pytest.raises(ValueError, match="n must"):
        resample(c, 1)


def test_inputs_not_modified() -> None:
    rng = np.random.default_rng(15)
    c0, c1 = _curve(rng, 9, 2), _curve(rng, 12, 2)
    q1 = srv(c1)
    t = uniform_knots(8)
    phi = random_warp(rng, 9)
    phi[-1] = 1.0 - 1e-14  # gets snapped inside, never in the caller's array
    copies = [x.copy() for x in (c0, c1, q1, t, phi)]
    open_geodesic(c0, c1, 0.3)
    open_distance(c0, c1)
    act(q1, None, t, phi)
    invert_warp(t, phi)
    compose_warps(t, phi, t, phi)
    resample(c0, 20)
    for x, y in zip((c0, c1, q1, t, phi), copies, strict=True):
        assert np.array_equal(x, y)
