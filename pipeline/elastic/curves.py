"""Open curves in R^d: piecewise-constant functions, SRV distance and geodesic, the reparametrisation action.

Everything here is exact for the discretisation of docs/design.md section 4: a piecewise-constant function is a pair
``(knots (m+1,), values (m, d))`` (value ``values[j]`` on ``[knots[j], knots[j+1])``), and every integral is a
finite sum over **pieces**, the intervals of the merged partition of the grids involved, each with its length
``l_p``: ``<q, p> = sum_p l_p <q_p, p_p>``. Grids that are combined must span the same interval; endpoints that
differ by at most 1e-12 (relative to the span) are taken as equal.

Public API (the grids themselves, ``uniform_knots``, ``merged_knots``, ``pieces``: :mod:`pipeline.elastic.grids`)
----------
inner(q0, k0, q1, k1=None) -> float           L2 inner product over merged pieces (None = uniform)
norm_sq(q, k=None) -> float                    ``sum_k h_k |q_k|^2``
distance_sq(q0, k0, q1, k1) -> float           ``||q0 - q1||^2`` over merged pieces (no cancellation)
open_distance(c0, c1, knots0=None, knots1=None) -> float     ``||q0 - q1||`` (Satz 1)
open_geodesic(c0, c1, tau, knots0=None, knots1=None) -> Geodesic(knots, curve, q, zero_crossings)
antiparallel_pieces(q0, k0, q1, k1) -> list[ZeroCrossing]    where the straight SRV line passes through 0
act(q1, k1, phi_knots, phi_values) -> (knots, values)        exact ``(q1 * phi)(t) = sqrt(phi'(t)) q1(phi(t))``
warp_eval(phi_knots, phi_values, t) -> values               piecewise-linear evaluation of a warp
compose_warps(t, phi_a, t_b, phi_b) -> (n,)    node values of ``phi_b o phi_a`` at ``t``
invert_warp(t, phi, t_out=None) -> (n_out,)    node values of ``phi^{-1}`` at ``t_out`` (exact for PL phi)
resample(c, n, knots=None, method="linear")    resampling to ``n`` uniform nodes (linear or cubic spline)
cubic_spline_slopes(y, t) -> (m, d)           knot slopes of the not-a-knot C^2 cubic spline
curve_from_q(q, start, knots=None)             alias of ``srv.srv_inverse``

Warps: a warp ``phi`` is piecewise linear through ``(phi_knots[k], phi_values[k])``, strictly increasing, and
maps the first curve's time to the second's (``phi_values`` span the second grid's interval).

References
----------
Bauer, Eslitzbichler, Grasmair 2017, Satz 1 (open geodesic) and section 2.2 (reparametrisation action).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .grids import (
    _END_RTOL,
    _as_curve,
    _as_knots,
    _as_values,
    _check_grid,
    _pieces,
    _row_norms,
    _sorted_union,
    pieces,
    uniform_knots,
)
from .srv import srv, srv_inverse

__all__ = [
    "Geodesic",
    "ZeroCrossing",
    "act",
    "antiparallel_pieces",
    "compose_warps",
    "cubic_spline_slopes",
    "curve_from_q",
    "distance_sq",
    "inner",
    "invert_warp",
    "norm_sq",
    "open_distance",
    "open_geodesic",
    "resample",
    "warp_eval",
]

_ANTIPARALLEL_ATOL = 1e-9  # radians: q0 and q1 count as opposite when their angle is within this of pi


class ZeroCrossing(NamedTuple):
    """A merged piece ``[t_start, t_end)`` on which the SRV line ``(1-s) q0 + s q1`` passes through 0 at s = tau."""

    piece: int
    t_start: float
    t_end: float
    tau: float


class Geodesic(NamedTuple):
    """Result of :func:`open_geodesic`.

    Attributes
    ----------
    knots : (P+1,) merged knots of both curves' grids.
    curve : (P+1, d) the geodesic curve ``c(tau)`` at those knots.
    q : (P, d) its SRV ``(1-tau) q0 + tau q1`` on the merged pieces.
    zero_crossings : tuple of ZeroCrossing
        Pieces where ``q(tau)`` vanishes (to rounding, relative 1e-12) although neither ``q0`` nor ``q1`` does:
        there ``c0'`` is a negative multiple of ``c1'`` and the blended curve stops.
    """

    knots: np.ndarray
    curve: np.ndarray
    q: np.ndarray
    zero_crossings: tuple[ZeroCrossing, ...]


# ---------------------------------------------------------------------------------------------------------------
# grids and pieces
# ---------------------------------------------------------------------------------------------------------------


def _pc(q: np.ndarray, k: np.ndarray | None, name: str) -> tuple[np.ndarray, np.ndarray]:
    vals = _as_values(q, name=name)
    return vals, _as_knots(k, vals.shape[0], name=f"knots of {name}")


# ---------------------------------------------------------------------------------------------------------------
# inner products and distances
# ---------------------------------------------------------------------------------------------------------------


def inner(q0: np.ndarray, k0: np.ndarray | None, q1: np.ndarray, k1: np.ndarray | None = None) -> float:
    """``<q0, q1> = sum_p l_p <q0_p, q1_p>`` over the merged pieces (``None`` knots mean uniform)."""
    a, ka = _pc(q0, k0, "q0")
    b, kb = _pc(q1, k1, "q1")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"q0 and q1 have different dimensions: {a.shape[1]} and {b.shape[1]}")
    lengths, (ia, ib) = _pieces(ka, kb)
    return float(np.sum(lengths * np.einsum("ij,ij->i", a[ia], b[ib])))


def norm_sq(q: np.ndarray, k: np.ndarray | None = None) -> float:
    """``||q||^2 = sum_k h_k |q_k|^2`` (for an SRV: the curve's length)."""
    a, ka = _pc(q, k, "q")
    return float(np.sum(np.diff(ka) * np.einsum("ij,ij->i", a, a)))


def distance_sq(
    q0: np.ndarray, k0: np.ndarray | None, q1: np.ndarray, k1: np.ndarray | None
) -> float:
    """``||q0 - q1||^2 = sum_p l_p |q0_p - q1_p|^2`` over merged pieces (differences first: no cancellation)."""
    a, ka = _pc(q0, k0, "q0")
    b, kb = _pc(q1, k1, "q1")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"q0 and q1 have different dimensions: {a.shape[1]} and {b.shape[1]}")
    lengths, (ia, ib) = _pieces(ka, kb)
    diff = a[ia] - b[ib]
    return float(np.sum(lengths * np.einsum("ij,ij->i", diff, diff)))


