"""Square-root velocity (SRV) transform, its inverse, and the general elastic map R^{a,b} (docs/design.md section 4).

Discretisation (exact, docs/design.md section 4 "SRV (eq. 2.2)"): an open curve with ``n`` samples ``c`` of shape
``(n, d)`` is the piecewise-linear curve through ``c_k`` at the knots ``t_k`` (default ``t_k = k/(n-1)``). On
segment ``k`` (length ``h_k = t_{k+1} - t_k``) its velocity is constant, ``v_k = (c_{k+1} - c_k) / h_k``, so its
SRV is the piecewise-constant function

    q_k = v_k / sqrt(|v_k|)        (q_k = 0 where |v_k| = 0, exactly),

and the inverse is the exact cumulative sum ``c_{k+1} = c_k + h_k |q_k| q_k``.

General elastic map (Bauer, Bruveris, Marsland, Michor 2014; Kurtek-Needham): for ``a > 0, b > 0`` with
``a^2 <= 4 b^2``,

    R^{a,b}(c) = |c'|^{1/2} (a u, sqrt(4 b^2 - a^2)) in R^{d+1},    u = c'/|c'| (u = 0 where c' = 0),

with inverse ``c' = |p|^2 u / (4 b^2)`` (``u`` the direction of the first ``d`` components). Since
``|R^{a,b}(c)|^2 = 4 b^2 |c'|``, the image is the cone of half-opening angle ``beta`` with ``sin(beta) = kappa``,
``kappa = a / (2 b)``. Its intrinsic (flat-cone) distance is, pointwise,

    dist^2(p0, p1) = |p0|^2 + |p1|^2 - 2 |p0| |p1| cos(min(pi, kappa alpha)),

``alpha`` the angle between the directions of the first ``d`` components; :func:`rab_distance` integrates it
over the merged pieces and returns the square root (an L2 metric of a pointwise metric, hence a metric). The
pointwise formula is the Euclidean-cone metric over the sphere with angles scaled by ``kappa``; since ``alpha``
is at most pi and ``kappa <= 1`` on the valid range, the ``min(pi, .)`` never binds there (kept as in docs/design.md).

Exact relation to the SRV (tested): for ``a = 2 b`` the last component is exactly 0 and

    R^{2b,b}(c) = (2 b q, 0),   rab_distance(R^{2b,b} c0, R^{2b,b} c1) = 2 b ||q0 - q1||,

so the SRV itself is ``R^{1,1/2}`` (a = 1, b = 1/2): ``rab(c, 1, 0.5)[:, :d] == srv(c)``. For other ``b`` with
``a = 2 b`` the map and its distance are the SRV ones scaled by ``2 b``. Matching (DP, refinement) uses the SRV.

Public API
----------
srv(c, knots=None) -> q (n-1, d)
srv_inverse(q, start, knots=None) -> c (n, d)
rab(c, a, b, knots=None) -> p (n-1, d+1)
rab_inverse(p, a, b, start, knots=None) -> c (n, d)
rab_distance(p0, p1, a, b, knots=None, knots1=None) -> float
segment_lengths(knots) -> h (m,)

The validation helpers and the merged pieces are :mod:`pipeline.elastic.grids`'. Inputs are never modified (every
function works on copies or new arrays).

References
----------
Bauer, Eslitzbichler, Grasmair, *Landmark-guided elastic shape analysis of human character motions*, 2017, eq. 2.2.
Bauer, Bruveris, Marsland, Michor, *Constructing reparameterization invariant metrics on spaces of plane
curves*, 2014.
"""

from __future__ import annotations

import numpy as np

from .grids import _as_curve, _as_knots, _as_start, _as_values, _pieces, _row_norms

__all__ = ["rab", "rab_distance", "rab_inverse", "segment_lengths", "srv", "srv_inverse"]


def segment_lengths(knots: np.ndarray) -> np.ndarray:
    """Lengths ``h_k = t_{k+1} - t_k`` of the pieces of a knot vector (validated, strictly increasing)."""
    k = np.asarray(knots, dtype=np.float64)
    return np.diff(_as_knots(k, k.shape[0] - 1))


# ---------------------------------------------------------------------------------------------------------------
# SRV
# ---------------------------------------------------------------------------------------------------------------


