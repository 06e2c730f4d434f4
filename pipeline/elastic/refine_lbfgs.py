"""The refinement's optimiser: Riemannian L-BFGS on the L2 unit sphere of psi = sqrt(phi') (docs/design.md section 4,
Lemmas 4 and 5; the energy model is :mod:`pipeline.elastic.refine_model`).

Optimiser
---------
Riemannian L-BFGS (memory 30) on the sphere: steps along great circles psi cos(theta) + e sin(theta), stored
pairs carried to the new tangent space by orthogonal projection (vector transport by projection), pairs with
non-positive curvature skipped, Armijo backtracking with c = 1e-4. Every trial step is first capped by bisection
so that min_slope <= psi_k^2 <= max_slope on the result, so slopes never collapse to 0 (where sqrt(phi') would
lose its sign information and the energy its smoothness). With landmarks the initial inverse Hessian of the
two-loop recursion is not a multiple of the identity but the inverse of I / gamma + 2 lam sum_i J_i J_i^T
(Woodbury, a K x K solve), J_i the tangent gradients of the landmark residuals: the known Gauss-Newton
curvature of the stiff landmark terms (lam is ~1e5 times the data scale). On the strong warp at n = 1000 with
three landmarks this cut the steps from 640-1010 to 100-130 (w = 1e5).

Stops: the gradient norm, three steps in a row of negligible decrease, ``max_iter``, and (``window`` K > 0) the
windowed relative stop: the last K accepted steps together lowered the energy by at most rtol max(|E|, 1e-3
scale), for descents that crawl (docs/design.md section 4, measurements there).

The two-loop recursion and the transports run in :mod:`pipeline.elastic.refine_kernels`.

References
----------
W. Huang, K. A. Gallivan, P.-A. Absil, A Broyden class of quasi-Newton methods for Riemannian optimization,
SIAM J. Optim. 25(3), 2015 (Riemannian L-BFGS). J. Nocedal, S. J. Wright, Numerical Optimization, Algorithm 7.4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgError, cho_factor, cho_solve

from . import refine_kernels
from .refine_model import _Problem


def _sphere_step(psi: np.ndarray, direction: np.ndarray, h: float, alpha: float) -> np.ndarray:
    """Point exp_psi(alpha d) on the L2 unit sphere (great circle), renormalised against rounding."""
    nd = np.sqrt(h * float(np.dot(direction, direction)))
    theta = alpha * nd
    out = np.cos(theta) * psi + np.sin(theta) * (direction / nd)
    return out / np.sqrt(h * float(np.dot(out, out)))


def _solve_spd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a^-1 b for the preconditioner's L x L system I / (2 lam) + gamma h J J^T: by Cholesky (half an LU's work: a
    10-minute take has 1,007 landmarks, and 300 LU solves were 9 of its 40 s), by LU where the transported pairs
    gave gamma <= 0 and the matrix is not positive definite."""
    try:
        return np.asarray(cho_solve(cho_factor(a, check_finite=False), b, check_finite=False))
    except LinAlgError:
        return np.asarray(np.linalg.solve(a, b))


# L-BFGS pairs: rows (start + t) % m of S and Y (m = memory), t = 0 (oldest) .. count - 1, in the L2 metric
@dataclass
class _Run:
    psi: np.ndarray
    data: float
    landmark: float
    grad: np.ndarray
    iterations: int
    converged: bool
    reason: str


