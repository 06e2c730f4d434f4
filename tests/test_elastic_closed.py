"""Tests of pipeline.elastic.closed: closure constraint, projection, RATTLE Exp, shooting Log, distance."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.elastic import closed as C
from pipeline.elastic import closed_geodesic as CG
from pipeline.elastic import closed_manifold as CM


def _open_curve(n_segments: int, d: int, seed: int, gap_fraction: float = 0.2, length: float = 2.0) -> np.ndarray:
    """Samples (n_segments + 1, d) of a smooth random curve in R^d whose closure gap is gap_fraction of its length.

    A random trigonometric closed curve plus a linear drift; the drift is rescaled (bisection on its size) so
    that |c_end - c_0| / length = gap_fraction, then the whole curve is scaled to the given length.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(n_segments + 1) / n_segments
    c = np.zeros((n_segments + 1, d))
    for m in range(1, 4):
        c += np.outer(np.cos(2 * np.pi * m * t), rng.normal(size=d) / m)
        c += np.outer(np.sin(2 * np.pi * m * t), rng.normal(size=d) / m)
    direction = rng.normal(size=d)
    direction /= np.linalg.norm(direction)

    def ratio(s: float) -> float:
        x = c + s * np.outer(t, direction)
        return np.linalg.norm(x[-1] - x[0]) / np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1))

    lo, hi = 0.0, 100.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ratio(mid) < gap_fraction else (lo, mid)
    x = c + lo * np.outer(t, direction)
    return x * (length / np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1)))


def _open_srv(c: np.ndarray) -> np.ndarray:
    """SRV of an open polygon on t_k = k/n, computed directly (independently of the module)."""
    n = c.shape[0] - 1
    v = np.diff(c, axis=0) * n
    return v / np.sqrt(np.linalg.norm(v, axis=1))[:, None]


def _smooth_tangent(q: np.ndarray, seed: int, rel_size: float) -> np.ndarray:
    """A smooth (low-frequency) random tangent vector at q with ||v|| = rel_size ||q||."""
    rng = np.random.default_rng(seed)
    spec = np.fft.rfft(rng.normal(size=q.shape), axis=0)
    spec[8:] = 0.0
    v = CM.tangent_project(q, np.fft.irfft(spec, n=q.shape[0], axis=0))
    return v * (rel_size * CM.l2_norm(q) / CM.l2_norm(v))


def _inner(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sum(a * b) / a.shape[0])


DIMS = [2, 3, 60]


def test_closure_gap_is_the_polygon_gap() -> None:
    c = _open_curve(40, 3, seed=1)
    q = _open_srv(c)
    np.testing.assert_allclose(CM.closure_gap(q), c[-1] - c[0], atol=1e-13)
    # A closed polygon has zero gap, and closed_srv / closed_curve are inverse to each other.
    pts = np.random.default_rng(2).normal(size=(17, 4))
    qc = CM.closed_srv(pts)
    assert np.linalg.norm(CM.closure_gap(qc)) < 1e-12
    np.testing.assert_allclose(CM.closed_curve(qc, start=pts[0]), pts, atol=1e-12)
    np.testing.assert_allclose(CM.closed_curve(qc, centroid=np.zeros(4)).mean(axis=0), 0.0, atol=1e-12)


def test_gradient_and_gram_match_finite_differences() -> None:
    q = _open_srv(_open_curve(30, 3, seed=3))
    n, d = q.shape
    g = CM.closure_gradient(q)
    rng = np.random.default_rng(4)
    w = rng.normal(size=q.shape)
    eps = 1e-6
    fd = (CM.closure_gap(q + eps * w) - CM.closure_gap(q - eps * w)) / (2 * eps)
    # dF_i[w] = <grad F_i, w> in the L2 inner product h sum_k.
    np.testing.assert_allclose(fd, [_inner(g[i], w) for i in range(d)], rtol=1e-7, atol=1e-9)
    gram = np.array([[_inner(g[i], g[j]) for j in range(d)] for i in range(d)])
    np.testing.assert_allclose(CM.closure_gram(q), gram, rtol=1e-12)
    # A zero sample contributes nothing (the second gradient term is 0 there, not NaN).
    q0 = q.copy()
    q0[5] = 0.0
    assert np.all(np.isfinite(CM.closure_gradient(q0)))
    np.testing.assert_array_equal(CM.closure_gradient(q0)[:, 5], 0.0)