def srv(c: np.ndarray, knots: np.ndarray | None = None) -> np.ndarray:
    """Square-root velocity of a piecewise-linear curve (docs/design.md section 4, eq. 2.2).

    Parameters
    ----------
    c : (n, d) array
        Samples ``c_k`` at the knots, n >= 2.
    knots : (n,) array, optional
        Strictly increasing parameter values of the samples; default ``t_k = k / (n - 1)``.

    Returns
    -------
    q : (n-1, d) array
        ``q_k = v_k / sqrt(|v_k|)`` with ``v_k = (c_{k+1} - c_k) / h_k``; ``q_k = 0`` exactly where
        ``c_{k+1} = c_k`` (no epsilon: every nonzero segment keeps its exact value).
    """
    curve = _as_curve(c)
    t = _as_knots(knots, curve.shape[0] - 1)
    v = np.diff(curve, axis=0) / np.diff(t)[:, None]
    speed = _row_norms(v)
    root = np.sqrt(speed)
    q = np.zeros_like(v)
    moving = speed > 0.0
    q[moving] = v[moving] / root[moving, None]
    return q


def srv_inverse(q: np.ndarray, start: np.ndarray, knots: np.ndarray | None = None) -> np.ndarray:
    """Curve of an SRV: ``c_0 = start``, ``c_{k+1} = c_k + h_k |q_k| q_k`` (exact cumulative sum, eq. 2.2).

    Parameters
    ----------
    q : (m, d) array
        Piecewise-constant SRV on m segments.
    start : (d,) array
        The curve's first sample ``c(0)``.
    knots : (m+1,) array, optional
        Knots of the segments; default uniform ``k / m``.

    Returns
    -------
    c : (m+1, d) array
    """
    qq = _as_values(q)
    t = _as_knots(knots, qq.shape[0])
    c0 = _as_start(start, qq.shape[1])
    steps = np.diff(t)[:, None] * _row_norms(qq)[:, None] * qq
    out = np.empty((qq.shape[0] + 1, qq.shape[1]))
    out[0] = c0
    out[1:] = c0 + np.cumsum(steps, axis=0)
    return out


# ---------------------------------------------------------------------------------------------------------------
# general elastic map R^{a,b}
# ---------------------------------------------------------------------------------------------------------------


def _check_ab(a: float, b: float) -> tuple[float, float]:
    a_f, b_f = float(a), float(b)
    if not (np.isfinite(a_f) and np.isfinite(b_f)):
        raise ValueError(f"a and b must be finite; got a={a!r}, b={b!r}")
    if a_f <= 0.0 or b_f <= 0.0:
        raise ValueError(f"R^(a,b) needs a > 0 and b > 0; got a={a_f}, b={b_f}")
    if a_f * a_f > 4.0 * b_f * b_f:
        raise ValueError(f"R^(a,b) is defined only for 4 b^2 >= a^2; got a={a_f}, b={b_f} (4b^2={4 * b_f * b_f})")
    return a_f, b_f


def rab(c: np.ndarray, a: float, b: float, knots: np.ndarray | None = None) -> np.ndarray:
    """General elastic map ``R^{a,b}(c) = |c'|^{1/2} (a u, sqrt(4b^2 - a^2))`` per segment (docs/design.md section 4).

    Parameters
    ----------
    c : (n, d) array
    a, b : float
        Elastic constants, ``a > 0``, ``b > 0``, ``a^2 <= 4 b^2`` (ValueError otherwise).
    knots : (n,) array, optional
        Default uniform.

    Returns
    -------
    p : (n-1, d+1) array
        On a zero segment (``c_{k+1} = c_k``) the row is 0. For ``a = 2 b`` the last column is exactly 0 and the
        first ``d`` columns equal ``2 b * srv(c)`` (so ``a = 1, b = 1/2`` is the SRV).
    """
    a_f, b_f = _check_ab(a, b)
    curve = _as_curve(c)
    t = _as_knots(knots, curve.shape[0] - 1)
    v = np.diff(curve, axis=0) / np.diff(t)[:, None]
    speed = _row_norms(v)
    moving = speed > 0.0
    root = np.sqrt(speed)
    out = np.zeros((v.shape[0], v.shape[1] + 1))
    # a |v|^{1/2} v/|v| = a v / |v|^{1/2}: one division, the same rounding as srv() (so a = 2b matches 2b*srv).
    out[moving, :-1] = a_f * (v[moving] / root[moving, None])
    # sqrt(4b^2 - a^2) written as sqrt((2b - a)(2b + a)): exactly 0 for a = 2b, no cancellation near it.
    out[:, -1] = np.sqrt((2.0 * b_f - a_f) * (2.0 * b_f + a_f)) * root
    return out


