"""Monotone alignments of two event sequences (the solvers of :mod:`pipeline.landmarks.correspondence`; issues
#16 and #24).

Each event is either paired with one event of the other sequence, or left unmatched at a price ``u``; pairs keep
the order of both sequences. With pair costs ``c(i, j)`` the objective is

    sum over pairs c(i, j) + u * (number of unmatched events of both sequences).

A pair costing ``2 u`` or more is never worth taking (leaving both is as cheap), so only the *candidate* pairs
with ``c < 2 u`` matter, and the objective is ``(n + m) u - W`` where ``W`` is the largest total gain
``sum (2 u - c)`` over chains of candidates strictly increasing in both indices. :func:`sparse_alignment` finds
that chain in ``O(K log m)`` for ``K`` candidates (a Fenwick tree of prefix maxima over B's index), which is what
makes the correspondence near-linear in the number of events: each event has a few candidates inside its time
window, not the whole other clip (issue #24: the dense ``clocks x n x m`` cost array of two 19,698-frame takes
took 1.9 GB).

:func:`align_events` (the dense ``O(n m)`` DP over a full cost matrix, as in edit distance),
:func:`alignment_cost` (its total alone, vectorised by rows) and :func:`brute_force_alignment` (enumeration)
are the references the tests compare the sparse solver with. The helpers the correspondence builds its candidates
with: :func:`window_candidates` (pairs within a time window, by binary search), :class:`EventFeatures`
(vectorised feature costs), :func:`vector_clock` and :func:`local_rate`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from pipeline.landmarks.events import Event

__all__ = ["Clock", "EventFeatures", "align_events", "alignment_cost", "brute_force_alignment", "local_rate",
           "sparse_alignment", "vector_clock", "window_candidates"]

#: A clock: B's times (s) predicted for an array of A's times.
Clock = Callable[[np.ndarray], np.ndarray]


def sparse_alignment(i: np.ndarray, j: np.ndarray, cost: np.ndarray, n: int, m: int, unmatched_cost: float
                     ) -> tuple[list[int], float]:
    """Minimum-cost monotone alignment over candidate pairs.

    Parameters
    ----------
    i, j : ndarray (K,) of int
        The candidates' indices into the two sequences (any order; a pair may appear once).
    cost : ndarray (K,)
        Their costs; candidates costing ``2 * unmatched_cost`` or more (or inf) are ignored.
    n, m : int
        Lengths of the two sequences.
    unmatched_cost : float
        Price ``u`` of each unmatched event.

    Returns
    -------
    chosen : list of int
        Indices into the candidates of the pairs taken, increasing in both ``i`` and ``j``.
    total : float
        ``sum of the chosen costs + u * (n + m - 2 * len(chosen))``, the minimum over monotone matchings.
    """
    i = np.asarray(i, dtype=np.int64).reshape(-1)
    j = np.asarray(j, dtype=np.int64).reshape(-1)
    c = np.asarray(cost, dtype=np.float64).reshape(-1)
    u = float(unmatched_cost)
    gain = 2.0 * u - c
    ok = np.flatnonzero(np.isfinite(c) & (gain > 0))
    # Rows in increasing i; within one row, all queries are made before any update (no two pairs of one row chain).
    ok = ok[np.lexsort((j[ok], i[ok]))]
    size = max(m, 1)
    tree_val = np.zeros(size + 1)  # Fenwick tree over j + 1: prefix maximum of the best chain gain ending there
    tree_arg = np.full(size + 1, -1, dtype=np.int64)
    best = np.zeros(ok.size)
    prev = np.full(ok.size, -1, dtype=np.int64)
    pos = 0
    while pos < ok.size:
        row = i[ok[pos]]
        end = pos
        while end < ok.size and i[ok[end]] == row:
            end += 1
        for p in range(pos, end):
            k = ok[p]
            q = int(j[k])  # prefix max over j' < j: Fenwick indices 1..q
            v, a = 0.0, -1
            while q > 0:
                if tree_val[q] > v:
                    v, a = tree_val[q], tree_arg[q]
                q -= q & -q
            best[p] = v + gain[k]
            prev[p] = a
        for p in range(pos, end):
            q = int(j[ok[p]]) + 1
            while q <= size:
                if best[p] > tree_val[q]:
                    tree_val[q], tree_arg[q] = best[p], p
                q += q & -q
        pos = end
    chosen: list[int] = []
    if ok.size and best.max() > 0:
        p = int(np.argmax(best))
        total_gain = float(best[p])
        while p >= 0:
            chosen.append(int(ok[p]))
            p = int(prev[p])
    else:
        total_gain = 0.0
    chosen.reverse()
    return chosen, float((n + m) * u - total_gain)


def align_events(cost: np.ndarray, unmatched_cost: float) -> tuple[list[tuple[int, int]], float]:
    """Minimum-cost monotone alignment of two sequences given the pair costs ``cost (n, m)`` (inf: not allowed)
    and a price per unmatched element, by the dense DP; returns the pairs and the total cost."""
    n, m = cost.shape
    D = np.empty((n + 1, m + 1))
    D[:, 0] = np.arange(n + 1) * unmatched_cost
    D[0, :] = np.arange(m + 1) * unmatched_cost
    move = np.zeros((n + 1, m + 1), dtype=np.int8)  # 0 pair, 1 skip A, 2 skip B
    move[1:, 0] = 1
    move[0, 1:] = 2
    for a in range(1, n + 1):
        for b in range(1, m + 1):
            best, how = D[a - 1, b] + unmatched_cost, 1
            if D[a, b - 1] + unmatched_cost < best:
                best, how = D[a, b - 1] + unmatched_cost, 2
            c = cost[a - 1, b - 1]
            if D[a - 1, b - 1] + c < best:
                best, how = D[a - 1, b - 1] + c, 0
            D[a, b], move[a, b] = best, how
    pairs = []
    a, b = n, m
    while a > 0 or b > 0:
        how = int(move[a, b])
        if how == 0:
            pairs.append((a - 1, b - 1))
            a, b = a - 1, b - 1
        elif how == 1:
            a -= 1
        else:
            b -= 1
    return pairs[::-1], float(D[n, m])


def alignment_cost(cost: np.ndarray, unmatched_cost: float) -> float | np.ndarray:
    """:func:`align_events`'s total alone, a row at a time: with ``c_j = min(D[i-1, j] + u, D[i-1, j-1] +
    cost[i-1, j-1])``, ``D[i, j] = min_k<=j (c_k + (j - k) u)``, a running minimum (no traceback). ``cost`` may
    be a stack ``(K, n, m)`` of cost matrices: then the K totals."""
    c3 = np.asarray(cost, dtype=np.float64)
    single = c3.ndim == 2
    if single:
        c3 = c3[None]
    _, n, m = c3.shape
    u = unmatched_cost
    ramp = np.arange(m + 1) * u
    prev = np.broadcast_to(ramp, (c3.shape[0], m + 1)).copy()
    for a in range(1, n + 1):
        c = prev + u
        c[:, 1:] = np.minimum(c[:, 1:], prev[:, :-1] + c3[:, a - 1])
        prev = ramp + np.minimum.accumulate(c - ramp, axis=1)
    return float(prev[0, m]) if single else prev[:, m].copy()


def brute_force_alignment(cost: np.ndarray, unmatched_cost: float) -> float:
    """The minimum of :func:`align_events`'s objective over every monotone matching, by enumeration (tests)."""
    n, m = cost.shape
    best = (n + m) * unmatched_cost
    for k in range(1, min(n, m) + 1):
        for ia in itertools.combinations(range(n), k):
            for jb in itertools.combinations(range(m), k):
                c = sum(cost[a, b] for a, b in zip(ia, jb, strict=True)) + (n + m - 2 * k) * unmatched_cost
                best = min(best, c)
    return float(best)


