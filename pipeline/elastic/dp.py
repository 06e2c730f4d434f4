"""Exact dynamic programme for the landmark energy on the grid of a coprime stencil (DESIGN.md section 4).

The DP (eqs. 5.1-5.3) minimises, over piecewise-linear warps phi whose pieces join grid nodes
(t_i, s_j) = (i / (n0 - 1), j / (n1 - 1)) by moves (a, b) of the coprime stencil 1 <= a, b <= M,

    E(phi) = ||q0 - q1 * phi||^2 + lam sum_i (phi(theta0_i) - theta1_i)^2
             [+ lam sum_i (phi^-1(theta1_i) - theta0_i)^2   (E_sym, ``symmetric=True``)]

exactly: every edge cost is the exact integral over the merged pieces of the two piecewise-constant SRVs.

Edge cost in index units. For the move (a, b) from node (k, l) to (i, j) = (k + a, l + b), the breakpoints of
q0 lie at the edge fractions p / a and those of q1 at r / b; in units of 1 / (a b) they are the integers p b and
r a, so the merged pieces (a + b - 1 of them, a and b being coprime) form a fixed list of
(q0 offset du, q1 offset dv, edge fraction w) independent of (k, l). With m = (b / N1) / (a / N0) the slope
(N0 = n0 - 1, N1 = n1 - 1 segments) and t-length w a / N0 of a piece,

    -2 sqrt(m) sum_p l_p <q0_u, q1_v> = -2 sqrt(a b / (N0 N1)) sum_p w_p G[k + du_p, l + dv_p],   G = q0 q1^T.

The terms int |q0|^2 + int |q1|^2 add up to ||q0||^2 + ||q1||^2 on every full path, so the sweep drops them and
the reported energy adds them back. The reported energy is recomputed along the optimal path (directly from
q0 and q1, not from the DP table), so it is the energy of the returned phi.

Sweep. Row i of H depends only on earlier rows (every move has a >= 1), so a row is one loop over j that the
compiler vectorises. Row i is computed on [lo[i], hi[i]]: the cone of slopes [1/M, M] from (0, 0) and to the end
(full grid; no path leaves it, and every node in it is on some path), a band (banded mode), or the cones between
consecutive exact landmark nodes. The fast kernel is generated per M (:func:`_kernel_source`, its passes as
LLVM IR by :func:`_pass_intrinsic`): each loop body evaluates a group of moves at once, so a G cell that several
moves read is loaded once, and equal-weight pieces are summed before scaling. On every row the fast kernel
evaluates the moves a <= amax[i] (:func:`_row_move_split`; the others read +inf sources, so moves that would
jump over an exact landmark node are excluded). On the rows whose edges can contain a theta0 (a landmark in one
of the M segments before the row) the passes store every move's value and :func:`_landmark_row` adds the
landmark terms before the minimum; in E_sym the columns next to a theta1 are recomputed by :func:`_row_generic`
(per-move loops with every term). Full-grid G and H buffers are reused per thread (:func:`_scratch`). The
traceback re-evaluates the moves at each path node (no predecessor table). Plain float64 with multiply-adds
(no other fast-math), one thread: bitwise reproducible on a given CPU (the kernel asks LLVM for 512-bit
vectors where the CPU has them, :func:`_prefer_512bit_vectors`; lanes are independent cells, so the vector
width does not change a result). The generated module is written once to a cache directory (next to
NUMBA_CACHE_DIR) so that numba caches its
machine code on disk.

Exact landmarks (lambda = infinity). Landmark i is snapped to the grid node
(round(theta0_i (n0 - 1)), round(theta1_i (n1 - 1))) and the path must pass through every snapped node: the DP
runs on each landmark interval (one sweep, moves may not jump over a landmark row). The residuals
phi(theta0_i) - theta1_i that the snapping leaves (at most half a frame of c1 plus half a frame of c0 times the
local slope) are reported in ``DPResult.residuals``; consecutive snapped nodes must be joinable with slopes in
[1/M, M], else ValueError.

Banded mode (coarse-to-fine). Both SRVs are integrated to curves, resampled piecewise-linearly to half the
segments and transformed back, recursively, until both have at most COARSE_MAX_NODES nodes; that level is solved
on the full grid. At each finer level the DP runs in a band of +-w cells (default 8) around the upsampled path,
with G computed only inside the band; where the optimal path touches the band's edge (or no path fits) w is
doubled and the level redone. A heuristic: on smooth problems the result equals the full-grid optimum; on curves
without shared structure it can miss it by a few per cent (``band=None`` forces the full grid).
"""

from __future__ import annotations

import functools
import gc
import hashlib
import importlib.util
import logging
import math
import os
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

from .energy import check_landmarks, check_srv_pair

__all__ = [
    "AUTO_BAND_CELLS",
    "COARSE_MAX_NODES",
    "DEFAULT_BAND_WIDTH",
    "MAX_M",
    "DPResult",
    "coprime_stencil",
    "dp_warp",
]

_LOG = logging.getLogger(__name__)

#: Above this many grid cells (n0 * n1), ``band="auto"`` switches to the coarse-to-fine banded mode.
AUTO_BAND_CELLS = 4_000_000
#: Half-width (cells) of the band around the upsampled coarse path.
DEFAULT_BAND_WIDTH = 8
#: The coarse-to-fine recursion halves both grids until both have at most this many nodes.
COARSE_MAX_NODES = 128
#: Largest stencil size accepted (M = 12: 91 moves).
MAX_M = 12


@dataclass(frozen=True)
class DPResult:
    """Result of :func:`dp_warp`.

    Attributes
    ----------
    phi : (n0,) warp node values at c0's nodes t_i (phi[0] = 0, phi[-1] = 1), the piecewise-linear
        interpolation of the path (nodes the path skips are interpolated along the edge).
    energy : reported energy = data + landmark, energy of ``phi`` (eq. 3.1, or E_sym).
    data : ||q0 - q1 * phi||^2 (includes the constant prefix terms ||q0||^2 + ||q1||^2).
    landmark : the lambda-weighted landmark terms (0.0 in exact mode, where lambda = infinity and the
        residuals are reported in ``residuals`` instead).
    path : (P, 2) int64 grid nodes (i, j) of the optimal path, from (0, 0) to (n0 - 1, n1 - 1).
    banded : whether the coarse-to-fine banded mode produced the result.
    cells : number of DP cells evaluated (all levels and retries in banded mode).
    seconds : wall time of the call.
    residuals : (K,) phi(theta0_i) - theta1_i in normalised time.
    residuals_inverse : (K,) phi^-1(theta1_i) - theta0_i in normalised time.
    band_width : final band half-width at the finest level (None on the full grid).
    """

    phi: np.ndarray
    energy: float
    data: float
    landmark: float
    path: np.ndarray
    banded: bool
    cells: int
    seconds: float
    residuals: np.ndarray = field(default_factory=lambda: np.zeros(0))
    residuals_inverse: np.ndarray = field(default_factory=lambda: np.zeros(0))
    band_width: int | None = None


# --------------------------------------------------------------------------------------------------------------
# Stencil and piece tables
# --------------------------------------------------------------------------------------------------------------


def coprime_stencil(M: int) -> np.ndarray:
    """Moves (a, b) with 1 <= a, b <= M and gcd(a, b) = 1, as a (K, 2) int64 array sorted by (a, b).

    M = 6 gives 23 moves, M = 7 gives 35, M = 10 gives 63 (DESIGN.md section 4, "Dynamic programming").
    """
    if isinstance(M, bool) or not isinstance(M, int | np.integer) or M < 1:
        raise ValueError(f"M must be a positive integer, got {M!r}")
    moves = [(a, b) for a in range(1, M + 1) for b in range(1, M + 1) if math.gcd(a, b) == 1]
    return np.array(moves, dtype=np.int64).reshape(-1, 2)