@pytest.mark.parametrize("d", DIMS)
def test_projection_closes_open_inputs(d: int) -> None:
    for seed in range(3):
        c = _open_curve(128, d, seed=10 * d + seed, gap_fraction=0.2)
        q = _open_srv(c)
        length = CM.l2_norm(q) ** 2
        assert np.linalg.norm(CM.closure_gap(q)) == pytest.approx(0.2 * length, rel=1e-6)
        before = q.copy()
        qc = CM.project_closed(q)
        np.testing.assert_array_equal(q, before)  # input not modified
        assert np.linalg.norm(CM.closure_gap(qc)) < 1e-10
        # The closed curve it reconstructs ends where it starts (independent check via positions).
        pts = np.vstack([CM.closed_curve(qc), [0.0] * d])
        steps = np.linalg.norm(qc, axis=1)[:, None] * qc / qc.shape[0]
        assert np.linalg.norm(pts[-2] + steps[-1] - pts[0]) < 1e-10
        # Projection is a small correction: its size is of the order of the gap, not of the curve.
        assert CM.l2_norm(qc - q) < 0.5 * CM.l2_norm(q)
        # Idempotent.
        np.testing.assert_allclose(CM.project_closed(qc), qc, atol=1e-14)


@pytest.mark.parametrize("d", DIMS)
def test_tangent_projection(d: int) -> None:
    q = CM.project_closed(_open_srv(_open_curve(64, d, seed=d)))
    v = np.random.default_rng(d).normal(size=q.shape)
    p = CM.tangent_project(q, v)
    g = CM.closure_gradient(q)
    assert max(abs(_inner(g[i], p)) for i in range(d)) < 1e-12 * CM.l2_norm(v) * CM.l2_norm(q)
    np.testing.assert_allclose(CM.tangent_project(q, p), p, atol=1e-12)
    # The removed part is normal: <v - p, p> = 0 (orthogonal projection).
    assert abs(_inner(v - p, p)) < 1e-10 * _inner(v, v)


@pytest.mark.parametrize("d", DIMS)
def test_rattle_steps_stay_closed_and_tangent(d: int) -> None:
    q0 = CM.project_closed(_open_srv(_open_curve(128, d, seed=100 + d)))
    for rel in (0.5, 1.0):
        v = _smooth_tangent(q0, seed=d, rel_size=rel)
        path = CG.rattle_path(q0, v, n_steps=20)
        assert path.positions.shape == (21,) + q0.shape
        for q, p in zip(path.positions, path.velocities, strict=True):
            assert np.linalg.norm(CM.closure_gap(q)) < 1e-8
            g = CM.closure_gradient(q)
            tangency = max(abs(_inner(g[i], p)) for i in range(d))
            assert tangency < 1e-8 * CM.l2_norm(p) * CM.l2_norm(q)
        # The speed of a geodesic is constant: RATTLE keeps ||p|| to O(dt^2).
        speeds = [CM.l2_norm(p) for p in path.velocities]
        assert max(speeds) / min(speeds) - 1 < 1e-2
        np.testing.assert_allclose(path.positions[-1], CG.exp_closed(q0, v, n_steps=20), atol=1e-13)


def test_exp_converges_at_second_order() -> None:
    q0 = CM.project_closed(_open_srv(_open_curve(64, 3, seed=7)))
    v = _smooth_tangent(q0, seed=7, rel_size=0.8)
    ref = CG.exp_closed(q0, v, n_steps=320)
    errs = [CM.l2_norm(CG.exp_closed(q0, v, n_steps=n) - ref) for n in (10, 20, 40)]
    assert errs[0] / errs[1] == pytest.approx(4.0, rel=0.15)
    assert errs[1] / errs[2] == pytest.approx(4.0, rel=0.15)


