"""numba kernels of the dynamic programme (:mod:`pipeline.elastic.dp`): the generated row sweep, the traceback,
the exact path energy, the banded Gram matrix and the coarse levels' SRVs; and of the refinement
(:mod:`pipeline.elastic.refine`): its smoothed-model sums and its L-BFGS recursion and transports.

:mod:`pipeline.elastic.dp` holds the problem set-up and calls these through :func:`pipeline.elastic.dp.kernel`,
which prefers the ahead-of-time compiled copies (:mod:`pipeline.elastic.aot`) and imports this module (and so
numba) only when they are missing or stale. The callers pass C-contiguous int64 / float64 / int8 arrays (the
stencil tables read-only) and int64 / float64 / bool scalars: one signature per kernel, the one the
ahead-of-time build compiles (numba would compile others for other layouts).
"""

from __future__ import annotations

import functools
import gc
import hashlib
import importlib.util
import math
import os
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

from .dp import _ROW_PAD, coprime_stencil

#: dp.py's source: part of the generated kernels' cache key (the kernels' row layout is set up there).
_DP_SOURCE = Path(__file__).with_name("dp.py")

# --------------------------------------------------------------------------------------------------------------
# numba kernels (one signature each: C-contiguous int64 / float64 / int8 arrays, int64 / float64 / bool scalars)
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
        f'"""Generated by pipeline.elastic.dp_kernels._kernel_source({M}); do not edit."""',
        "import numba",
        "import numpy as np",
        "",
        "from pipeline.elastic.dp_kernels import _fix_cells, _landmark_row, _pass_intrinsic",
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

    The module name carries a hash of the generated source, of this file and of dp.py (which lays out the
    sweep's arguments), so a change of any of them compiles afresh instead of loading a stale cache.
    """
    src = _kernel_source(M)
    tag = hashlib.sha1((src + Path(__file__).read_text() + _DP_SOURCE.read_text()).encode()).hexdigest()[:16]
    name = f"elastic_dp_kernel_M{M}_{tag}"
    path = _kernel_dir() / f"{name}.py"
    if not path.exists() or path.read_text() != src:
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(src)
        os.replace(tmp, path)  # atomic: concurrent processes write identical content
        _prune_stale_kernels(path.parent, M, keep=name)
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, path)
        assert spec is not None and spec.loader is not None
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod  # numba's cache rebuilds the function's environment by importing the module
        spec.loader.exec_module(mod)
    return sys.modules[name].sweep


#: A generated kernel of another source version is removed once it is this old (seconds): each edit of the
#: kernel sources would otherwise leave its kernels (about 1 MB per stencil with numba's cache) behind for good.
STALE_KERNEL_AGE_S = 24 * 3600.0


def _prune_stale_kernels(kernel_dir: Path, M: int, keep: str) -> list[Path]:
    """Remove stencil M's generated kernel modules other than ``keep`` that are older than
    :data:`STALE_KERNEL_AGE_S`, with their files in numba's cache; returns what was removed.

    Why the age: a module of another version may belong to another checkout sharing the cache directory and be
    in use right now; one not written for a day is not. A removed one that is still wanted is just regenerated.
    """
    import time

    removed: list[Path] = []
    now = time.time()
    for old in kernel_dir.glob(f"elastic_dp_kernel_M{M}_*.py"):
        if old.stem == keep:
            continue
        try:
            if now - old.stat().st_mtime < STALE_KERNEL_AGE_S:
                continue
            old.unlink()
        except OSError:
            continue  # another process removed or replaced it first
        removed.append(old)
        # numba's index and data files of the module: in a folder per source folder under NUMBA_CACHE_DIR, or
        # in __pycache__ beside the module without it
        cached = list((kernel_dir / "__pycache__").glob(f"{old.stem}.*"))
        if os.environ.get("NUMBA_CACHE_DIR"):
            cached += Path(os.environ["NUMBA_CACHE_DIR"]).glob(f"*/{old.stem}.*")
        for f in cached:
            try:
                f.unlink()
                removed.append(f)
            except OSError:
                pass
    return removed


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
        # contiguous copies of the two small blocks: numba's np.dot calls BLAS only on contiguous operands
        blk = np.dot(np.ascontiguousarray(q0[r0:r1]), np.ascontiguousarray(q1[cmin : cmax + 1]).T)
        for r in range(r0, r1):
            o = gbase[r]
            for c in range(c_lo[r], c_hi[r] + 1):
                Gbuf[o + c] = blk[r - r0, c - cmin]


@numba.njit(cache=True, nogil=True)
def _dot4(a, b):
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


@numba.njit(cache=True, nogil=True)
def _coarsen_srv(q, n_seg):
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


# --------------------------------------------------------------------------------------------------------------
# The refinement's kernels (pipeline.elastic.refine)


@numba.njit(cache=True, nogil=True)
def _smoothed_sums(q0, q1, v1, cum_q1, j, u, h1):
    """The smoothed-model sums of refine's ``_Problem.energy_parts`` at the nodes phi_k = s_j[k] + u[k] h1, in one
    pass.

    Returns (ck, left, right), each (n - 1,): ck[k] = <q0_k, D_k> with D_k = (Q1(s_j[k+1]) - Q1(s_j[k])) +
    h1 (val[k+1] - val[k]) (the cubic Hermite Q1s), left[k] = <q0_k, q1s(phi_k+1)>, right[k] = <q0_k, q1s(phi_k)>,
    where val, q1s are ``_Problem._hermite``'s. Every element of val, q1s and D_k is computed with the same
    float64 operations in the same order as that numpy code; the three dot products are summed over the
    dimensions left to right (numpy's einsum sums in another order: equal to rounding). Why one pass: the numpy
    form makes ~15 (nodes, d) temporaries and three row gathers per energy evaluation, about 100 of which a
    refinement at 2000 nodes makes.
    """
    n = j.shape[0]
    d = q1.shape[1]
    ck = np.empty(n - 1)
    left = np.empty(n - 1)
    right = np.empty(n - 1)
    val_prev = np.empty(d)
    der_prev = np.empty(d)
    val = np.empty(d)
    der = np.empty(d)
    for k in range(n):
        jj = j[k]
        uk = u[k]
        u2 = uk * uk
        u3 = u2 * uk
        wa = 3.0 * u2 - 2.0 * u3
        wb = u3 - 2.0 * u2 + uk
        wc = u3 - u2
        da = 6.0 * uk - 6.0 * u2
        db = 3.0 * u2 - 4.0 * uk + 1.0
        dc = 3.0 * u2 - 2.0 * uk
        qr = q1[jj]
        vr = v1[jj]
        vs = v1[jj + 1]
        for c in range(d):  # row views: a plain loop the compiler vectorises
            val[c] = qr[c] * wa + vr[c] * wb + vs[c] * wc
            der[c] = qr[c] * da + vr[c] * db + vs[c] * dc
        if k > 0:  # segment k - 1, between node k - 1 (prev) and node k
            c1 = cum_q1[jj]
            c0 = cum_q1[j[k - 1]]
            a = q0[k - 1]
            s_ck = 0.0
            s_left = 0.0
            s_right = 0.0
            for c in range(d):
                s_ck += a[c] * ((c1[c] - c0[c]) + h1 * (val[c] - val_prev[c]))
                s_left += a[c] * der[c]
                s_right += a[c] * der_prev[c]
            ck[k - 1] = s_ck
            left[k - 1] = s_left
            right[k - 1] = s_right
        val_prev, val = val, val_prev
        der_prev, der = der, der_prev
    return ck, left, right


# L-BFGS with <a, b> = h sum_k a_k b_k (sums by _dot4). Compiled because the recursion and the transports are
# ~270 vector operations per iteration at memory 30: about half of a 2000-node refinement's time as numpy calls.


@numba.njit(cache=True, nogil=True)
def _lbfgs_pull(S, Y, start, count, h, qv, rho, alpha):
    """First loop of the two-loop recursion (Nocedal & Wright, Algorithm 7.4), newest pair first:
    rho_t = 1 / <y_t, s_t>, alpha_t = rho_t <s_t, q>, q <- q - alpha_t y_t (qv, rho, alpha in place)."""
    m, n = S.shape
    for t in range(count - 1, -1, -1):
        r = (start + t) % m
        rho[t] = 1.0 / (h * _dot4(S[r], Y[r]))
        a = rho[t] * (h * _dot4(S[r], qv))
        alpha[t] = a
        for k in range(n):
            qv[k] -= a * Y[r, k]


@numba.njit(cache=True, nogil=True)
def _lbfgs_push(S, Y, start, count, h, qv, rho, alpha):
    """Second loop, oldest pair first: q <- q + (alpha_t - rho_t <y_t, q>) s_t (qv in place)."""
    m, n = S.shape
    for t in range(count):
        r = (start + t) % m
        c = alpha[t] - rho[t] * (h * _dot4(Y[r], qv))
        for k in range(n):
            qv[k] += c * S[r, k]


@numba.njit(cache=True, nogil=True)
def _lbfgs_transport(A, start, count, p, h):
    """Vector transport by projection onto the tangent space at p of the rows in use: a <- a - <a, p> p."""
    m, n = A.shape
    for t in range(count):
        r = (start + t) % m
        c = h * _dot4(A[r], p)
        for k in range(n):
            A[r, k] -= c * p[k]
