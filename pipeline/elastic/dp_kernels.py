"""numba kernels of the dynamic programme (:mod:`pipeline.elastic.dp`, docs/design.md section 4, eqs. 5.1-5.3): the
generic row (every term), the landmark rows, the traceback, the exact path energy (eq. 3.1 along the path), the
banded Gram matrix and the coarse levels' SRVs. The fast row sweep is generated per stencil by
:mod:`pipeline.elastic.dp_sweep` and calls :func:`_landmark_row` and :func:`_fix_cells` from here.

Plain ``numba.njit(cache=True, nogil=True)`` functions (through :func:`pipeline.elastic.jit.kernel`, the same call typed
for mypy): compiled at first use and kept in numba's on-disk cache
(``NUMBA_CACHE_DIR``; ``make install`` warms it, :mod:`pipeline.elastic.warm`). The callers pass C-contiguous
int64 / float64 / int8 arrays (the stencil tables read-only) and int64 / float64 / bool scalars.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import kernel

# --------------------------------------------------------------------------------------------------------------
# numba kernels (one signature each: C-contiguous int64 / float64 / int8 arrays, int64 / float64 / bool scalars)
#
# Storage. Row i of H (i = -M .. N0; the M rows above 0 are padding filled with +inf) lives at
# Hbuf[hbase[i + M] + j] for the stored columns of that row; G row r (r = -M .. N0 - 1, padding rows = 0) at
# Gbuf[gbase[r + M] + c] (on the full grid gbase points into a window of the rows the current block of rows
# reads, see pipeline.elastic.dp._sweep_full_grid). Every row stores the columns that the M rows below it read
# (and at least M columns of padding to the left), so the fast kernel needs no bounds logic: unreachable /
# unstored cells are +inf in H and 0 in G. The DP computes row i only on [lo[i], hi[i]] (the cone, the band, or
# the cone between exact landmark nodes). The move index is not stored: the traceback re-evaluates the moves at
# each path node.
# --------------------------------------------------------------------------------------------------------------


@kernel
def _add_landmark_terms(
    tv: np.ndarray, L: int, j0: int, a: int, b: int, k: int, i: int, lt_P: np.ndarray, lt_x: np.ndarray,
    lt_y: np.ndarray, lam: float, inv_N1: float,
) -> None:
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


@kernel
def _row_generic(
    i: int, N0: int, N1: int, M: int, ma: np.ndarray, mb: np.ndarray, pstart: np.ndarray, pdu: np.ndarray,
    pdv: np.ndarray, pw: np.ndarray, coefs: np.ndarray, Gbuf: np.ndarray, gbase: np.ndarray, Hbuf: np.ndarray,
    hbase: np.ndarray, lo: np.ndarray, hi: np.ndarray, barrier: np.ndarray, lt_P: np.ndarray, lt_x: np.ndarray,
    lt_y: np.ndarray, ls_seg: np.ndarray, ls_x: np.ndarray, ls_y: np.ndarray, lam: float, symmetric: bool,
    tv: np.ndarray, best: np.ndarray, c_from: int, c_to: int,
) -> None:  # fmt: skip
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


@kernel
def _landmark_row(
    i: int, TV: np.ndarray, stride: int, L: int, ma: np.ndarray, mb: np.ndarray, j0: int, lt_P: np.ndarray,
    lt_x: np.ndarray, lt_y: np.ndarray, lam: float, N1: int, out: np.ndarray,
) -> None:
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


@kernel
def _gram_cell(q0: np.ndarray, q1: np.ndarray, u: int, v: int) -> float:
    """G[u, v] = <q0[u], q1[v]>, summed in index order (the traceback's G cells; the sweep's come from BLAS)."""
    s = 0.0
    for c in range(q0.shape[1]):
        s += q0[u, c] * q1[v, c]
    return s


@kernel
def _move_value(
    i: int, j: int, m: int, N0: int, N1: int, M: int, ma: np.ndarray, mb: np.ndarray, pstart: np.ndarray,
    pdu: np.ndarray, pdv: np.ndarray, pw: np.ndarray, coefs: np.ndarray, q0: np.ndarray, q1: np.ndarray,
    Hbuf: np.ndarray, hbase: np.ndarray, lo: np.ndarray, hi: np.ndarray, barrier: np.ndarray, lt_P: np.ndarray,
    lt_x: np.ndarray, lt_y: np.ndarray, ls_seg: np.ndarray, ls_x: np.ndarray, ls_y: np.ndarray, lam: float,
    symmetric: bool,
) -> float:  # fmt: skip
    """H(source) + edge cost (every term) of move m into node (i, j); +inf if the move is not allowed.

    The edge's G cells are dot products of q0 and q1 (:func:`_gram_cell`), not read from a Gram table: the
    full-grid sweep keeps only a window of G's rows (:func:`pipeline.elastic.dp._run`). They can differ from the
    sweep's BLAS values in the last bits, like the scalar summation order here: the traceback's tolerance
    allows for both.
    """
    a = ma[m]
    b = mb[m]
    k = i - a
    l = j - b
    if k < barrier[i] or k < 0 or l < lo[k] or l > hi[k]:
        return np.inf
    s = 0.0
    for p in range(pstart[m], pstart[m + 1]):
        s += pw[p] * _gram_cell(q0, q1, k + pdu[p], l + pdv[p])
    v = Hbuf[hbase[k + M] + l] + coefs[m] * s
    for q in range(lt_P[k], lt_P[i]):
        e = (l + b * (lt_x[q] - k) / a) / N1 - lt_y[q]
        v += lam * e * e
    if symmetric:
        for q in range(ls_seg.shape[0]):
            if l <= ls_seg[q] < j:
                e = (k + a * (ls_x[q] - l) / b) / N0 - ls_y[q]
                v += lam * e * e
    result: float = v
    return result


@kernel
def _fix_cells(
    i: int, N0: int, N1: int, M: int, ma: np.ndarray, mb: np.ndarray, pstart: np.ndarray, pdu: np.ndarray,
    pdv: np.ndarray, pw: np.ndarray, coefs: np.ndarray, Gbuf: np.ndarray, gbase: np.ndarray, Hbuf: np.ndarray,
    hbase: np.ndarray, lo: np.ndarray, hi: np.ndarray, barrier: np.ndarray, lt_P: np.ndarray, lt_x: np.ndarray,
    lt_y: np.ndarray, ls_seg: np.ndarray, ls_x: np.ndarray, ls_y: np.ndarray, lam: float, symmetric: bool,
    tv: np.ndarray, best: np.ndarray,
) -> None:  # fmt: skip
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


@kernel
def _traceback(
    N0: int, N1: int, M: int, ma: np.ndarray, mb: np.ndarray, pstart: np.ndarray, pdu: np.ndarray, pdv: np.ndarray,
    pw: np.ndarray, coefs: np.ndarray, q0: np.ndarray, q1: np.ndarray, Hbuf: np.ndarray, hbase: np.ndarray,
    lo: np.ndarray, hi: np.ndarray, barrier: np.ndarray, lt_P: np.ndarray, lt_x: np.ndarray, lt_y: np.ndarray,
    ls_seg: np.ndarray, ls_x: np.ndarray, ls_y: np.ndarray, lam: float, symmetric: bool, order: np.ndarray,
    i_end: int, j_end: int,
) -> np.ndarray:  # fmt: skip
    """Optimal path (P, 2) to the end node (i_end, j_end) ((N0, N1) with fixed ends): at each node, the move that
    attains the minimum, back to a start node on row 0 or column 0 ((0, 0) with fixed ends; with free ends the
    start cells are the finite cells of row 0 and column 0, which no move reaches)."""
    out = np.empty((i_end + 2, 2), dtype=np.int64)
    i = i_end
    j = j_end
    n = 0
    if not Hbuf[hbase[i_end + M] + j_end] < np.inf:
        return np.empty((0, 2), dtype=np.int64)
    K = ma.shape[0]
    prev = -1
    while True:
        out[n, 0] = i
        out[n, 1] = j
        n += 1
        if i == 0 or j == 0:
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
                i, j, mm, N0, N1, M, ma, mb, pstart, pdu, pdv, pw, coefs, q0, q1, Hbuf, hbase, lo, hi,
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
    res = np.empty((n, 2), dtype=np.int64)
    for p in range(n):
        res[p, 0] = out[n - 1 - p, 0]
        res[p, 1] = out[n - 1 - p, 1]
    return res


@kernel
def _path_cross(
    q0: np.ndarray, q1: np.ndarray, path: np.ndarray, N0: int, N1: int, move_index: np.ndarray, pstart: np.ndarray,
    pdu: np.ndarray, pdv: np.ndarray, plen: np.ndarray,
) -> float:
    """<q0, q1 * phi> for the path's piecewise-linear phi, summed over every edge's merged pieces exactly.

    Independent of the DP's tables H and G: the pieces of each edge (a, b) come from the piece table
    (:func:`pipeline.elastic.stencil.piece_tables`, move index ``move_index[a, b]``), the dot products from q0, q1.
    """
    d = q0.shape[1]
    total = 0.0
    for e in range(path.shape[0] - 1):
        k = path[e, 0]
        l = path[e, 1]
        a = path[e + 1, 0] - k
        b = path[e + 1, 1] - l
        ab = a * b
        m = move_index[a, b]
        s = 0.0
        for p in range(pstart[m], pstart[m + 1]):
            u = k + pdu[p]
            v = l + pdv[p]
            dot = 0.0
            for c in range(d):
                dot += q0[u, c] * q1[v, c]
            s += plen[p] * dot
        total += math.sqrt(ab / (float(N0) * float(N1))) * s / ab
    return total

#: Row block of the banded Gram computation (one small BLAS product per block).
_GRAM_BLOCK = 16


@kernel
def _band_gram(
    q0: np.ndarray, q1: np.ndarray, c_lo: np.ndarray, c_hi: np.ndarray, gbase: np.ndarray, Gbuf: np.ndarray,
) -> None:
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
        # contiguous copies of the two small blocks: numba's np.dot calls BLAS only on contiguous operands
        blk = np.dot(np.ascontiguousarray(q0[r0:r1]), np.ascontiguousarray(q1[cmin : cmax + 1]).T)
        for r in range(r0, r1):
            o = gbase[r]
            for c in range(c_lo[r], c_hi[r] + 1):
                Gbuf[o + c] = blk[r - r0, c - cmin]


@kernel
def _dot4(a: np.ndarray, b: np.ndarray) -> float:
    """sum_k a[k] b[k] in four interleaved partial sums (a fixed order, so deterministic). One running sum waits
    for each addition before the next (LLVM keeps the order of floating-point additions as written); four keep
    the adder busy."""
    n = a.shape[0]
    s0 = s1 = s2 = s3 = 0.0
    n4 = n - n % 4
    for k in range(0, n4, 4):
        s0 += a[k] * b[k]
        s1 += a[k + 1] * b[k + 1]
        s2 += a[k + 2] * b[k + 2]
        s3 += a[k + 3] * b[k + 3]
    for k in range(n4, n):
        s0 += a[k] * b[k]
    return (s0 + s1) + (s2 + s3)


@kernel
def _coarsen_srv(q: np.ndarray, n_seg: int) -> np.ndarray:
    """SRV of the curve of q (integrated exactly, c_{k+1} = c_k + |q_k| q_k / N) resampled piecewise-linearly
    at n_seg + 1 uniform nodes (the coarse levels of the banded mode)."""
    N, d = q.shape
    c = np.zeros((N + 1, d))
    for k in range(N):
        sp = math.sqrt(_dot4(q[k], q[k])) / N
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
        nv = math.sqrt(_dot4(v, v))
        if nv > 0.0:
            sc = 1.0 / math.sqrt(nv)
            for t in range(d):
                out[m - 1, t] = v[t] * sc
        for t in range(d):
            prev[t] = cur[t]
    return out

