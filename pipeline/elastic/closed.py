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
    "ClosedMatch",
    "LogResult",
    "RattlePath",
    "circle_warp_eval",
    "closed_curve",
    "closed_distance",
    "closed_energy",
    "closed_srv",
    "closure_gap",
    "closure_gradient",
    "closure_gram",
    "exp_closed",
    "geodesic_path",
    "l2_norm",
    "log_closed",
    "match_closed",
    "project_closed",
    "rattle_path",
    "reparametrize_closed",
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


# ----------------------------------------------------------------------------------------------------------
# Matching of closed curves with landmarks (energy 3.2)
# ----------------------------------------------------------------------------------------------------------


def _periodic_moments(c: np.ndarray) -> np.ndarray:
    """Second derivatives M (n, d) of the periodic cubic spline through c_j at u_j = j/n.

    The moment equations M_{j-1} + 4 M_j + M_{j+1} = 6 n^2 (c_{j+1} - 2 c_j + c_{j-1}) are circulant, so one
    FFT solves them (eigenvalues 4 + 2 cos(2 pi k / n) >= 2: always well conditioned).
    """
    n = c.shape[0]
    rhs = 6.0 * n * n * (np.roll(c, -1, axis=0) - 2.0 * c + np.roll(c, 1, axis=0))
    eig = 4.0 + 2.0 * np.cos(2.0 * np.pi * np.arange(n) / n)
    return np.real(np.fft.ifft(np.fft.fft(rhs, axis=0) / eig[:, None], axis=0))