def open_distance(
    c0: np.ndarray, c1: np.ndarray, knots0: np.ndarray | None = None, knots1: np.ndarray | None = None
) -> float:
    """SRV distance of two open curves, ``||q0 - q1||`` on the merged pieces (Satz 1; no resampling)."""
    x0, x1 = _as_curve(c0, "c0"), _as_curve(c1, "c1")
    if x0.shape[1] != x1.shape[1]:
        raise ValueError(f"c0 and c1 have different dimensions: {x0.shape[1]} and {x1.shape[1]}")
    t0 = _as_knots(knots0, x0.shape[0] - 1, "knots0")
    t1 = _as_knots(knots1, x1.shape[0] - 1, "knots1")
    return float(np.sqrt(distance_sq(srv(x0, t0), t0, srv(x1, t1), t1)))


def antiparallel_pieces(
    q0: np.ndarray, k0: np.ndarray | None, q1: np.ndarray, k1: np.ndarray | None
) -> list[ZeroCrossing]:
    """Merged pieces where ``q0`` and ``q1`` are nonzero and opposite (angle within 1e-9 rad of pi).

    On such a piece the straight line ``(1-s) q0 + s q1`` passes through 0 at ``s = |q0| / (|q0| + |q1|)``, the
    tau at which the geodesic's curve stops there (``c0'`` a negative multiple of ``c1'``: Satz 1's exception).
    """
    a, ka = _pc(q0, k0, "q0")
    b, kb = _pc(q1, k1, "q1")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"q0 and q1 have different dimensions: {a.shape[1]} and {b.shape[1]}")
    merged, _, (ia, ib) = pieces(ka, kb)
    x, y = a[ia], b[ib]
    nx, ny = _row_norms(x), _row_norms(y)
    out: list[ZeroCrossing] = []
    both = np.flatnonzero((nx > 0.0) & (ny > 0.0))
    if both.size == 0:
        return out
    ux = x[both] / nx[both, None]
    uy = y[both] / ny[both, None]
    # pi - angle(ux, uy) = 2 atan2(|ux + uy|, |ux - uy|), accurate near pi
    gap = 2.0 * np.arctan2(_row_norms(ux + uy), _row_norms(ux - uy))
    for j in np.flatnonzero(gap <= _ANTIPARALLEL_ATOL):
        p = int(both[j])
        out.append(ZeroCrossing(p, float(merged[p]), float(merged[p + 1]), float(nx[p] / (nx[p] + ny[p]))))
    return out


