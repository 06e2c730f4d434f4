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
    result: np.ndarray = out / np.sqrt(h * float(np.dot(out, out)))
    return result


def _solve_spd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a^-1 b for the preconditioner's L x L system I / (2 lam) + gamma h J J^T: by Cholesky (half an LU's work: a
    10-minute take has 1,007 landmarks, and 300 LU solves were 9 of its 40 s), by LU where the transported pairs
    gave gamma <= 0 and the matrix is not positive definite."""
    try:
        return np.asarray(cho_solve(cho_factor(a, check_finite=False), b, check_finite=False))
    except LinAlgError:
        return np.asarray(np.linalg.solve(a, b))


def _dot(h: float, a: np.ndarray, b: np.ndarray) -> float:
    """The L2 inner product h sum_k a_k b_k of piecewise-constant functions."""
    return h * float(np.dot(a, b))


def _project(h: float, p: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v projected onto the tangent space at p of the unit sphere."""
    result: np.ndarray = v - _dot(h, v, p) * p
    return result


class _Pairs:
    """The stored L-BFGS pairs (s, y): rows (start + t) % memory of S and Y, t = 0 (oldest) .. count - 1, in the
    current tangent space and the L2 metric; the two-loop recursion and the transports run in
    :mod:`pipeline.elastic.refine_kernels`."""

    def __init__(self, memory: int, n: int) -> None:
        self.memory = memory
        self.S = np.empty((memory, n))
        self.Y = np.empty_like(self.S)
        self.rho, self.alphas = np.empty(memory), np.empty(memory)
        self.start = self.count = 0

    def reset(self) -> None:
        self.start = self.count = 0

    def last(self) -> tuple[np.ndarray, np.ndarray]:
        r = (self.start + self.count - 1) % self.memory
        return self.S[r], self.Y[r]

    def pull(self, h: float, qv: np.ndarray) -> None:
        refine_kernels._lbfgs_pull(self.S, self.Y, self.start, self.count, h, qv, self.rho, self.alphas)

    def push(self, h: float, qv: np.ndarray) -> None:
        refine_kernels._lbfgs_push(self.S, self.Y, self.start, self.count, h, qv, self.rho, self.alphas)

    def transport(self, p: np.ndarray, h: float) -> None:
        refine_kernels._lbfgs_transport(self.S, self.start, self.count, p, h)
        refine_kernels._lbfgs_transport(self.Y, self.start, self.count, p, h)

    def add(self, h: float, step: np.ndarray, yv: np.ndarray) -> None:
        """Store a pair if its curvature is positive (dropping the oldest when full)."""
        if self.memory and _dot(h, step, yv) > 1e-12 * np.sqrt(_dot(h, step, step) * _dot(h, yv, yv)):
            if self.count == self.memory:  # drop the oldest pair
                self.start, self.count = (self.start + 1) % self.memory, self.count - 1
            self.S[(self.start + self.count) % self.memory] = step
            self.Y[(self.start + self.count) % self.memory] = yv
            self.count += 1


def _inverse_hessian_times(prob: _Problem, psi: np.ndarray, grad: np.ndarray, pairs: _Pairs,
                           precondition: bool) -> np.ndarray:
    """H grad by the two-loop recursion in the L2 metric, the initial inverse Hessian gamma I, or with landmarks
    the inverse of I / gamma0 + 2 lam J J^T (Woodbury), gamma0 from the pairs with the known landmark curvature
    removed: the data term's scale, not the landmarks'."""
    h = prob.h0
    gnorm = np.sqrt(_dot(h, grad, grad))
    qv = grad.copy()
    pairs.pull(h, qv)
    if pairs.count:
        s_last, y_last = pairs.last()
        gamma = _dot(h, s_last, y_last) / _dot(h, y_last, y_last)
    else:
        gamma = min(1.0, 0.1 / gnorm)  # first step: a geodesic angle of at most 0.1 rad
    if precondition:
        # The rows are structured (a step at each landmark minus a constant): every product below is a
        # prefix sum, not a dense (L, n) array (refine_model.LandmarkJacobian).
        jac = prob.residual_jacobian(psi)
        if pairs.count:
            y_data = y_last - 2.0 * prob.lam * jac.combine(jac.inner(s_last))
            sy = _dot(h, s_last, y_data)
            gamma = sy / _dot(h, y_data, y_data) if sy > 0 else gamma
        small_mat = np.eye(jac.size) / (2.0 * prob.lam) + gamma * jac.gram()
        coef = _solve_spd(small_mat, jac.inner(qv))
        qv = gamma * qv - gamma**2 * jac.combine(coef)
    else:
        qv *= gamma
    pairs.push(h, qv)
    return qv


