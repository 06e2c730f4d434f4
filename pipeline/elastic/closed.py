"""Closed curves in R^d under the SRV (L2) metric: closure constraint, projection, Exp, Log, distance, matching.

Discretisation (DESIGN.md section 4, "Closed curves"): a closed curve with n samples c_0 .. c_{n-1} has n
segments, the last from c_{n-1} back to c_0, on the uniform grid t_k = k/n of [0, 1] with h = 1/n. Its SRV is
q (n, d), piecewise constant, q_k = v_k / sqrt|v_k| with v_k = (c_{k+1} - c_k)/h (indices mod n). The inner
product is the L2 one, <q, p> = h sum_k q_k . p_k.

The closed curves form the submanifold {F = 0} of codimension d, where

    F(q) = sum_k h |q_k| q_k = c_n - c_0

is exactly the closure gap of the curve integrated from q (Bauer, Bruveris, Marsland, Michor 2014, Satz 2 of the
seed). With e_i the unit vectors of R^d,

    grad F_i(q) = |q| e_i + (q_i / |q|) q            (the second term 0 where q = 0),
    J_ij = <grad F_i, grad F_j> = integral (|q|^2 delta_ij + 3 q_i q_j).

Nothing here depends on d = 2 or 3: every solve is a d x d system with the Gram matrix J.

Geodesics on {F = 0} with the induced L2 metric solve q'' = -sum_i lambda_i grad F_i(q); they are integrated
with RATTLE (positions kept on F = 0 by Newton on the multiplier, velocities made tangent by a d x d solve),
and the logarithm is found by shooting (the LOG algorithm of BBMM 2014 section 2.3.1 with an adaptive step).
The closed distance is ||Log_{q0}(q1)||, the length of the RATTLE path, not ||q0 - q1||.

References
----------
M. Bauer, M. Bruveris, S. Marsland, P. W. Michor, "Constructing reparameterization invariant metrics on spaces
of plane curves", Differential Geometry and its Applications 34 (2014), section 2.3.1.
M. Bauer, M. Eslitzbichler, M. Grasmair, "Landmark-guided elastic shape analysis of human character motions",
Inverse Problems and Imaging 11(4) (2017), energy (3.2).
E. Hairer, C. Lubich, G. Wanner, "Geometric Numerical Integration", section VII.1.4 (RATTLE).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from pipeline.elastic.srv import srv, srv_inverse

__all__ = [
    "LogResult",
    "RattlePath",
    "closed_curve",
    "closed_distance",
    "closed_srv",
    "closure_gap",
    "closure_gradient",
    "closure_gram",
    "exp_closed",
    "geodesic_path",
    "l2_norm",
    "log_closed",
    "project_closed",
    "rattle_path",
    "shift_start",
    "tangent_project",
]

#: Default number of RATTLE steps for Exp (the discrete geodesic is second-order accurate in 1/n_steps).
DEFAULT_STEPS = 20


# ----------------------------------------------------------------------------------------------------------
# Conversions and small helpers
# ----------------------------------------------------------------------------------------------------------


def _as_q(q: np.ndarray) -> np.ndarray:
    """Copy ``q`` to a float64 (n, d) array (a 1-D input is read as d = 1), checking it is finite."""
    arr = np.array(q, dtype=np.float64, copy=True)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] < 2:
        raise ValueError(f"expected an (n, d) SRV with n >= 2 segments, got shape {np.shape(q)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("SRV contains non-finite values")
    return arr


def closed_srv(c: np.ndarray) -> np.ndarray:
    """SRV q (n, d) of the closed polygon through the samples c (n, d), eq. (2.2) with t_k = k/n.

    The n-th segment runs from c_{n-1} back to c_0, so F(q) = 0 up to rounding for every input; q is the open
    SRV (:func:`pipeline.elastic.srv.srv`) of c_0, ..., c_{n-1}, c_0. Segments of length zero get q_k = 0.
    """
    pts = _as_q(c)
    return srv(np.vstack([pts, pts[:1]]))


def closed_curve(q: np.ndarray, start: np.ndarray | None = None, centroid: np.ndarray | None = None) -> np.ndarray:
    """Samples c (n, d) of the curve with SRV q: c_{k+1} = c_k + h |q_k| q_k (the exact SRV inverse).

    Parameters
    ----------
    q : (n, d) SRV on the uniform grid of n segments.
    start : (d,) position of c_0 (default the origin). Ignored if ``centroid`` is given.
    centroid : (d,) if given, the curve is translated so that the mean of its n samples is this point.

    Returns
    -------
    c : (n, d) samples c_0 .. c_{n-1}; the curve closes (c_n = c_0) iff F(q) = 0.
    """
    qq = _as_q(q)
    c = srv_inverse(qq, np.zeros(qq.shape[1]))[:-1]
    if centroid is not None:
        c += np.asarray(centroid, dtype=np.float64) - c.mean(axis=0)
    elif start is not None:
        c += np.asarray(start, dtype=np.float64)
    return c


def shift_start(q: np.ndarray, k: int) -> np.ndarray:
    """The same closed curve with its start point moved to sample k: a cyclic roll, (q') _j = q_{j+k mod n}.

    This is the action of the rotation t -> t + k/n of the circle, an isometry of the L2 metric.
    """
    qq = _as_q(q)
    return np.roll(qq, -int(k), axis=0)


def l2_norm(q: np.ndarray) -> float:
    """||q|| = sqrt(h sum_k |q_k|^2); ||q||^2 is the length of the curve."""
    qq = np.asarray(q, dtype=np.float64)
    return float(np.sqrt(np.sum(qq * qq) / qq.shape[0]))


def _norms(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pointwise |q_k| and 1/|q_k| (0 where q_k = 0, where the second gradient term vanishes)."""
    r = np.linalg.norm(q, axis=1)
    inv = np.zeros_like(r)
    nz = r > 0
    inv[nz] = 1.0 / r[nz]
    return r, inv


# ----------------------------------------------------------------------------------------------------------
# The constraint
# ----------------------------------------------------------------------------------------------------------


def closure_gap(q: np.ndarray) -> np.ndarray:
    """F(q) = sum_k h |q_k| q_k (d,), the closure gap c_n - c_0; zero iff the curve is closed."""
    qq = np.asarray(q, dtype=np.float64)
    r = np.linalg.norm(qq, axis=1)
    return (r[:, None] * qq).sum(axis=0) / qq.shape[0]


def closure_gradient(q: np.ndarray) -> np.ndarray:
    """The L2 gradients of the components of F, shape (d, n, d): G[i] = |q| e_i + (q_i / |q|) q.

    Forming them costs O(n d^2) memory; the other functions apply them implicitly instead.
    """
    qq = np.asarray(q, dtype=np.float64)
    n, d = qq.shape
    r, inv = _norms(qq)
    g = np.einsum("k,ij->ikj", r, np.eye(d)) + np.einsum("ki,k,kj->ikj", qq, inv, qq)
    return g


def closure_gram(q: np.ndarray) -> np.ndarray:
    """J_ij = <grad F_i, grad F_j> = integral (|q|^2 delta_ij + 3 q_i q_j), a (d, d) SPD matrix (q != 0)."""
    qq = np.asarray(q, dtype=np.float64)
    n, d = qq.shape
    return (np.sum(qq * qq) * np.eye(d) + 3.0 * qq.T @ qq) / n


def _cross_gram(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """K_ij = <grad F_i(a), grad F_j(b)>, the exact Jacobian of Lambda -> -F(a) for a = q_n + dt p - G(b) Lambda.

    Expanding the product of (|a| e_i + a_i a/|a|) and (|b| e_j + b_j b/|b|) pointwise gives
    |a||b| delta_ij + (|a|/|b|) b_i b_j + (|b|/|a|) a_i a_j + (a.b)/(|a||b|) a_i b_j.
    """
    n, d = a.shape
    ra, ia = _norms(a)
    rb, ib = _norms(b)
    k = np.sum(ra * rb) * np.eye(d)
    k += (b * (ra * ib)[:, None]).T @ b
    k += (a * (rb * ia)[:, None]).T @ a
    k += (a * (np.sum(a * b, axis=1) * ia * ib)[:, None]).T @ b
    return k / n


def _apply_gradient(q: np.ndarray, x: np.ndarray) -> np.ndarray:
    """sum_i x_i grad F_i(q) (n, d), pointwise |q_k| x + (q_k . x) q_k / |q_k|."""
    r, inv = _norms(q)
    return r[:, None] * x[None, :] + ((q @ x) * inv)[:, None] * q


def _gradient_dot(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(<grad F_i(q), v>)_i (d,), i.e. h sum_k (|q_k| v_k + q_k (q_k . v_k) / |q_k|), the differential dF(q)[v]."""
    r, inv = _norms(q)
    return (r[:, None] * v + (np.sum(q * v, axis=1) * inv)[:, None] * q).sum(axis=0) / q.shape[0]


def _gap_tolerance(q: np.ndarray, rel_tol: float) -> float:
    """Absolute closure tolerance rel_tol * (length + tiny); F has the units of length, so scale by ||q||^2."""
    return rel_tol * max(float(np.sum(q * q) / q.shape[0]), 1e-300)


def project_closed(q: np.ndarray, rel_tol: float = 1e-14, max_iter: int = 100) -> np.ndarray:
    """Project q onto the closed curves {F = 0} by Newton steps with backtracking (any d).

    Each step solves J(q) x = F(q) and moves q <- q - alpha sum_i x_i grad F_i(q) (the minimum-norm Newton
    step for the underdetermined system F = 0), halving alpha until |F| decreases. Stops when
    |F| <= rel_tol * length or when rounding stops the decrease.

    Parameters
    ----------
    q : (n, d) SRV (not modified).
    rel_tol : tolerance on |F| relative to the curve length ||q||^2.
    max_iter : cap on the Newton steps.

    Returns
    -------
    (n, d) SRV of a closed curve near q.

    Raises
    ------
    RuntimeError if the iteration stalls far from F = 0 (e.g. q = 0, or a gap comparable to the length).
    """
    cur = _as_q(q)
    tol = _gap_tolerance(cur, rel_tol)
    f = closure_gap(cur)
    fn = float(np.linalg.norm(f))
    for _ in range(max_iter):
        if fn <= tol:
            return cur
        x = np.linalg.solve(closure_gram(cur), f)
        step = _apply_gradient(cur, x)
        alpha = 1.0
        improved = False
        while alpha > 1e-12:
            trial = cur - alpha * step
            ft = closure_gap(trial)
            ftn = float(np.linalg.norm(ft))
            if ftn < fn:
                cur, f, fn, improved = trial, ft, ftn, True
                break
            alpha *= 0.5
        if not improved:
            break
    # Rounding floor: accept if we are within a few ulps of the length, else report the failure.
    if fn <= max(tol, 1e3 * np.finfo(float).eps * _gap_tolerance(cur, 1.0)):
        return cur
    raise RuntimeError(f"project_closed: closure gap stalled at |F| = {fn:.3e} (length {l2_norm(cur) ** 2:.3e})")


def tangent_project(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """P_q(v) = v - sum_i y_i grad F_i(q) with J y = (<grad F_i, v>)_i: the L2-orthogonal projection onto
    the tangent space {dF(q)[v] = 0} of the closed curves at q."""
    qq = np.asarray(q, dtype=np.float64)
    vv = np.array(v, dtype=np.float64, copy=True).reshape(qq.shape)
    y = np.linalg.solve(closure_gram(qq), _gradient_dot(qq, vv))
    return vv - _apply_gradient(qq, y)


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
    path_q = [q.copy()] if keep_path else None
    path_p = [p.copy()] if keep_path else None
    lam = np.zeros(q.shape[1])
    for s in range(n_steps):
        free = q + dt * p
        lam_s = lam.copy()  # the multiplier varies smoothly: warm start from the previous step
        best = None
        for _ in range(50):
            trial = free - _apply_gradient(q, lam_s)
            f = closure_gap(trial)
            fn = float(np.linalg.norm(f))
            if best is None or fn < best[0]:
                best = (fn, trial, lam_s.copy())
            if fn <= tol:
                break
            lam_s = lam_s + np.linalg.solve(_cross_gram(trial, q), f)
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