def _lbfgs(
    prob: _Problem,
    psi: np.ndarray,
    smooth: bool,
    lo: float,
    hi: float,
    max_iter: int,
    memory: int,
    gtol: float,
    ftol: float,
    rtol: float = 0.0,
    window: int = 0,
) -> _Run:
    """Riemannian L-BFGS on the L2 unit sphere from psi (monotone: every accepted step passes Armijo).

    Stops: the gradient below ``gtol`` times the data scale; three steps in a row each lowering the energy by at
    most ``ftol`` times the scale; with ``window`` K > 0, the last K accepted steps together lowering it by at most
    ``rtol max(|E|, 1e-3 scale)`` (a descent that crawls, e.g. along the slope bounds); ``max_iter`` steps."""
    h = prob.h0
    scale = float(np.sum(h * prob.sq0) + np.sum(prob.h1 * prob.sq1))
    gscale = scale  # not + lam: with a huge lambda that would stop before the data term is resolved

    def dot(a: np.ndarray, b: np.ndarray) -> float:
        return h * float(np.dot(a, b))

    def project(p: np.ndarray, v: np.ndarray) -> np.ndarray:
        return v - dot(v, p) * p

    def feasible(p: np.ndarray) -> bool:
        w = p**2
        return bool(np.all(p > 0.0) and w.min() >= lo and w.max() <= hi)

    data, landmark, grad = prob.psi_energy(psi, True, smooth)
    assert grad is not None  # the start is strictly increasing (checked by the caller)
    precondition = prob.lam > 0.0 and prob.theta0.size > 0
    energy = data + landmark
    pull, push, transport = refine_kernels._lbfgs_pull, refine_kernels._lbfgs_push, refine_kernels._lbfgs_transport
    S = np.empty((memory, psi.shape[0]))  # the stored pairs (see _lbfgs_pull), in the current tangent space
    Y = np.empty_like(S)
    rho, alphas = np.empty(memory), np.empty(memory)
    start = count = 0
    iterations, converged, reason, small = 0, False, "max_iter", 0
    history = [energy]  # energies after each accepted step (the windowed stop)
    while iterations < max_iter:
        gnorm = np.sqrt(dot(grad, grad))
        if gnorm <= gtol * gscale:
            converged, reason = True, "gradient"
            break
        # Two-loop recursion in the L2 metric.
        qv = grad.copy()
        pull(S, Y, start, count, h, qv, rho, alphas)
        if count:
            s_last, y_last = S[(start + count - 1) % memory], Y[(start + count - 1) % memory]
            gamma = dot(s_last, y_last) / dot(y_last, y_last)
        else:
            gamma = min(1.0, 0.1 / gnorm)  # first step: a geodesic angle of at most 0.1 rad
        if precondition:
            # B0 = I / gamma0 + 2 lam J J^T (Woodbury), gamma0 from the pairs with the known landmark
            # curvature removed: the data term's scale, not the landmarks'.
            # The rows are structured (a step at each landmark minus a constant): every product below is a
            # prefix sum, not a dense (L, n) array (refine_model.LandmarkJacobian).
            jac = prob.residual_jacobian(psi)
            if count:
                y_data = y_last - 2.0 * prob.lam * jac.combine(jac.inner(s_last))
                sy = dot(s_last, y_data)
                gamma = sy / dot(y_data, y_data) if sy > 0 else gamma
            small_mat = np.eye(jac.size) / (2.0 * prob.lam) + gamma * jac.gram()
            coef = _solve_spd(small_mat, jac.inner(qv))
            qv = gamma * qv - gamma**2 * jac.combine(coef)
        else:
            qv *= gamma
        push(S, Y, start, count, h, qv, rho, alphas)
        direction = project(psi, -qv)
        slope = dot(grad, direction)
        if not slope < 0.0:
            start = count = 0
            direction = -grad * min(1.0, 0.1 / gnorm)
            slope = dot(grad, direction)
        # Cap the step below a quarter great circle and, by bisection, to the slope bounds.
        alpha = min(1.0, (np.pi / 4) / np.sqrt(dot(direction, direction)))
        if not feasible(_sphere_step(psi, direction, h, alpha)):
            ok, bad = 0.0, alpha
            for _ in range(40):
                mid = 0.5 * (ok + bad)
                if feasible(_sphere_step(psi, direction, h, mid)):
                    ok = mid
                else:
                    bad = mid
            alpha = ok
        accepted = False
        for _ in range(40):  # Armijo backtracking, c = 1e-4
            if alpha <= 0.0:
                break
            trial = _sphere_step(psi, direction, h, alpha)
            # The gradient costs little more than the energy and the first trial is usually accepted.
            d_t, l_t, g_t = prob.psi_energy(trial, True, smooth)
            if g_t is not None and d_t + l_t <= energy + 1e-4 * alpha * slope:
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            if count:  # retry from a steepest-descent step before giving up
                start = count = 0
                continue
            converged, reason = True, "line search"
            break
        new_energy = d_t + l_t
        step = project(trial, alpha * direction)  # vector transport by projection
        yv = g_t - project(trial, grad)
        transport(S, start, count, trial, h)
        transport(Y, start, count, trial, h)
        if memory and dot(step, yv) > 1e-12 * np.sqrt(dot(step, step) * dot(yv, yv)):
            if count == memory:  # drop the oldest pair
                start, count = (start + 1) % memory, count - 1
            S[(start + count) % memory] = step
            Y[(start + count) % memory] = yv
            count += 1
        decrease = energy - new_energy
        psi, grad, energy, data, landmark = trial, g_t, new_energy, d_t, l_t
        iterations += 1
        small = small + 1 if decrease <= ftol * scale else 0
        if small >= 3:
            converged, reason = True, "energy"
            break
        if window > 0:
            history.append(energy)
            if len(history) > window and history[-1 - window] - energy <= rtol * max(abs(energy), 1e-3 * scale):
                converged, reason = True, "window"
                break
    return _Run(psi, data, landmark, grad, iterations, converged, reason)
