"""Tests of pipeline.elastic.refine(_model): exact discrete energy, its gradient on the psi sphere, the descent."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.elastic.energy import landmark_energy, landmark_lambda, symmetric_energy
from pipeline.elastic.refine import refine_warp
from pipeline.elastic.refine_model import discrete_energy, phi_from_psi, psi_energy_gradient, psi_from_phi
from pipeline.elastic.warp_cases import inverse_warp, smooth_gamma, strong_gamma, warped_pair

# ---------------------------------------------------------------------------------------------------------------
# test curves: c1 = c0 o gamma with a known gamma (c0 a smooth function, sampled at c1's warped times)
# ---------------------------------------------------------------------------------------------------------------


def _pair(n0: int, n1: int, d: int, gamma, seed: int = 3):
    return warped_pair(n0, n1, d, gamma, seed)


def _random_psi(rng: np.random.Generator, m: int) -> np.ndarray:
    psi = np.sqrt(rng.uniform(0.2, 3.0, size=m))
    return psi / np.sqrt(np.sum(psi**2) / m)


# ---------------------------------------------------------------------------------------------------------------
# the discrete energy
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("d", [1, 3, 60])
def test_discrete_energy_equals_energy_module(d):
    """The antiderivative form (R2) equals energy.py's merged-piece sum (an independent computation)."""
    rng = np.random.default_rng(10 + d)
    n0, n1 = 37, 51
    q0, q1 = rng.normal(size=(n0 - 1, d)), rng.normal(size=(n1 - 1, d))
    phi = phi_from_psi(_random_psi(rng, n0 - 1))
    th0, th1 = np.array([0.0, 0.2, 0.5, 0.81, 1.0]), np.array([0.0, 0.33, 0.42, 0.9, 1.0])
    lam = 7.5
    scale = float(np.sum(q0**2) / (n0 - 1) + np.sum(q1**2) / (n1 - 1))
    for symmetric, ref in ((False, landmark_energy), (True, symmetric_energy)):
        mine = discrete_energy(q0, q1, phi, th0, th1, lam, symmetric)
        other = ref(q0, q1, phi, th0, th1, lam)
        assert mine[0] == pytest.approx(other.data, abs=1e-12 * scale)
        assert mine[1] == pytest.approx(other.landmark, rel=1e-12, abs=1e-13)
        assert mine[2] == pytest.approx(other.total, abs=1e-12 * scale)


def test_discrete_energy_against_dense_quadrature():
    """Midpoint quadrature of ||q0 - sqrt(phi') q1(phi)||^2 on 400k points agrees to quadrature accuracy."""
    rng = np.random.default_rng(5)
    n0, n1, d = 21, 30, 2
    q0, q1 = rng.normal(size=(n0 - 1, d)), rng.normal(size=(n1 - 1, d))
    phi = phi_from_psi(_random_psi(rng, n0 - 1))
    t = (np.arange(400_000) + 0.5) / 400_000
    k = np.minimum((t * (n0 - 1)).astype(int), n0 - 2)
    slope = np.diff(phi) * (n0 - 1)
    s = phi[k] + (t - k / (n0 - 1)) * slope[k]
    j = np.minimum((s * (n1 - 1)).astype(int), n1 - 2)
    r = q0[k] - np.sqrt(slope[k])[:, None] * q1[j]
    dense = float(np.mean(np.sum(r**2, axis=1)))
    assert discrete_energy(q0, q1, phi)[0] == pytest.approx(dense, rel=1e-4)


def test_phi_psi_round_trip():
    rng = np.random.default_rng(1)
    phi = np.concatenate([[0.0], np.sort(rng.uniform(size=30)), [1.0]])
    back = phi_from_psi(psi_from_phi(phi))
    np.testing.assert_allclose(back, phi, atol=1e-14)
    assert back[0] == 0.0 and back[-1] == 1.0


