"""Tests of pipeline.elastic.srv: exact SRV round trip, the R^{a,b} map, its relation to the SRV, cone metric."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.elastic.srv import rab, rab_distance, rab_inverse, segment_lengths, srv, srv_inverse


def _random_curve(rng: np.random.Generator, n: int, d: int, repeats: int = 3) -> np.ndarray:
    c = np.cumsum(rng.normal(size=(n, d)), axis=0)
    # repeated samples -> zero segments (the SRV must be exactly 0 there)
    for k in rng.choice(np.arange(1, n), size=repeats, replace=False):
        c[k] = c[k - 1]
    return c


def _random_knots(rng: np.random.Generator, n: int) -> np.ndarray:
    h = rng.uniform(0.2, 3.0, size=n - 1)
    t = np.concatenate([[0.0], np.cumsum(h)])
    return t / t[-1]


@pytest.mark.parametrize("d", [1, 2, 3, 60])
@pytest.mark.parametrize("uniform", [True, False])
def test_srv_round_trip_exact(d: int, uniform: bool) -> None:
    rng = np.random.default_rng(100 + d + (0 if uniform else 1000))
    n = 80
    c = _random_curve(rng, n, d)
    knots = None if uniform else _random_knots(rng, n)
    q = srv(c, knots)
    assert q.shape == (n - 1, d)
    back = srv_inverse(q, c[0], knots)
    assert np.max(np.abs(back - c)) < 1e-12
    # zero segments are exactly zero, all others nonzero
    zero_seg = np.all(np.diff(c, axis=0) == 0.0, axis=1)
    assert zero_seg.sum() == 3
    assert np.all(q[zero_seg] == 0.0)
    assert np.all(np.linalg.norm(q[~zero_seg], axis=1) > 0.0)


def test_srv_hand_values() -> None:
    # one segment (3, 4) over h = 1/2: v = (6, 8), |v| = 10, q = v / sqrt(10)
    c = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 4.0]])
    q = srv(c, np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(q[0], np.array([6.0, 8.0]) / np.sqrt(10.0), rtol=1e-15)
    assert np.all(q[1] == 0.0)


def test_srv_norm_is_length_and_tiny_segments_survive() -> None:
    rng = np.random.default_rng(7)
    c = _random_curve(rng, 40, 3)
    t = _random_knots(rng, 40)
    q = srv(c, t)
    length = np.sum(np.sqrt(np.sum(np.diff(c, axis=0) ** 2, axis=1)))
    assert np.isclose(np.sum(np.diff(t) * np.sum(q * q, axis=1)), length, rtol=1e-13)
    # a segment of size 1e-170 (whose squared norm underflows) must not be set to 0
    tiny = np.array([[0.0, 0.0], [3e-170, 4e-170]])
    qt = srv(tiny)
    assert np.all(qt != 0.0)
    np.testing.assert_allclose(np.sum(qt * qt), 5e-170, rtol=1e-14)
    np.testing.assert_allclose(srv_inverse(qt, tiny[0]), tiny, rtol=1e-14, atol=0)


def test_srv_bad_input() -> None:
    with pytest.raises(ValueError, match="NaN"):
        srv(np.array([[0.0], [np.nan]]))
    with pytest.raises(ValueError, match="2-D"):
        srv(np.zeros(5))
    with pytest.raises(ValueError, match="at least 2"):
        srv(np.zeros((1, 2)))
    with pytest.raises(ValueError, match="strictly increasing"):
        srv(np.zeros((3, 2)), np.array([0.0, 0.0, 1.0]))
    with pytest.raises(ValueError, match="entries"):
        srv(np.zeros((3, 2)), np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="start"):
        srv_inverse(np.zeros((3, 2)), np.zeros(3))
    assert np.array_equal(segment_lengths(np.array([0.0, 0.25, 1.0])), [0.25, 0.75])


def test_inputs_not_modified() -> None:
    rng = np.random.default_rng(3)
    c = _random_curve(rng, 20, 2)
    t = _random_knots(rng, 20)
    c_copy, t_copy = c.copy(), t.copy()
    q = srv(c, t)
    q_copy = q.copy()
    srv_inverse(q, c[0], t)
    p = rab(c, 1.0, 0.7, t)
    p_copy = p.copy()
    rab_inverse(p, 1.0, 0.7, c[0], t)
    rab_distance(p, p[::-1], 1.0, 0.7, t)
    assert np.array_equal(c, c_copy) and np.array_equal(t, t_copy)
    assert np.array_equal(q, q_copy) and np.array_equal(p, p_copy)


# ---------------------------------------------------------------------------------------------------------------
# R^{a,b}
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("b", [0.5, 0.8, 2.0])
def test_rab_at_a_equals_2b_is_scaled_srv(b: float) -> None:
    rng = np.random.default_rng(int(b * 10))
    c = _random_curve(rng, 50, 3)
    t = _random_knots(rng, 50)
    p = rab(c, 2.0 * b, b, t)
    q = srv(c, t)
    assert p.shape == (49, 4)
    assert np.all(p[:, -1] == 0.0)  # exactly 0, not just small
    np.testing.assert_allclose(p[:, :3], 2.0 * b * q, rtol=1e-15, atol=0)
    if b == 0.5:
        assert np.array_equal(p[:, :3], q)  # R^{1,1/2} is the SRV itself, bit for bit


def test_rab_distance_at_a_equals_2b_is_scaled_srv_distance() -> None:
    rng = np.random.default_rng(11)
    c0 = _random_curve(rng, 30, 2)
    c1 = _random_curve(rng, 45, 2)
    t0, t1 = _random_knots(rng, 30), _random_knots(rng, 45)
    q0, q1 = srv(c0, t0), srv(c1, t1)
    # independent ||q0 - q1||: dense midpoint sampling would be inexact; instead merge the grids by hand
    merged = np.union1d(t0, t1)
    mid = 0.5 * (merged[:-1] + merged[1:])
    diff = q0[np.searchsorted(t0, mid) - 1] - q1[np.searchsorted(t1, mid) - 1]
    expected = np.sqrt(np.sum(np.diff(merged) * np.sum(diff * diff, axis=1)))
    for b in (0.5, 1.3):
        got = rab_distance(rab(c0, 2 * b, b, t0), rab(c1, 2 * b, b, t1), 2 * b, b, t0, t1)
        assert np.isclose(got, 2 * b * expected, rtol=1e-13)


@pytest.mark.parametrize(("a", "b"), [(1.0, 0.5), (1.0, 1.0), (0.3, 2.0), (2.0, 1.5)])
def test_rab_inverse_round_trip_and_norm(a: float, b: float) -> None:
    rng = np.random.default_rng(int(100 * a + 10 * b))
    c = _random_curve(rng, 60, 3)
    t = _random_knots(rng, 60)
    p = rab(c, a, b, t)
    v = np.diff(c, axis=0) / np.diff(t)[:, None]
    # |R^{a,b}|^2 = (a^2 + 4b^2 - a^2) |c'| = 4 b^2 |c'|; the point lies on the cone last = sqrt(4b^2-a^2)|c'|^(1/2)
    np.testing.assert_allclose(np.sum(p * p, axis=1), 4 * b * b * np.linalg.norm(v, axis=1), rtol=1e-13)
    np.testing.assert_allclose(p[:, -1], np.sqrt(4 * b * b - a * a) * np.sqrt(np.linalg.norm(v, axis=1)),
                               rtol=1e-13, atol=1e-15)
    assert np.max(np.abs(rab_inverse(p, a, b, c[0], t) - c)) < 1e-12


def test_rab_rejects_invalid_constants() -> None:
    c = np.array([[0.0, 0.0], [1.0, 1.0]])
    with pytest.raises(ValueError, match="4 b\\^2 >= a\\^2"):
        rab(c, 2.1, 1.0)
    with pytest.raises(ValueError, match="a > 0 and b > 0"):
        rab(c, 1.0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        rab(c, np.nan, 1.0)
    with pytest.raises(ValueError, match="4 b\\^2 >= a\\^2"):
        rab_inverse(np.zeros((1, 3)), 3.0, 1.0, np.zeros(2))
    with pytest.raises(ValueError, match="4 b\\^2 >= a\\^2"):
        rab_distance(np.zeros((1, 3)), np.zeros((1, 3)), 3.0, 1.0)


def test_rab_distance_planar_unrolled_cone() -> None:
    """For planar curves the image cone unrolls onto a sector: direction angle phi -> kappa phi, radius |p|.

    The distance is then a Euclidean distance in the unrolled plane (computed here from coordinates).
    """
    a, b = 1.0, 0.8
    kappa = a / (2 * b)
    rng = np.random.default_rng(5)
    r0, r1 = rng.uniform(0.1, 2.0, size=200), rng.uniform(0.1, 2.0, size=200)
    ang0 = rng.uniform(-np.pi, np.pi, size=200)
    dang = rng.uniform(-np.pi, np.pi, size=200)  # the angle between the directions is |dang|
    ang1 = ang0 + dang
    s = np.sqrt(4 * b * b - a * a)

    def on_cone(r: np.ndarray, ang: np.ndarray) -> np.ndarray:
        # |p| = r with p = rho (a cos, a sin, s), rho = r / (2b)
        rho = r / (2 * b)
        return np.stack([rho * a * np.cos(ang), rho * a * np.sin(ang), rho * s * np.ones_like(ang)], axis=1)

    p0, p1 = on_cone(r0, ang0), on_cone(r1, ang1)
    flat0 = np.stack([r0, np.zeros_like(r0)], axis=1)
    flat1 = np.stack([r1 * np.cos(kappa * dang), r1 * np.sin(kappa * dang)], axis=1)
    expected_sq = np.sum((flat0 - flat1) ** 2, axis=1)
    for i in range(0, 200, 7):
        got = rab_distance(p0[i : i + 1], p1[i : i + 1], a, b)
        assert np.isclose(got, np.sqrt(expected_sq[i]), rtol=1e-12, atol=1e-14)
    # integrated over uniform pieces of length 1/200
    got = rab_distance(p0, p1, a, b)
    assert np.isclose(got, np.sqrt(np.mean(expected_sq)), rtol=1e-12)


@pytest.mark.parametrize(("a", "b"), [(1.0, 0.5), (1.0, 0.9), (0.4, 1.0)])
def test_rab_distance_is_a_metric(a: float, b: float) -> None:
    rng = np.random.default_rng(int(1000 * a * b))
    n = 12
    t = _random_knots(rng, n)
    curves = [_random_curve(rng, n, 3, repeats=2) for _ in range(12)]
    # include exactly opposite velocities (alpha = pi) and a scaled copy (alpha = 0)
    curves.append(2.0 * curves[0][::-1])
    curves.append(-curves[1])
    images = [rab(c, a, b, t) for c in curves]
    for p in images:
        assert rab_distance(p, p, a, b, t) == 0.0
    dist = np.array([[rab_distance(p, r, a, b, t) for r in images] for p in images])
    assert np.allclose(dist, dist.T, rtol=1e-14, atol=0)
    off = ~np.eye(len(images), dtype=bool)
    assert np.all(dist[off] > 0.0)
    k = len(images)
    for i in range(k):
        for j in range(k):
            # d(i, j) <= d(i, m) + d(m, j) for every m
            assert np.all(dist[i, j] <= dist[i, :] + dist[:, j] + 1e-12)
    # pointwise triangle inequality on many random triples of single points on the cone
    pts = [rab(_random_curve(rng, 2, 3, repeats=0), a, b) for _ in range(300)]
    for i in range(0, 297, 3):
        x, y, z = pts[i], pts[i + 1], pts[i + 2]
        assert rab_distance(x, z, a, b) <= rab_distance(x, y, a, b) + rab_distance(y, z, a, b) + 1e-12