def _feasible_step(psi: np.ndarray, direction: np.ndarray, h: float, lo: float, hi: float) -> float:
    """The first trial step: below a quarter great circle and, by bisection, inside the slope bounds
    lo <= psi_k^2 <= hi."""

    def feasible(p: np.ndarray) -> bool:
        w = p**2
        return bool(np.all(p > 0.0) and w.min() >= lo and w.max() <= hi)

    alpha = min(1.0, (np.pi / 4) / np.sqrt(_dot(h, direction, direction)))
    if not feasible(_sphere_step(psi, direction, h, alpha)):
        ok, bad = 0.0, alpha
        for _ in range(40):
            mid = 0.5 * (ok + bad)
            if feasible(_sphere_step(psi, direction, h, mid)):
                ok = mid
            else:
                bad = mid
        alpha = ok
    return alpha


def _armijo(prob: _Problem, psi: np.ndarray, direction: np.ndarray, alpha: float, slope: float, energy: float,
            smooth: bool) -> tuple[float, np.ndarray, float, float, np.ndarray] | None:
    """Armijo backtracking (c = 1e-4) from ``alpha``: (alpha, the point, its data, landmark energy and gradient),
    or None when 40 halvings find no decrease."""
    for _ in range(40):
        if alpha <= 0.0:
            break
        trial = _sphere_step(psi, direction, prob.h0, alpha)
        # The gradient costs little more than the energy and the first trial is usually accepted.
        d_t, l_t, g_t = prob.psi_energy(trial, True, smooth)
        if g_t is not None and d_t + l_t <= energy + 1e-4 * alpha * slope:
            return alpha, trial, d_t, l_t, g_t
        alpha *= 0.5
    return None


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
    data, landmark, start_grad = prob.psi_energy(psi, True, smooth)
    assert start_grad is not None  # the start is strictly increasing (checked by the caller)
    grad: np.ndarray = start_grad
    precondition = prob.lam > 0.0 and prob.theta0.size > 0
    energy = data + landmark
    pairs = _Pairs(memory, psi.shape[0])
    iterations, converged, reason, small = 0, False, "max_iter", 0
    history = [energy]  # energies after each accepted step (the windowed stop)
    while iterations < max_iter:
        gnorm = np.sqrt(_dot(h, grad, grad))
        if gnorm <= gtol * gscale:
            converged, reason = True, "gradient"
            break
        direction = _project(h, psi, -_inverse_hessian_times(prob, psi, grad, pairs, precondition))
        slope = _dot(h, grad, direction)
        if not slope < 0.0:
            pairs.reset()
            direction = -grad * min(1.0, 0.1 / gnorm)
            slope = _dot(h, grad, direction)
        found = _armijo(prob, psi, direction, _feasible_step(psi, direction, h, lo, hi), slope, energy, smooth)
        if found is None:
            if pairs.count:  # retry from a steepest-descent step before giving up
                pairs.reset()
                continue
            converged, reason = True, "line search"
            break
        alpha, trial, d_t, l_t, g_t = found
        new_energy = d_t + l_t
        step = _project(h, trial, alpha * direction)  # vector transport by projection
        yv = g_t - _project(h, trial, grad)
        pairs.transport(trial, h)
        pairs.add(h, step, yv)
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
