"""The DP's fast row sweep (docs/design.md section 4, eqs. 5.1-5.3), generated per stencil M as plain numba code.

For row i of the DP table H, node j (x = j - lo[i]) reads the G cells (i - r, j - c), 1 <= r, c <= M, and
the sources H(i - a, j - b). A move's value is H(source) + sum over its weight classes of k * (sum of the
class's G cells): the pieces of equal length (:func:`pipeline.elastic.stencil.move_pieces`) share one weight
k = -2 sqrt(a b / (N0 N1)) length / (a b), so their G cells are summed before one multiplication (eq. 5.2 in
index units, see :mod:`pipeline.elastic.dp`). The moves are evaluated in *passes*: each pass is one loop over x
whose body evaluates a group of moves (sorted by slope) that read at most :data:`_PASS_G_LIMIT` distinct G cells,
so a cell that several moves read is loaded once. The loop body is straight-line code the compiler vectorises
(lanes are independent cells); plain float64 arithmetic in the order written (no fast-math), so a result is
bitwise reproducible on a given CPU.

Why generated: the body of a pass depends on M (which cells, which moves, which weights); written out per M it
is straight-line code, where a loop over a move table would reload the G cells for every move (measured on the
full n = 1000, d = 60 grid: see bench/dp.py). The source (:func:`sweep_source`) is readable Python; it is
written once as a module file in a cache folder (next to NUMBA_CACHE_DIR) and imported, so that numba caches
its machine code on disk like any other module's.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from .stencil import ROW_PAD, coprime_stencil, move_pieces

__all__ = ["LM_CHUNK", "STALE_KERNEL_AGE_S", "sweep", "sweep_source"]

#: The sweep calls these kernels: part of the generated module's cache key (numba's cache of a function does
#: not notice edits of the functions it calls in other files).
_KERNELS_SOURCE = Path(__file__).with_name("dp_kernels.py")

#: A pass evaluates moves (sorted by slope) that together read at most this many distinct G cells per j, so
#: that the loaded values are shared between moves (M = 10: 4 passes at 36 cells, 3 at 52).
_PASS_G_LIMIT = 36
_PASS_G_LIMIT_LARGE_M = 52  # for M >= 9

#: Rows with landmark terms are evaluated in chunks of this many cells (a multiple of ROW_PAD).
LM_CHUNK = 64


#: A move's weight classes: (piece length, its G cells (r, c)) pairs.
_Classes = tuple[tuple[int, tuple[tuple[int, int], ...]], ...]


@functools.lru_cache(maxsize=32)
def _kernel_spec(M: int) -> tuple[tuple[tuple[int, int], ...], tuple[tuple[int, ...], ...], tuple[_Classes, ...]]:
    """The sweep's plan for stencil M: (moves, passes, classes).

    classes[m] lists move m's weight classes (length, cells): its pieces of equal length (in units of 1 / (a b))
    and their G cells (r, c), counted back from the target node (i, j), sorted. A pass is a list of moves
    (sorted by slope) that together read at most _PASS_G_LIMIT (M < 9) or _PASS_G_LIMIT_LARGE_M distinct G cells.
    """
    st = [tuple(mv) for mv in coprime_stencil(M).tolist()]
    classes: list[_Classes] = []
    cells: list[set[tuple[int, int]]] = []
    for a, b in st:
        groups: dict[int, list[tuple[int, int]]] = {}
        for du, dv, length in move_pieces(a, b):
            groups.setdefault(length, []).append((a - du, b - dv))  # (r, c) back from (i, j)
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
    """(cells, G rows, H rows) that pass n_pass of the sweep for stencil M reads."""
    st, passes, classes = _kernel_spec(M)
    grp = passes[n_pass]
    pcells = sorted({rc for m in grp for _, offs in classes[m] for rc in offs})
    return pcells, sorted({r for r, _ in pcells}), sorted({st[m][0] for m in grp})


def _pass_source(M: int, n_pass: int, store: bool) -> list[str]:
    """Source lines of pass n_pass (``_pass<n>``, or ``_pass<n>_store`` with ``store``).

    ``_pass<n>(Gbuf, Hbuf, out, og.., oh.., count, nn)``: for x in [0, count), G cell (r, c) =
    Gbuf[og<r> + x + M - c], source of move (a, b) = Hbuf[oh<a> + x + M - b] (read through one view per row:
    the loop indexes from 0); out[x] = the minimum over the
    pass's moves (pass 0), or min(out[x], that minimum). ``_pass<n>_store(..., stride)`` (rows with landmark
    terms) stores every move's value at out[m stride + x] instead (m the move's stencil index).
    """
    st, passes, classes = _kernel_spec(M)
    grp = passes[n_pass]
    pcells, rows_g, rows_h = _pass_layout(M, n_pass)
    name = f"_pass{n_pass}_store" if store else f"_pass{n_pass}"
    params = ["Gbuf", "Hbuf", "out", *[f"og{r}" for r in rows_g], *[f"oh{a}" for a in rows_h], "count", "nn"]
    if store:
        params.append("stride")
    L = ["@numba.njit(cache=True, nogil=True)", f"def {name}({', '.join(params)}):"]
    L.append(f'    """Moves {", ".join(f"({st[m][0]}, {st[m][1]})" for m in grp)}."""')
    for m in grp:
        a, b = st[m]
        L.append(f"    c{m} = -2.0 * math.sqrt({float(a * b)!r} / nn)")
        for length, _ in classes[m]:
            L.append(f"    k{m}_{length} = c{m} * {length / (a * b)!r}")
    for r in rows_g:
        L.append(f"    gr{r} = Gbuf[og{r} : og{r} + count + {M}]")
    for a in rows_h:
        L.append(f"    h{a} = Hbuf[oh{a} : oh{a} + count + {M}]")
    if store:
        for m in grp:
            L.append(f"    tv{m} = out[{m} * stride : {m} * stride + count]")
    else:
        L.append("    out = out[:count]")
    L.append("    for x in range(count):")
    for r, c in pcells:
        L.append(f"        g{r}_{c} = gr{r}[x + {M - c}]")
    for t, m in enumerate(grp):
        a, b = st[m]
        terms = [f"h{a}[x + {M - b}]"]
        for length, offs in classes[m]:
            terms.append(f"k{m}_{length} * ({' + '.join(f'g{r}_{c}' for r, c in offs)})")
        L.append(f"        v = {' + '.join(terms)}")
        if store:
            L.append(f"        tv{m}[x] = v")
        elif t == 0:
            L.append("        best = v")
        else:
            L.append("        best = v if v < best else best")
    if not store:
        if n_pass > 0:
            L.append("        acc = out[x]")
            L.append("        best = best if best < acc else acc")
        L.append("        out[x] = best")
    return L


def sweep_source(M: int) -> str:
    """Source of the module for stencil M: its passes and ``sweep``, which fills the rows ``i_from`` .. ``i_to`` - 1
    of the DP table H row by row (and writes the free-end DP's column-0 start cells ``hcol``,
    :mod:`pipeline.elastic.dp_free`; empty with fixed ends). The caller sweeps rows 1 .. N0 in blocks, the G rows
    that each block reads in the window ``gbase`` points to (:func:`pipeline.elastic.dp._run`).

    On rows whose edges can contain a theta0 the passes store every move's value and
    :func:`pipeline.elastic.dp_kernels._landmark_row` adds the landmark terms before the minimum; in E_sym the
    cells next to a theta1 are recomputed by :func:`pipeline.elastic.dp_kernels._fix_cells`.
    """
    _, passes, _ = _kernel_spec(M)

    def offsets(n: int, shift: str) -> str:
        """Pass n's offset arguments: its G rows' then its H rows' offsets, each plus ``shift``."""
        _, rows_g, rows_h = _pass_layout(M, n)
        return ", ".join([f"og{r}{shift}" for r in rows_g] + [f"oh{a}{shift}" for a in rows_h])

    args = ("N0, N1, M, ma, mb, pstart, pdu, pdv, pw, coefs, Gbuf, gbase, Hbuf, hbase, lo, hi, barrier, "
            "lt_P, lt_x, lt_y, ls_seg, ls_x, ls_y, lam, symmetric")  # fmt: skip
    L: list[str] = [
        f'"""Generated by pipeline.elastic.dp_sweep.sweep_source({M}); do not edit."""',
        "import math",
        "",
        "import numba",
        "import numpy as np",
        "",
        "from pipeline.elastic.dp_kernels import _fix_cells, _landmark_row",
        "",
    ]
    for n in range(len(passes)):
        for store in (False, True):
            L += ["", *_pass_source(M, n, store), ""]
    L += [
        "",
        "@numba.njit(cache=True, nogil=True)",
        f"def sweep({args}, amax, lm_row, hstart, oinf, hcol, i_from, i_to):",
        "    nn = float(N0) * float(N1)",
        "    tv = np.empty(N1 + 2, dtype=np.float64)",
        f"    rowbuf = np.empty(N1 + {2 + ROW_PAD}, dtype=np.float64)",
        "    best = np.empty(N1 + 2, dtype=np.float64)",
        f"    TV = np.empty(ma.shape[0] * {LM_CHUNK}, dtype=np.float64)  # per-move values (landmark rows)",
        "    for i in range(i_from, i_to):",
        "        # row i's stored cells, Hbuf[hstart[i + M] : hstart[i + M + 1]], outside [lo, hi]: unreachable, +inf",
        f"        for c in range(hstart[i + {M}], hbase[i + {M}] + lo[i]):",
        "            Hbuf[c] = np.inf",
        f"        for c in range(hbase[i + {M}] + hi[i] + 1, hstart[i + {M + 1}]):",
        "            Hbuf[c] = np.inf",
        "        L = hi[i] - lo[i] + 1",
        f"        # the trip count is rounded up to whole vectors ({ROW_PAD} lanes); the extra lanes read the rows'",
        "        # slack and are discarded",
        f"        n_vec = (L + {ROW_PAD - 1}) // {ROW_PAD}",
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
    L.append(f"            # chunks of {LM_CHUNK} cells (the values of all moves stay in the L1 cache)")
    L.append(f"            for xo in range(0, L, {LM_CHUNK}):")
    L.append(f"                count = {ROW_PAD} * min({LM_CHUNK // ROW_PAD}, n_vec - xo // {ROW_PAD})")
    for n in range(len(passes)):
        L.append(f"                _pass{n}_store(Gbuf, Hbuf, TV, {offsets(n, ' + xo')}, count, nn, {LM_CHUNK})")
    L.append(f"                _landmark_row(i, TV, {LM_CHUNK}, min({LM_CHUNK}, L - xo), ma, mb, lo[i] + xo,")
    L.append("                              lt_P, lt_x, lt_y, lam, N1, rowbuf[xo:])")
    L.append("        else:")
    for n in range(len(passes)):
        L.append(f"            _pass{n}(Gbuf, Hbuf, rowbuf, {offsets(n, '')}, {ROW_PAD} * n_vec, nn)")
    L.append(f"        o = hbase[i + {M}] + lo[i]")
    L.append("        for x in range(L):")
    L.append("            Hbuf[o + x] = rowbuf[x]")
    L.append("        if symmetric:")
    L.append(f"            _fix_cells(i, {args}, tv, best)")
    L.append("        if i < hcol.shape[0]:")
    L.append("            # free start: the start cell (i, 0) (no move reaches column 0) with its start value")
    L.append(f"            Hbuf[hbase[i + {M}]] = hcol[i]")
    return "\n".join(L) + "\n"


def _kernel_dir() -> Path:
    """Folder for the generated sweep modules (next to the numba cache when NUMBA_CACHE_DIR is set)."""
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


@functools.lru_cache(maxsize=16)
def sweep(M: int) -> Callable[..., None]:
    """The generated ``sweep`` for stencil M (compiled at its first call, or loaded from numba's disk cache).

    The module's name carries a hash of the generated source and of dp_kernels.py (whose functions it calls),
    so an edit of either compiles afresh instead of loading a stale cache.
    """
    src = sweep_source(M)
    tag = hashlib.sha1((src + _KERNELS_SOURCE.read_text()).encode()).hexdigest()[:16]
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
    result: Callable[..., None] = sys.modules[name].sweep
    return result


#: A generated module of another source version is removed once it is this old (seconds): each edit of the
#: kernel sources would otherwise leave its modules (about 1 MB per stencil with numba's cache) behind for good.
STALE_KERNEL_AGE_S = 24 * 3600.0


def _prune_stale_kernels(kernel_dir: Path, M: int, keep: str) -> list[Path]:
    """Remove stencil M's generated modules other than ``keep`` that are older than :data:`STALE_KERNEL_AGE_S`,
    with their files in numba's cache; returns what was removed.

    Why the age: a module of another version may belong to another checkout sharing the cache directory and be
    in use right now; one not written for a day is not. A removed one that is still wanted is just regenerated.
    """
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