# ---------------------------------------------------------------------------------------------------------------
# the gradient
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("smoothed", [False, True])
@pytest.mark.parametrize(
    ("landmarks", "symmetric", "d"),
    [(False, False, 3), (True, False, 3), (True, True, 3), (False, False, 60), (True, True, 60)],
)
def test_gradient_matches_central_differences(landmarks, symmetric, d, smoothed):
    """dF(psi)[v] = h <grad, v> at random generic psi, to 1e-5 relative (central differences, step 1e-6).

    Both the exact discrete energy and the smoothed model; generic psi puts no node on a knot of q1.
    """
    rng = np.random.default_rng(100 + d + 10 * landmarks + 20 * symmetric)
    n0, n1 = 45, 58
    q0, q1 = rng.normal(size=(n0 - 1, d)), rng.normal(size=(n1 - 1, d))
    if landmarks:
        # On, between and at the ends of c0's nodes; lambda at the default scale (large, as in use).
        th0 = np.array([0.0, 4 / 44, 0.3071, 0.6, 0.95, 1.0])
        th1 = np.array([0.0, 0.12, 0.28, 0.55, 0.97, 1.0])
        lam = landmark_lambda(q0, q1, 1e3)
    else:
        th0 = th1 = np.zeros(0)
        lam = 0.0
    h = 1.0 / (n0 - 1)
    step = 1e-6
    for _ in range(4):
        psi = _random_psi(rng, n0 - 1)
        _, grad = psi_energy_gradient(q0, q1, psi, th0, th1, lam, symmetric, smoothed)
        # tangent to the sphere (F is homogeneous of degree 0)
        assert abs(h * np.dot(grad, psi)) <= 1e-9 * np.sqrt(h * np.dot(grad, grad))
        for _ in range(3):
            v = rng.normal(size=n0 - 1)
            fp, _ = psi_energy_gradient(q0, q1, psi + step * v, th0, th1, lam, symmetric, smoothed)
            fm, _ = psi_energy_gradient(q0, q1, psi - step * v, th0, th1, lam, symmetric, smoothed)
            fd = (fp - fm) / (2.0 * step)
            analytic = h * float(np.dot(grad, v))
            assert fd == pytest.approx(analytic, rel=1e-5)


