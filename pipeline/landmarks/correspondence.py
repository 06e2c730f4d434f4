"""Stage 3 for a pair: which events of clip A go with which of clip B (``landmarks.select: matched``;
docs/design.md section 6, "Correspondence"; issue #16).

A monotone sequence alignment (a DP over the two time-sorted event sequences, as in edit distance): each event
is either paired with one event of the other clip, or left unmatched at the price ``unmatched_cost``. Pairs
keep the order of both sequences. The cost of pairing A's event ``i`` with B's event ``j`` is

    c(i, j) = ((pred_b(t_a_i) - t_b_j) / time_scale_s)^2 + feature_weight * sum_k (log(x_a_ik / x_b_jk))^2

where ``pred_b`` is B's time predicted for A's time by the landmark-free elastic warp (elastic-reparam) and the
features are the events' amplitudes, durations and (jumps) heights, compared as ratios; kind agreement is a hard
cost: events of different kinds or sides cannot be paired (a jump pairs only with a jump, never with a lift peak
or a knee crossing). A pair costing more than two unmatched events is never taken (leaving both is cheaper), so
every pair is within ``time_scale_s * sqrt(2 * unmatched_cost)`` of its predicted time.

:func:`align_events` solves the DP (O(n m)); :func:`brute_force_alignment` enumerates every monotone matching (the
test of the DP). :func:`match_events` runs it on two clips' events and says, for each unmatched event, why.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from pipeline.landmarks.events import Event

__all__ = ["CorrespondenceOptions", "EventMatch", "affine_clocks", "align_events", "alignment_cost",
           "brute_force_alignment", "implausible_steps", "match_events", "pair_cost", "step_period_ratio"]


@dataclass(frozen=True)
class CorrespondenceOptions:
    """Costs of the event alignment.

    Attributes
    ----------
    time_scale_s : float
        A pair whose B event is this far from its predicted time costs 1.
    unmatched_cost : float
        Price of leaving one event unmatched.
    feature_weight : float
        Weight of the squared log-ratios of the features.
    kinds : tuple of str
        The event kinds taking part in the alignment.
    landmark_kinds : tuple of str
        The kinds whose pairs become landmarks. ``start`` and ``stop`` are soft (the speed gate's transitions
        move with its threshold): they vote in the alignment (a clip that starts from standing is placed against
        the other's start) but are no landmarks.
    tie_cost : float
        With free ends, clocks whose alignments cost within this of the cheapest are near-ties; the one least
        shifted from the whole-clip warp wins.
    """

    time_scale_s: float = 0.15
    unmatched_cost: float = 1.0
    feature_weight: float = 0.5
    kinds: tuple[str, ...] = ("knee", "clearance", "turn", "start", "stop")
    landmark_kinds: tuple[str, ...] = ("knee", "clearance", "turn")
    tie_cost: float = 0.05


@dataclass
class EventMatch:
    """The alignment of two clips' events.

    Attributes
    ----------
    pairs : list of (int, int)
        Indices into ``events_a`` and ``events_b``, increasing in both.
    cost : float
        Total cost (pairs plus unmatched prices).
    events_a, events_b : list of Event
    unmatched_a, unmatched_b : list of (int, str)
        Index and reason of each unmatched event.
    pair_costs : list of float
    """

    pairs: list[tuple[int, int]]
    cost: float
    events_a: list[Event]
    events_b: list[Event]
    unmatched_a: list[tuple[int, str]] = field(default_factory=list)
    unmatched_b: list[tuple[int, str]] = field(default_factory=list)
    pair_costs: list[float] = field(default_factory=list)
    clock: str = "warp"

    def frames(self, kinds: Sequence[str] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The pairs' frames in A and in B (the landmarks of eq. 3.1), of the given kinds only if ``kinds``."""
        use = [(i, j) for i, j in self.pairs if kinds is None or self.events_a[i].kind in kinds]
        fa = np.array([self.events_a[i].frame for i, _ in use], dtype=np.float64)
        fb = np.array([self.events_b[j].frame for _, j in use], dtype=np.float64)
        return fa, fb

    def record(self) -> dict:
        """JSON-ready: every pair, every unmatched event and why."""
        def ev(e: Event) -> dict:
            return {"kind": e.kind, "side": e.side, "frame": float(e.frame)}

        return {
            "pairs": [{"a": ev(self.events_a[i]), "b": ev(self.events_b[j]), "cost": float(c)}
                      for (i, j), c in zip(self.pairs, self.pair_costs, strict=True)],
            "unmatched_a": [{**ev(self.events_a[i]), "reason": r} for i, r in self.unmatched_a],
            "unmatched_b": [{**ev(self.events_b[j]), "reason": r} for j, r in self.unmatched_b],
            "cost": float(self.cost), "clock": self.clock,
        }


def pair_cost(a: Event, b: Event, predicted_b_s: float, options: CorrespondenceOptions) -> float:
    """Cost of pairing ``a`` with ``b`` (``inf`` for other kinds or sides); ``predicted_b_s``: B's time that the
    landmark-free warp gives for ``a``'s time."""
    if a.kind != b.kind or a.side != b.side:
        return math.inf
    c = ((predicted_b_s - b.time_s) / options.time_scale_s) ** 2
    for k, xa in a.features.items():
        xb = b.features.get(k)
        if xb is not None and xa > 0 and xb > 0:
            c += options.feature_weight * math.log(xa / xb) ** 2
    return float(c)


def align_events(cost: np.ndarray, unmatched_cost: float) -> tuple[list[tuple[int, int]], float]:
    """Minimum-cost monotone alignment of two sequences given the pair costs ``cost (n, m)`` (inf: not allowed)
    and a price per unmatched element; returns the pairs and the total cost."""
    n, m = cost.shape
    D = np.empty((n + 1, m + 1))
    D[:, 0] = np.arange(n + 1) * unmatched_cost
    D[0, :] = np.arange(m + 1) * unmatched_cost
    move = np.zeros((n + 1, m + 1), dtype=np.int8)  # 0 pair, 1 skip A, 2 skip B
    move[1:, 0] = 1
    move[0, 1:] = 2
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            best, how = D[i - 1, j] + unmatched_cost, 1
            if D[i, j - 1] + unmatched_cost < best:
                best, how = D[i, j - 1] + unmatched_cost, 2
            c = cost[i - 1, j - 1]
            if D[i - 1, j - 1] + c < best:
                best, how = D[i - 1, j - 1] + c, 0
            D[i, j], move[i, j] = best, how
    pairs = []
    i, j = n, m
    while i > 0 or j > 0:
        how = move[i, j]
        if how == 0:
            pairs.append((i - 1, j - 1))
            i, j = i - 1, j - 1
        elif how == 1:
            i -= 1
        else:
            j -= 1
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
    for i in range(1, n + 1):
        c = prev + u
        c[:, 1:] = np.minimum(c[:, 1:], prev[:, :-1] + c3[:, i - 1])
        prev = ramp + np.minimum.accumulate(c - ramp, axis=1)
    return float(prev[0, m]) if single else prev[:, m].copy()


def brute_force_alignment(cost: np.ndarray, unmatched_cost: float) -> float:
    """The minimum of :func:`align_events`'s objective over every monotone matching, by enumeration (tests)."""
    n, m = cost.shape
    best = (n + m) * unmatched_cost
    for k in range(1, min(n, m) + 1):
        for ia in itertools.combinations(range(n), k):
            for jb in itertools.combinations(range(m), k):
                c = sum(cost[i, j] for i, j in zip(ia, jb, strict=True)) + (n + m - 2 * k) * unmatched_cost
                best = min(best, c)
    return float(best)


def step_period_ratio(events_a: Sequence[Event], events_b: Sequence[Event]) -> float:
    """B's gait period over A's: the ratio of the median intervals between same-side knee crossings (1 when a clip
    has fewer than two)."""
    def period(ev: Sequence[Event]) -> float | None:
        gaps = []
        for side in ("left", "right"):
            t = [e.time_s for e in ev if e.kind == "knee" and e.side == side]
            gaps += list(np.diff(t))
        return float(np.median(gaps)) if gaps else None

    pa, pb = period(events_a), period(events_b)
    return pb / pa if pa and pb else 1.0


def affine_clocks(events_a: Sequence[Event], events_b: Sequence[Event], rate: float,
                  resolution_s: float = 0.02) -> list[float]:
    """Offsets ``o`` of the clocks ``t_b = o + rate t_a`` that put some pair of same-kind, same-side events
    exactly on each other (rounded to ``resolution_s``, unique): the candidates of free-end correspondence, where
    one clip has steps the other has not and a warp over whole clips would spread the events."""
    out = {round((b.time_s - rate * a.time_s) / resolution_s) * resolution_s
           for a in events_a for b in events_b if a.kind == b.kind and a.side == b.side}
    return sorted(out)


def _compatible_costs(ea: Sequence[Event], eb: Sequence[Event], opts: CorrespondenceOptions
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The clock-free parts of the pair costs: the feature term (inf for other kinds or sides), A's and B's times."""
    feat = np.array([[pair_cost(a, b, b.time_s, opts) for b in eb] for a in ea], dtype=np.float64)
    return (feat.reshape(len(ea), len(eb)), np.array([a.time_s for a in ea], dtype=np.float64),
            np.array([b.time_s for b in eb], dtype=np.float64))


def implausible_steps(pairs: Sequence[tuple[int, int]], ta: np.ndarray, tb: np.ndarray, max_rate: float) -> int:
    """How many consecutive pairs imply B playing faster than ``max_rate`` or slower than ``1 / max_rate``
    between them (B's seconds per A's second)."""
    bad = 0
    for (i0, j0), (i1, j1) in zip(pairs, pairs[1:], strict=False):
        da, db = ta[i1] - ta[i0], tb[j1] - tb[j0]
        if da <= 0 or db <= 0 or not 1.0 / max_rate <= db / da <= max_rate:
            bad += 1
    return bad


def match_events(events_a: Sequence[Event], events_b: Sequence[Event], predict_b_s: Callable[[float], float],
                 options: CorrespondenceOptions | None = None, free_ends: bool = False,
                 max_rate: float | None = None) -> EventMatch:
    """Align two clips' events (the kinds of ``options.kinds``); ``predict_b_s`` maps A's time (s) to B's by the
    landmark-free warp.

    ``free_ends``: also try the clocks ``t_b = o + r t_a`` (:func:`affine_clocks`, ``r`` the gait-period ratio
    :func:`step_period_ratio`) and keep the cheapest alignment; the warp's clock wins ties. With clips of other
    lengths the landmark-free warp (fixed ends) stretches one over the other and predicts the events spread out;
    an offset clock finds the common part. ``EventMatch.clock`` says which clock won. ``max_rate``: each clock's
    alignment pays ``unmatched_cost`` more per consecutive pair that implies B playing faster than ``max_rate``
    or slower than its inverse (:func:`implausible_steps`), so that a clock skipping steps loses.
    """
    opts = options or CorrespondenceOptions()
    ea = [e for e in events_a if e.kind in opts.kinds]
    eb = [e for e in events_b if e.kind in opts.kinds]
    feat, ta, tb = _compatible_costs(ea, eb, opts)
    clocks: list[tuple[str, np.ndarray]] = [("warp", np.array([predict_b_s(t) for t in ta], dtype=np.float64))]
    if free_ends and ea and eb:
        rate = step_period_ratio(ea, eb)
        clocks += [(f"offset {o:+.2f} s, rate {rate:.3f}", o + rate * ta) for o in affine_clocks(ea, eb, rate)]
    # Each clock's alignment cost first (cheap, no traceback); then the full DP and the plausibility penalty in
    # increasing order of that cost, until the cost alone exceeds the best total so far plus the tie margin (the
    # penalty only adds, so no clock left out could win or tie).
    preds = np.stack([pred_arr for _, pred_arr in clocks]).reshape(len(clocks), len(ea))
    costs = feat[None] + ((preds[:, :, None] - tb[None, None, :]) / opts.time_scale_s) ** 2
    raw = alignment_cost(costs, opts.unmatched_cost)
    tried = []
    for k in sorted(range(len(clocks)), key=lambda k: (raw[k], k)):
        if tried and raw[k] > min(t[0] for t in tried) + opts.tie_cost:
            break
        name, pred_arr = clocks[k]
        pairs, total = align_events(costs[k], opts.unmatched_cost)
        if max_rate is not None:
            total += opts.unmatched_cost * implausible_steps(pairs, ta, tb, max_rate)
        # How far the clock moves B's start from A's (0 for the warp of whole clips).
        shift = 0.0 if k == 0 else abs(float(pred_arr[0] - clocks[0][1][0]))
        tried.append((total, shift, k, name, pred_arr, pairs, costs[k]))
    # The cheapest; among near-ties (a periodic walk pairs as well one cycle later) the least shifted from the
    # whole-clip warp: material is cut only where the events say so.
    low = min(t[0] for t in tried)
    total, _, _, clock, pred_arr, pairs, cost = min((t for t in tried if t[0] <= low + opts.tie_cost),
                                                   key=lambda t: (t[1], t[0], t[2]))
    pred = [float(x) for x in pred_arr]
    # Pairs must be strictly increasing in both clips' frames (two events of one clip at the same frame, e.g. a
    # lift peak on a knee crossing, would give a landmark interval of length 0): later duplicates are dropped.
    kept: list[tuple[int, int]] = []
    dropped: dict[str, set[int]] = {"a": set(), "b": set()}
    for i, j in pairs:
        if kept and (ea[i].frame <= ea[kept[-1][0]].frame + 1e-6 or eb[j].frame <= eb[kept[-1][1]].frame + 1e-6):
            dropped["a"].add(i)
            dropped["b"].add(j)
            continue
        kept.append((i, j))
    paired_a = {i for i, _ in kept}
    paired_b = {j for _, j in kept}
    limit = opts.time_scale_s * math.sqrt(2 * opts.unmatched_cost)

    def why_a(i: int) -> str:
        if i in dropped["a"]:
            return "paired at the same frame as an earlier pair"
        same = [j for j, b in enumerate(eb) if b.kind == ea[i].kind and b.side == ea[i].side]
        if not same:
            return f"B has no {ea[i].kind} event of side {ea[i].side}"
        j = min(same, key=lambda j: abs(eb[j].time_s - pred[i]))
        gap = eb[j].time_s - pred[i]
        if abs(gap) > limit:
            return (f"nearest {ea[i].kind} event of B is {gap:+.3f} s from the predicted time (beyond "
                    f"{limit:.3f} s)")
        return "its candidates are paired with other events (order or features)"

    def why_b(j: int) -> str:
        if j in dropped["b"]:
            return "paired at the same frame as an earlier pair"
        same = [i for i, a in enumerate(ea) if a.kind == eb[j].kind and a.side == eb[j].side]
        if not same:
            return f"A has no {eb[j].kind} event of side {eb[j].side}"
        i = min(same, key=lambda i: abs(pred[i] - eb[j].time_s))
        gap = eb[j].time_s - pred[i]
        if abs(gap) > limit:
            return (f"nearest {eb[j].kind} event of A predicts {-gap:+.3f} s from it (beyond {limit:.3f} s; "
                    "outside A's span?)")
        return "its candidates are paired with other events (order or features)"

    return EventMatch(
        pairs=kept, cost=total, events_a=ea, events_b=eb, clock=clock,
        unmatched_a=[(i, why_a(i)) for i in range(len(ea)) if i not in paired_a],
        unmatched_b=[(j, why_b(j)) for j in range(len(eb)) if j not in paired_b],
        pair_costs=[float(cost[i, j]) for i, j in kept],
    )