def _eval_closed(
    c: np.ndarray, moments: np.ndarray | None, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Points and u-derivatives (m, d) of the closed curve through c at u_j = j/n, at parameters u (any real,
    read mod 1): the polygon if ``moments`` is None, else the periodic cubic spline with those moments."""
    n = c.shape[0]
    h = 1.0 / n
    x = np.mod(u, 1.0) * n
    j = np.minimum(np.floor(x).astype(np.int64), n - 1)
    f = (x - j)[:, None]
    j1 = (j + 1) % n
    a = 1.0 - f
    pts = a * c[j] + f * c[j1]
    der = (c[j1] - c[j]) * n
    if moments is not None:
        m0, m1 = moments[j], moments[j1]
        pts = pts + ((a**3 - a) * m0 + (f**3 - f) * m1) * (h * h / 6.0)
        der = der + ((1.0 - 3.0 * a * a) * m0 + (3.0 * f * f - 1.0) * m1) * (h / 6.0)
    return pts, der


def _wrap(x: np.ndarray) -> np.ndarray:
    """Signed distance on the circle R/Z: x wrapped into [-1/2, 1/2)."""
    return np.mod(np.asarray(x, dtype=np.float64) + 0.5, 1.0) - 0.5


def circle_warp_eval(phi: np.ndarray, t: np.ndarray) -> np.ndarray:
    """phi(t) for a circle map given by unwrapped node values phi (n+1,) at t_k = k/n (phi[-1] = phi[0] + 1),
    linear between nodes; t is read mod 1 and the result is not wrapped."""
    p = np.asarray(phi, dtype=np.float64)
    n = p.shape[0] - 1
    tt = np.mod(np.asarray(t, dtype=np.float64), 1.0)
    return np.interp(tt, np.arange(n + 1) / n, p)


def reparametrize_closed(c1: np.ndarray, phi: np.ndarray, interpolation: str = "cubic") -> np.ndarray:
    """Samples (n, d) of c1 o phi at t_k = k/n, k < n, for a circle map phi given by n+1 unwrapped node values.

    ``interpolation`` says what curve the samples c1 stand for: "cubic" the periodic cubic spline through them
    (the samples of a smooth curve; c1 o phi is then exact to O(h^4)), "linear" the polygon. On the polygon,
    re-sampling at warped times cuts its corners by O(h^2) amounts that vary from sample to sample, which leaves
    an O(h) floor on the SRV distance between a curve and a reparametrised copy (measured: 1.8e-3 ||q0|| at
    n = 256 for a moderately curved shape and warp slopes 0.6 .. 1.4, against 4e-7 with "cubic").
    """
    pts1 = _as_q(c1)
    p = np.asarray(phi, dtype=np.float64)
    moments = _moments_for(pts1, interpolation)
    out, _ = _eval_closed(pts1, moments, p[:-1])
    return out


def _moments_for(c: np.ndarray, interpolation: str) -> np.ndarray | None:
    if interpolation == "cubic":
        if c.shape[0] < 3:
            raise ValueError("cubic interpolation needs at least 3 samples")
        return _periodic_moments(c)
    if interpolation == "linear":
        return None
    raise ValueError(f"interpolation must be 'cubic' or 'linear', got {interpolation!r}")


def _resample_closed(c: np.ndarray, n: int, interpolation: str) -> np.ndarray:
    """n samples at u_k = k/n of the closed curve through c (the curve's own normalised time, not arc length)."""
    pts, _ = _eval_closed(c, _moments_for(c, interpolation), np.arange(n) / n)
    return pts


class _Surrogate:
    """The point-based surrogate on c0's grid, E(sigma, x) = ||q0 - Q(phi)||^2 + lam sum_i wrap(phi(theta0_i) -
    theta1_i)^2, with phi_k = sigma + S_k / S, S_k = sum_{j<k} x_j^2 (so phi is increasing for every x) and
    Q(phi) the closed SRV of the samples c1(phi_k). Value and exact gradient (chain rule through the SRV)."""

    def __init__(self, q0, c1, moments, theta0, theta1, lam):
        self.q0 = q0
        self.n = q0.shape[0]
        self.c1 = c1
        self.moments = moments
        self.theta0 = np.asarray(theta0, dtype=np.float64)
        self.theta1 = np.asarray(theta1, dtype=np.float64)
        self.lam = float(lam)
        kk = np.floor(self.theta0 * self.n).astype(np.int64)
        self.lm_k = np.minimum(kk, self.n - 1)
        self.lm_f = self.theta0 * self.n - self.lm_k

    def phi(self, params: np.ndarray) -> np.ndarray:
        x2 = params[1:] ** 2
        s = np.concatenate([[0.0], np.cumsum(x2)])
        return params[0] + s / s[-1]

    def __call__(self, params: np.ndarray) -> tuple[float, np.ndarray]:
        n = self.n
        sigma, x = params[0], params[1:]
        x2 = x * x
        s_k = np.concatenate([[0.0], np.cumsum(x2)])
        total = s_k[-1]
        phi = sigma + s_k / total
        pts, der = _eval_closed(self.c1, self.moments, phi[:-1])
        w = (np.roll(pts, -1, axis=0) - pts) * n
        speed = np.maximum(np.linalg.norm(w, axis=1), 1e-300)
        root = np.sqrt(speed)
        qq = w / root[:, None]
        diff = self.q0 - qq
        data = float(np.sum(diff * diff)) / n
        g_q = -2.0 * diff / n
        unit = w / speed[:, None]
        g_w = (g_q - 0.5 * unit * np.sum(unit * g_q, axis=1)[:, None]) / root[:, None]
        g_pts = n * (np.roll(g_w, 1, axis=0) - g_w)
        g_phi = np.zeros(n + 1)
        g_phi[:-1] = np.sum(g_pts * der, axis=1)
        landmark = 0.0
        if self.theta0.size:
            k, f = self.lm_k, self.lm_f
            r = _wrap(phi[k] + f * (phi[k + 1] - phi[k]) - self.theta1)
            landmark = self.lam * float(np.sum(r * r))
            np.add.at(g_phi, k, 2.0 * self.lam * r * (1.0 - f))
            np.add.at(g_phi, k + 1, 2.0 * self.lam * r * f)
        grad = np.empty_like(params)
        grad[0] = np.sum(g_phi)
        tail = np.cumsum(g_phi[::-1])[::-1]  # tail[j] = sum_{k >= j} g_phi_k
        mean = np.sum(g_phi * s_k) / total
        grad[1:] = 2.0 * x / total * (tail[1:] - mean)
        return data + landmark, grad


def _lbfgs(fun, x0: np.ndarray, max_iter: int, memory: int = 20, rel_ftol: float = 1e-14) -> tuple[np.ndarray, float]:
    """Minimise fun (value, gradient) by L-BFGS with Armijo backtracking (a small numpy implementation)."""
    x = x0.copy()
    f, g = fun(x)
    s_hist: list[np.ndarray] = []
    y_hist: list[np.ndarray] = []
    for _ in range(max_iter):
        d = -g
        if y_hist:
            q = g.copy()
            coeffs = []
            for s, y in zip(reversed(s_hist), reversed(y_hist), strict=True):
                rho = 1.0 / float(y @ s)
                a = rho * float(s @ q)
                q -= a * y
                coeffs.append((rho, a))
            q *= float(s_hist[-1] @ y_hist[-1]) / float(y_hist[-1] @ y_hist[-1])
            for (s, y), (rho, a) in zip(zip(s_hist, y_hist, strict=True), reversed(coeffs), strict=True):
                q += s * (a - rho * float(y @ q))
            d = -q
        slope = float(g @ d)
        if slope >= 0.0:  # not a descent direction: restart from the gradient
            s_hist.clear()
            y_hist.clear()
            d = -g
            slope = float(g @ d)
        step = 1.0 if y_hist else 1e-3 * max(float(np.linalg.norm(x)), 1e-3) / max(float(np.linalg.norm(g)), 1e-300)
        accepted = False
        while step > 1e-16:
            xn = x + step * d
            fn, gn = fun(xn)
            if np.isfinite(fn) and fn <= f + 1e-4 * step * slope:
                accepted = True
                break
            step *= 0.5
        if not accepted:
            break
        s_vec, y_vec = xn - x, gn - g
        if float(s_vec @ y_vec) > 1e-12 * float(np.linalg.norm(s_vec)) * float(np.linalg.norm(y_vec)):
            s_hist.append(s_vec)
            y_hist.append(y_vec)
            if len(s_hist) > memory:
                s_hist.pop(0)
                y_hist.pop(0)
        decrease = f - fn
        x, f, g = xn, fn, gn
        if decrease <= rel_ftol * max(abs(f), 1e-300):
            break
    return x, f


@dataclass(frozen=True)
class ClosedMatch:
    """Result of :func:`match_closed`.

    Attributes
    ----------
    phi : (n0 + 1,) the circle map at c0's nodes t_k = k/n0, unwrapped: phi[0] = start in [0, 1) is c1's time
        matched to c0's start point, phi increasing, phi[-1] = phi[0] + 1. Read c1's time as phi mod 1.
    start : phi[0].
    q0 : (n0, d) closed SRV of c0.
    q1_matched : (n0, d) closed SRV of c1 o phi (samples c1(phi(t_k)), see :func:`reparametrize_closed`).
    log : (n0, d) Log_{q0}(q1 o phi).
    distance : ||Log_{q0}(q1 o phi)||, the closed (geodesic) distance after matching.
    data, landmark, energy : the parts of energy (3.2): distance^2, lam sum dist_{S^1}(phi(theta0_i), theta1_i)^2,
        and their sum.
    surrogate : the L2 surrogate ||q0 - q1 o phi||^2 plus the landmark term, the functional that was minimised.
    residuals : (K,) signed circular landmark residuals phi(theta0_i) - theta1_i in [-1/2, 1/2) (c1's time).
    lam : the landmark weight lambda used.
    shift : the integer start-point shift (sample of c1) the DP ran from.
    dp_energy : the DP energy (L2 surrogate with the exact piecewise-constant action) at that shift.
    refined : whether the continuous refinement (start point and warp) was run.
    """

    phi: np.ndarray
    start: float
    q0: np.ndarray
    q1_matched: np.ndarray
    log: np.ndarray
    distance: float
    data: float
    landmark: float
    energy: float
    surrogate: float
    residuals: np.ndarray
    lam: float
    shift: int
    dp_energy: float
    refined: bool


def _admissible_shifts(n1: int, theta0: np.ndarray, theta1: np.ndarray) -> np.ndarray:
    """Integer start shifts s (sigma = s/n1) for which the landmarks, unrolled into the shifted frame
    theta1' = (theta1 - sigma) mod 1, increase in the order of theta0: only then can an increasing warp with
    phi(0) = 0 in that frame (an orientation-preserving circle map) meet them all."""
    shifts = np.arange(n1)
    if theta0.size == 0:
        return shifts
    order = np.argsort(theta0, kind="stable")
    t1 = np.mod(theta1[order][None, :] - shifts[:, None] / n1, 1.0)
    ok = np.all(np.diff(t1, axis=1) > 0.0, axis=1) if theta0.size > 1 else np.ones(n1, dtype=bool)
    # a landmark at theta0 = 0 must sit at the start of the shifted frame, not at its end
    return shifts[ok]


def _dp_at_shift(q0, q1, s, theta0, theta1, lam, M):
    from pipeline.elastic.dp import dp_warp  # numba kernel: import lazily so closed.py loads without compiling

    n1 = q1.shape[0]
    t1 = np.mod(theta1 - s / n1, 1.0)
    return dp_warp(q0, shift_start(q1, s), theta0, t1, lam=lam, M=M)


def _check_landmarks(theta0, theta1) -> tuple[np.ndarray, np.ndarray]:
    t0 = np.array(theta0, dtype=np.float64, copy=True).reshape(-1)
    t1 = np.array(theta1, dtype=np.float64, copy=True).reshape(-1)
    if t0.shape != t1.shape:
        raise ValueError(f"theta0 and theta1 must have the same length, got {t0.size} and {t1.size}")
    if not (np.all(np.isfinite(t0)) and np.all(np.isfinite(t1))):
        raise ValueError("landmarks contain NaN or inf")
    return np.mod(t0, 1.0), np.mod(t1, 1.0)


def closed_energy(
    c0: np.ndarray,
    c1: np.ndarray,
    phi: np.ndarray,
    theta0=(),
    theta1=(),
    lam: float = 0.0,
    interpolation: str = "cubic",
    n_steps: int = DEFAULT_STEPS,
    rel_tol: float = 1e-8,
) -> tuple[float, float, np.ndarray, np.ndarray]:
    """Energy (3.2) of a circle map: ||Log_{q0}(q1 o phi)||^2 + lam sum_i dist_{S^1}(phi(theta0_i), theta1_i)^2.

    Returns
    -------
    (data, landmark, log, q1_matched): the two parts, the Log vector and the SRV of c1 o phi on c0's grid.
    """
    pts0 = _as_q(c0)
    t0, t1 = _check_landmarks(theta0, theta1)
    q0 = closed_srv(pts0)
    q1m = closed_srv(reparametrize_closed(c1, phi, interpolation))
    v = log_closed(q0, q1m, n_steps=n_steps, rel_tol=rel_tol)
    data = l2_norm(v) ** 2
    r = _wrap(circle_warp_eval(phi, t0) - t1) if t0.size else np.zeros(0)
    return data, float(lam) * float(np.sum(r * r)), v, q1m


def match_closed(
    c0: np.ndarray,
    c1: np.ndarray,
    theta0=(),
    theta1=(),
    landmark_weight: float | None = None,
    M: int = 6,
    coarse_n: int = 64,
    refine: bool = True,
    interpolation: str = "cubic",
    max_refine_iter: int = 500,
    n_steps: int = DEFAULT_STEPS,
    rel_tol: float = 1e-8,
) -> ClosedMatch:
    """Match two closed curves with landmarks: start point, warp, and the energy (3.2) (DESIGN.md section 4).

    Steps (all on c0's grid of n0 samples; c1 may have another count n1):

    1. Start point. For every admissible cyclic shift of c1 (see below) the open DP (:func:`dp_warp`) on the
       unrolled circle minimises the L2 surrogate ||q0 - q1 * phi||^2 plus lam sum (phi(theta0_i) - theta1_i')^2,
       with the landmarks of c1 unrolled into the shifted frame, theta1' = (theta1 - shift/n1) mod 1. Only
       shifts that keep theta1' increasing in the order of theta0 are admissible (no orientation-preserving
       circle map meets the landmarks otherwise); for them the linear residual in the frame is the circular
       one. The search runs at ``coarse_n`` samples over all shifts, then at full resolution over the shifts
       within one coarse cell of the best.
    2. Refinement (``refine``): start point sigma and warp are optimised continuously (L-BFGS, exact gradient)
       on the point-based surrogate ||q0 - Q(c1 o phi)||^2 + lam sum wrap(phi(theta0_i) - theta1_i)^2, where
       Q(c1 o phi) is the SRV of the samples c1(phi(t_k)) (the curve through c1's samples given by
       ``interpolation``; see :func:`reparametrize_closed`). The DP warp is the starting point; the refined map
       is kept only if its surrogate is lower.
    3. Reported energy (3.2): ||Log_{q0}(q1 o phi)||^2 + lam sum dist_{S^1}(phi(theta0_i), theta1_i)^2, with
       the shooting Log.

    Parameters
    ----------
    c0, c1 : (n0, d), (n1, d) samples of closed curves at their own normalised times k/n (not repeated at the end).
    theta0, theta1 : (K,) landmark times on the circles (read mod 1), theta0 on c0 and theta1 on c1.
    landmark_weight : w in lam = w (||q0||^2 + ||q1||^2)/2; default ``energy.DEFAULT_LANDMARK_WEIGHT``.
    M : DP stencil size.
    coarse_n : samples of the coarse start-point search (skipped when n0 <= coarse_n).
    refine : run step 2.
    interpolation : "cubic" or "linear", how c1 is evaluated between its samples in steps 2 and 3.
    max_refine_iter : L-BFGS iterations.
    n_steps, rel_tol : RATTLE steps and tolerance of the Log in step 3.

    Raises
    ------
    ValueError if the landmarks' cyclic orders on the two curves differ, or bad shapes.
    """
    from pipeline.elastic.energy import DEFAULT_LANDMARK_WEIGHT, landmark_lambda

    pts0, pts1 = _as_q(c0), _as_q(c1)
    if pts0.shape[1] != pts1.shape[1]:
        raise ValueError(f"c0 and c1 have different dimensions: {pts0.shape[1]} and {pts1.shape[1]}")
    t0, t1 = _check_landmarks(theta0, theta1)
    weight = DEFAULT_LANDMARK_WEIGHT if landmark_weight is None else float(landmark_weight)
    n0, n1 = pts0.shape[0], pts1.shape[0]
    q0, q1 = closed_srv(pts0), closed_srv(pts1)
    lam = landmark_lambda(q0, q1, weight) if t0.size else 0.0

    fine_shifts = _admissible_shifts(n1, t0, t1)
    if fine_shifts.size == 0:
        raise ValueError("the landmarks are in different cyclic orders on the two curves: no circle map meets them")
    if n0 > coarse_n or n1 > coarse_n:
        nc = int(coarse_n)
        qc0 = closed_srv(_resample_closed(pts0, nc, interpolation))
        qc1 = closed_srv(_resample_closed(pts1, nc, interpolation))
        lam_c = landmark_lambda(qc0, qc1, weight) if t0.size else 0.0
        coarse = [(_dp_at_shift(qc0, qc1, s, t0, t1, lam_c, M).energy, s) for s in _admissible_shifts(nc, t0, t1)]
        if coarse:
            best_c = min(coarse)[1]
            centre = best_c * n1 / nc
            radius = n1 / nc + 1.0
            dist = np.abs(_wrap((fine_shifts - centre) / n1)) * n1
            near = fine_shifts[dist <= radius]
            fine_shifts = near if near.size else fine_shifts
    results = [(_dp_at_shift(q0, q1, int(s), t0, t1, lam, M), int(s)) for s in fine_shifts]
    dp_best, shift = min(results, key=lambda r: r[0].energy)
    phi = shift / n1 + np.asarray(dp_best.phi, dtype=np.float64)
    phi[0], phi[-1] = shift / n1, shift / n1 + 1.0

    moments = _moments_for(pts1, interpolation)
    sur = _Surrogate(q0, pts1, moments, t0, t1, lam)
    x0 = np.concatenate([[phi[0]], np.sqrt(np.maximum(np.diff(phi), 0.0))])
    f_dp, _ = sur(x0)
    surrogate, refined = f_dp, False
    if refine:
        x_opt, f_opt = _lbfgs(sur, x0, max_iter=max_refine_iter)
        if f_opt < f_dp:
            phi, surrogate, refined = sur.phi(x_opt), f_opt, True
    # canonical form: start in [0, 1)
    phi = phi - np.floor(phi[0])
    data, landmark, v, q1m = closed_energy(
        pts0, pts1, phi, t0, t1, lam, interpolation=interpolation, n_steps=n_steps, rel_tol=rel_tol
    )
    resid = _wrap(circle_warp_eval(phi, t0) - t1) if t0.size else np.zeros(0)
    return ClosedMatch(
        phi=phi,
        start=float(phi[0]),
        q0=q0,
        q1_matched=q1m,
        log=v,
        distance=float(np.sqrt(data)),
        data=data,
        landmark=landmark,
        energy=data + landmark,
        surrogate=float(surrogate),
        residuals=resid,
        lam=float(lam),
        shift=shift,
        dp_energy=float(dp_best.energy),
        refined=refined,
    )