def test_landmark_gradient_has_the_continuous_form():
    """Landmark-only gradient = 4 lam r (psi 1[s < theta0] - phi(theta0) psi) with the partial segment exact."""
    rng = np.random.default_rng(2)
    n0, n1, d = 21, 21, 2
    q0 = np.zeros((n0 - 1, d))
    q1 = np.zeros((n1 - 1, d))  # data term 0: only the landmark term remains
    psi = _random_psi(rng, n0 - 1)
    th0, th1, lam = np.array([0.43]), np.array([0.5]), 3.0
    _, grad = psi_energy_gradient(q0, q1, psi, th0, th1, lam)
    phi = phi_from_psi(psi)
    h = 1.0 / (n0 - 1)
    k = int(th0[0] // h)
    frac = th0[0] / h - k
    at = phi[k] + frac * (phi[k + 1] - phi[k])
    r = at - th1[0]
    indicator = np.where(np.arange(n0 - 1) < k, 1.0, 0.0)
    indicator[k] = frac
    expected = 4.0 * lam * r * (psi * indicator - at * psi)  # minus the normal part <g, psi> psi
    np.testing.assert_allclose(grad, expected, rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------------------------------------------------------
# the descent
# ---------------------------------------------------------------------------------------------------------------


def test_refinement_recovers_a_known_warp_and_never_increases_energy():
    """From a coarse (DP-like) start, the warp converges to gamma^-1 within the grid's discretisation."""
    n = 200
    q0, q1, truth = _pair(n, n, 3, strong_gamma)
    coarse = np.linspace(0.0, 1.0, 9)
    t = np.linspace(0.0, 1.0, n)
    start = np.interp(t, coarse, inverse_warp(strong_gamma, coarse))
    assert np.max(np.abs(start - truth)) > 5e-3
    res = refine_warp(q0, q1, start)
    assert res.total <= res.initial_total
    # Tolerance: the smoothed model's minimiser is O(h^2) from gamma^-1 (measured 2e-6 .. 7e-6 at n = 1000,
    # 1.2e-4 here at n = 200, h = 5e-3, on this strong warp); a tenth of a segment (5e-4) leaves room for
    # other seeds while still failing any refinement that stops at DP accuracy (the start is 50x worse).
    assert np.max(np.abs(res.phi - truth)) < 5e-4
    e = landmark_energy(q0, q1, res.phi, [], [], 0.0)
    assert e.total == pytest.approx(res.total, rel=1e-9)
    assert res.total < 0.5 * res.initial_total


def test_exact_model_minimises_the_exact_energy():
    """model="exact" descends on energy.py's energy itself: it ends below the energy of gamma^-1 and below
    the smoothed model's warp (whose exact energy is judged, never minimised)."""
    n = 120
    q0, q1, truth = _pair(n, n, 3, smooth_gamma)
    start = np.linspace(0.0, 1.0, n)
    exact = refine_warp(q0, q1, start, model="exact", max_iter=400)
    smooth = refine_warp(q0, q1, start, model="smoothed")
    both = refine_warp(q0, q1, start, model="smoothed+exact", max_iter=400)
    e_truth = landmark_energy(q0, q1, truth, [], [], 0.0).total
    assert exact.total < e_truth
    assert exact.total <= smooth.total
    assert both.total <= smooth.total
    # still recovers the warp, within half a segment (its bias is a fraction of h, see the module docstring)
    assert np.max(np.abs(exact.phi - truth)) < 0.5 / (n - 1)
    with pytest.raises(ValueError):
        refine_warp(q0, q1, start, model="newton")


@pytest.mark.parametrize("symmetric", [False, True])
def test_energy_never_increases_from_any_start(symmetric):
    rng = np.random.default_rng(7)
    n0, n1, d = 60, 75, 4
    q0, q1 = rng.normal(size=(n0 - 1, d)), rng.normal(size=(n1 - 1, d))
    th0, th1 = np.array([0.25, 0.7]), np.array([0.4, 0.6])
    lam = landmark_lambda(q0, q1, 1e4)
    for _ in range(3):
        start = phi_from_psi(_random_psi(rng, n0 - 1))
        res = refine_warp(q0, q1, start, th0, th1, lam, symmetric=symmetric, max_iter=60)
        ref = (symmetric_energy if symmetric else landmark_energy)(q0, q1, res.phi, th0, th1, lam)
        ini = (symmetric_energy if symmetric else landmark_energy)(q0, q1, start, th0, th1, lam)
        assert ref.total <= ini.total
        assert res.total == pytest.approx(ref.total, rel=1e-9)
        assert res.initial_total == pytest.approx(ini.total, rel=1e-9)
        assert np.all(np.diff(res.phi) > 0) and res.phi[0] == 0.0 and res.phi[-1] == 1.0


def test_min_and_max_slope_are_respected():
    """The strong warp wants slopes 0.29 .. 3.3: bounds [0.5, 2] must hold on every returned segment."""
    n = 120
    q0, q1, _ = _pair(n, n, 3, strong_gamma)
    start = np.linspace(0.0, 1.0, n)
    res = refine_warp(q0, q1, start, min_slope=0.5, max_slope=2.0, max_iter=200)
    slopes = np.diff(res.phi) * (n - 1)
    assert slopes.min() >= 0.5 * (1 - 1e-9)
    assert slopes.max() <= 2.0 * (1 + 1e-9)
    assert res.total < res.initial_total
    # The bounds bind (otherwise this test would not test them).
    free = refine_warp(q0, q1, start, max_iter=200)
    free_slopes = np.diff(free.phi) * (n - 1)
    assert free_slopes.min() < 0.45 and free_slopes.max() > 2.2


def test_large_landmark_weight_drives_residuals_to_zero():
    n = 150
    q0, q1, _ = _pair(n, n, 3, smooth_gamma)
    th0, th1 = np.array([0.3, 0.62]), np.array([0.35, 0.6])
    start = np.linspace(0.0, 1.0, n)
    for symmetric in (False, True):
        res = refine_warp(q0, q1, start, th0, th1, landmark_lambda(q0, q1, 1e7), symmetric=symmetric)
        resid = np.interp(th0, np.linspace(0.0, 1.0, n), res.phi) - th1
        assert np.max(np.abs(resid)) < 1e-4  # a fiftieth of a frame at n = 150
        if symmetric:
            inv = np.interp(th1, res.phi, np.linspace(0.0, 1.0, n)) - th0
            assert np.max(np.abs(inv)) < 1e-4


def test_inputs_are_not_modified():
    rng = np.random.default_rng(4)
    n0, n1, d = 30, 40, 3
    q0, q1 = rng.normal(size=(n0 - 1, d)), rng.normal(size=(n1 - 1, d))
    phi = phi_from_psi(_random_psi(rng, n0 - 1))
    th0, th1 = np.array([0.3]), np.array([0.5])
    copies = [a.copy() for a in (q0, q1, phi, th0, th1)]
    refine_warp(q0, q1, phi, th0, th1, 10.0, symmetric=True, max_iter=20)
    psi = psi_from_phi(phi)
    psi_copy = psi.copy()
    psi_energy_gradient(q0, q1, psi, th0, th1, 10.0, True)
    for a, b in zip((q0, q1, phi, th0, th1), copies, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(psi, psi_copy)


def test_invalid_inputs_raise_value_error():
    q0, q1 = np.ones((9, 2)), np.ones((9, 2))
    phi = np.linspace(0.0, 1.0, 10)
    with pytest.raises(ValueError):
        refine_warp(q0, np.ones((9, 3)), phi)
    bad = q0.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError):
        refine_warp(bad, q1, phi)
    with pytest.raises(ValueError):
        refine_warp(q0, q1, phi[::-1])
    with pytest.raises(ValueError):
        refine_warp(q0, q1, phi[:-1])
    with pytest.raises(ValueError):
        refine_warp(q0, q1, phi, [0.2, 0.3], [0.5])
    with pytest.raises(ValueError):
        refine_warp(q0, q1, phi, [1.2], [0.5], 1.0)
