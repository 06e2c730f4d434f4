"""Exact dynamic programme for the landmark energy on the grid of a coprime stencil (docs/design.md section 4).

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
consecutive exact landmark nodes. The fast sweep is generated per M (:mod:`pipeline.elastic.dp_sweep`): each loop
body evaluates a group of moves at once, so a G cell that several moves read is loaded once, and equal-weight
pieces are summed before scaling. On every row the sweep evaluates the moves a <= amax[i] (:func:`_row_move_split`;
the others read +inf sources, so moves that would jump over an exact landmark node are excluded). On the rows whose
edges can contain a theta0 (a landmark in one of the M segments before the row) the passes store every move's value
and :func:`dp_kernels._landmark_row` adds the landmark terms before the minimum; in E_sym the columns next to a
theta1 are recomputed by :func:`dp_kernels._row_generic` (per-move loops with every term). On the full grid G is
computed in blocks of GRAM_ROWS rows just before the sweep reaches them, into a window of M + GRAM_ROWS + 1 rows
(:func:`_sweep_full_grid`), and H stores each row's cone columns only (:func:`_h_layout`); both buffers are reused
per thread (:func:`_scratch`). The traceback re-evaluates the moves at each path node, their G cells from q0 and q1
(no predecessor table, no Gram matrix). Plain float64 (no fast-math), one thread: bitwise reproducible on a given
CPU. The stencil and its piece table are :mod:`pipeline.elastic.stencil`'s; the kernels are plain numba functions
(:mod:`pipeline.elastic.dp_kernels`, :mod:`pipeline.elastic.dp_sweep`) kept in numba's on-disk cache.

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

import logging
import math
import mmap
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.timing import Stopwatch

from . import dp_kernels
from .dp_sweep import sweep
from .energy import check_landmarks, check_srv_pair
from .stencil import ROW_PAD, coprime_stencil, move_index, move_order, piece_tables

__all__ = [
    "AUTO_BAND_CELLS",
    "COARSE_MAX_NODES",
    "DEFAULT_BAND_WIDTH",
    "MAX_M",
    "DPResult",
    "FreeCells",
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
                f"[1/{M}, {M}]; resample both curves to a common grid (docs/design.md section 4, 'Working grid') "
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
        result: int = self.q0.shape[0]
        return result

    @property
    def N1(self) -> int:
        result: int = self.q1.shape[0]
        return result


def _landmark_arrays(pr: _Problem) -> tuple[np.ndarray, ...]:
    """Kernel landmark arrays (see :func:`dp_kernels._row_generic`); empty in exact mode (there lambda = infinity)."""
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


def _h_layout(lo: np.ndarray, hi: np.ndarray, M: int) -> tuple[np.ndarray, np.ndarray]:
    """Where the DP table's rows live in Hbuf: (hstart, hbase), row i (i = -M .. N0) stored at
    Hbuf[hstart[i + M] : hstart[i + M + 1]], its cell j at Hbuf[hbase[i + M] + j].

    Each row stores only the columns [S_lo, S_hi] that it and its reader rows use (:func:`_storage`), one row after
    the other. Why not whole rows (issue 27): on the full grid the cone of slopes [1/M, M] is about 3/4 of the
    rectangle (M = 7), and every megabyte a process touches for the first time costs page faults (about 0.6 ms
    on the 2-core machine of docs/design.md section 7). The padded lanes of a row's last vector read on into
    the next row's cells (or the +inf run after the last row); their values are discarded.
    """
    s_lo, s_hi, _ = _storage(lo, hi, M, extra=1)
    hstart = np.zeros(s_lo.shape[0] + 1, dtype=np.int64)
    np.cumsum(s_hi - s_lo + 1, out=hstart[1:])
    return hstart, hstart[:-1] - s_lo


def _row_move_split(N0: int, M: int, barrier: np.ndarray, lt_P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row i: amax[i], the largest a of a move into row i that the kernel may take, and lm_row[i].

    A move (a, b) into row i starts on row k = i - a; it is excluded when k < barrier[i] (it would jump over an
    exact landmark node). lm_row[i] = 1 when some edge into row i can contain a theta0, i.e. when a t-landmark
    lies in a segment g with i - M <= g <= i - 1: there the moves' values get the landmark terms
    (:func:`dp_kernels._landmark_row`).
    """
    rows = np.arange(N0 + 1, dtype=np.int64)
    amax = np.minimum(M, rows - barrier)
    lm_row = (lt_P - lt_P[np.maximum(rows - M, 0)]) > 0
    return np.ascontiguousarray(amax, dtype=np.int64), lm_row.astype(np.int8)


