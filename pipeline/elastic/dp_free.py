"""Free-end dynamic programme: the best match of a part of c0 with a part of c1, per unit of matched length
(docs/design.md section 4, "Free ends"; issue #16).

The fixed-ends DP (:mod:`pipeline.elastic.dp`, eqs. 5.1-5.3) joins (0, 0) to (N0, N1). Here the path may start on
any *start cell* (i, 0), i <= SA (c0's first SA segments cut, c1 starts at its first node) or (0, j), j <= SB
(c1's first SB segments cut), and end on any *end cell* (i, N1), i >= N0 - EA, or (N0, j), j >= N1 - EB. So
material of either curve before and after the matched part is cut, not squeezed in.

Cost of a path from (i_s, j_s) to (i_e, j_e), in the energy (3.1) restricted to the matched spans
[t_s, t_e] of c0 and [s_s, s_e] of c1 (the same edge costs as the fixed DP, section 4 "Dynamic programming"):

    C = int_{t_s}^{t_e} |q0|^2 dt + int_{s_s}^{s_e} |q1|^2 ds - 2 <q0, q1 * phi>_{[t_s, t_e]}
        + lam sum_{i kept} (phi(theta0_i) - theta1_i)^2                     [+ the E_sym terms]

The first two terms no longer add up to a constant: they are the prefix sums P0, P1 of |q|^2 at the path's
ends. A landmark is kept when an edge of the path contains it (theta0_i in (t_s, t_e], the edge rule of the
fixed DP); the others are outside the matched span and dropped (reported).

Length. Shorter matches cost less, so the paths are compared per unit of matched length,

    L = ( int_{t_s}^{t_e} |q0|^2 dt + int_{s_s}^{s_e} |q1|^2 ds ) / 2,

the mean of the two matched pieces' squared SRV norms, i.e. of their arc lengths in joint space (|q|^2 = |c'|,
eq. 2.2). It is the normalisation the energy already uses: the landmark weight is lambda = landmark_weight
(||q0||^2 + ||q1||^2) / 2 (section 4, "Landmark energy"), and C / L = 2 - 2 <q0, q1 * phi> / L (+ landmarks) is
scale free, 0 for identical pieces and at most 4. Time length (the mean of t_e - t_s and s_e - s_s) would reward
matching standing-still material (q = 0 costs nothing and adds time), arc length is neutral to it.

Minimising C / L (Dinkelbach). The ratio is not additive along the path, but for fixed mu, C - mu L is: with
c = 1 - mu / 2 it is c (P0(t_e) - P0(t_s) + P1(s_e) - P1(s_s)) - 2 <q0, q1 * phi> + landmarks, so it is the fixed
DP's sweep with start values H(start) = -c (P0(t_s) + P1(s_s)) (+ a landmark at theta0 = 0) and end values
c (P0(t_e) + P1(s_e)) added at the end cells (:class:`pipeline.elastic.dp.FreeCells`). Dinkelbach's iteration
(W. Dinkelbach, On nonlinear fractional programming, Management Science 13(7), 1967): mu_0 = 0; path_k = argmin
C - mu_k L; mu_{k+1} = C(path_k) / L(path_k); stop when mu no longer falls. F(mu) = min C - mu L is concave and
decreasing, F(mu_{k+1}) <= 0, and the mu_k fall strictly until F(mu) = 0, where the path minimises C / L among
all stencil paths between the start and end cells (exactly: the set of paths is finite). Two to five DPs in
practice. The full grid only (no banded mode).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.timing import Stopwatch

from . import dp_kernels
from .dp import MAX_M, FreeCells, _ceil_div, _check_waypoints, _Problem, _run
from .energy import check_landmarks, check_srv_pair
from .stencil import coprime_stencil, move_index, piece_tables

__all__ = ["FreeDPResult", "dp_warp_free", "free_cone"]

#: Dinkelbach's iteration stops after this many DPs (it needs 2-5; a safeguard).
MAX_DINKELBACH = 30


@dataclass(frozen=True)
class FreeDPResult:
    """Result of :func:`dp_warp_free`.

    Attributes
    ----------
    path : (P, 2) int64 grid nodes (i, j) from the start cell to the end cell.
    start, end : the path's first and last node (i, j).
    span0, span1 : (t_s, t_e) and (s_s, s_e): the matched spans of c0 and c1 in normalised time.
    energy, data, landmark : C and its parts over the matched spans (exact, recomputed along the path).
    length : L, the mean squared SRV norm of the two matched pieces (module docstring).
    ratio : C / L of the path (the minimum over all paths between the start and end cells).
    ratios : mu_1, mu_2, ... of Dinkelbach's iteration (the last is ``ratio``).
    kept : (K,) bool, landmark i inside the matched span (counted in C); the others are dropped.
    residuals : (K,) phi(theta0_i) - theta1_i of the kept landmarks (NaN for the dropped).
    cells : DP cells evaluated (all iterations).
    seconds : wall time.
    """

    path: np.ndarray
    start: tuple[int, int]
    end: tuple[int, int]
    span0: tuple[float, float]
    span1: tuple[float, float]
    energy: float
    data: float
    landmark: float
    length: float
    ratio: float
    ratios: tuple[float, ...]
    kept: np.ndarray
    residuals: np.ndarray
    cells: int
    seconds: float


def free_cone(
    N0: int, N1: int, M: int, start: tuple[int, int], end: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """Per row i the j range [lo, hi] of the cells on some stencil path from a start cell to an end cell.

    ``start = (SA, SB)``: start cells (i, 0), i <= SA, and (0, j), j <= SB; ``end = (EA, EB)``: end cells
    (i, N1), i >= N0 - EA, and (N0, j), j >= N1 - EB. From the start cells, row i reaches exactly
    [ceil(max(0, i - SA) / M), SB + M i] (the union of the cones [j_s + ceil(di / M), j_s + M di] of the start
    cells is contiguous); back from the end cells, with d = N0 - i, [N1 - EB - M d, N1 - ceil(max(0, d - EA) / M)].
    A cell on both is on a path, so the intersection is exact.
    """
    SA, SB = start
    EA, EB = end
    i = np.arange(N0 + 1, dtype=np.int64)
    d = N0 - i
    lo = np.maximum(_ceil_div(np.maximum(0, i - SA), M), N1 - EB - M * d)
    hi = np.minimum(SB + M * i, N1 - _ceil_div(np.maximum(0, d - EA), M))
    return np.maximum(lo, 0).astype(np.int64), np.minimum(hi, N1).astype(np.int64)


def _landmark_terms(path: np.ndarray, N0: int, N1: int, th0: np.ndarray, th1: np.ndarray, lam: float,
                    symmetric: bool) -> tuple[float, np.ndarray, np.ndarray]:
    """Landmark part of C, the kept mask and the residuals, by the DP's edge rule (theta0 in (t_s, t_e], or
    theta0 = 0 with a start on row 0; E_sym: theta1 in (s_s, s_e], or 0 with a start on column 0)."""
    t = path[:, 0] / N0
    s = path[:, 1] / N1
    kept = ((th0 > t[0]) | ((th0 == 0.0) & (path[0, 0] == 0))) & (th0 <= t[-1])
    res = np.where(kept, np.interp(th0, t, s) - th1, np.nan)
    total = lam * float(np.sum(res[kept] ** 2))
    if symmetric:
        kept1 = ((th1 > s[0]) | ((th1 == 0.0) & (path[0, 1] == 0))) & (th1 <= s[-1])
        inv = np.interp(th1[kept1], s, t) - th0[kept1]
        total += lam * float(np.sum(inv * inv))
    return total, kept, res


def _landmarks_at_time_zero(s_row: np.ndarray, t_col: np.ndarray, th0: np.ndarray, th1: np.ndarray, lam: float,
                            symmetric: bool) -> tuple[np.ndarray, np.ndarray]:
    """The landmark terms of the start cells: on a start cell of row 0 phi(0) = s_j, so each theta0 = 0 adds
    lam (s_j - theta1)^2; in E_sym, on column 0 phi^-1(0) = t_i, each theta1 = 0 adds lam (t_i - theta0)^2."""
    lm_row = np.zeros(s_row.size)
    lm_col = np.zeros(t_col.size)
    for a, b in zip(th0.tolist(), th1.tolist(), strict=True):
        if a == 0.0:
            lm_row += lam * (s_row - b) ** 2
        if symmetric and b == 0.0:
            lm_col += lam * (t_col - a) ** 2
    return lm_row, lm_col


def _path_data(q0: np.ndarray, q1: np.ndarray, path: np.ndarray, P0: np.ndarray, P1: np.ndarray,
               M: int) -> tuple[float, float]:
    """Data part of C and the matched length L of a path (module docstring), from the prefix sums P0, P1 of
    |q|^2 / N and the path's exact cross term."""
    N0, N1 = q0.shape[0], q1.shape[0]
    (i_s, j_s), (i_e, j_e) = path[0], path[-1]
    norms = float(P0[i_e] - P0[i_s] + P1[j_e] - P1[j_s])
    _, _, pstart, pdu, pdv, _, plen = piece_tables(M)
    cross = float(dp_kernels._path_cross(q0, q1, path, N0, N1, move_index(M), pstart, pdu, pdv, plen))
    length = 0.5 * norms
    if not length > 0.0:
        raise ValueError("free-end DP: the matched pieces have zero length (curves that do not move)")
    return norms - 2.0 * cross, length