def open_geodesic(
    c0: np.ndarray,
    c1: np.ndarray,
    tau: float,
    knots0: np.ndarray | None = None,
    knots1: np.ndarray | None = None,
) -> Geodesic:
    """Point at ``tau`` of the SRV geodesic from ``c0`` to ``c1`` (Satz 1, docs/design.md section 4).

    ``q(tau) = (1 - tau) q0 + tau q1`` on the merged pieces; ``c(tau)(0) = (1 - tau) c0(0) + tau c1(0)``;
    ``c(tau)`` at the merged knots is the cumulative sum of ``l_p |q_p(tau)| q_p(tau)``. ``tau = 0`` gives ``c0``
    and ``tau = 1`` gives ``c1`` (evaluated at the merged knots); other finite tau extrapolate along the line.
    Note that ``c(tau)(1)`` is in general **not** ``(1 - tau) c0(1) + tau c1(1)``.

    Returns
    -------
    Geodesic(knots, curve, q, zero_crossings); see :class:`Geodesic`. All pieces where the line passes through 0
    for some tau are given by :func:`antiparallel_pieces`.
    """
    tau_f = float(tau)
    if not np.isfinite(tau_f):
        raise ValueError(f"tau must be finite; got {tau!r}")
    x0, x1 = _as_curve(c0, "c0"), _as_curve(c1, "c1")
    if x0.shape[1] != x1.shape[1]:
        raise ValueError(f"c0 and c1 have different dimensions: {x0.shape[1]} and {x1.shape[1]}")
    t0 = _as_knots(knots0, x0.shape[0] - 1, "knots0")
    t1 = _as_knots(knots1, x1.shape[0] - 1, "knots1")
    merged, lengths, (i0, i1) = pieces(t0, t1)
    a = srv(x0, t0)[i0]
    b = srv(x1, t1)[i1]
    q = (1.0 - tau_f) * a + tau_f * b
    start = (1.0 - tau_f) * x0[0] + tau_f * x1[0]
    # c(tau) = start + cumsum(l_p |q_p| q_p), |q_p| by np.linalg.norm: the blend's curves (pipeline.blend.curves)
    # have always been integrated with exactly these operations, and their output bytes stay so
    curve = np.empty((q.shape[0] + 1, q.shape[1]))
    curve[0] = start
    np.cumsum((lengths * np.linalg.norm(q, axis=1))[:, None] * q, axis=0, out=curve[1:])
    curve[1:] += start
    na, nb, nq = _row_norms(a), _row_norms(b), _row_norms(q)
    vanish = (na > 0.0) & (nb > 0.0) & (nq <= 1e-12 * (np.abs(1.0 - tau_f) * na + np.abs(tau_f) * nb))
    crossings = tuple(
        ZeroCrossing(int(p), float(merged[p]), float(merged[p + 1]), float(na[p] / (na[p] + nb[p])))
        for p in np.flatnonzero(vanish)
    )
    return Geodesic(merged, curve, q, crossings)


# ---------------------------------------------------------------------------------------------------------------
# warps and the reparametrisation action
# ---------------------------------------------------------------------------------------------------------------