#: Full-grid G and H buffers up to this size are kept per thread and reused by the next call: touching fresh
#: memory costs page faults (about 0.6 ms per MB on the 2-core machine of docs/design.md section 7; at n = 1000,
#: M = 7 the H table on the cone is 6 MB, the G window 0.6 MB).
_SCRATCH_MAX_BYTES = 32 * 2**20

#: Rows of G per BLAS product in the full-grid sweep (:func:`_sweep_full_grid`).
GRAM_ROWS = 64

_SCRATCH = threading.local()


def _small_pages(n: int) -> np.ndarray:
    """n float64 of fresh anonymous memory in ordinary pages (zeros).

    Not ``np.empty``: numpy advises the kernel to back an array of 4 MB or more with transparent huge pages
    (``madvise(MADV_HUGEPAGE)``), and where THP is in ``madvise`` mode the first touch of such memory may stall
    on the compaction that finds free 2 MB pages. That stall made the first full-size DP of a process (n = 1000:
    then two 8 MB buffers) take 45-55 ms of CPU against 13 ms for the next calls (issue 27). Same memory, same
    values: the results are unchanged.
    """
    try:
        mem = mmap.mmap(-1, max(n, 1) * 8, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    except (AttributeError, OSError, TypeError, ValueError):  # no anonymous mmap flags (Windows): numpy's memory
        return np.empty(n, dtype=np.float64)
    return np.frombuffer(mem, dtype=np.float64, count=n)


def _scratch(key: str, n: int) -> np.ndarray:
    """An uninitialised float64 buffer of n elements; the same memory on the next call from this thread
    (the caller initialises what it reads; nothing returned to the user refers to it)."""
    cache = _SCRATCH.__dict__
    buf = cache.get(key)
    if buf is None or buf.shape[0] < n:
        buf = _small_pages(n)
        if n * 8 <= _SCRATCH_MAX_BYTES:
            cache[key] = buf
        else:
            cache.pop(key, None)
    return buf[:n]


@dataclass(frozen=True)
class FreeCells:
    """Start and end cells of a free-end DP (:mod:`pipeline.elastic.dp_free`) with their values.

    Attributes
    ----------
    row0 : (J,) start values H(0, j) of the start cells (0, j), j = 0 .. J - 1.
    col0 : (I,) start values H(i, 0) of the start cells (i, 0), i = 1 .. I - 1 (col0[0] is unused: row0[0]).
    end_row : (J',) values added to H(N0, j) at the end cells (N0, j), j = N1 - J' + 1 .. N1.
    end_col : (I',) values added to H(i, N1) at the end cells (i, N1), i = N0 - I' + 1 .. N0.
    """

    row0: np.ndarray
    col0: np.ndarray
    end_row: np.ndarray
    end_col: np.ndarray


def _gram_blocks(N0: int) -> list[tuple[int, int]]:
    """The full-grid sweep's row blocks [i_from, i_to) over rows 1 .. N0, :data:`GRAM_ROWS` rows each.

    A last block of a single row is merged into the one before: numpy computes a one-row product by BLAS's
    matrix-vector kernel, whose sums can differ in the last bits from the matrix-matrix kernel that computes
    every other block (and computed the whole Gram matrix at once before issue 27).
    """
    starts = list(range(1, N0 + 1, GRAM_ROWS))
    if len(starts) > 1 and N0 + 1 - starts[-1] == 1:
        starts.pop()
    return list(zip(starts, [*starts[1:], N0 + 1], strict=True))


def _sweep_full_grid(pr: _Problem, args: tuple[Any, ...], tail: tuple[Any, ...]) -> None:
    """The full-grid sweep in row blocks, each block's G rows computed just before it into a window of rows.

    Row i reads the G rows i - M .. i - 1 only, so a block of rows [i0, i1) needs the rows i0 - 1 - M .. i1 - 2:
    the M rows kept from the block before (zeros above row 0) and the new rows i0 - 1 .. i1 - 2 from one BLAS
    product. ``gbase`` (the kernel's row offsets into G, ``args[11]``) points each block's rows into the window.
    Why a window and not the whole Gram matrix (issue 27): at n = 1000 the whole matrix is 8 MB of memory that
    the first call of a process touches for the first time (page faults: about 5 ms of a 20 ms DP); the window
    is (M + GRAM_ROWS + 1) rows, and its rows are still in the cache when the sweep reads them. Same values: a
    row block of a BLAS product is the same sums as those rows of the whole product (numpy's matmul; one-row
    blocks excluded, :func:`_gram_blocks`).
    """
    N0, N1, M = pr.N0, pr.N1, pr.M
    WG = N1 + M + 1 + ROW_PAD  # every row stores columns -M .. N1 + ROW_PAD (the padded lanes' reads stay in it)
    blocks = _gram_blocks(N0)
    rows = M + max(i1 - i0 for i0, i1 in blocks)
    Gw = _scratch("G", rows * WG).reshape(rows, WG)
    Gw[:M] = 0.0  # the rows above row 0
    Gw[:, :M] = 0.0
    Gw[:, M + N1 :] = 0.0
    gbase = args[11]
    kernel = sweep(M)
    n_prev = 0
    for i0, i1 in blocks:
        if n_prev:
            Gw[:M] = Gw[n_prev : n_prev + M]  # the previous block's last M rows: G rows i0 - 1 - M .. i0 - 2
        n_new = i1 - i0
        np.matmul(pr.q0[i0 - 1 : i1 - 1], pr.q1.T, out=Gw[M : M + n_new, M : M + N1])  # BLAS writes in place
        r = np.arange(i0 - 1 - M, i1 - 1, dtype=np.int64)  # window row w holds G row i0 - 1 - M + w
        gbase[r + M] = (r - (i0 - 1 - M)) * WG + M
        kernel(*args[:10], Gw.reshape(-1), *args[11:], *tail, i0, i1)
        n_prev = n_new


def _run(
    pr: _Problem, lo: np.ndarray, hi: np.ndarray, barrier: np.ndarray, band: bool, free: FreeCells | None = None
) -> tuple[np.ndarray, int, float]:
    """One DP over the rows' j ranges [lo, hi]; returns (path, cells, value of the path's end). G comes from BLAS
    in row blocks (:func:`_sweep_full_grid`) unless ``band``. ``free`` (full grid only): the start cells and their
    values, the end cells and their added values; the path ends at the end cell of least value (fixed ends: from
    (0, 0) at 0 to (N0, N1))."""
    N0, N1, M = pr.N0, pr.N1, pr.M
    ma, mb, pstart, pdu, pdv, pw, _ = piece_tables(M)
    coefs = -2.0 * np.sqrt((ma * mb).astype(np.float64) / (float(N0) * float(N1)))
    cells = int(np.sum(hi - lo + 1))
    if band:
        g_lo, g_hi, WG = _storage(lo, hi, M, extra=0)
        gbase = np.arange(N0 + M, dtype=np.int64) * WG - g_lo
        Gbuf = np.zeros((N0 + M) * WG + ROW_PAD + WG, dtype=np.float64)  # slack for the padded trip counts
        gb = np.ascontiguousarray(gbase[M:])
        c_lo = np.maximum(g_lo[M:], 0)
        c_hi = np.minimum(g_hi[M:], N1 - 1)
        dp_kernels._band_gram(pr.q0, pr.q1, c_lo, c_hi, gb, Gbuf)
    else:
        gbase = np.zeros(N0 + M, dtype=np.int64)  # G is a window of rows (_sweep_full_grid)
        Gbuf = np.zeros(0, dtype=np.float64)
    hstart, hbase = _h_layout(lo, hi, M)
    # after the rows: a run of +inf, the sources of the moves that the fast kernel must not take (see sweep), also
    # read by the padded lanes of the last rows
    oinf = int(hstart[-1])
    n_inf = int(np.max(hi - lo)) + 1 + 2 * ROW_PAD + 2 * M + 2
    if band:
        Hbuf = np.full(oinf + n_inf, np.inf)
    else:
        Hbuf = _scratch("H", oinf + n_inf)
        Hbuf[: hstart[M + 1]] = np.inf  # padding rows and row 0; the sweep fills each later row's margins
        Hbuf[oinf:] = np.inf
    Hbuf[hbase[M]] = 0.0  # start node (0, 0)
    hcol = np.zeros(0, dtype=np.float64)
    if free is not None:
        if band:
            raise ValueError("free ends run on the full grid")
        Hbuf[hbase[M] : hbase[M] + free.row0.shape[0]] = free.row0  # start cells (0, j)
        hcol = np.ascontiguousarray(free.col0, dtype=np.float64)  # start cells (i, 0), set by the sweep
    lm = _landmark_arrays(pr)
    lt_P = lm[0]
    amax, lm_row = _row_move_split(N0, M, barrier, lt_P)
    lam = float(pr.lam if not pr.exact else 0.0)
    sym = bool(pr.symmetric)
    args: tuple[Any, ...] = (N0, N1, M, ma, mb, pstart, pdu, pdv, pw, coefs, Gbuf, gbase, Hbuf, hbase, lo, hi,
                             barrier, *lm, lam, sym)  # fmt: skip
    tail = (amax, lm_row, hstart, oinf, hcol)
    if band:
        sweep(M)(*args, *tail, 1, N0 + 1)
    else:
        _sweep_full_grid(pr, args, tail)
    i_end, j_end, end_value = _path_end(N0, N1, M, Hbuf, hbase, lo, hi, free)
    traceback: Callable[..., np.ndarray] = dp_kernels._traceback
    path = traceback(N0, N1, M, ma, mb, pstart, pdu, pdv, pw, coefs, pr.q0, pr.q1, Hbuf, hbase, lo, hi, barrier,
                     *lm, lam, sym, move_order(M), i_end, j_end)  # fmt: skip
    return path, cells, end_value


def _path_end(
    N0: int, N1: int, M: int, Hbuf: np.ndarray, hbase: np.ndarray, lo: np.ndarray, hi: np.ndarray,
    free: FreeCells | None,
) -> tuple[int, int, float]:
    """(i, j, value) of the path's end: (N0, N1) with fixed ends, else the end cell of least value (H plus its
    added value, +inf outside the rows' ranges [lo, hi], which are not stored; ties: the first of the end row, then
    of the end column, so the choice is deterministic)."""
    if free is None:
        return N0, N1, float(Hbuf[hbase[N0 + M] + N1])
    jr = np.arange(N1 - free.end_row.shape[0] + 1, N1 + 1)
    ic = np.arange(N0 - free.end_col.shape[0] + 1, N0 + 1)
    h_row = np.where((jr >= lo[N0]) & (jr <= hi[N0]), Hbuf[hbase[N0 + M] + np.clip(jr, lo[N0], hi[N0])], np.inf)
    h_col = np.where((lo[ic] <= N1) & (N1 <= hi[ic]), Hbuf[hbase[ic + M] + np.clip(N1, lo[ic], hi[ic])], np.inf)
    v_row = h_row + free.end_row
    v_col = h_col + free.end_col
    if v_row.size and (not v_col.size or v_row.min() <= v_col.min()):
        i_end, j_end = N0, int(jr[int(np.argmin(v_row))])
    else:
        i_end, j_end = int(ic[int(np.argmin(v_col))]), N1
    end_value = float(min(v_row.min() if v_row.size else np.inf, v_col.min() if v_col.size else np.inf))
    return i_end, j_end, end_value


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
        coarsen = dp_kernels._coarsen_srv
        levels.append(
            _Problem(coarsen(cur.q0, n0c), coarsen(cur.q1, n1c), pr.theta0, pr.theta1, pr.lam, pr.M, pr.symmetric,
                     pr.exact)
        )  # fmt: skip
    top = levels[-1]
    wps = _waypoints(top.N0, top.N1, pr.theta0, pr.theta1, pr.exact)
    lo, hi, barrier = _cone(top.N0, top.N1, pr.M, wps)
    path, cells, _ = _run(top, lo, hi, barrier, band=False)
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
            new_path, c, _ = _run(lev, lo, hi, barrier, band=True)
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
    M : stencil size, moves (a, b) coprime with 1 <= a, b <= M (1 <= M <= MAX_M). Each M has its own generated
        sweep, compiled by numba at its first use (seconds; then loaded from numba's disk cache). ``make install``
        warms the cache for the configs' stencils (:mod:`pipeline.elastic.warm`).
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
    clock = Stopwatch()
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
    banded, w0 = _band_choice(band, n0, n1, log)

    pr = _Problem(q0, q1, th0, th1, lam, int(M), bool(symmetric), bool(exact))
    if banded:
        path, cells, w_final = _solve_banded(pr, w0, log)
    else:
        lo, hi, barrier = _cone(N0, N1, M, wps)
        path, cells, _ = _run(pr, lo, hi, barrier, band=False)
        w_final = None
    if path.shape[0] == 0 or path[0, 0] != 0 or path[0, 1] != 0:
        raise RuntimeError("DP found no path although the slope range is feasible; this is a bug")

    phi, data, landmark, res, res_inv = _path_energy(q0, q1, path, th0, th1, lam, int(M), bool(symmetric),
                                                     bool(exact))
    return DPResult(
        phi=phi,
        energy=data + landmark,
        data=data,
        landmark=landmark,
        path=path,
        banded=banded,
        cells=cells,
        seconds=clock.seconds,
        residuals=res,
        residuals_inverse=res_inv,
        band_width=w_final,
    )


def _band_choice(band: str | int | None, n0: int, n1: int, log: Callable[[str], None] | None) -> tuple[bool, int]:
    """(banded?, starting band half-width) from :func:`dp_warp`'s ``band`` (the automatic choice is logged)."""
    if band == "auto":
        banded = n0 * n1 > AUTO_BAND_CELLS
        w0 = DEFAULT_BAND_WIDTH
        if banded:
            msg = (f"dp_warp: {n0}x{n1} = {n0 * n1} cells > {AUTO_BAND_CELLS}: using the coarse-to-fine banded DP "
                   f"(w={w0}); pass band=None for the full grid")  # fmt: skip
            _LOG.info(msg)
            if log is not None:
                log(msg)
        return banded, w0
    if band is None:
        return False, 0
    if isinstance(band, int | np.integer) and not isinstance(band, bool) and band >= 1:
        return True, int(band)
    raise ValueError(f"band must be 'auto', None or a positive int, got {band!r}")


def _path_energy(
    q0: np.ndarray, q1: np.ndarray, path: np.ndarray, th0: np.ndarray, th1: np.ndarray, lam: float, M: int,
    symmetric: bool, exact: bool,
) -> tuple[np.ndarray, float, float, np.ndarray, np.ndarray]:
    """The returned warp's node values and energy, recomputed from q0, q1 and the path (not read from the DP
    table): (phi, data, landmark, residuals, inverse residuals); the landmark part is 0 with exact landmarks."""
    N0, N1 = q0.shape[0], q1.shape[0]
    t_nodes = path[:, 0] / N0
    s_nodes = path[:, 1] / N1
    phi = np.interp(np.arange(N0 + 1) / N0, t_nodes, s_nodes)
    phi[0], phi[-1] = 0.0, 1.0
    norms = float(np.einsum("ij,ij->", q0, q0) / N0 + np.einsum("ij,ij->", q1, q1) / N1)
    _, _, pstart, pdu, pdv, _, plen = piece_tables(M)
    data = norms - 2.0 * float(dp_kernels._path_cross(q0, q1, path, N0, N1, move_index(M), pstart, pdu, pdv, plen))
    res = np.interp(th0, t_nodes, s_nodes) - th1
    res_inv = np.interp(th1, s_nodes, t_nodes) - th0
    if exact:
        landmark = 0.0
    else:
        landmark = lam * float(np.sum(res * res))
        if symmetric:
            landmark += lam * float(np.sum(res_inv * res_inv))
    return phi, data, landmark, res, res_inv