def dp_warp_free(
    q0: np.ndarray,
    q1: np.ndarray,
    theta0: Sequence[float] | np.ndarray = (),
    theta1: Sequence[float] | np.ndarray = (),
    lam: float = 0.0,
    M: int = 6,
    symmetric: bool = False,
    start: tuple[int, int] = (0, 0),
    end: tuple[int, int] = (0, 0),
) -> FreeDPResult:
    """The stencil path between the start and end cells of least energy per matched length, C / L (module
    docstring), by Dinkelbach's iteration over fixed-mu DPs.

    Parameters
    ----------
    q0, q1 : SRVs of c0 and c1 on their uniform grids ((n0 - 1, d), (n1 - 1, d)).
    theta0, theta1 : landmarks in normalised time (the penalty form; no exact mode).
    lam : landmark weight lambda >= 0 (``energy.landmark_lambda``).
    M : stencil size.
    symmetric : add the E_sym inverse terms.
    start : (SA, SB), the bound of the start: c0 may lose its first SA segments or c1 its first SB.
    end : (EA, EB), the bound of the end: c0 may lose its last EA segments or c1 its last EB.
        ``start = end = (0, 0)`` is the fixed-ends problem.

    Raises
    ------
    ValueError : bad inputs, bounds outside the grids, or no stencil path from (0, 0) to (N0, N1).
    """
    clock = Stopwatch()
    q0, q1 = check_srv_pair(q0, q1)
    th0, th1 = check_landmarks(theta0, theta1)
    coprime_stencil(M)
    if M > MAX_M:
        raise ValueError(f"M={M} is above MAX_M={MAX_M}")
    lam = float(lam)
    if not math.isfinite(lam) or lam < 0.0:
        raise ValueError(f"lam must be finite and >= 0, got {lam}")
    N0, N1 = q0.shape[0], q1.shape[0]
    SA, SB = (int(x) for x in start)
    EA, EB = (int(x) for x in end)
    if min(SA, SB, EA, EB) < 0 or SA + EA >= N0 or SB + EB >= N1:
        raise ValueError(f"free-end bounds start={start}, end={end} must be >= 0 and leave at least one segment "
                         f"of each curve ({N0} and {N1} segments)")
    _check_waypoints(np.array([[0, 0], [N0, N1]], dtype=np.int64), M, N0 + 1, N1 + 1)
    lo, hi = free_cone(N0, N1, M, (SA, SB), (EA, EB))
    barrier = np.zeros(N0 + 1, dtype=np.int64)
    pr = _Problem(q0, q1, th0, th1, lam, int(M), bool(symmetric), False)
    P0 = np.concatenate([[0.0], np.cumsum(np.einsum("ij,ij->i", q0, q0))]) / N0
    P1 = np.concatenate([[0.0], np.cumsum(np.einsum("ij,ij->i", q1, q1))]) / N1
    j_row = np.arange(hi[0] + 1)
    i_col = np.arange(min(SA, N0) + 1)
    lm_row, lm_col = _landmarks_at_time_zero(j_row / N1, i_col / N0, th0, th1, lam, bool(symmetric))
    j_end = np.arange(N1 - EB, N1 + 1)
    i_end = np.arange(N0 - EA, N0 + 1)
    mu, ratios, cells, best = 0.0, [], 0, None
    for _ in range(MAX_DINKELBACH):
        c = 1.0 - 0.5 * mu
        free = FreeCells(row0=-c * P1[j_row] + lm_row, col0=-c * P0[i_col] + lm_col,
                         end_row=c * (P0[N0] + P1[j_end]), end_col=c * (P0[i_end] + P1[N1]))
        path, n_cells, _ = _run(pr, lo, hi, barrier, band=False, free=free)
        cells += n_cells
        if path.shape[0] < 2 or (path[0, 0] != 0 and path[0, 1] != 0):
            raise RuntimeError("free-end DP found no path; this is a bug")
        data, length = _path_data(q0, q1, path, P0, P1, int(M))
        lm_total, kept, res = _landmark_terms(path, N0, N1, th0, th1, lam, bool(symmetric))
        ratio = (data + lm_total) / length
        if best is not None and not ratio < mu - 1e-12 * max(1.0, abs(mu)):
            break  # F(mu) = 0: no path has a lower ratio than the last winner
        best = (path, data, lm_total, length, ratio, kept, res)
        ratios.append(ratio)
        mu = ratio
    assert best is not None
    path, data, lm_total, length, ratio, kept, res = best
    (i_s, j_s), (i_e, j_e) = (int(x) for x in path[0]), (int(x) for x in path[-1])
    return FreeDPResult(
        path=path, start=(i_s, j_s), end=(i_e, j_e), span0=(i_s / N0, i_e / N0), span1=(j_s / N1, j_e / N1),
        energy=data + lm_total, data=data, landmark=lm_total, length=length, ratio=ratio, ratios=tuple(ratios),
        kept=kept, residuals=res, cells=cells, seconds=clock.seconds,
    )