def _check_warp(phi_knots: np.ndarray, phi_values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    tk = _check_grid(phi_knots, "phi_knots")
    pv = np.array(phi_values, dtype=np.float64, copy=True)
    if pv.ndim != 1 or pv.shape[0] != tk.shape[0]:
        raise ValueError(f"phi_values must be 1-D with {tk.shape[0]} entries (one per knot); got shape {pv.shape}")
    if not np.all(np.isfinite(pv)):
        raise ValueError("phi_values contains NaN or inf")
    if np.any(np.diff(pv) <= 0.0):
        raise ValueError("the warp phi must be strictly increasing")
    return tk, pv


def warp_eval(phi_knots: np.ndarray, phi_values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Evaluate the piecewise-linear warp through ``(phi_knots, phi_values)`` at ``t`` (linear interpolation).

    ``t`` must lie in ``[phi_knots[0], phi_knots[-1]]`` (ValueError otherwise; warps are not extrapolated).
    """
    tk, pv = _check_warp(phi_knots, phi_values)
    tt = np.array(t, dtype=np.float64, copy=True)
    if not np.all(np.isfinite(tt)):
        raise ValueError("evaluation points contain NaN or inf")
    if np.any(tt < tk[0]) or np.any(tt > tk[-1]):
        raise ValueError(f"evaluation points must lie in [{tk[0]}, {tk[-1]}]")
    result: np.ndarray = np.interp(tt, tk, pv)
    return result


def act(
    q1: np.ndarray, k1: np.ndarray | None, phi_knots: np.ndarray, phi_values: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Exact reparametrisation action ``(q1 * phi)(t) = sqrt(phi'(t)) q1(phi(t))`` (docs/design.md section 4).

    ``phi`` is piecewise linear through ``(phi_knots, phi_values)``, strictly increasing, with ``phi_values``
    spanning ``q1``'s interval (endpoints within 1e-12 are snapped). The result is piecewise constant on the
    merge of ``phi_knots`` and the preimages ``phi^{-1}(k1)``; on each piece its value is ``sqrt(slope) * q1_i``
    with the slope of phi's piece and the q1 piece the image lies in.

    The partition is built in q1's time ``s`` (union of ``phi_values`` and ``k1``), where every index is exact,
    and mapped back through ``phi^{-1}`` (phi's knots exactly, q1's knots by the linear formula); pieces whose
    preimage rounds to zero length are dropped.

    Returns
    -------
    knots : (P+1,) strictly increasing, from ``phi_knots[0]`` to ``phi_knots[-1]``.
    values : (P, d).
    """
    vals, kq = _pc(q1, k1, "q1")
    tk, pv = _check_warp(phi_knots, phi_values)
    span = kq[-1] - kq[0]
    if abs(pv[0] - kq[0]) > _END_RTOL * span or abs(pv[-1] - kq[-1]) > _END_RTOL * span:
        raise ValueError(
            f"phi must map onto q1's interval [{kq[0]!r}, {kq[-1]!r}]; its values span [{pv[0]!r}, {pv[-1]!r}]"
        )
    pv[0], pv[-1] = kq[0], kq[-1]
    if np.any(np.diff(pv) <= 0.0):
        raise ValueError("the warp phi must be strictly increasing")
    slopes = np.diff(pv) / np.diff(tk)
    # partition in s: all phi values and all q1 knots; is_phi marks points that are phi nodes (exact preimage)
    s_all = np.concatenate([pv, kq])
    s, first = _sorted_union(s_all)
    is_phi = first < pv.shape[0]
    j = np.clip(np.searchsorted(pv, s, side="right") - 1, 0, pv.shape[0] - 2)  # phi piece starting at/below s
    t = np.where(
        is_phi,
        tk[np.clip(first, 0, pv.shape[0] - 1)],
        np.clip(tk[j] + (s - pv[j]) / slopes[j], tk[j], tk[j + 1]),
    )
    left = s[:-1]
    jp = np.clip(np.searchsorted(pv, left, side="right") - 1, 0, pv.shape[0] - 2)
    iq = np.clip(np.searchsorted(kq, left, side="right") - 1, 0, kq.shape[0] - 2)
    out_vals = np.sqrt(slopes[jp])[:, None] * vals[iq]
    keep = np.diff(t) > 0.0
    knots_out = np.concatenate([t[:1], t[1:][keep]])
    return knots_out, out_vals[keep]


def compose_warps(t: np.ndarray, phi_a: np.ndarray, t_b: np.ndarray, phi_b: np.ndarray) -> np.ndarray:
    """Node values at ``t`` of ``phi_b o phi_a``: ``phi_b(phi_a(t_k))`` with ``phi_b`` piecewise linear on ``t_b``.

    The values at the nodes are exact; the composition of two piecewise-linear warps is piecewise linear on a
    finer grid, so interpolating the returned node values between the nodes is an approximation.
    """
    ta, pa = _check_warp(t, phi_a)
    tb, pb = _check_warp(t_b, phi_b)
    span = tb[-1] - tb[0]
    if pa[0] < tb[0] - _END_RTOL * span or pa[-1] > tb[-1] + _END_RTOL * span:
        raise ValueError(f"phi_a's values [{pa[0]!r}, {pa[-1]!r}] leave phi_b's domain [{tb[0]!r}, {tb[-1]!r}]")
    del ta
    result: np.ndarray = np.interp(np.clip(pa, tb[0], tb[-1]), tb, pb)
    return result


def invert_warp(t: np.ndarray, phi: np.ndarray, t_out: np.ndarray | None = None) -> np.ndarray:
    """Node values of ``phi^{-1}`` at ``t_out`` (default ``t``), ``phi`` piecewise linear through ``(t, phi)``.

    Exact up to rounding: the inverse of a piecewise-linear increasing map is piecewise linear through
    ``(phi_k, t_k)``, so linear interpolation of that table is its value. ``t_out`` must lie in phi's range
    (values within 1e-12 of the ends are clipped).
    """
    tk, pv = _check_warp(t, phi)
    to = tk if t_out is None else np.array(t_out, dtype=np.float64, copy=True)
    if not np.all(np.isfinite(to)):
        raise ValueError("t_out contains NaN or inf")
    span = pv[-1] - pv[0]
    if np.any(to < pv[0] - _END_RTOL * span) or np.any(to > pv[-1] + _END_RTOL * span):
        raise ValueError(f"t_out must lie in phi's range [{pv[0]!r}, {pv[-1]!r}]")
    result: np.ndarray = np.interp(np.clip(to, pv[0], pv[-1]), pv, tk)
    return result


def resample(c: np.ndarray, n: int, knots: np.ndarray | None = None, method: str = "linear") -> np.ndarray:
    """Sample the curve through ``c`` (at ``knots``, default uniform) at ``n`` uniform nodes.

    The new nodes are ``uniform_knots(n-1)`` mapped affinely onto ``[knots[0], knots[-1]]`` (normalised time,
    never arc length); end samples are copied exactly.

    Parameters
    ----------
    c : ndarray (m, d)
        Samples of the curve.
    n : int
        Number of output nodes (>= 2).
    knots : ndarray (m,), optional
        Parameter values of the samples (default uniform ``k / (m - 1)``).
    method : {"linear", "cubic"}
        ``"linear"``: the piecewise-linear curve of docs/design.md section 4. ``"cubic"``: the C^2 interpolating cubic
        spline with not-a-knot end conditions (:func:`cubic_spline_slopes`; 3 samples give the interpolating
        parabola, 2 the line). A motion is a smooth function of time sampled at frames: when a clip is
        upsampled to a finer working grid, the linear interpolant puts a kink at every original frame (its SRV
        jumps there), and a matcher lines those kinks up with the other curve's; the spline's SRV is continuous,
        and its error is O(h^4) against O(h^2) for smooth motions.

    Returns
    -------
    ndarray (n, d)
    """
    x = _as_curve(c)
    n_i = int(n)
    if n_i != n or n_i < 2:
        raise ValueError(f"n must be an integer >= 2; got {n!r}")
    if method not in ("linear", "cubic"):
        raise ValueError(f"method must be 'linear' or 'cubic'; got {method!r}")
    t = _as_knots(knots, x.shape[0] - 1)
    u = t[0] + uniform_knots(n_i - 1) * (t[-1] - t[0])
    u[-1] = t[-1]
    j = np.clip(np.searchsorted(t, u, side="right") - 1, 0, t.shape[0] - 2)
    h = t[j + 1] - t[j]
    w = ((u - t[j]) / h)[:, None]
    if method == "linear" or x.shape[0] == 2:
        out = (1.0 - w) * x[j] + w * x[j + 1]
    else:
        # Cubic Hermite form of the spline on each interval, with the spline's knot slopes.
        m = cubic_spline_slopes(x, t)
        w2 = w * w
        w3 = w2 * w
        hh = h[:, None]
        out = ((2.0 * w3 - 3.0 * w2 + 1.0) * x[j] + (w3 - 2.0 * w2 + w) * hh * m[j]
               + (-2.0 * w3 + 3.0 * w2) * x[j + 1] + (w3 - w2) * hh * m[j + 1])
    out[0], out[-1] = x[0], x[-1]
    result: np.ndarray = out
    return result


def cubic_spline_slopes(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Knot derivatives ``s (m, d)`` of the C^2 cubic spline through ``y (m, d)`` at knots ``t (m,)``, m >= 3.

    Not-a-knot end conditions (the third derivative is continuous at the second and the last-but-one knot, so
    a cubic is reproduced exactly); for m = 3 the interpolating parabola. With ``h_i = t_i+1 - t_i`` and
    ``delta_i = (y_i+1 - y_i) / h_i``, C^2 continuity at an interior knot is the tridiagonal row
    ``h_i s_i-1 + 2 (h_i-1 + h_i) s_i + h_i-1 s_i+1 = 3 (h_i delta_i-1 + h_i-1 delta_i)``; the end rows are the
    not-a-knot conditions with the neighbouring row eliminated. Solved by the Thomas algorithm (the matrix is
    diagonally dominant in its interior rows), vectorised over the d columns.
    """
    y = np.asarray(y, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    m = y.shape[0]
    h = np.diff(t)
    delta = np.diff(y, axis=0) / h[:, None]
    if m == 3:
        # Parabola through the three points: its derivative at each knot.
        s = np.empty_like(y)
        c2 = (delta[1] - delta[0]) / (t[2] - t[0])
        s[0] = delta[0] - c2 * h[0]
        s[1] = delta[0] + c2 * h[0]
        s[2] = delta[1] + c2 * h[1]
        return s
    lower = np.zeros(m)  # coefficient of s_i-1 in row i
    diag = np.zeros(m)
    upper = np.zeros(m)  # coefficient of s_i+1 in row i
    rhs = np.zeros_like(y)
    lower[1:-1] = h[1:]
    diag[1:-1] = 2.0 * (h[:-1] + h[1:])
    upper[1:-1] = h[:-1]
    rhs[1:-1] = 3.0 * (h[1:, None] * delta[:-1] + h[:-1, None] * delta[1:])
    # Not-a-knot at the start: h1 s0 + (h0 + h1) s1 = ((h0 + 2 (h0 + h1)) h1 delta0 + h0^2 delta1) / (h0 + h1).
    diag[0], upper[0] = h[1], h[0] + h[1]
    rhs[0] = ((h[0] + 2.0 * (h[0] + h[1])) * h[1] * delta[0] + h[0] ** 2 * delta[1]) / (h[0] + h[1])
    # and at the end: (h_-2 + h_-1) s_-2 + h_-2 s_-1 = (h_-1^2 delta_-2 + (2 (h_-2 + h_-1) + h_-1) h_-2 delta_-1)
    # / (h_-2 + h_-1).
    lower[-1], diag[-1] = h[-1] + h[-2], h[-2]
    rhs[-1] = (h[-1] ** 2 * delta[-2] + (2.0 * (h[-2] + h[-1]) + h[-1]) * h[-2] * delta[-1]) / (h[-2] + h[-1])
    # Thomas sweeps without pivoting: the pivots are h1, h0 + h1, then those of the diagonally dominant interior
    # rows, and the last row's stays positive (about 0.46 h for uniform knots).
    # The scalar recurrences run on Python floats; the row updates are then two numpy operations per row.
    lo_l, di_l, up_l = lower.tolist(), diag.tolist(), upper.tolist()
    cp = [0.0] * m
    inv = [0.0] * m
    inv[0] = 1.0 / di_l[0]
    cp[0] = up_l[0] * inv[0]
    for i in range(1, m):
        inv[i] = 1.0 / (di_l[i] - lo_l[i] * cp[i - 1])
        cp[i] = up_l[i] * inv[i]
    inv_a = np.asarray(inv)
    dp = rhs * inv_a[:, None]
    fac = (lower * inv_a).tolist()
    for i in range(1, m):
        dp[i] -= fac[i] * dp[i - 1]
    s = dp
    for i in range(m - 2, -1, -1):
        s[i] -= cp[i] * s[i + 1]
    result: np.ndarray = s
    return result


def curve_from_q(q: np.ndarray, start: np.ndarray, knots: np.ndarray | None = None) -> np.ndarray:
    """The curve of an SRV (alias of :func:`pipeline.elastic.srv.srv_inverse`)."""
    return srv_inverse(q, start, knots)