def test_rattle_is_time_reversible() -> None:
    # RATTLE is a symmetric method: integrating back from the end point with the reversed end velocity
    # returns to the start (to the solver tolerance), so Log_{q1}(q0) = -p(1).
    q0 = CM.project_closed(_open_srv(_open_curve(64, 2, seed=8)))
    v = _smooth_tangent(q0, seed=8, rel_size=0.7)
    path = CG.rattle_path(q0, v, n_steps=15)
    back = CG.exp_closed(path.positions[-1], -path.velocities[-1], n_steps=15)
    assert CM.l2_norm(back - q0) < 1e-10 * CM.l2_norm(q0)


@pytest.mark.parametrize("d", DIMS)
def test_log_recovers_exp(d: int) -> None:
    q0 = CM.project_closed(_open_srv(_open_curve(128, d, seed=200 + d)))
    for seed, rel in ((1, 0.5), (2, 0.3)):
        v = _smooth_tangent(q0, seed=seed + d, rel_size=rel)
        q1 = CG.exp_closed(q0, v)
        res = CG.log_closed(q0, q1, full_output=True)
        assert res.converged
        assert CM.l2_norm(res.v - v) <= 1e-6 * CM.l2_norm(v)
        assert CG.closed_distance(q0, q1) == pytest.approx(CM.l2_norm(v), rel=1e-6)
    # A rough (white-noise) tangent vector too.
    v = CM.tangent_project(q0, np.random.default_rng(d).normal(size=q0.shape))
    v *= 0.5 * CM.l2_norm(q0) / CM.l2_norm(v)
    got = CG.log_closed(q0, CG.exp_closed(q0, v))
    assert CM.l2_norm(got - v) <= 1e-6 * CM.l2_norm(v)


def test_scaling_is_a_straight_geodesic() -> None:
    # F is homogeneous of degree 2, so s -> s q0 stays closed: the segment from q0 to 2 q0 lies in the
    # manifold and is a geodesic of it, of length ||q0||.
    q0 = CM.project_closed(_open_srv(_open_curve(64, 3, seed=9)))
    assert CG.closed_distance(q0, 2.0 * q0) == pytest.approx(CM.l2_norm(q0), rel=1e-9)
    mid = CG.geodesic_path(q0, 2.0 * q0, [0.0, 0.5, 1.0])
    np.testing.assert_allclose(mid[0], q0)
    np.testing.assert_allclose(mid[1], 1.5 * q0, atol=1e-9)
    np.testing.assert_allclose(mid[2], 2.0 * q0, atol=1e-9)


def test_distance_exceeds_chord_and_is_start_point_invariant() -> None:
    q0 = CM.project_closed(_open_srv(_open_curve(96, 2, seed=11)))
    q1 = CM.project_closed(_open_srv(_open_curve(96, 2, seed=12)))
    d01 = CG.closed_distance(q0, q1)
    assert d01 > CM.l2_norm(q0 - q1)  # the manifold is curved: the geodesic is longer than the chord
    d10 = CG.closed_distance(q1, q0)
    assert d10 == pytest.approx(d01, rel=1e-3)  # symmetric up to the O(dt^2) discretisation
    # Moving both start points by the same sample is an isometry (a rotation of the circle).
    assert CG.closed_distance(CM.shift_start(q0, 17), CM.shift_start(q1, 17)) == pytest.approx(d01, rel=1e-9)


def test_shift_start_is_a_roll_of_the_samples() -> None:
    pts = np.random.default_rng(13).normal(size=(20, 2))
    q = CM.closed_srv(pts)
    np.testing.assert_allclose(CM.shift_start(q, 5), CM.closed_srv(np.roll(pts, -5, axis=0)), atol=1e-12)
    np.testing.assert_allclose(CM.shift_start(q, -3), CM.closed_srv(np.roll(pts, 3, axis=0)), atol=1e-12)


def test_exp_rejects_open_base_point() -> None:
    q = _open_srv(_open_curve(32, 2, seed=14))
    with pytest.raises(ValueError, match="not closed"):
        CG.exp_closed(q, np.zeros_like(q))


# ----------------------------------------------------------------------------------------------------------
# Matching (energy 3.2)
# ----------------------------------------------------------------------------------------------------------


