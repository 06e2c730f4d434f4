"""The DP's stencil and its piece table (docs/design.md section 4, "Dynamic programming", eqs. 5.1-5.3).

The moves of the coprime stencil M are the (a, b) with 1 <= a, b <= M and gcd(a, b) = 1. A move from node
(k, l) to (k + a, l + b) crosses a segments of c0 and b of c1; in units of 1 / (a b) of the edge, q0's
breakpoints lie at the multiples of b and q1's at the multiples of a, so the edge splits into a + b - 1 merged
pieces. Piece p = [x0, x1] uses q0's segment k + du and q1's segment l + dv, read at its midpoint
(du = floor(xm / b), dv = floor(xm / a)), and has length x1 - x0 in those units: the **piece table**, written
here once and used by the DP set-up (:mod:`pipeline.elastic.dp`), the generated sweep
(:mod:`pipeline.elastic.dp_sweep`) and the path energy (:func:`pipeline.elastic.dp_kernels._path_cross`).

Also here: the traceback's move order and the row padding of the DP's storage layout (both sides of the
kernel calls need it).
"""

from __future__ import annotations

import functools
import math

import numpy as np

__all__ = ["ROW_PAD", "coprime_stencil", "move_index", "move_order", "move_pieces", "piece_tables"]

#: Trip-count padding of the sweep's rows (a multiple of the compiler's vector width: 8 doubles in a 512-bit
#: vector). Every stored row has this many columns of slack to the right.
ROW_PAD = 8


def coprime_stencil(M: int) -> np.ndarray:
    """Moves (a, b) with 1 <= a, b <= M and gcd(a, b) = 1, as a (K, 2) int64 array sorted by (a, b).

    M = 6 gives 23 moves, M = 7 gives 35, M = 10 gives 63 (docs/design.md section 4, "Dynamic programming").
    """
    if isinstance(M, bool) or not isinstance(M, int | np.integer) or M < 1:
        raise ValueError(f"M must be a positive integer, got {M!r}")
    moves = [(a, b) for a in range(1, M + 1) for b in range(1, M + 1) if math.gcd(a, b) == 1]
    return np.array(moves, dtype=np.int64).reshape(-1, 2)


@functools.lru_cache(maxsize=512)
def move_pieces(a: int, b: int) -> tuple[tuple[int, int, int], ...]:
    """The merged pieces (du, dv, length) of the move (a, b), in order along the edge (length in 1 / (a b))."""
    xs = sorted(set(range(0, a * b + 1, b)) | set(range(0, a * b + 1, a)))
    out = []
    for x0, x1 in zip(xs[:-1], xs[1:], strict=True):
        xm2 = x0 + x1  # twice the midpoint, kept integer
        out.append((xm2 // (2 * b), xm2 // (2 * a), x1 - x0))
    return tuple(out)


@functools.lru_cache(maxsize=32)
def piece_tables(M: int) -> tuple[np.ndarray, ...]:
    """The piece table of stencil M in CSR form: (ma, mb, pstart, pdu, pdv, pw, plen).

    Move m = (ma[m], mb[m]) has the pieces pstart[m] .. pstart[m + 1] - 1 (:func:`move_pieces`), of length
    plen (integer, units of 1 / (a b)) and weight pw = plen / (a b) (the fraction of the edge). Read-only.
    """
    st = coprime_stencil(M)
    pstart = [0]
    pdu: list[int] = []
    pdv: list[int] = []
    plen: list[int] = []
    pw: list[float] = []
    for a, b in st.tolist():
        for du, dv, length in move_pieces(a, b):
            pdu.append(du)
            pdv.append(dv)
            plen.append(length)
            pw.append(length / (a * b))
        pstart.append(len(pdu))
    out = (
        np.ascontiguousarray(st[:, 0]),
        np.ascontiguousarray(st[:, 1]),
        np.array(pstart, dtype=np.int64),
        np.array(pdu, dtype=np.int64),
        np.array(pdv, dtype=np.int64),
        np.array(pw, dtype=np.float64),
        np.array(plen, dtype=np.int64),
    )
    for arr in out:
        arr.setflags(write=False)
    return out


@functools.lru_cache(maxsize=32)
def move_index(M: int) -> np.ndarray:
    """(M + 1, M + 1) int64: the stencil index of the move (a, b), -1 where (a, b) is not a move. Read-only."""
    out = np.full((M + 1, M + 1), -1, dtype=np.int64)
    for m, (a, b) in enumerate(coprime_stencil(M).tolist()):
        out[a, b] = m
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=32)
def move_order(M: int) -> np.ndarray:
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