@functools.lru_cache(maxsize=32)
def _piece_tables(M: int) -> tuple[np.ndarray, ...]:
    """Per move: the merged pieces (du, dv, w) in index units, in CSR form (pstart, pdu, pdv, pw).

    Breakpoints of the edge (a, b) in units of 1 / (a b): q0's at multiples of b, q1's at multiples of a. A piece
    [x0, x1] uses q0 offset floor(xm / b) and q1 offset floor(xm / a) at its midpoint xm; its weight is the
    fraction (x1 - x0) / (a b) of the edge.
    """
    st = coprime_stencil(M)
    pstart = [0]
    pdu: list[int] = []
    pdv: list[int] = []
    pw: list[float] = []
    for a, b in st.tolist():
        xs = sorted(set(range(0, a * b + 1, b)) | set(range(0, a * b + 1, a)))
        for x0, x1 in zip(xs[:-1], xs[1:], strict=True):
            xm2 = x0 + x1  # twice the midpoint, kept integer
            pdu.append(xm2 // (2 * b))
            pdv.append(xm2 // (2 * a))
            pw.append((x1 - x0) / (a * b))
        pstart.append(len(pdu))
    out = (
        np.ascontiguousarray(st[:, 0]),
        np.ascontiguousarray(st[:, 1]),
        np.array(pstart, dtype=np.int64),
        np.array(pdu, dtype=np.int64),
        np.array(pdv, dtype=np.int64),
        np.array(pw, dtype=np.float64),
    )
    for arr in out:
        arr.setflags(write=False)
    return out


@functools.lru_cache(maxsize=32)
def _move_order(M: int) -> np.ndarray:
    """(K, K) int64: row m lists all moves by |log(b/a) - log(b_m/a_m)| (ties: smaller a + b, then index), m first.

    The traceback tries the moves in this order after move m (paths are smooth, the next move is usually close).
    """
    st = coprime_stencil(M)
    ls = np.log(st[:, 1] / st[:, 0])
    out = np.empty((st.shape[0], st.shape[0]), dtype=np.int64)
    for m in range(st.shape[0]):
        out[m] = np.lexsort((np.arange(st.shape[0]), st.sum(axis=1), np.abs(ls - ls[m])))
    out.setflags(write=False)
    return out


# --------------------------------------------------------------------------------------------------------------
# numba kernels (one signature each: C-contiguous int64 / float64 / int8 arrays, int64 / float64 scalars)
#
# Storage. Row i of H (i = -M .. N0; the M rows above 0 are padding filled with +inf) lives at
# Hbuf[hbase[i + M] + j] for the stored columns of that row; G row r (r = -M .. N0 - 1, padding rows = 0) at
# Gbuf[gbase[r + M] + c]. Every row stores the columns that the M rows below it read (and at least M columns
# of padding to the left), so the fast kernel needs no bounds logic: unreachable / unstored cells are +inf in
# H and 0 in G. The DP computes row i only on [lo[i], hi[i]] (the cone, the band, or the cone between exact
# landmark nodes). The move index is not stored: the traceback re-evaluates the moves at each path node.
# --------------------------------------------------------------------------------------------------------------


@numba.njit(cache=True, nogil=True)
def _add_landmark_terms(tv, L, j0, a, b, k, i, lt_P, lt_x, lt_y, lam, inv_N1):
    """tv[x] += lam (s_l + m (theta0 - t_k) - theta1)^2 for the cells j = j0 + x (l = j - b) of move (a, b) from
    row k into row i, for every theta0 in the edge's c0-interval (landmarks lt[lt_P[k]:lt_P[i]])."""
    for q in range(lt_P[k], lt_P[i]):
        # a reciprocal instead of a division per cell (the traceback's scalar re-evaluation divides: it allows
        # for last-bit differences)
        c = (j0 - b) + b * ((lt_x[q] - k) / a)
        y = lt_y[q]
        for x in range(L):
            e = (x + c) * inv_N1 - y
            tv[x] += lam * e * e


@numba.njit(cache=True, nogil=True)
def _row_generic(
    i, N0, N1, M, ma, mb, pstart, pdu, pdv, pw, coefs,
    Gbuf, gbase, Hbuf, hbase, lo, hi, barrier,
    lt_P, lt_x, lt_y, ls_seg, ls_x, ls_y, lam, symmetric, tv, best, c_from, c_to,
):  # fmt: skip
    """H(i, j) for j in [c_from, c_to] with every term: per move, straight loops over j (vectorised), pieces
    four at a time.

    Used in E_sym for the cells that some edge reaches across a theta1 (:func:`_fix_cells`). Terms: the
    landmark term lam (s_l + m (theta0 - t_k) - theta1)^2 on edges with theta0 in (t_k, t_i] (t-landmarks
    sorted, those in segments k .. i-1 are lt[lt_P[k]:lt_P[i]], lt_x = theta0 N0, lt_y = theta1), and the
    inverse term lam (t_k + (theta1 - s_l) / m - theta0)^2 on edges whose s-interval (s_l, s_j] contains theta1
    (segment ls_seg, ls_x = theta1 N1, ls_y = theta0); moves from rows < barrier[i] (an exact landmark node) are
    excluded.
    """
    K = ma.shape[0]
    lo_i = c_from
    hi_i = c_to
    inv_N1 = 1.0 / N1
    n_s = ls_seg.shape[0]
    Lrow = hi_i - lo_i + 1
    for x in range(Lrow):
        best[x] = np.inf
    for m in range(K):
        a = ma[m]
        b = mb[m]
        k = i - a
        if k < barrier[i] or k < 0:
            continue
        js = max(lo_i, lo[k] + b)  # the source (k, j - b) must be a computed cell of row k
        je = min(hi_i, hi[k] + b)
        if js > je:
            continue
        L = je - js + 1
        coef = coefs[m]
        o = hbase[k + M] - b + js
        hv = Hbuf[o : o + L]
        for x in range(L):
            tv[x] = hv[x]
        p = pstart[m]
        p1 = pstart[m + 1]
        while p + 3 < p1:
            o = gbase[k + pdu[p] + M] - b + pdv[p] + js
            g0 = Gbuf[o : o + L]
            o = gbase[k + pdu[p + 1] + M] - b + pdv[p + 1] + js
            g1 = Gbuf[o : o + L]
            o = gbase[k + pdu[p + 2] + M] - b + pdv[p + 2] + js
            g2 = Gbuf[o : o + L]
            o = gbase[k + pdu[p + 3] + M] - b + pdv[p + 3] + js
            g3 = Gbuf[o : o + L]
            w0 = coef * pw[p]
            w1 = coef * pw[p + 1]
            w2 = coef * pw[p + 2]
            w3 = coef * pw[p + 3]
            for x in range(L):
                tv[x] += (w0 * g0[x] + w1 * g1[x]) + (w2 * g2[x] + w3 * g3[x])
            p += 4
        while p < p1:
            o = gbase[k + pdu[p] + M] - b + pdv[p] + js
            g0 = Gbuf[o : o + L]
            w0 = coef * pw[p]
            for x in range(L):
                tv[x] += w0 * g0[x]
            p += 1
        _add_landmark_terms(tv, L, js, a, b, k, i, lt_P, lt_x, lt_y, lam, inv_N1)
        if symmetric:
            for q in range(n_s):
                g = ls_seg[q]
                j0 = max(js, g + 1)
                j1 = min(je, g + b)
                for j in range(j0, j1 + 1):
                    e = (k + a * (ls_x[q] - (j - b)) / b) / N0 - ls_y[q]
                    tv[j - js] += lam * e * e
        bv = best[js - lo_i : je - lo_i + 1]
        for x in range(L):
            v = tv[x]
            bv[x] = v if v < bv[x] else bv[x]
    o = hbase[i + M] + lo_i
    out = Hbuf[o : o + Lrow]
    for x in range(Lrow):
        out[x] = best[x]


@numba.njit(cache=True, nogil=True)
def _landmark_row(i, TV, stride, L, ma, mb, j0, lt_P, lt_x, lt_y, lam, N1, out):
    """out[x] = min over moves m of TV[m stride + x] + the move's landmark terms, for the cells j = j0 + x of
    row i, x in [0, L).

    TV holds each move's H(source) + cross term (the fast kernel's passes in store mode; +inf for moves the
    kernel may not take). The landmark term lam (s_l + m (theta0 - t_k) - theta1)^2 is added for every theta0 in
    the edge's c0-interval (t_k, t_i] (landmarks in segments k .. i - 1: lt[lt_P[k]:lt_P[i]]).
    """
    inv_N1 = 1.0 / N1
    for x in range(L):
        out[x] = np.inf
    for m in range(ma.shape[0]):
        a = ma[m]
        b = mb[m]
        k = i - a
        tv = TV[m * stride : m * stride + L]
        if k >= 0:
            _add_landmark_terms(tv, L, j0, a, b, k, i, lt_P, lt_x, lt_y, lam, inv_N1)
        for x in range(L):
            v = tv[x]
            out[x] = v if v < out[x] else out[x]


@numba.njit(cache=True, nogil=True)
def _move_value(
    i, j, m, N0, N1, M, ma, mb, pstart, pdu, pdv, pw, coefs,
    Gbuf, gbase, Hbuf, hbase, lo, hi, barrier,
    lt_P, lt_x, lt_y, ls_seg, ls_x, ls_y, lam, symmetric,
):  # fmt: skip
    """H(source) + edge cost (every term) of move m into node (i, j); +inf if the move is not allowed."""
    a = ma[m]
    b = mb[m]
    k = i - a
    l = j - b
    if k < barrier[i] or k < 0 or l < lo[k] or l > hi[k]:
        return np.inf
    s = 0.0
    for p in range(pstart[m], pstart[m + 1]):
        s += pw[p] * Gbuf[gbase[k + pdu[p] + M] + l + pdv[p]]
    v = Hbuf[hbase[k + M] + l] + coefs[m] * s
    for q in range(lt_P[k], lt_P[i]):
        e = (l + b * (lt_x[q] - k) / a) / N1 - lt_y[q]
        v += lam * e * e
    if symmetric:
        for q in range(ls_seg.shape[0]):
            if l <= ls_seg[q] < j:
                e = (k + a * (ls_x[q] - l) / b) / N0 - ls_y[q]
                v += lam * e * e
    return v


@numba.njit(cache=True, nogil=True)
def _fix_cells(
    i, N0, N1, M, ma, mb, pstart, pdu, pdv, pw, coefs,
    Gbuf, gbase, Hbuf, hbase, lo, hi, barrier,
    lt_P, lt_x, lt_y, ls_seg, ls_x, ls_y, lam, symmetric, tv, best,
):  # fmt: skip
    """E_sym: recompute the cells of row i that some edge reaches across a theta1 (j in seg + 1 .. seg + M)."""
    for q in range(ls_seg.shape[0]):
        g = ls_seg[q]
        c_from = max(lo[i], g + 1)
        c_to = min(hi[i], g + M)
        if c_from <= c_to:
            _row_generic(
                i, N0, N1, M, ma, mb, pstart, pdu, pdv, pw, coefs, Gbuf, gbase, Hbuf, hbase, lo, hi, barrier,
                lt_P, lt_x, lt_y, ls_seg, ls_x, ls_y, lam, symmetric, tv, best, c_from, c_to,
            )  # fmt: skip


@numba.njit(cache=True, nogil=True)
def _traceback(
    N0, N1, M, ma, mb, pstart, pdu, pdv, pw, coefs,
    Gbuf, gbase, Hbuf, hbase, lo, hi, barrier,
    lt_P, lt_x, lt_y, ls_seg, ls_x, ls_y, lam, symmetric, order,
):  # fmt: skip
    """Optimal path (P, 2) from (0, 0) to (N0, N1): at each node, the move that attains the minimum."""
    out = np.empty((N0 + 2, 2), dtype=np.int64)
    i = N0
    j = N1
    n = 0
    if not Hbuf[hbase[N0 + M] + N1] < np.inf:
        return np.empty((0, 2), dtype=np.int64)
    K = ma.shape[0]
    prev = -1
    while True:
        out[n, 0] = i
        out[n, 1] = j
        n += 1
        if i == 0:
            break
        # The move that attains H(i, j): re-evaluated in scalar arithmetic, which can differ from the kernel's
        # summation order in the last bits, hence the tolerance. Paths are smooth, so the moves are tried in
        # order of slope distance from the previous move (order[prev]: prev itself first); without a move within
        # the tolerance, the smallest value wins.
        target = Hbuf[hbase[i + M] + j]
        tol = 1e-12 * (1.0 + abs(target))
        m = -1
        bestv = np.inf
        for t in range(K):
            mm = order[prev, t] if prev >= 0 else t
            v = _move_value(
                i, j, mm, N0, N1, M, ma, mb, pstart, pdu, pdv, pw, coefs, Gbuf, gbase, Hbuf, hbase, lo, hi,
                barrier, lt_P, lt_x, lt_y, ls_seg, ls_x, ls_y, lam, symmetric,
            )  # fmt: skip
            if v <= target + tol:
                m = mm
                break
            if v < bestv:
                bestv = v
                m = mm
        if m < 0:
            return np.empty((0, 2), dtype=np.int64)
        prev = m
        i -= ma[m]
        j -= mb[m]
    if j != 0:
        return np.empty((0, 2), dtype=np.int64)
    res = np.empty((n, 2), dtype=np.int64)
    for p in range(n):
        res[p, 0] = out[n - 1 - p, 0]
        res[p, 1] = out[n - 1 - p, 1]
    return res


# --------------------------------------------------------------------------------------------------------------
# The fast row kernel: generated per M (all moves of a pass in one loop body over j)
# --------------------------------------------------------------------------------------------------------------

def _prefer_512bit_vectors(function) -> None:  # noqa: ANN001 - an llvmlite ir.Function
    """Give the LLVM function being lowered the attribute "prefer-vector-width"="512".

    Why: LLVM's tuning for AVX-512 CPUs prefers 256-bit vectors; the fast kernel is bound by FP-add throughput
    over independent cells, and 512-bit vectors measured 13 % faster on its sweep here (M = 10, n = 1000).
    Without AVX-512 the attribute has no effect. The attribute goes on the one function being lowered (the
    generated ``sweep``), not on the process-wide target machine. llvmlite's attribute set accepts only its
    known keywords, so the string attribute is added with ``set.add``.
    """
    set.add(function.attributes, '"prefer-vector-width"="512"')


#: A pass of the generated kernel evaluates moves (sorted by slope) that together read at most this many
#: distinct G cells per j, so that the loaded values are shared between moves (M = 10: 4 passes at 36 cells,
#: 3 at 52, measured 7 % faster).
_PASS_G_LIMIT = 36
_PASS_G_LIMIT_LARGE_M = 52  # for M >= 9


@functools.lru_cache(maxsize=32)
def _kernel_spec(M: int) -> tuple[tuple[tuple[int, int], ...], tuple[tuple[int, ...], ...], tuple]:
    """The fast kernel's plan for stencil M: (moves, passes, classes).

    classes[m] lists move m's weight classes (length, cells): its pieces of equal length (in units of 1 / (a b))
    and their G cells (r, c), counted back from the target node (i, j), sorted. A pass is a list of moves
    (sorted by slope) that together read at most _PASS_G_LIMIT (M < 9) or _PASS_G_LIMIT_LARGE_M distinct G cells.
    """
    st = [tuple(mv) for mv in coprime_stencil(M).tolist()]
    classes = []
    cells: list[set[tuple[int, int]]] = []
    for a, b in st:
        xs = sorted(set(range(0, a * b + 1, b)) | set(range(0, a * b + 1, a)))
        groups: dict[int, list[tuple[int, int]]] = {}
        for x0, x1 in zip(xs[:-1], xs[1:], strict=True):
            xm2 = x0 + x1
            groups.setdefault(x1 - x0, []).append((a - xm2 // (2 * b), b - xm2 // (2 * a)))  # (r, c) back from (i, j)
        classes.append(tuple((length, tuple(sorted(offs))) for length, offs in sorted(groups.items())))
        cells.append({rc for offs in groups.values() for rc in offs})
    passes: list[tuple[int, ...]] = []
    cur: list[int] = []
    cur_cells: set[tuple[int, int]] = set()
    for m in sorted(range(len(st)), key=lambda m: (st[m][1] / st[m][0], m)):
        need = cur_cells | cells[m]
        if cur and len(need) > (_PASS_G_LIMIT if M < 9 else _PASS_G_LIMIT_LARGE_M):
            passes.append(tuple(cur))
            cur, need = [], set(cells[m])
        cur.append(m)
        cur_cells = need
    passes.append(tuple(cur))
    return tuple(st), tuple(passes), tuple(classes)


def _pass_layout(M: int, n_pass: int) -> tuple[list[tuple[int, int]], list[int], list[int]]:
    """(cells, G rows, H rows) that pass n_pass of the kernel for stencil M reads."""
    st, passes, classes = _kernel_spec(M)
    grp = passes[n_pass]
    pcells = sorted({rc for m in grp for _, offs in classes[m] for rc in offs})
    return pcells, sorted({r for r, _ in pcells}), sorted({st[m][0] for m in grp})


@functools.lru_cache(maxsize=256)
def _pass_intrinsic(M: int, n_pass: int, store: bool = False):  # noqa: ANN202 - a numba intrinsic
    """Pass n_pass of the fast kernel for stencil M, as a numba intrinsic that emits the loop in LLVM IR.

    ``_kpass(Gbuf, Hbuf, out, offs, n_vec, nn)``: for x in [0, 8 n_vec), with offs = (og_r for the pass's G
    rows r, then oh_a for its H rows a):

        best = min over the pass's moves (a, b) of
               ((Hbuf[oh_a + x + M - b] + k_1 * (sum of class 1's G cells)) + k_2 * (...)) + ...,
        G cell (r, c) = Gbuf[og_r + x + M - c],  k_l = c_m * (l / (a b)),  c_m = -2 sqrt(a b / nn);
        out[x] = best (pass 0) or min(out[x], best).

    ``store=True`` (rows with landmark terms): ``_kpass(Gbuf, Hbuf, TV, offs, n_vec, nn, stride)`` stores every
    move's value at TV[m stride + x] instead (m the move's stencil index), for :func:`_landmark_row`.

    Each class's G cells are summed left to right and each "+ k_l * sum" is one multiply-add
    (``llvm.fmuladd``: fused where the CPU has FMA), min(v, acc) as "v if v < acc else acc"; no other
    fast-math freedom, so a result is bitwise reproducible on a given CPU. The multiply-adds measured 9 %
    faster at M = 10 (sweep 19.5 against 21.4 ms, interleaved runs) and agree with the scalar
    :func:`_move_value` to rounding (the traceback's tolerance). Why IR: numba's front end (typing and
    lowering) took about one second per pass of hundreds of additions; the IR costs LLVM's time only. LLVM
    vectorises the loop (lanes are independent cells), with 512-bit vectors where available (see
    :func:`_prefer_512bit_vectors`).
    """
    from llvmlite import ir
    from numba.core import cgutils

    st, passes, classes = _kernel_spec(M)
    grp = passes[n_pass]
    pcells, rows_g, rows_h = _pass_layout(M, n_pass)
    n_offs = len(rows_g) + len(rows_h)

    def typer(typingctx, g_t, h_t, out_t, offs_t, n_t, nn_t, *stride_t):
        sig = types.none(g_t, h_t, out_t, offs_t, n_t, nn_t, *stride_t)
        if not (isinstance(offs_t, types.UniTuple) and offs_t.count == n_offs) or len(stride_t) != int(store):
            raise TypeError(f"_kpass(M={M}, pass {n_pass}, store={store}): wrong arguments")

        def codegen(context, builder, signature, args):
            _prefer_512bit_vectors(builder.function)
            g_arg, h_arg, out_arg, offs, n_vec, nn = args[:6]
            f64 = ir.DoubleType()
            gdata = context.make_array(signature.args[0])(context, builder, g_arg).data
            hdata = context.make_array(signature.args[1])(context, builder, h_arg).data
            odata = context.make_array(signature.args[2])(context, builder, out_arg).data
            og = {r: builder.extract_value(offs, t) for t, r in enumerate(rows_g)}
            oh = {a: builder.extract_value(offs, len(rows_g) + t) for t, a in enumerate(rows_h)}
            sqrt = builder.module.declare_intrinsic("llvm.sqrt", [f64])
            # fused where the CPU has FMA (one rounding instead of two), multiply then add where it has not
            fmuladd = builder.module.declare_intrinsic("llvm.fmuladd", [f64], ir.FunctionType(f64, [f64, f64, f64]))
            kc = {}
            for m in grp:
                a, b = st[m]
                ab_nn = builder.fdiv(ir.Constant(f64, float(a * b)), nn)
                cm = builder.fmul(ir.Constant(f64, -2.0), builder.call(sqrt, [ab_nn]))
                for length, _ in classes[m]:
                    kc[m, length] = builder.fmul(cm, ir.Constant(f64, length / (a * b)))
            count = builder.mul(n_vec, ir.Constant(n_vec.type, _ROW_PAD))
            # row base pointers outside the loop; inside, base[x + k] (inbounds, nsw): one register per row,
            # the constant k folds into the address
            gp = {r: builder.gep(gdata, [og[r]], inbounds=True) for r in rows_g}
            hp = {a: builder.gep(hdata, [oh[a]], inbounds=True) for a in rows_h}
            with cgutils.for_range(builder, count) as loop:
                x = loop.index

                def load(base, k):
                    idx = builder.add(x, ir.Constant(x.type, k), flags=["nsw"])
                    return builder.load(builder.gep(base, [idx], inbounds=True))

                g = {(r, c): load(gp[r], M - c) for r, c in pcells}
                best = None
                for m in grp:
                    a, b = st[m]
                    v = load(hp[a], M - b)
                    for length, offs_rc in classes[m]:
                        ssum = g[offs_rc[0]]
                        for rc in offs_rc[1:]:
                            ssum = builder.fadd(ssum, g[rc])
                        v = builder.call(fmuladd, [kc[m, length], ssum, v])
                    if store:
                        idx = builder.add(builder.mul(ir.Constant(x.type, m), args[6]), x)
                        builder.store(v, builder.gep(odata, [idx], inbounds=True))
                        continue
                    best = v if best is None else builder.select(builder.fcmp_ordered("<", v, best), v, best)
                if not store:
                    optr = builder.gep(odata, [x])
                    if n_pass > 0:
                        acc = builder.load(optr)
                        best = builder.select(builder.fcmp_ordered("<", best, acc), best, acc)
                    builder.store(best, optr)
            return context.get_dummy_value()

        return sig, codegen

    if store:

        def _kpass_store(typingctx, g_t, h_t, out_t, offs_t, n_t, nn_t, stride_t):
            return typer(typingctx, g_t, h_t, out_t, offs_t, n_t, nn_t, stride_t)

        return intrinsic(_kpass_store)

    def _kpass(typingctx, g_t, h_t, out_t, offs_t, n_t, nn_t):
        return typer(typingctx, g_t, h_t, out_t, offs_t, n_t, nn_t)

    return intrinsic(_kpass)


def _kernel_source(M: int) -> str:
    """Source of ``sweep`` for stencil M (the module file that numba caches).

    For row i, node j (x = j - lo[i]) reads the G cells (i - r, j - c), 1 <= r, c <= M, and the sources
    H(i - a, j - b). Each move's cost is H + sum over weight classes of const * (sum of G cells); a G cell that
    several moves of a pass read is loaded once. The passes are numba intrinsics (:func:`_pass_intrinsic`)
    called per row. On rows whose edges can contain a theta0, the passes store every move's value and
    :func:`_landmark_row` adds the landmark terms.
    """
    _, passes, _ = _kernel_spec(M)

    def offsets(n: int, shift: str) -> str:
        """The offsets tuple of pass n's call: its G rows' then its H rows' offsets, each plus ``shift``."""
        _, rows_g, rows_h = _pass_layout(M, n)
        return ", ".join([f"og{r}{shift}" for r in rows_g] + [f"oh{a}{shift}" for a in rows_h])

    args = ("N0, N1, M, ma, mb, pstart, pdu, pdv, pw, coefs, Gbuf, gbase, Hbuf, hbase, lo, hi, barrier, "
            "lt_P, lt_x, lt_y, ls_seg, ls_x, ls_y, lam, symmetric")  # fmt: skip
    L: list[str] = [
        f'"""Generated by pipeline.elastic.dp._kernel_source({M}); do not edit."""',
        "import numba",
        "import numpy as np",
        "",
        "from pipeline.elastic.dp import _fix_cells, _landmark_row, _pass_intrinsic",
        "",
        *[f"_kpass{n} = _pass_intrinsic({M}, {n})" for n in range(len(passes))],
        *[f"_kpass{n}_store = _pass_intrinsic({M}, {n}, True)" for n in range(len(passes))],
        "",
        "",
        "@numba.njit(cache=True, nogil=True)",
        f"def sweep({args}, amax, lm_row, W, oinf):",
        "    nn = float(N0) * float(N1)",
        "    tv = np.empty(N1 + 2, dtype=np.float64)",
        f"    rowbuf = np.empty(N1 + {2 + _ROW_PAD}, dtype=np.float64)",
        "    best = np.empty(N1 + 2, dtype=np.float64)",
        f"    TV = np.empty(ma.shape[0] * {_LM_CHUNK}, dtype=np.float64)  # per-move values (landmark rows)",
        "    for i in range(1, N0 + 1):",
        "        # stored cells of row i outside [lo, hi] are unreachable: +inf",
        f"        o = (i + {M}) * W",
        "        for c in range(o, hbase[i + M] + lo[i]):",
        "            Hbuf[c] = np.inf",
        "        for c in range(hbase[i + M] + hi[i] + 1, o + W):",
        "            Hbuf[c] = np.inf",
        "        L = hi[i] - lo[i] + 1",
        "        # the trip count is rounded up to whole vectors (_ROW_PAD lanes), so the vector loop does all the",
        "        # work; the extra lanes read the rows' slack and are discarded",
        f"        n_vec = (L + {_ROW_PAD - 1}) // {_ROW_PAD}",
        f"        c0 = lo[i] - {M}",
        "        # moves with a > amax[i] (they would jump over an exact landmark node) read the +inf run of Hbuf",
        "        # at oinf as their sources",
        "        am = amax[i]",
    ]
    for r in range(1, M + 1):
        L.append(f"        og{r} = gbase[i - {r} + {M}] + c0")
        L.append(f"        oh{r} = hbase[i - {r} + {M}] + c0 if am >= {r} else oinf")
    L.append("        if lm_row[i]:")
    L.append("            # edges into this row can contain a theta0: every move's value, then the landmark terms, in")
    L.append(f"            # chunks of {_LM_CHUNK} cells (the values of all moves stay in the L1 cache)")
    L.append(f"            for xo in range(0, L, {_LM_CHUNK}):")
    L.append(f"                nv = min({_LM_CHUNK // _ROW_PAD}, n_vec - xo // {_ROW_PAD})")
    for n in range(len(passes)):
        L.append(f"                _kpass{n}_store(Gbuf, Hbuf, TV, ({offsets(n, ' + xo')}), nv, nn, {_LM_CHUNK})")
    L.append(f"                _landmark_row(i, TV, {_LM_CHUNK}, min({_LM_CHUNK}, L - xo), ma, mb, lo[i] + xo,")
    L.append("                              lt_P, lt_x, lt_y, lam, N1, rowbuf[xo:])")
    L.append("        else:")
    for n in range(len(passes)):
        L.append(f"            _kpass{n}(Gbuf, Hbuf, rowbuf, ({offsets(n, '')}), n_vec, nn)")
    L.append(f"        o = hbase[i + {M}] + lo[i]")
    L.append("        for x in range(L):")
    L.append("            Hbuf[o + x] = rowbuf[x]")
    L.append("        if symmetric:")
    L.append(f"            _fix_cells(i, {args}, tv, best)")
    return "\n".join(L) + "\n"


def _kernel_dir() -> Path:
    """Directory for the generated kernel modules (next to the numba cache when NUMBA_CACHE_DIR is set)."""
    cands = []
    if os.environ.get("NUMBA_CACHE_DIR"):
        cands.append(Path(os.environ["NUMBA_CACHE_DIR"]) / "elastic_dp_kernels")
    cands.append(Path.home() / ".cache" / "elastic-mocap" / "dp_kernels")
    cands.append(Path(tempfile.gettempdir()) / f"elastic-mocap-dp-kernels-{os.getuid()}")
    for d in cands:
        try:
            d.mkdir(parents=True, exist_ok=True)
            if os.access(d, os.W_OK):
                return d
        except OSError:
            continue
    raise RuntimeError(f"no writable directory for the generated DP kernels among {cands}")


def _load_numba_registries() -> None:
    """Import numba's lazily loaded implementation registries without its BLAS probe importing scipy.linalg.

    Why: the first call of any numba function in a process, cached or not, runs ``CPUContext.refresh()``, which
    imports ``numba.np.arraymath``; at import that module probes for BLAS (``_check_blas`` ->
    ``import scipy.linalg.cython_blas``), which imports all of scipy.linalg: 0.1-0.5 s of a retime process that
    otherwise never imports scipy. None of our kernels needs the probe's answer (it only selects the inner
    product that ``np.correlate`` / ``np.convolve`` compile to); np.dot in :func:`_band_gram` resolves the BLAS
    routine from scipy.linalg.cython_blas at its first call, at run time, independently of the probe. So the
    probe is made to fail fast (a ``None`` entry in sys.modules makes that one import raise ImportError without
    importing scipy), then the entry is removed again; the probe is left alone when scipy.linalg or numba's
    registries are already loaded (e.g. in batch workers, which import scipy.linalg for threadpoolctl). The
    refresh itself then runs here, once per process, with the cyclic GC paused (see below).
    """
    global _REGISTRIES_LOADED
    if _REGISTRIES_LOADED:
        return
    _REGISTRIES_LOADED = True
    # The registries create ~100 000 long-lived objects; the cyclic GC would scan the growing heap some 100
    # times meanwhile (0.05-0.07 s measured in a retime process), for no garbage: paused for this one step.
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        blas = "scipy.linalg.cython_blas"
        if not ("numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules or blas in sys.modules):
            sys.modules[blas] = None  # type: ignore[assignment]
            try:
                import numba.np.arraymath  # noqa: F401
            finally:
                if blas in sys.modules and sys.modules[blas] is None:
                    del sys.modules[blas]
        try:
            from numba.core.registry import cpu_target

            cpu_target.target_context.refresh()  # what the first kernel call (cache load or compile) does first
        except (ImportError, AttributeError):  # another numba layout: the first kernel call refreshes as usual
            pass
    finally:
        if gc_was_enabled:
            gc.enable()


_REGISTRIES_LOADED = False


@functools.lru_cache(maxsize=16)
def _fast_sweep(M: int) -> Callable[..., None]:
    """The generated ``sweep`` for stencil M, written once as a module file so numba can cache it on disk.

    The module name carries a hash of the generated source and of this file, so a change of either compiles
    afresh instead of loading a stale cache.
    """
    src = _kernel_source(M)
    tag = hashlib.sha1((src + Path(__file__).read_text()).encode()).hexdigest()[:16]
    name = f"elastic_dp_kernel_M{M}_{tag}"
    path = _kernel_dir() / f"{name}.py"
    if not path.exists() or path.read_text() != src:
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(src)
        os.replace(tmp, path)  # atomic: concurrent processes write identical content
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, path)
        assert spec is not None and spec.loader is not None
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod  # numba's cache rebuilds the function's environment by importing the module
        spec.loader.exec_module(mod)
    return sys.modules[name].sweep


@numba.njit(cache=True, nogil=True)
def _path_cross(q0, q1, path, N0, N1):
    """<q0, q1 * phi> for the path's piecewise-linear phi, by merging the breakpoints of every edge exactly.

    Independent of the DP tables: pieces are rebuilt per edge from integer breakpoints, dot products from q0, q1.
    """
    d = q0.shape[1]
    total = 0.0
    for e in range(path.shape[0] - 1):
        k = path[e, 0]
        l = path[e, 1]
        a = path[e + 1, 0] - k
        b = path[e + 1, 1] - l
        ab = a * b
        s = 0.0
        x0 = 0
        pa = 1  # next q0 breakpoint index (at pa * b)
        pb = 1  # next q1 breakpoint index (at pb * a)
        while x0 < ab:
            x1 = min(pa * b, pb * a)
            xm2 = x0 + x1
            u = k + xm2 // (2 * b)
            v = l + xm2 // (2 * a)
            dot = 0.0
            for c in range(d):
                dot += q0[u, c] * q1[v, c]
            s += (x1 - x0) * dot
            if pa * b == x1:
                pa += 1
            if pb * a == x1:
                pb += 1
            x0 = x1
        total += math.sqrt(ab / (float(N0) * float(N1))) * s / ab
    return total


#: Rows with landmark terms are evaluated in chunks of this many cells (a multiple of _ROW_PAD).
_LM_CHUNK = 64

#: Trip-count padding of the fast kernel's rows (a multiple of the compiler's vector width: 8 doubles in a
#: 512-bit vector). Every stored row has this many columns of slack to the right.
_ROW_PAD = 8

#: Row block of the banded Gram computation (one small BLAS product per block).
_GRAM_BLOCK = 16


@numba.njit(cache=True, nogil=True)
def _band_gram(q0, q1, c_lo, c_hi, gbase, Gbuf):
    """G[r, c] = <q0[r], q1[c]> for c in [c_lo[r], c_hi[r]], stored at Gbuf[gbase[r] + c].

    Blocks of rows share one BLAS product over the union of their column ranges (a few per cent of the grid
    on a band, at BLAS speed).
    """
    N0 = q0.shape[0]
    for r0 in range(0, N0, _GRAM_BLOCK):
        r1 = min(r0 + _GRAM_BLOCK, N0)
        cmin = c_lo[r0]
        cmax = c_hi[r0]
        for r in range(r0, r1):
            cmin = min(cmin, c_lo[r])
            cmax = max(cmax, c_hi[r])
        if cmax < cmin:
            continue
        blk = np.dot(q0[r0:r1], q1[cmin : cmax + 1].T)
        for r in range(r0, r1):
            o = gbase[r]
            for c in range(c_lo[r], c_hi[r] + 1):
                Gbuf[o + c] = blk[r - r0, c - cmin]


@numba.njit(cache=True, nogil=True)
def _sumsq(x):
    """Sum of squares with four interleaved partial sums (a fixed order, so deterministic; not latency-bound)."""
    n = x.shape[0]
    s0 = s1 = s2 = s3 = 0.0
    n4 = n - n % 4
    for t in range(0, n4, 4):
        s0 += x[t] * x[t]
        s1 += x[t + 1] * x[t + 1]
        s2 += x[t + 2] * x[t + 2]
        s3 += x[t + 3] * x[t + 3]
    for t in range(n4, n):
        s0 += x[t] * x[t]
    return (s0 + s1) + (s2 + s3)


@numba.njit(cache=True, nogil=True)
def _coarsen_srv(q, n_seg):
    """SRV of the curve of q (integrated exactly, c_{k+1} = c_k + |q_k| q_k / N) resampled piecewise-linearly
    at n_seg + 1 uniform nodes (the coarse levels of the banded mode)."""
    N, d = q.shape
    c = np.zeros((N + 1, d))
    for k in range(N):
        sp = math.sqrt(_sumsq(q[k])) / N
        for t in range(d):
            c[k + 1, t] = c[k, t] + sp * q[k, t]
    out = np.zeros((n_seg, d))
    prev = c[0].copy()
    cur = np.empty(d)
    v = np.empty(d)
    for m in range(1, n_seg + 1):
        x = m * N / n_seg
        idx = min(int(x), N - 1)
        f = x - idx
        for t in range(d):
            cur[t] = c[idx, t] * (1.0 - f) + c[idx + 1, t] * f
        for t in range(d):
            v[t] = (cur[t] - prev[t]) * n_seg
        nv = math.sqrt(_sumsq(v))
        if nv > 0.0:
            sc = 1.0 / math.sqrt(nv)
            for t in range(d):
                out[m - 1, t] = v[t] * sc
        for t in range(d):
            prev[t] = cur[t]
    return out


# --------------------------------------------------------------------------------------------------------------
# Grid geometry: cones, waypoints, bands
# --------------------------------------------------------------------------------------------------------------


def _ceil_div(x: np.ndarray | int, M: int) -> np.ndarray | int:
    return -((-x) // M)


def _cone(N0: int, N1: int, M: int, wps: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row i: the reachable j range [lo, hi] between consecutive waypoints, and the barrier row.

    A node (i, j) between waypoints (ia, ja) and (ib, jb) lies on a stencil path through both iff
    ceil((i - ia) / M) <= j - ja <= M (i - ia) and ceil((ib - i) / M) <= jb - j <= M (ib - i): every such
    offset is a sum of moves (1, b) or (a, 1) with 1 <= a, b <= M, all coprime, so the cone is exactly the set
    of usable cells.
    """
    lo = np.empty(N0 + 1, dtype=np.int64)
    hi = np.empty(N0 + 1, dtype=np.int64)
    barrier = np.zeros(N0 + 1, dtype=np.int64)
    lo[0] = hi[0] = 0
    for (ia, ja), (ib, jb) in zip(wps[:-1].tolist(), wps[1:].tolist(), strict=True):
        i = np.arange(ia + 1, ib + 1, dtype=np.int64)
        d1 = i - ia
        d2 = ib - i
        lo[ia + 1 : ib + 1] = np.maximum(ja + _ceil_div(d1, M), jb - M * d2)
        hi[ia + 1 : ib + 1] = np.minimum(ja + M * d1, jb - _ceil_div(d2, M))
        barrier[ia + 1 : ib + 1] = ia
    return lo, hi, barrier


def _check_waypoints(wps: np.ndarray, M: int, n0: int, n1: int) -> None:
    """Raise ValueError if some consecutive pair of path nodes needs an index slope outside [1/M, M]."""
    for (ia, ja), (ib, jb) in zip(wps[:-1].tolist(), wps[1:].tolist(), strict=True):
        di, dj = ib - ia, jb - ja
        if di < 1 or dj < 1 or dj > M * di or di > M * dj:
            if (ia, ja) == (0, 0) and (ib, jb) == (n0 - 1, n1 - 1):
                what = f"c0 has {n0} samples and c1 has {n1} samples ({n0 - 1} and {n1 - 1} segments)"
            else:
                what = (
                    f"between path nodes ({ia}, {ja}) and ({ib}, {jb}) of the grids of c0 ({n0} samples) "
                    f"and c1 ({n1} samples) there are {di} and {dj} segments"
                )
            raise ValueError(
                f"DP slope range infeasible: {what}, but the stencil M={M} only allows index slopes in "
                f"[1/{M}, {M}]; resample both curves to a common grid (DESIGN.md section 4, 'Working grid') "
                f"or use a larger M"
            )


def _waypoints(N0: int, N1: int, theta0: np.ndarray, theta1: np.ndarray, exact: bool) -> np.ndarray:
    """Path nodes the path must visit: (0, 0), the snapped exact landmarks, (N0, N1)."""
    pts = [(0, 0)]
    if exact:
        order = np.argsort(theta0, kind="stable")
        for p in order.tolist():
            pts.append((int(np.rint(theta0[p] * N0)), int(np.rint(theta1[p] * N1))))
    pts.append((N0, N1))
    out: list[tuple[int, int]] = []
    for p in pts:
        if not out or out[-1] != p:  # duplicates (e.g. a landmark snapped onto an end node) are one node
            out.append(p)
    return np.array(out, dtype=np.int64).reshape(-1, 2)


@dataclass
class _Problem:
    """One DP level: curves, grid sizes, landmarks and stencil tables."""

    q0: np.ndarray
    q1: np.ndarray
    theta0: np.ndarray
    theta1: np.ndarray
    lam: float
    M: int
    symmetric: bool
    exact: bool

    @property
    def N0(self) -> int:
        return self.q0.shape[0]

    @property
    def N1(self) -> int:
        return self.q1.shape[0]


def _landmark_arrays(pr: _Problem) -> tuple[np.ndarray, ...]:
    """Kernel landmark arrays (see :func:`_row_generic`); empty in exact mode (there lambda = infinity)."""
    N0, N1 = pr.N0, pr.N1
    if pr.exact or pr.theta0.size == 0 or pr.lam == 0.0:
        e_i = np.zeros(0, dtype=np.int64)
        e_f = np.zeros(0, dtype=np.float64)
        return np.zeros(N0 + 1, dtype=np.int64), e_f, e_f, e_i, e_f, e_f
    th0, th1 = pr.theta0, pr.theta1
    # t-landmarks with theta0 > 0, by the segment g whose interval (t_g, t_{g+1}] contains theta0
    mask = th0 > 0.0
    order = np.argsort(th0, kind="stable")
    order = order[mask[order]]
    seg = np.clip(np.ceil(th0[order] * N0).astype(np.int64) - 1, 0, N0 - 1)
    lt_P = np.searchsorted(seg, np.arange(N0 + 1), side="left").astype(np.int64)
    lt_x = np.ascontiguousarray(th0[order] * N0)
    lt_y = np.ascontiguousarray(th1[order])
    if pr.symmetric:
        mask1 = th1 > 0.0
        ls_seg = np.clip(np.ceil(th1[mask1] * N1).astype(np.int64) - 1, 0, N1 - 1)
        ls_x = np.ascontiguousarray(th1[mask1] * N1)
        ls_y = np.ascontiguousarray(th0[mask1])
    else:
        ls_seg = np.zeros(0, dtype=np.int64)
        ls_x = ls_y = np.zeros(0, dtype=np.float64)
    return lt_P, lt_x, lt_y, ls_seg, ls_x, ls_y


def _storage(lo: np.ndarray, hi: np.ndarray, M: int, extra: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Stored column range of every padded row -M .. N0 (+ ``extra`` - 1 rows): [S_lo, S_hi] covers the columns
    [lo[i'] - M, hi[i']] that its reader rows i' = i+1 .. i+M (fast kernel views) and the row itself use."""
    N0 = lo.shape[0] - 1
    i = np.arange(-M, N0 + extra, dtype=np.int64)
    s_lo = lo[np.clip(i + 1, 1, N0)] - M
    s_hi = hi[np.clip(i + M, 0, N0)]
    own = (i >= 0) & (i <= N0)
    s_lo[own] = np.minimum(s_lo[own], lo[i[own]])
    s_hi[own] = np.maximum(s_hi[own], hi[i[own]])
    return s_lo, s_hi, int(np.max(s_hi - s_lo + 1))


def _row_move_split(N0: int, M: int, barrier: np.ndarray, lt_P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row i: amax[i], the largest a of a move into row i that the kernel may take, and lm_row[i].

    A move (a, b) into row i starts on row k = i - a; it is excluded when k < barrier[i] (it would jump over an
    exact landmark node). lm_row[i] = 1 when some edge into row i can contain a theta0, i.e. when a t-landmark
    lies in a segment g with i - M <= g <= i - 1: there the moves' values get the landmark terms
    (:func:`_landmark_row`).
    """
    rows = np.arange(N0 + 1, dtype=np.int64)
    amax = np.minimum(M, rows - barrier)
    lm_row = (lt_P - lt_P[np.maximum(rows - M, 0)]) > 0
    return np.ascontiguousarray(amax, dtype=np.int64), lm_row.astype(np.int8)


#: Full-grid G and H buffers up to this size are kept per thread and reused by the next call: touching fresh
#: memory costs page faults (about 2.5 ms for the two 8 MB buffers at n = 1000, a tenth of the DP).
_SCRATCH_MAX_BYTES = 32 * 2**20

_SCRATCH = threading.local()


def _scratch(key: str, n: int) -> np.ndarray:
    """An uninitialised float64 buffer of n elements; the same memory on the next call from this thread
    (the caller initialises what it reads; nothing returned to the user refers to it)."""
    cache = _SCRATCH.__dict__
    buf = cache.get(key)
    if buf is None or buf.shape[0] < n:
        buf = np.empty(n, dtype=np.float64)
        if n * 8 <= _SCRATCH_MAX_BYTES:
            cache[key] = buf
        else:
            cache.pop(key, None)
    return buf[:n]


def _run(pr: _Problem, lo: np.ndarray, hi: np.ndarray, barrier: np.ndarray, band: bool) -> tuple[np.ndarray, int]:
    """One DP over the rows' j ranges [lo, hi]; returns (path, cells). G is dense (BLAS) unless ``band``."""
    N0, N1, M = pr.N0, pr.N1, pr.M
    ma, mb, pstart, pdu, pdv, pw = _piece_tables(M)
    coefs = -2.0 * np.sqrt((ma * mb).astype(np.float64) / (float(N0) * float(N1)))
    cells = int(np.sum(hi - lo + 1))
    if band:
        s_lo, s_hi, W = _storage(lo, hi, M, extra=1)
        g_lo, g_hi, WG = _storage(lo, hi, M, extra=0)
        gbase = np.arange(N0 + M, dtype=np.int64) * WG - g_lo
        Gbuf = np.zeros((N0 + M) * WG + _ROW_PAD + WG, dtype=np.float64)  # slack for the padded trip counts
        gb = np.ascontiguousarray(gbase[M:])
        c_lo = np.maximum(g_lo[M:], 0)
        c_hi = np.minimum(g_hi[M:], N1 - 1)
        _band_gram(pr.q0, pr.q1, c_lo, c_hi, gb, Gbuf)
    else:
        # full grid: every row stores columns -M .. N1 + _ROW_PAD (the padded lanes' reads stay in the row);
        # G from one BLAS call into the padded buffer
        s_lo = np.full(N0 + M + 1, -M, dtype=np.int64)
        W = N1 + M + 1 + _ROW_PAD
        WG = N1 + M + 1 + _ROW_PAD
        Gp = _scratch("G", (N0 + M) * WG).reshape(N0 + M, WG)
        Gp[:M] = 0.0
        Gp[:, :M] = 0.0
        Gp[:, M + N1 :] = 0.0
        np.matmul(pr.q0, pr.q1.T, out=Gp[M:, M : M + N1])  # BLAS writes straight into the padded buffer
        Gbuf = Gp.reshape(-1)
        gbase = np.arange(N0 + M, dtype=np.int64) * WG + M
    hbase = np.arange(N0 + M + 1, dtype=np.int64) * W - s_lo
    # after the rows: a run of +inf, the sources of the moves that the fast kernel must not take (see sweep)
    n_inf = W + 2 * _ROW_PAD + 2 * M + 2
    if band:
        # trip counts are padded to _ROW_PAD lanes, whose reads must see defined values
        oinf = (N0 + M + 1) * W + _ROW_PAD + W
        Hbuf = np.full(oinf + n_inf, np.inf)
    else:
        oinf = (N0 + M + 1) * W
        Hbuf = _scratch("H", oinf + n_inf)
        Hbuf[: (M + 1) * W] = np.inf  # padding rows and row 0; the sweep fills each later row's margins
        Hbuf[oinf:] = np.inf
    Hbuf[hbase[M]] = 0.0  # start node (0, 0)
    lm = _landmark_arrays(pr)
    lt_P = lm[0]
    amax, lm_row = _row_move_split(N0, M, barrier, lt_P)
    lam = float(pr.lam if not pr.exact else 0.0)
    args = (N0, N1, M, ma, mb, pstart, pdu, pdv, pw, coefs, Gbuf, gbase, Hbuf, hbase, lo, hi, barrier,
            *lm, lam, bool(pr.symmetric))  # fmt: skip
    _fast_sweep(M)(*args, amax, lm_row, W, oinf)
    path = _traceback(*args, _move_order(M))
    return path, cells


# --------------------------------------------------------------------------------------------------------------
# Coarse-to-fine
# --------------------------------------------------------------------------------------------------------------


def _band_rows(centre: np.ndarray, w: int, clo: np.ndarray, chi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row ranges of a band of +-w cells around the monotone curve j = centre(i), inside the cone."""
    N0 = centre.shape[0] - 1
    prev = centre[np.maximum(np.arange(N0 + 1) - 1, 0)]
    nxt = centre[np.minimum(np.arange(N0 + 1) + 1, N0)]
    lo = np.floor(prev).astype(np.int64) - w
    hi = np.ceil(nxt).astype(np.int64) + w
    lo = np.minimum(np.maximum(lo, clo), chi)
    hi = np.maximum(np.minimum(hi, chi), clo)
    hi = np.maximum(hi, lo)
    return lo, hi


def _solve_banded(
    pr: _Problem, w0: int, log: Callable[[str], None] | None
) -> tuple[np.ndarray, int, int]:
    """Coarse-to-fine: halve until both grids have <= COARSE_MAX_NODES nodes, solve fully, refine in bands."""
    levels = [pr]
    while max(levels[-1].N0, levels[-1].N1) + 1 > COARSE_MAX_NODES:
        cur = levels[-1]
        n0c, n1c = (cur.N0 + 1) // 2, (cur.N1 + 1) // 2
        if n0c < 1 or n1c < 1:
            break
        try:
            _check_waypoints(_waypoints(n0c, n1c, pr.theta0, pr.theta1, pr.exact), pr.M, n0c + 1, n1c + 1)
        except ValueError:
            break  # the coarse grid cannot express the path (e.g. close exact landmarks): solve fully here
        levels.append(
            _Problem(_coarsen_srv(cur.q0, n0c), _coarsen_srv(cur.q1, n1c), pr.theta0, pr.theta1, pr.lam,
                     pr.M, pr.symmetric, pr.exact)
        )  # fmt: skip
    top = levels[-1]
    wps = _waypoints(top.N0, top.N1, pr.theta0, pr.theta1, pr.exact)
    lo, hi, barrier = _cone(top.N0, top.N1, pr.M, wps)
    path, cells = _run(top, lo, hi, barrier, band=False)
    w = w0
    for lev in reversed(levels[:-1]):
        prev_N0, prev_N1 = path[-1, 0], path[-1, 1]
        t_prev = path[:, 0] / prev_N0
        s_prev = path[:, 1] / prev_N1
        centre = np.interp(np.arange(lev.N0 + 1) / lev.N0, t_prev, s_prev) * lev.N1
        wps = _waypoints(lev.N0, lev.N1, pr.theta0, pr.theta1, pr.exact)
        clo, chi, barrier = _cone(lev.N0, lev.N1, pr.M, wps)
        w = w0
        while True:
            lo, hi = _band_rows(centre, w, clo, chi)
            new_path, c = _run(lev, lo, hi, barrier, band=True)
            cells += c
            full = bool(np.all(lo == clo) and np.all(hi == chi))
            if new_path.shape[0] > 0:
                pi, pj = new_path[:, 0], new_path[:, 1]
                touch = np.any(((pj == lo[pi]) & (lo[pi] > clo[pi])) | ((pj == hi[pi]) & (hi[pi] < chi[pi])))
                if not touch or full:
                    break
                why = "the path touches the band's edge"
            else:
                if full:
                    raise RuntimeError("no stencil path inside the full cone; this is a bug")
                why = "no path inside the band"
            if log is not None:
                log(f"banded DP at {lev.N0 + 1}x{lev.N1 + 1}: {why} (w={w}); widening to {2 * w}")
            w *= 2
        path = new_path
    return path, cells, w


# --------------------------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------------------------


def dp_warp(
    q0: np.ndarray,
    q1: np.ndarray,
    theta0: Sequence[float] | np.ndarray = (),
    theta1: Sequence[float] | np.ndarray = (),
    lam: float = 0.0,
    M: int = 6,
    symmetric: bool = False,
    exact: bool = False,
    band: str | int | None = "auto",
    log: Callable[[str], None] | None = None,
) -> DPResult:
    """Globally optimal stencil warp of the landmark energy (eq. 3.1) or E_sym (section 2.6) by DP (eqs. 5.1-5.3).

    Parameters
    ----------
    q0 : (n0 - 1, d) SRV of c0, piecewise constant on the uniform grid t_i = i / (n0 - 1).
    q1 : (n1 - 1, d) SRV of c1 on s_j = j / (n1 - 1).
    theta0, theta1 : (K,) landmark times in [0, 1] (subframe allowed) on c0 and c1.
    lam : landmark weight lambda >= 0 (see ``energy.landmark_lambda``); ignored when ``exact``.
    M : stencil size, moves (a, b) coprime with 1 <= a, b <= M (1 <= M <= MAX_M; each M compiles its own
        generated kernel once, a few seconds, cached on disk).
    symmetric : minimise E_sym (adds lam (phi^-1(theta1_i) - theta0_i)^2).
    exact : lambda = infinity. Rule: landmark i is snapped to the grid node
        (round(theta0_i (n0 - 1)), round(theta1_i (n1 - 1))) and the path is constrained to pass through
        every snapped node (the DP runs on each landmark interval, in one sweep with barriers);
        the snapping residuals phi(theta0_i) - theta1_i (at most half a frame on each side) are reported in
        ``residuals``. The landmark part of the energy is reported as 0.
    band : "auto" (banded when n0 * n1 > AUTO_BAND_CELLS, reported via ``log``/logging and ``banded``),
        an int band half-width w (force banded), or None (force the full grid).
    log : optional callback for messages (automatic banding, band widening).

    Returns
    -------
    DPResult. The energy is recomputed along the optimal path exactly (not read from the DP table).

    Raises
    ------
    ValueError : bad shapes, NaN, landmarks outside [0, 1], or a slope range the stencil cannot express
        (the message names both sample counts).
    """
    t_start = time.perf_counter()
    q0, q1 = check_srv_pair(q0, q1)  # copies: the caller's arrays are never touched
    th0, th1 = check_landmarks(theta0, theta1)
    coprime_stencil(M)  # validates M
    if M > MAX_M:
        raise ValueError(f"M={M} is above MAX_M={MAX_M} (the generated kernel's size and compile time grow as M^3)")
    lam = float(lam)
    if not exact and (not math.isfinite(lam) or lam < 0.0):
        raise ValueError(f"lam must be finite and >= 0 (use exact=True for lambda = infinity), got {lam}")
    n0, n1 = q0.shape[0] + 1, q1.shape[0] + 1
    N0, N1 = n0 - 1, n1 - 1
    _check_waypoints(np.array([[0, 0], [N0, N1]], dtype=np.int64), M, n0, n1)
    wps = _waypoints(N0, N1, th0, th1, exact)
    if exact:
        _check_waypoints(wps, M, n0, n1)
    if band == "auto":
        banded = n0 * n1 > AUTO_BAND_CELLS
        w0 = DEFAULT_BAND_WIDTH
        if banded:
            msg = (f"dp_warp: {n0}x{n1} = {n0 * n1} cells > {AUTO_BAND_CELLS}: using the coarse-to-fine banded DP "
                   f"(w={w0}); pass band=None for the full grid")  # fmt: skip
            _LOG.info(msg)
            if log is not None:
                log(msg)
    elif band is None:
        banded, w0 = False, 0
    elif isinstance(band, int | np.integer) and not isinstance(band, bool) and band >= 1:
        banded, w0 = True, int(band)
    else:
        raise ValueError(f"band must be 'auto', None or a positive int, got {band!r}")

    pr = _Problem(q0, q1, th0, th1, lam, int(M), bool(symmetric), bool(exact))
    _load_numba_registries()  # before the first kernel call (see there)
    if banded:
        path, cells, w_final = _solve_banded(pr, w0, log)
    else:
        lo, hi, barrier = _cone(N0, N1, M, wps)
        path, cells = _run(pr, lo, hi, barrier, band=False)
        w_final = None
    if path.shape[0] == 0:
        raise RuntimeError("DP found no path although the slope range is feasible; this is a bug")

    # energy of the returned warp, recomputed from q0, q1 and phi
    t_nodes = path[:, 0] / N0
    s_nodes = path[:, 1] / N1
    phi = np.interp(np.arange(n0) / N0, t_nodes, s_nodes)
    phi[0], phi[-1] = 0.0, 1.0
    norms = float(np.einsum("ij,ij->", q0, q0) / N0 + np.einsum("ij,ij->", q1, q1) / N1)
    data = norms - 2.0 * float(_path_cross(q0, q1, path, N0, N1))
    res = np.interp(th0, t_nodes, s_nodes) - th1
    res_inv = np.interp(th1, s_nodes, t_nodes) - th0
    if exact:
        landmark = 0.0
    else:
        landmark = lam * float(np.sum(res * res))
        if symmetric:
            landmark += lam * float(np.sum(res_inv * res_inv))
    return DPResult(
        phi=phi,
        energy=data + landmark,
        data=data,
        landmark=landmark,
        path=path,
        banded=banded,
        cells=cells,
        seconds=time.perf_counter() - t_start,
        residuals=res,
        residuals_inverse=res_inv,
        band_width=w_final,
    )