def vector_clock(predict_b_s: Callable[[Any], Any]) -> Clock:
    """``predict_b_s`` on arrays: called once on the array where it accepts one, else element by element."""
    def clock(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)
        try:
            out = np.asarray(predict_b_s(t), dtype=np.float64)
            if out.shape == t.shape:
                return out
        except (TypeError, ValueError):
            pass
        return np.array([predict_b_s(float(x)) for x in t.reshape(-1)], dtype=np.float64).reshape(t.shape)
    return clock


def window_candidates(pred: np.ndarray, t_sorted: np.ndarray, window: float | np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Pairs ``(k, l)`` with ``|t_sorted[l] - pred[k]| <= window`` (``t_sorted`` increasing), by binary search."""
    lo = np.searchsorted(t_sorted, pred - window, side="left")
    hi = np.searchsorted(t_sorted, pred + window, side="right")
    counts = np.maximum(hi - lo, 0)
    k = np.repeat(np.arange(pred.size), counts)
    start = np.repeat(np.cumsum(counts) - counts, counts)
    return k, np.repeat(lo, counts) + (np.arange(k.size) - start)


class EventFeatures:
    """Log-features of two lists of events (NaN where absent or not positive), for vectorised feature costs."""

    def __init__(self, ea: Sequence[Event], eb: Sequence[Event]):
        keys = sorted({k for e in (*ea, *eb) for k in e.features if k != "flight"})

        def table(ev: Sequence[Event]) -> np.ndarray:
            x = np.full((len(ev), len(keys)), np.nan)
            for r, e in enumerate(ev):
                for c, k in enumerate(keys):
                    v = e.features.get(k)
                    if v is not None and v > 0:
                        x[r, c] = math.log(v)
            return x

        self.a, self.b = table(ea), table(eb)

    def cost(self, ia: np.ndarray, jb: np.ndarray, weight: float) -> np.ndarray:
        if self.a.shape[1] == 0 or ia.size == 0:
            return np.zeros(ia.size)
        d = self.a[ia] - self.b[jb]
        return weight * np.nansum(d * d, axis=1)


def local_rate(ta: np.ndarray, tb: np.ndarray, ina: dict, inb: dict) -> float | None:
    """B's over A's median interval between consecutive minor events of one class and side inside a segment
    (the segment's own cadence ratio); None without two of a kind in both."""
    def period(t: np.ndarray, groups: dict) -> float | None:
        gaps = np.concatenate([np.diff(t[idx]) for idx in groups.values() if idx.size > 1] or [np.empty(0)])
        return float(np.median(gaps)) if gaps.size else None

    pa, pb = period(ta, ina), period(tb, inb)
    return pb / pa if pa and pb else None
