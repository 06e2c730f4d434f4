"""Geodesics of closed curves on {F = 0} with the induced L2 metric (docs/design.md section 4, "Closed curves"): Exp by
RATTLE, Log by shooting (BBMM 2014 section 2.3.1), the closed distance ||Log_{q0}(q1)|| and the geodesic path.
The constraint and projections are :mod:`pipeline.elastic.closed_manifold`.

References
----------
M. Bauer, M. Bruveris, S. Marsland, P. W. Michor, "Constructing reparameterization invariant metrics on spaces
of plane curves", Differential Geometry and its Applications 34 (2014), section 2.3.1.
E. Hairer, C. Lubich, G. Wanner, "Geometric Numerical Integration", section VII.1.4 (RATTLE).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Literal, overload

import numpy as np

from .closed_manifold import (
    _apply_gradient,
    _as_q,
    _cross_gram,
    _gap_tolerance,
    closure_gap,
    l2_norm,
    tangent_project,
)

__all__ = [
    "LogResult",
    "RattlePath",
    "closed_distance",
    "exp_closed",
    "geodesic_path",
    "log_closed",
    "rattle_path",
]

#: Default number of RATTLE steps for Exp (the discrete geodesic is second-order accurate in 1/n_steps).
DEFAULT_STEPS = 20


# ----------------------------------------------------------------------------------------------------------
# Exp by RATTLE
# ----------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RattlePath:
    """A discrete geodesic from RATTLE: positions and velocities at tau_s = s / n_steps, s = 0 .. n_steps.

    Attributes
    ----------
    positions : (n_steps + 1, n, d) SRVs on {F = 0}.
    velocities : (n_steps + 1, n, d) tangent velocities dq/dtau.
    """

    positions: np.ndarray
    velocities: np.ndarray

    @property
    def length(self) -> float:
        """Length of the path, sum_s ||q_{s+1} - q_s|| (equal to ||v|| up to O(dt^2))."""
        diffs = np.diff(self.positions, axis=0)
        n = self.positions.shape[1]
        return float(np.sum(np.sqrt(np.sum(diffs * diffs, axis=(1, 2)) / n)))


def _check_closed(q: np.ndarray, what: str) -> None:
    gap = float(np.linalg.norm(closure_gap(q)))
    if gap > _gap_tolerance(q, 1e-8):
        raise ValueError(f"{what} is not closed (|F| = {gap:.3e}); call project_closed first")


def _rattle(q0: np.ndarray, v: np.ndarray, n_steps: int, keep_path: bool) -> tuple[np.ndarray, ...]:
    """Integrate q'' = -sum lambda_i grad F_i(q), F(q) = 0 on tau in [0, 1] with n_steps RATTLE steps.

    One step (dt = 1/n_steps), with Lam = dt^2 lambda / 2:
        q_{s+1} = q_s + dt p_s - sum_i Lam_i grad F_i(q_s),  Lam solved by Newton so that F(q_{s+1}) = 0,
        p_{s+1} = P_{q_{s+1}}((q_{s+1} - q_s) / dt)       (the mu solve, a d x d system).
    The Newton matrix is the exact cross Gram <grad F(q_{s+1}), grad F(q_s)>, so convergence is quadratic.
    """
    if n_steps < 1:
        raise ValueError("n_steps must be >= 1")
    dt = 1.0 / n_steps
    q = q0.copy()
    p = tangent_project(q, v)
    tol = _gap_tolerance(q, 1e-14)
    floor = 1e3 * np.finfo(float).eps * _gap_tolerance(q, 1.0)
    path_q, path_p = [q.copy()], [p.copy()]  # kept only with keep_path
    lam = np.zeros(q.shape[1])
    for s in range(n_steps):
        free = q + dt * p
        lam_s = lam.copy()  # the multiplier varies smoothly: warm start from the previous step
        best: tuple[float, np.ndarray, np.ndarray] | None = None
        for _ in range(50):
            trial = free - _apply_gradient(q, lam_s)
            f = closure_gap(trial)
            fn = float(np.linalg.norm(f))
            if best is None or fn < best[0]:
                best = (fn, trial, lam_s.copy())
            if fn <= tol:
                break
            lam_s = lam_s + np.linalg.solve(_cross_gram(trial, q), f)
        assert best is not None  # the loop runs at least once
        fn, trial, lam_s = best
        if fn > max(tol, floor) and fn > _gap_tolerance(q, 1e-10):
            raise RuntimeError(
                f"RATTLE step {s}: position constraint not met (|F| = {fn:.3e}); use more steps (n_steps)"
            )
        lam = lam_s
        p = tangent_project(trial, (trial - q) / dt)
        q = trial
        if keep_path:
            path_q.append(q.copy())
            path_p.append(p.copy())
    if keep_path:
        return np.stack(path_q), np.stack(path_p)
    return q, p


def rattle_path(q0: np.ndarray, v: np.ndarray, n_steps: int = DEFAULT_STEPS) -> RattlePath:
    """The whole discrete geodesic tau -> Exp_{q0}(tau v) by RATTLE (see :func:`exp_closed`)."""
    qq = _as_q(q0)
    _check_closed(qq, "q0")
    vv = np.array(v, dtype=np.float64, copy=True).reshape(qq.shape)
    pos, vel = _rattle(qq, vv, n_steps, keep_path=True)
    return RattlePath(positions=pos, velocities=vel)


def exp_closed(q0: np.ndarray, v: np.ndarray, n_steps: int = DEFAULT_STEPS) -> np.ndarray:
    """Exp_{q0}(v) on the closed curves {F = 0} with the L2 metric, by RATTLE with n_steps steps.

    Parameters
    ----------
    q0 : (n, d) closed SRV (|F(q0)| <= 1e-8 length, else ValueError).
    v : (n, d) initial velocity; its normal part is removed first (it is projected with P_{q0}).
    n_steps : RATTLE steps on tau in [0, 1]; the result is second-order accurate in 1/n_steps and exactly on
        {F = 0} (to rounding) for every n_steps.

    Returns
    -------
    (n, d) closed SRV at tau = 1.
    """
    qq = _as_q(q0)
    _check_closed(qq, "q0")
    vv = np.array(v, dtype=np.float64, copy=True).reshape(qq.shape)
    q1, _ = _rattle(qq, vv, n_steps, keep_path=False)
    return q1


# ----------------------------------------------------------------------------------------------------------
# Log by shooting, geodesics, distance
# ----------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LogResult:
    """Result of the shooting method.

    Attributes
    ----------
    v : (n, d) tangent vector at q0 with Exp_{q0}(v) ~ q1.
    residual : ||q1 - Exp_{q0}(v)|| / ||q0|| at the end.
    iterations : shooting iterations used (one Exp each, plus rejected trials).
    converged : whether the residual reached the tolerance.
    """

    v: np.ndarray
    residual: float
    iterations: int
    converged: bool


@overload
def log_closed(q0: np.ndarray, q1: np.ndarray, n_steps: int = ..., rel_tol: float = ..., max_iter: int = ...,
               full_output: Literal[False] = ...) -> np.ndarray: ...
@overload
def log_closed(q0: np.ndarray, q1: np.ndarray, n_steps: int = ..., rel_tol: float = ..., max_iter: int = ..., *,
               full_output: Literal[True]) -> LogResult: ...
def log_closed(
    q0: np.ndarray,
    q1: np.ndarray,
    n_steps: int = DEFAULT_STEPS,
    rel_tol: float = 1e-10,
    max_iter: int = 300,
    full_output: bool = False,
) -> np.ndarray | LogResult:
    """Log_{q0}(q1) on the closed curves by shooting (LOG of BBMM 2014 section 2.3.1, adaptive step).

    Starting from p = P_{q0}(q1 - q0), repeat r = q1 - Exp_{q0}(p), p <- p + alpha P_{q0}(r). The step alpha
    grows (x1.5, at most 1) after an accepted step and is halved, with the trial discarded, whenever the residual
    ||r|| would not fall, so the residual decreases monotonically. Exp is the same RATTLE map as
    :func:`exp_closed` with ``n_steps``, so Log inverts that discrete map exactly.

    Parameters
    ----------
    q0, q1 : (n, d) closed SRVs on the same grid.
    n_steps : RATTLE steps per Exp.
    rel_tol : stop when ||q1 - Exp_{q0}(p)|| <= rel_tol * max(||q0||, ||q1||).
    max_iter : cap on Exp evaluations.
    full_output : return a :class:`LogResult` instead of the vector.

    Returns
    -------
    v (n, d) in T_{q0}, or a LogResult. If the tolerance is not reached a RuntimeWarning is issued (with
    ``full_output=False``) and the best vector found is returned.
    """
    a = _as_q(q0)
    b = _as_q(q1)
    if a.shape != b.shape:
        raise ValueError(f"q0 and q1 must be on the same grid, got {a.shape} and {b.shape}")
    _check_closed(a, "q0")
    _check_closed(b, "q1")
    scale = max(l2_norm(a), l2_norm(b), 1e-300)
    tol = rel_tol * scale
    p = tangent_project(a, b - a)
    e, _ = _rattle(a, p, n_steps, keep_path=False)
    r = b - e
    res = l2_norm(r)
    alpha = 1.0
    it = 1
    while res > tol and it < max_iter:
        trial_p = p + alpha * tangent_project(a, r)
        try:
            trial_e, _ = _rattle(a, trial_p, n_steps, keep_path=False)
        except RuntimeError:
            trial_e = None
        it += 1
        trial_res = l2_norm(b - trial_e) if trial_e is not None else np.inf
        if trial_res < res:
            p, r, res = trial_p, b - trial_e, trial_res
            alpha = min(1.0, 1.5 * alpha)
        else:
            alpha *= 0.5
            if alpha < 1e-8:
                break
    converged = res <= tol
    if full_output:
        return LogResult(v=p, residual=res / scale, iterations=it, converged=converged)
    if not converged:
        warnings.warn(
            f"log_closed: shooting stopped at relative residual {res / scale:.2e} after {it} Exp evaluations",
            RuntimeWarning,
            stacklevel=2,
        )
    return p


def closed_distance(q0: np.ndarray, q1: np.ndarray, n_steps: int = DEFAULT_STEPS, rel_tol: float = 1e-10) -> float:
    """Geodesic distance on the closed curves, ||Log_{q0}(q1)|| (the length of the RATTLE path), not ||q0 - q1||.

    This is the distance between the parametrised curves; the distance between shapes also optimises the
    reparametrisation and start point (:func:`match_closed`).
    """
    v = log_closed(q0, q1, n_steps=n_steps, rel_tol=rel_tol)
    return l2_norm(v)


def geodesic_path(
    q0: np.ndarray,
    q1: np.ndarray,
    taus: np.ndarray,
    n_steps: int = DEFAULT_STEPS,
    rel_tol: float = 1e-10,
    v: np.ndarray | None = None,
) -> np.ndarray:
    """Closed SRVs along the geodesic from q0 to q1 at the times taus: Exp_{q0}(tau Log_{q0}(q1)).

    Parameters
    ----------
    q0, q1 : (n, d) closed SRVs on the same grid.
    taus : (m,) times in [0, 1] (tau = 0 gives q0, tau = 1 gives q1 to the Log tolerance).
    n_steps : RATTLE steps per Exp (and per Log evaluation).
    v : the Log if already computed (skips the shooting).

    Returns
    -------
    (m, n, d) closed SRVs.
    """
    a = _as_q(q0)
    if v is None:
        v = log_closed(a, q1, n_steps=n_steps, rel_tol=rel_tol)
    taus = np.atleast_1d(np.asarray(taus, dtype=np.float64))
    out = np.empty((taus.size,) + a.shape)
    for i, tau in enumerate(taus):
        out[i] = a if tau == 0.0 else exp_closed(a, tau * v, n_steps=n_steps)
    return out
