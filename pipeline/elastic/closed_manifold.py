"""Closed curves in R^d under the SRV (L2) metric: the closure constraint, its gradient and Gram matrix, the
projection onto {F = 0} and onto its tangent spaces (docs/design.md section 4, "Closed curves"). Geodesics (RATTLE Exp,
Log by shooting, distance) are :mod:`pipeline.elastic.closed_geodesic`; matching with landmarks (energy 3.2)
:mod:`pipeline.elastic.closed`.

Discretisation (docs/design.md section 4, "Closed curves"): a closed curve with n samples c_0 .. c_{n-1} has n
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

import numpy as np

from .srv import srv, srv_inverse

__all__ = [
    "closed_curve",
    "closed_srv",
    "closure_gap",
    "closure_gradient",
    "closure_gram",
    "l2_norm",
    "project_closed",
    "shift_start",
    "tangent_project",
]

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
    result: np.ndarray = (r[:, None] * qq).sum(axis=0) / qq.shape[0]
    return result


def closure_gradient(q: np.ndarray) -> np.ndarray:
    """The L2 gradients of the components of F, shape (d, n, d): G[i] = |q| e_i + (q_i / |q|) q.

    Forming them costs O(n d^2) memory; the other functions apply them implicitly instead.
    """
    qq = np.asarray(q, dtype=np.float64)
    n, d = qq.shape
    r, inv = _norms(qq)
    g = np.einsum("k,ij->ikj", r, np.eye(d)) + np.einsum("ki,k,kj->ikj", qq, inv, qq)
    result: np.ndarray = g
    return result


def closure_gram(q: np.ndarray) -> np.ndarray:
    """J_ij = <grad F_i, grad F_j> = integral (|q|^2 delta_ij + 3 q_i q_j), a (d, d) SPD matrix (q != 0)."""
    qq = np.asarray(q, dtype=np.float64)
    n, d = qq.shape
    result: np.ndarray = (np.sum(qq * qq) * np.eye(d) + 3.0 * qq.T @ qq) / n
    return result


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
    result: np.ndarray = k / n
    return result


def _apply_gradient(q: np.ndarray, x: np.ndarray) -> np.ndarray:
    """sum_i x_i grad F_i(q) (n, d), pointwise |q_k| x + (q_k . x) q_k / |q_k|."""
    r, inv = _norms(q)
    result: np.ndarray = r[:, None] * x[None, :] + ((q @ x) * inv)[:, None] * q
    return result


def _gradient_dot(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(<grad F_i(q), v>)_i (d,), i.e. h sum_k (|q_k| v_k + q_k (q_k . v_k) / |q_k|), the differential dF(q)[v]."""
    r, inv = _norms(q)
    result: np.ndarray = (r[:, None] * v + (np.sum(q * v, axis=1) * inv)[:, None] * q).sum(axis=0) / q.shape[0]
    return result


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
    result: np.ndarray = vv - _apply_gradient(qq, y)
    return result
