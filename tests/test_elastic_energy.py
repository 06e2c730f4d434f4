"""Tests of pipeline.elastic.energy: landmark energy (3.1), symmetric energy (2.6), lambda, validation.

Expected values are computed here independently: the data term by dense midpoint quadrature of
|q0(t) - sqrt(phi'(t)) q1(phi(t))|^2 (not with act), phi(theta0) from the node formula, phi^{-1} by bisection.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.elastic.energy import (
    DEFAULT_LANDMARK_WEIGHT,
    EnergyParts,
    data_energy,
    inverse_landmark_residuals,
    landmark_energy,
    landmark_lambda,
    landmark_residuals,
    symmetric_energy,
)
from pipeline.elastic.srv import srv
from pipeline.elastic.warp_cases import random_warp


def _dense_data(q0: np.ndarray, q1: np.ndarray, phi: np.ndarray, per: int = 40_000) -> tuple[float, float]:
    """Midpoint quadrature of the data term on each segment of c0 (where q0 and phi' are constant).

    Returns (value, error bound): inside a segment of width w the integrand jumps only where phi crosses a knot
    of q1's grid; each jump costs at most (w / per) * 2 max|f|.
    """
    m0, m1 = len(q0), len(q1)
    total, bound = 0.0, 0.0
    for k in range(m0):
        a, b = k / m0, (k + 1) / m0
        slope = (phi[k + 1] - phi[k]) / (b - a)
        t = a + (np.arange(per) + 0.5) / per * (b - a)
        s = phi[k] + slope * (t - a)
        j = np.minimum((s * m1).astype(int), m1 - 1)
        f = np.sum((q0[k] - np.sqrt(slope) * q1[j]) ** 2, axis=1)
        total += np.mean(f) * (b - a)
        jumps = np.sum((np.arange(1, m1) / m1 > phi[k]) & (np.arange(1, m1) / m1 < phi[k + 1]))
        bound += jumps * (b - a) / per * 2.0 * np.max(f)
    return total, bound


def _phi_at(phi: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """phi(theta) from the node formula: theta = (k + w)/(n-1) -> (1 - w) phi_k + w phi_{k+1}."""
    x = theta * (len(phi) - 1)
    k = np.minimum(np.floor(x).astype(int), len(phi) - 2)
    w = x - k
    return (1 - w) * phi[k] + w * phi[k + 1]


def _phi_inv(phi: np.ndarray, s: np.ndarray) -> np.ndarray:
    lo, hi = np.zeros_like(s), np.ones_like(s)
    for _ in range(70):
        mid = 0.5 * (lo + hi)
        below = _phi_at(phi, mid) < s
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    return 0.5 * (lo + hi)


def _case(seed: int, n0: int = 7, n1: int = 10, d: int = 2):
    rng = np.random.default_rng(seed)
    c0 = np.cumsum(rng.normal(size=(n0, d)), axis=0)
    c1 = np.cumsum(rng.normal(size=(n1, d)), axis=0)
    c1[4] = c1[3]  # a zero segment
    phi = random_warp(rng, n0, strength=1.0)
    theta0 = np.array([0.0, 0.23, 0.5, 0.871])
    theta1 = np.array([0.05, 0.3, 0.41, 0.9])
    return srv(c0), srv(c1), phi, theta0, theta1, c0, c1


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_landmark_energy_against_dense_quadrature(seed: int) -> None:
    q0, q1, phi, th0, th1, _, _ = _case(seed)
    lam = 3.7
    parts = landmark_energy(q0, q1, phi, th0, th1, lam)
    assert isinstance(parts, EnergyParts)
    expected, bound = _dense_data(q0, q1, phi)
    assert abs(parts.data - expected) <= bound
    assert bound < 1e-3 * expected
    expected_lm = lam * np.sum((_phi_at(phi, th0) - th1) ** 2)
    assert np.isclose(parts.landmark, expected_lm, rtol=1e-13)
    assert parts.total == parts.data + parts.landmark
    assert data_energy(q0, q1, phi) == parts.data


def test_data_energy_simple_cases() -> None:
    q0, q1, phi, th0, th1, c0, _ = _case(4, n0=9, n1=9)
    ident = np.arange(9) / 8
    # identity warp on equal grids: plain sum h |q0 - q1|^2; and q1 = q0 gives 0
    assert np.isclose(data_energy(q0, q1, ident), np.sum((q0 - q1) ** 2) / 8, rtol=1e-13)
    assert data_energy(q0, q0, ident) == 0.0
    # reparametrising c0 itself: ||q0 - q0 * phi||^2 = 2||q0||^2 - 2 <q0, q0 * phi>, nonnegative, 0 only at id
    e = data_energy(q0, q0, phi)
    assert e > 0.0
    expected, bound = _dense_data(q0, q0, phi)
    assert abs(e - expected) <= bound


def test_symmetric_energy_adds_the_inverse_term() -> None:
    q0, q1, phi, th0, th1, _, _ = _case(5)
    lam = 2.5
    fwd = landmark_energy(q0, q1, phi, th0, th1, lam)
    sym = symmetric_energy(q0, q1, phi, th0, th1, lam)
    inv_expected = lam * np.sum((_phi_inv(phi, th1) - th0) ** 2)
    assert sym.data == fwd.data
    assert np.isclose(sym.landmark, fwd.landmark + inv_expected, rtol=1e-12)
    assert sym.total == sym.data + sym.landmark
    np.testing.assert_allclose(inverse_landmark_residuals(phi, th0, th1), _phi_inv(phi, th1) - th0, atol=1e-14)
    np.testing.assert_allclose(landmark_residuals(phi, th0, th1), _phi_at(phi, th0) - th1, atol=1e-15)
    # a warp through every landmark has zero landmark terms in both energies (phi(theta0) = theta1 exactly on
    # a grid whose nodes include the landmarks)
    t = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    p = np.array([0.0, 0.1, 0.4, 0.8, 1.0])
    qq = np.ones((4, 1))
    e = symmetric_energy(qq, qq, p, t[1:4], p[1:4], 1e6)
    assert e.landmark == 0.0


def test_landmark_lambda_scaling() -> None:
    q0, q1, _, _, _, c0, c1 = _case(6)
    # ||q||^2 is the polygon length of the curve, computed here from the samples
    l0 = np.sum(np.linalg.norm(np.diff(c0, axis=0), axis=1))
    l1 = np.sum(np.linalg.norm(np.diff(c1, axis=0), axis=1))
    assert np.isclose(landmark_lambda(q0, q1, 1.0), 0.5 * (l0 + l1), rtol=1e-13)
    assert np.isclose(landmark_lambda(q0, q1), DEFAULT_LANDMARK_WEIGHT * 0.5 * (l0 + l1), rtol=1e-13)
    assert landmark_lambda(q0, q1, 0.0) == 0.0
    # scale free: scaling both curves by s scales lambda and the data term alike (by s)
    s = 3.0
    q0s, q1s = srv(s * c0), srv(s * c1)
    assert np.isclose(landmark_lambda(q0s, q1s, 7.0), s * landmark_lambda(q0, q1, 7.0), rtol=1e-13)
    phi = np.linspace(0, 1, len(q0) + 1) ** 1.3
    assert np.isclose(data_energy(q0s, q1s, phi), s * data_energy(q0, q1, phi), rtol=1e-12)
    assert DEFAULT_LANDMARK_WEIGHT == 1e5
    with pytest.raises(ValueError, match="landmark_weight"):
        landmark_lambda(q0, q1, -1.0)
    with pytest.raises(ValueError, match="landmark_weight"):
        landmark_lambda(q0, q1, np.inf)


def test_no_landmarks_and_subframe_landmarks() -> None:
    q0, q1, phi, _, _, _, _ = _case(7)
    e = landmark_energy(q0, q1, phi, [], [], 10.0)
    assert e.landmark == 0.0 and e.total == e.data
    # subframe theta between nodes uses linear interpolation of the node values
    th0 = np.array([0.5 / 6])  # halfway between nodes 0 and 1 of a 7-node grid
    r = landmark_residuals(phi, th0, [0.0])
    assert np.isclose(r[0], 0.5 * (phi[0] + phi[1]), rtol=1e-15)


def test_validation_errors() -> None:
    q0, q1, phi, th0, th1, _, _ = _case(8)
    ok = (q0, q1, phi, th0, th1, 1.0)

    def call(i: int, value: object, fn=landmark_energy) -> None:
        args = list(ok)
        args[i] = value
        fn(*args)

    bad_q0 = q0.copy()
    bad_q0[1, 0] = np.nan
    bad_q1 = q1.copy()
    bad_q1[2, 1] = np.inf
    for fn in (landmark_energy, symmetric_energy):
        with pytest.raises(ValueError, match="q0 contains NaN"):
            call(0, bad_q0, fn)
        with pytest.raises(ValueError, match="q1 contains NaN or inf"):
            call(1, bad_q1, fn)
        with pytest.raises(ValueError, match="different dimensions"):
            call(1, q1[:, :1], fn)
        with pytest.raises(ValueError, match="strictly increasing"):
            call(2, np.r_[0.0, phi[2], phi[1], phi[3:]], fn)
        with pytest.raises(ValueError, match="from 0 to 1"):
            call(2, phi * 0.9, fn)
        with pytest.raises(ValueError, match="from 0 to 1"):
            call(2, phi + 0.01, fn)
        with pytest.raises(ValueError, match="len\\(q0\\) \\+ 1"):
            call(2, np.linspace(0, 1, len(phi) + 1), fn)
        with pytest.raises(ValueError, match="phi contains NaN"):
            call(2, np.r_[0.0, np.nan, phi[2:]], fn)
        with pytest.raises(ValueError, match="theta0 must lie in"):
            call(3, np.r_[th0[:-1], 1.2], fn)
        with pytest.raises(ValueError, match="theta1 must lie in"):
            call(4, np.r_[-0.1, th1[1:]], fn)
        with pytest.raises(ValueError, match="theta1 contains NaN"):
            call(4, np.r_[np.nan, th1[1:]], fn)
        with pytest.raises(ValueError, match="equal counts"):
            call(4, th1[:-1], fn)
        with pytest.raises(ValueError, match="lam"):
            call(5, -1.0, fn)
        with pytest.raises(ValueError, match="lam"):
            call(5, np.nan, fn)
    with pytest.raises(ValueError, match="equal counts"):
        landmark_residuals(phi, th0, th1[:2])


def test_inputs_not_modified() -> None:
    q0, q1, phi, th0, th1, _, _ = _case(9)
    phi = phi.copy()
    phi[-1] = 1.0 - 1e-13  # accepted (within 1e-12) and snapped on a copy only
    copies = [x.copy() for x in (q0, q1, phi, th0, th1)]
    landmark_energy(q0, q1, phi, th0, th1, 1.0)
    symmetric_energy(q0, q1, phi, th0, th1, 1.0)
    landmark_lambda(q0, q1)
    landmark_residuals(phi, th0, th1)
    inverse_landmark_residuals(phi, th0, th1)
    data_energy(q0, q1, phi)
    for x, y in zip((q0, q1, phi, th0, th1), copies, strict=True):
        assert np.array_equal(x, y)


def test_data_term_bound_behind_the_default_weight() -> None:
    # the residual bound sum eps^2 <= 4/w documented at DEFAULT_LANDMARK_WEIGHT rests on
    # 0 <= ||q0 - q1 * phi||^2 <= (||q0|| + ||q1||)^2 <= 2 (||q0||^2 + ||q1||^2) for every warp
    rng = np.random.default_rng(10)
    q0, q1, _, _, _, _, _ = _case(10, n0=12, n1=15, d=3)
    n0_sq, n1_sq = np.sum(q0 * q0) / len(q0), np.sum(q1 * q1) / len(q1)
    for _ in range(20):
        e = data_energy(q0, q1, random_warp(rng, 12, strength=2.0))
        assert 0.0 <= e <= (np.sqrt(n0_sq) + np.sqrt(n1_sq)) ** 2 + 1e-12
    # the extreme is reached for q1 = -q0 under the identity
    ident = np.arange(12) / 11
    assert np.isclose(data_energy(q0, -q0, ident), 4 * n0_sq, rtol=1e-13)
