"""The refinement preconditioner's landmark Jacobian (pipeline.elastic.refine_model.LandmarkJacobian, issue #24
"Scale with the take"): its rows, and the products L-BFGS takes from prefix sums (<J_i, v>, J^T c and the Gram
matrix h J J^T), against a dense Jacobian built independently by central differences of the landmark residuals
phi(theta0_i) - theta1_i and phi^-1(theta1_i) - theta0_i (written out here from the warp's node values) through
phi(psi) (R1), then made a Riemannian L2 gradient (divided by h, projected on the sphere's tangent space).
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.elastic import refine_model


def _residuals(psi: np.ndarray, theta0: np.ndarray, theta1: np.ndarray, symmetric: bool) -> np.ndarray:
    """Forward residuals phi(theta0) - theta1 (linear interpolation of the node values), then the inverse ones."""
    w = psi**2
    phi = np.concatenate([[0.0], np.cumsum(w)]) / w.sum()
    t = np.linspace(0.0, 1.0, phi.size)
    out = [np.interp(theta0, t, phi) - theta1]
    if symmetric:
        out.append(np.interp(theta1, phi, t) - theta0)
    return np.concatenate(out)


def _fd_jacobian(psi, theta0, theta1, symmetric, h):
    eps = 1e-6
    cols = []
    for j in range(psi.size):
        d = np.zeros(psi.size)
        d[j] = eps
        cols.append((_residuals(psi + d, theta0, theta1, symmetric) - _residuals(psi - d, theta0, theta1, symmetric))
                    / (2 * eps))
    euclid = np.array(cols).T
    riem = euclid / h  # dF[v] = h <G, v>
    return riem - (h * riem @ psi)[:, None] * psi[None, :]


@pytest.mark.parametrize("symmetric", [False, True])
@pytest.mark.parametrize("seed", [0, 1])
def test_structured_jacobian_and_its_products_equal_the_dense_finite_difference_one(symmetric, seed):
    rng = np.random.default_rng(seed)
    n0 = 41
    h = 1.0 / (n0 - 1)
    theta0 = np.sort(rng.uniform(0.02, 0.98, 9))
    theta0[3] = theta0[2] + 0.3 * h  # two landmarks on one segment
    theta0[-1] = 1.0 - 0.4 * h  # one on the last segment
    theta1 = np.sort(rng.uniform(0.02, 0.98, 9))
    d = 3
    prob = refine_model._Problem(rng.standard_normal((n0 - 1, d)), rng.standard_normal((57, d)), theta0, theta1,
                                 1e3, symmetric)
    psi = np.sqrt(rng.uniform(0.3, 2.5, n0 - 1))
    psi /= np.sqrt(h * psi @ psi)

    jac = prob.residual_jacobian(psi)
    dense = _fd_jacobian(psi, theta0, theta1, symmetric, h)

    assert jac.size == dense.shape[0] == (18 if symmetric else 9)
    scale = np.abs(dense).max()
    np.testing.assert_allclose(jac.dense(), dense, rtol=0, atol=1e-7 * scale)
    v = rng.standard_normal(n0 - 1)
    c = rng.standard_normal(jac.size)
    np.testing.assert_allclose(jac.inner(v), h * dense @ v, rtol=0, atol=1e-7 * scale * np.abs(v).sum() * h)
    np.testing.assert_allclose(jac.combine(c), dense.T @ c, rtol=0, atol=1e-7 * scale * np.abs(c).sum())
    gram = h * dense @ dense.T
    np.testing.assert_allclose(jac.gram(), gram, rtol=0, atol=1e-6 * np.abs(gram).max())
    np.testing.assert_allclose(jac.gram(), jac.gram().T, rtol=0, atol=0)


def test_rows_are_tangent_to_the_sphere():
    """<J_i, psi> = 0 (the projection is part of the rows): also at a psi that varies by 100x."""
    rng = np.random.default_rng(3)
    n0 = 300
    h = 1.0 / (n0 - 1)
    theta = np.sort(rng.uniform(0, 1, 25))
    prob = refine_model._Problem(rng.standard_normal((n0 - 1, 2)), rng.standard_normal((n0 - 1, 2)), theta,
                                 np.sort(rng.uniform(0, 1, 25)), 1.0, True)
    psi = np.sqrt(np.exp(rng.uniform(-2.3, 2.3, n0 - 1)))
    psi /= np.sqrt(h * psi @ psi)
    jac = prob.residual_jacobian(psi)
    np.testing.assert_allclose(h * jac.dense() @ psi, 0.0, atol=1e-12)
    np.testing.assert_allclose(jac.inner(psi), 0.0, atol=1e-12)


def test_the_preconditioner_solve_holds_for_indefinite_systems_too():
    """refine_lbfgs._solve_spd: Cholesky where the system is positive definite, LU where the transported pairs made
    gamma negative and it is not; a^-1 b either way (checked by the residual)."""
    from pipeline.elastic.refine_lbfgs import _solve_spd

    rng = np.random.default_rng(4)
    m = rng.standard_normal((30, 30))
    b = rng.standard_normal(30)
    for a in (m @ m.T + 1e-3 * np.eye(30), m @ m.T - 5.0 * np.eye(30)):
        np.testing.assert_allclose(a @ _solve_spd(a, b), b, rtol=0, atol=1e-8 * np.abs(b).max())