def _smooth_closed(t: np.ndarray, d: int, seed: int) -> np.ndarray:
    """A smooth closed curve in R^d at parameters t (period 1): an ellipse-like loop plus random harmonics."""
    rng = np.random.default_rng(seed)
    u = 2 * np.pi * np.asarray(t)[:, None]
    base = np.zeros((1, d))
    c = np.cos(u) * np.eye(d)[0] + np.sin(u) * (0.7 * np.eye(d)[1]) + base
    for m in (2, 3):
        c = c + 0.12 / m * (np.cos(m * u) * rng.normal(size=d) + np.sin(m * u) * rng.normal(size=d))
    return c


def _warp(u: np.ndarray) -> np.ndarray:
    """An increasing map of [0, 1] onto itself with slopes from 0.6 to 1.4."""
    return u + 0.4 * np.sin(2 * np.pi * u) / (2 * np.pi)


def _warp_inverse(t: np.ndarray) -> np.ndarray:
    u = np.array(t, dtype=float)
    for _ in range(60):  # Newton on _warp(u) = t
        u -= (_warp(u) - t) / (1 + 0.4 * np.cos(2 * np.pi * u))
    return u


@pytest.mark.parametrize("d", DIMS)
def test_matching_a_reparametrised_shifted_copy_gives_zero_distance(d: int) -> None:
    n = 256
    t = np.arange(n) / n
    shift = 0.3141
    c0 = _smooth_closed(t, d, seed=d)
    c1 = _smooth_closed(_warp(t) + shift, d, seed=d)  # c1(u) = c0(gamma(u) + shift): same shape
    q0 = CM.closed_srv(c0)
    plain = CG.closed_distance(q0, CM.closed_srv(c1))
    assert plain > 0.1 * CM.l2_norm(q0)  # without matching the two are far apart
    m = C.match_closed(c0, c1)
    assert m.distance <= 1e-3 * CM.l2_norm(q0)
    # The start point found is c1's time of c0(0): gamma(sigma) + shift = 0 mod 1.
    expected_start = np.mod(_warp_inverse(np.mod(-shift, 1.0)), 1.0)
    assert abs(C._wrap(m.start - expected_start)) < 2e-3
    # and the warp is the inverse reparametrisation at every node.
    expected = _warp_inverse(np.mod(t - shift, 1.0))
    assert np.max(np.abs(C._wrap(m.phi[:-1] - expected))) < 2e-3
    assert np.all(np.diff(m.phi) > 0) and m.phi[-1] == pytest.approx(m.phi[0] + 1.0)


def test_matching_with_landmarks_meets_them_and_reports_energy_32() -> None:
    n = 128
    t = np.arange(n) / n
    c0 = _smooth_closed(t, 2, seed=5)
    c1 = _smooth_closed(t, 2, seed=6)  # a different shape
    theta0 = np.array([0.1, 0.45, 0.8])
    theta1 = np.array([0.95, 0.2, 0.5])  # same cyclic order, unrolled past the start point
    m = C.match_closed(c0, c1, theta0, theta1)
    assert m.residuals.shape == (3,)
    assert np.max(np.abs(m.residuals)) < 1e-2
    # residuals recomputed independently from the node values of phi
    direct = np.mod(np.interp(theta0, np.arange(n + 1) / n, m.phi) - theta1 + 0.5, 1.0) - 0.5
    np.testing.assert_allclose(m.residuals, direct, atol=1e-12)
    # (3.2): the data part is the squared closed distance (not ||q0 - q1 o phi||^2), and the landmark part
    # is lam times the squared circular residuals
    dist = CG.closed_distance(m.q0, m.q1_matched)
    assert m.data == pytest.approx(dist**2, rel=1e-6)
    assert m.data > CM.l2_norm(m.q0 - m.q1_matched) ** 2
    assert m.landmark == pytest.approx(m.lam * np.sum(direct**2), rel=1e-9)
    assert m.energy == pytest.approx(m.data + m.landmark)
    # the matched SRV is the closed SRV of c1 sampled at phi (cubic interpolation is exact at the nodes)
    np.testing.assert_allclose(C.reparametrize_closed(c1, np.arange(n + 1) / n), c1, atol=1e-12)


def test_matching_rejects_landmarks_in_different_cyclic_orders() -> None:
    t = np.arange(64) / 64
    c0 = _smooth_closed(t, 2, seed=1)
    with pytest.raises(ValueError, match="cyclic order"):
        C.match_closed(c0, c0, [0.1, 0.4, 0.7], [0.4, 0.1, 0.7])