def rab_inverse(
    p: np.ndarray, a: float, b: float, start: np.ndarray, knots: np.ndarray | None = None
) -> np.ndarray:
    """Inverse of :func:`rab`: ``c' = |p|^2 u / (4 b^2)``, ``u`` the direction of ``p[:, :d]``, cumulated.

    Rows whose first ``d`` components are 0 give zero velocity. For points off the image cone this is a left
    inverse (the velocity is read from the norm and the direction only).

    Returns
    -------
    c : (m+1, d) array with ``c[0] = start``.
    """
    _, b_f = _check_ab(a, b)  # a does not enter the inverse: |p|^2 = 4 b^2 |c'| carries the speed
    pp = _as_values(p, name="p")
    if pp.shape[1] < 2:
        raise ValueError(f"p must have d+1 >= 2 columns; got shape {pp.shape}")
    d = pp.shape[1] - 1
    t = _as_knots(knots, pp.shape[0])
    c0 = _as_start(start, d)
    head = pp[:, :d]
    head_norm = _row_norms(head)
    full_sq = _row_norms(pp) ** 2
    vel = np.zeros_like(head)
    nz = head_norm > 0.0
    vel[nz] = (full_sq[nz] / (4.0 * b_f * b_f))[:, None] * (head[nz] / head_norm[nz, None])
    out = np.empty((pp.shape[0] + 1, d))
    out[0] = c0
    out[1:] = c0 + np.cumsum(np.diff(t)[:, None] * vel, axis=0)
    return out


def _cone_dist_sq(p0: np.ndarray, p1: np.ndarray, kappa: float) -> np.ndarray:
    """Pointwise squared flat-cone distance of rows of p0 and p1 (same shape (m, d+1))."""
    d = p0.shape[1] - 1
    r0 = _row_norms(p0)
    r1 = _row_norms(p1)
    h0, h1 = p0[:, :d], p1[:, :d]
    n0, n1 = _row_norms(h0), _row_norms(h1)
    both = (n0 > 0.0) & (n1 > 0.0)
    u0 = np.zeros_like(h0)
    u1 = np.zeros_like(h1)
    u0[both] = h0[both] / n0[both, None]
    u1[both] = h1[both] / n1[both, None]
    # alpha = 2 atan2(|u0 - u1|, |u0 + u1|): accurate for small and for near-pi angles (arccos is not).
    # Where a direction is undefined the row is 0 on the image cone and the formula does not depend on alpha.
    alpha = 2.0 * np.arctan2(_row_norms(u0 - u1), _row_norms(u0 + u1))
    theta = np.minimum(np.pi, kappa * alpha)
    # |p0|^2 + |p1|^2 - 2|p0||p1|cos(theta) rewritten without cancellation: (r0 - r1)^2 + 4 r0 r1 sin^2(theta/2).
    result: np.ndarray = (r0 - r1) ** 2 + 4.0 * r0 * r1 * np.sin(0.5 * theta) ** 2
    return result


def rab_distance(
    p0: np.ndarray,
    p1: np.ndarray,
    a: float,
    b: float,
    knots: np.ndarray | None = None,
    knots1: np.ndarray | None = None,
) -> float:
    """Flat-cone L2 distance of two R^{a,b} images (docs/design.md section 4, general elastic metric).

    ``sqrt( sum_p l_p dist^2(p0_p, p1_p) )`` over the merged pieces of both grids, with the pointwise
    ``dist^2 = |p0|^2 + |p1|^2 - 2 |p0||p1| cos(min(pi, kappa alpha))``, ``kappa = a / (2b)``.

    Parameters
    ----------
    p0, p1 : (m0, d+1), (m1, d+1) arrays
        Piecewise-constant images (e.g. from :func:`rab`).
    a, b : float
    knots : (m0+1,) array, optional
        Knots of ``p0`` (default uniform); also used for ``p1`` when ``knots1`` is None and ``m1 == m0``.
    knots1 : (m1+1,) array, optional
        Knots of ``p1`` (default: ``knots`` if the segment counts agree, else uniform).

    Returns
    -------
    float
        For ``a = 2b`` this is exactly the L2 distance of the images, i.e. ``2 b * ||q0 - q1||`` for SRVs q.
    """
    a_f, b_f = _check_ab(a, b)
    x0 = _as_values(p0, name="p0")
    x1 = _as_values(p1, name="p1")
    if x0.shape[1] != x1.shape[1]:
        raise ValueError(f"p0 and p1 have different widths: {x0.shape[1]} and {x1.shape[1]}")
    if x0.shape[1] < 2:
        raise ValueError(f"p0 and p1 need d+1 >= 2 columns; got {x0.shape[1]}")
    k0 = _as_knots(knots, x0.shape[0], name="knots")
    if knots1 is None and knots is not None and x1.shape[0] == x0.shape[0]:
        k1 = k0
    else:
        k1 = _as_knots(knots1, x1.shape[0], name="knots1")
    lengths, (i0, i1) = _pieces(k0, k1)
    dsq = _cone_dist_sq(x0[i0], x1[i1], a_f / (2.0 * b_f))
    return float(np.sqrt(np.sum(lengths * dsq)))
