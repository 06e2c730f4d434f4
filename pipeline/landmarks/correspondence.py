"""Stage 3 for a pair: which events of clip A go with which of clip B (``landmarks.select: matched``;
docs/design.md section 6, "Correspondence"; issues #16 and #24).

Salience first (issue #24). Rare events lead, knee crossings follow:

1. **Salient events** (clearances: kinds ``clearance``, ``lift`` and ``jump``, one class, so an obstacle cleared
   by two foot lifts pairs with the same obstacle jumped; turns; starts; stops) are aligned first, by a monotone
   alignment (:func:`pipeline.landmarks.alignment.sparse_alignment`) whose pair cost is

       c(i, j) = ((clock(t_a_i) - t_b_j) / s_sal)^2 + feature_weight * sum_k (log(x_a_ik / x_b_jk))^2
                 + flight_mismatch_cost [one flies, the other steps over] + side_mismatch_cost [other foot],

   with a broad time scale ``s_sal`` (``salient_time_scale_periods`` of A's own gait period, at least
   ``salient_time_scale_min_s``): the landmark-free clock may place an obstacle a second off, so order and
   features decide. Leaving a salient event unmatched costs ``salient_unmatched_cost`` (10x a knee crossing's),
   so pairs of ordinary crossings never outbid an obstacle. Consecutive salient pairs that imply B playing
   faster than ``max_rate`` (or slower than its inverse) lose the costlier of the two.
2. **A piecewise clock.** The salient pairs of the anchor kinds (clearances and turns; starts and stops are
   soft: the speed gate's threshold moves them) cut both clips into segments. Inside each, the knee crossings
   are aligned (same side only) under the better of two clocks: the straight line between the segment's anchors,
   or the landmark-free warp mapped affinely onto them (before the first and after the last anchor: the base
   clock shifted through the anchor, or the gait-period ratio from it). The pairing window is proportional to
   the segment: ``max(time_scale_s * sqrt(2 unmatched_cost), segment_window * segment duration)``, at most
   ``max_window_periods`` of B's gait period (so that a crossing never pairs one cycle off).
3. **Base clocks.** The landmark-free warp over whole clips; with ``free_ends`` also the clocks
   ``t_b = o + r t_a`` (``r`` the gait-period ratio) that put an event near either clip's start on an event of
   the other, scored cheaply (every event against its nearest partner, vectorised), the best few solved in full.
   The cheapest total wins; among near-ties the clock least shifted from the warp.

Every step works on candidate pairs inside a window (a few per event), never on a full ``n x m`` array, so the
correspondence is near-linear in the number of events (bench/long_takes.py).

:func:`match_events` returns an :class:`EventMatch`: every pair, and every unmatched event with the reason.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.landmarks.alignment import (
    Clock,
    EventFeatures,
    align_events,
    alignment_cost,
    brute_force_alignment,
    local_rate,
    sparse_alignment,
    vector_clock,
    window_candidates,
)
from pipeline.landmarks.events import Event

__all__ = ["ANCHOR_KINDS", "CLEARANCE_KINDS", "SALIENT_KINDS", "CorrespondenceOptions", "EventMatch",
           "align_events", "alignment_cost", "brute_force_alignment", "event_class", "implausible_steps", "is_salient",
           "match_events", "pair_cost", "sparse_alignment", "step_period_ratio"]

#: Kinds of the one "clearance" class: before and after issue #24 merged ``lift`` and ``jump`` into ``clearance``.
CLEARANCE_KINDS = ("clearance", "lift", "jump")
#: Rare events, aligned before the knee crossings.
SALIENT_KINDS = (*CLEARANCE_KINDS, "turn", "start", "stop")
#: Salient kinds whose pairs cut the clips into the piecewise clock's segments.
ANCHOR_KINDS = (*CLEARANCE_KINDS, "turn")


@dataclass(frozen=True)
class CorrespondenceOptions:
    """Costs of the event alignment (see the module docstring for the formulas).

    Attributes
    ----------
    time_scale_s : float
        Knee crossings: a pair this far from its predicted time costs 1 (outside anchored segments).
    unmatched_cost : float
        Price of leaving one knee crossing unmatched.
    feature_weight : float
        Weight of the squared log-ratios of the features.
    kinds : tuple of str
        The event kinds taking part in the alignment.
    landmark_kinds : tuple of str
        The kinds whose pairs become landmarks of eq. 3.1 (starts and stops vote but are no landmarks).
    tie_cost : float
        Base clocks whose alignments cost within this of the cheapest are near-ties.
    salient_unmatched_cost : float
        Price of leaving one salient event (clearance, turn, start, stop) unmatched.
    salient_time_scale_periods, salient_time_scale_min_s : float
        Salient pairs: the time scale is this many of A's gait periods, at least the minimum (seconds; also the
        scale when A has no gait period).
    flight_mismatch_cost : float
        A clearance with both feet airborne paired with one stepped over.
    side_mismatch_cost : float
        A clearance of the left foot paired with one of the right.
    segment_window : float
        Knee window inside a segment between two anchors, as a fraction of the segment's duration in B.
    max_window_periods : float
        Cap of that window, in B's gait periods.
    end_events : int
        Free ends: offset clocks pair one of the first ``end_events`` events of a kind in either clip.
    max_clocks : int
        Free ends: offset clocks solved in full (the best by the cheap score).
    salient_turn_deg : float
        Turns of at least this many degrees are salient; smaller ones (the heading's sway in a straight walk:
        12-28 degrees on every shared clip, against 55-183 for real turns) are paired like knee crossings.
    side_swap_cost : float
        In a segment next to an anchor, knee crossings may pair with the other side's (an obstacle cleared with
        the other lead leg) at this price per pair.
    """

    time_scale_s: float = 0.15
    unmatched_cost: float = 1.0
    feature_weight: float = 0.5
    kinds: tuple[str, ...] = ("knee", *SALIENT_KINDS)
    landmark_kinds: tuple[str, ...] = ("knee", *ANCHOR_KINDS)
    tie_cost: float = 0.05
    salient_unmatched_cost: float = 10.0
    salient_time_scale_periods: float = 1.0
    salient_time_scale_min_s: float = 0.5
    flight_mismatch_cost: float = 0.5
    side_mismatch_cost: float = 0.25
    segment_window: float = 0.1
    max_window_periods: float = 0.45
    end_events: int = 3
    max_clocks: int = 6
    salient_turn_deg: float = 40.0
    side_swap_cost: float = 0.3


def event_class(kind: str) -> str:
    """``clearance`` for every clearance kind (``clearance``, ``lift``, ``jump``), else the kind."""
    return "clearance" if kind in CLEARANCE_KINDS else kind


def _key(e: Event) -> tuple[str, str | None]:
    """What must agree for a pair: the class, and the side for knee crossings and turns."""
    cls = event_class(e.kind)
    return (cls, e.side if cls in ("knee", "turn") else None)


def is_salient(e: Event, options: CorrespondenceOptions) -> bool:
    """Clearances, starts, stops, and turns of at least ``options.salient_turn_deg``."""
    if e.kind == "turn":
        return float(e.features.get("amplitude", 0.0)) >= options.salient_turn_deg
    return e.kind in SALIENT_KINDS


def _airborne(e: Event) -> bool:
    return e.kind == "jump" or float(e.features.get("flight", 0.0)) > 0.5


def _feature_cost(a: Event, b: Event, options: CorrespondenceOptions) -> float:
    c = 0.0
    for k, xa in a.features.items():
        xb = b.features.get(k)
        if k != "flight" and xb is not None and xa > 0 and xb > 0:
            c += options.feature_weight * math.log(xa / xb) ** 2
    if event_class(a.kind) == "clearance":
        if _airborne(a) != _airborne(b):
            c += options.flight_mismatch_cost
        if a.side is not None and b.side is not None and a.side != b.side:
            c += options.side_mismatch_cost
    return c


def pair_cost(a: Event, b: Event, predicted_b_s: float, options: CorrespondenceOptions,
              time_scale_s: float | None = None) -> float:
    """Cost of pairing ``a`` with ``b`` (``inf`` for other classes, or other sides of knee crossings and turns);
    ``predicted_b_s``: B's time the clock gives for ``a``'s time; ``time_scale_s`` (default
    ``options.time_scale_s``) the time that costs 1."""
    if _key(a) != _key(b):
        return math.inf
    s = options.time_scale_s if time_scale_s is None else time_scale_s
    return float(((predicted_b_s - b.time_s) / s) ** 2 + _feature_cost(a, b, options))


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
    clock : str
        The base clock that won.
    segments : list of dict
        The piecewise clock: each segment's span, clock, window and pairs.
    """

    pairs: list[tuple[int, int]]
    cost: float
    events_a: list[Event]
    events_b: list[Event]
    unmatched_a: list[tuple[int, str]] = field(default_factory=list)
    unmatched_b: list[tuple[int, str]] = field(default_factory=list)
    pair_costs: list[float] = field(default_factory=list)
    clock: str = "warp"
    segments: list[dict] = field(default_factory=list)

    def frames(self, kinds: Sequence[str] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The pairs' frames in A and in B (the landmarks of eq. 3.1), of the given kinds only if ``kinds``."""
        use = [(i, j) for i, j in self.pairs if kinds is None or self.events_a[i].kind in kinds]
        fa = np.array([self.events_a[i].frame for i, _ in use], dtype=np.float64)
        fb = np.array([self.events_b[j].frame for _, j in use], dtype=np.float64)
        return fa, fb

    def record(self) -> dict:
        """JSON-ready: every pair, every unmatched event and why, and the piecewise clock's segments."""
        def ev(e: Event) -> dict:
            return {"kind": e.kind, "side": e.side, "frame": float(e.frame)}

        return {
            "pairs": [{"a": ev(self.events_a[i]), "b": ev(self.events_b[j]), "cost": float(c)}
                      for (i, j), c in zip(self.pairs, self.pair_costs, strict=True)],
            "unmatched_a": [{**ev(self.events_a[i]), "reason": r} for i, r in self.unmatched_a],
            "unmatched_b": [{**ev(self.events_b[j]), "reason": r} for j, r in self.unmatched_b],
            "cost": float(self.cost), "clock": self.clock, "segments": list(self.segments),
        }


def step_period_ratio(events_a: Sequence[Event], events_b: Sequence[Event]) -> float:
    """B's gait period over A's: the ratio of the median intervals between same-side knee crossings (1 when a clip
    has fewer than two)."""
    pa, pb = gait_period(events_a), gait_period(events_b)
    return pb / pa if pa and pb else 1.0


def gait_period(events: Sequence[Event]) -> float | None:
    """Median interval between same-side knee crossings (seconds), None without two of one side."""
    gaps: list[float] = []
    for side in ("left", "right"):
        t = [e.time_s for e in events if e.kind == "knee" and e.side == side]
        gaps += list(np.diff(t))
    return float(np.median(gaps)) if gaps else None


def implausible_steps(pairs: Sequence[tuple[int, int]], ta: np.ndarray, tb: np.ndarray, max_rate: float) -> int:
    """How many consecutive pairs imply B playing faster than ``max_rate`` or slower than ``1 / max_rate``
    between them (B's seconds per A's second)."""
    bad = 0
    for (i0, j0), (i1, j1) in zip(pairs, pairs[1:], strict=False):
        da, db = ta[i1] - ta[i0], tb[j1] - tb[j0]
        if da <= 0 or db <= 0 or not 1.0 / max_rate <= db / da <= max_rate:
            bad += 1
    return bad


@dataclass
class _Solution:
    total: float
    pairs: list[tuple[int, int]]
    costs: list[float]
    pred: np.ndarray          # B time predicted for each A event (NaN: not predicted)
    window: np.ndarray        # pairing window (s) of each A event
    dropped: dict[int, str]   # A event -> reason it lost its pair (rate, order)
    dropped_b: dict[int, str]
    segments: list[dict]
    name: str = "warp"
    shift: float = 0.0


class _Pair:
    """One clip pair's events and what every solution shares."""

    def __init__(self, ea: list[Event], eb: list[Event], opts: CorrespondenceOptions, max_rate: float | None):
        self.ea, self.eb, self.opts, self.max_rate = ea, eb, opts, max_rate
        self.ta = np.array([e.time_s for e in ea], dtype=np.float64)
        self.tb = np.array([e.time_s for e in eb], dtype=np.float64)
        self.feat = EventFeatures(ea, eb)
        sal_a = [is_salient(e, opts) for e in ea]
        sal_b = [is_salient(e, opts) for e in eb]
        self.sal_a = np.flatnonzero(np.array(sal_a, dtype=bool)).astype(np.int64)
        self.sal_b = np.flatnonzero(np.array(sal_b, dtype=bool)).astype(np.int64)
        # Minor events (knee crossings, small turns), grouped by class and side: paired inside the segments.
        keys = sorted({_key(e) for e, s in zip((*ea, *eb), sal_a + sal_b, strict=True) if not s}, key=str)
        self.knee_a = {k: np.array([i for i, e in enumerate(ea) if not sal_a[i] and _key(e) == k], dtype=np.int64)
                       for k in keys}
        self.knee_b = {k: np.array([j for j, e in enumerate(eb) if not sal_b[j] and _key(e) == k], dtype=np.int64)
                       for k in keys}
        self.period_a, self.period_b = gait_period(ea), gait_period(eb)
        self.rate = self.period_b / self.period_a if self.period_a and self.period_b else 1.0
        self.sal_scale = max(opts.salient_time_scale_min_s,
                             opts.salient_time_scale_periods * (self.period_a or 0.0))
        self.base_window = opts.time_scale_s * math.sqrt(2 * opts.unmatched_cost)
        self.sal_window = self.sal_scale * math.sqrt(2 * opts.salient_unmatched_cost)

    # -- step 1: salient events ------------------------------------------------------------------------------
    def salient(self, clock: Clock, pred: np.ndarray, window: np.ndarray, dropped: dict, dropped_b: dict
                ) -> tuple[list[tuple[int, int]], list[float], float]:
        opts, ea, eb = self.opts, self.ea, self.eb
        sa, sb = self.sal_a, self.sal_b
        u = opts.salient_unmatched_cost
        if sa.size:
            pred[sa] = clock(self.ta[sa])
            window[sa] = self.sal_window
        if not sa.size or not sb.size:
            return [], [], u * (sa.size + sb.size)
        ia, jb = [], []
        for key in {_key(ea[i]) for i in sa}:
            ka = sa[[_key(ea[i]) == key for i in sa]]
            kb = sb[[_key(eb[j]) == key for j in sb]]
            if not kb.size:
                continue
            k, l = window_candidates(pred[ka], self.tb[kb], self.sal_window)
            ia.append(ka[k])
            jb.append(kb[l])
        if not ia:
            return [], [], u * (sa.size + sb.size)
        ia_g, jb_g = np.concatenate(ia), np.concatenate(jb)
        cost = np.array([pair_cost(ea[i], eb[j], pred[i], opts, self.sal_scale) for i, j in zip(ia_g, jb_g,
                                                                                               strict=True)])
        # Local indices of the salient sequences for the solver.
        loc_a = np.searchsorted(sa, ia_g)
        loc_b = np.searchsorted(sb, jb_g)
        chosen, _ = sparse_alignment(loc_a, loc_b, cost, sa.size, sb.size, u)
        pairs = [(int(ia_g[c]), int(jb_g[c])) for c in chosen]
        costs = [float(cost[c]) for c in chosen]
        if self.max_rate is not None:
            pairs, costs = self._plausible(pairs, costs, dropped, dropped_b)
        total = sum(costs) + u * (sa.size + sb.size - 2 * len(pairs))
        return pairs, costs, float(total)

    def _plausible(self, pairs, costs, dropped, dropped_b):
        """Drop, one at a time, the costlier of two consecutive salient pairs implying B faster than ``max_rate``
        or slower than its inverse."""
        r = self.max_rate
        assert r is not None  # called only with a rate bound
        while True:
            bad = None
            for k in range(len(pairs) - 1):
                (i0, j0), (i1, j1) = pairs[k], pairs[k + 1]
                da, db = self.ta[i1] - self.ta[i0], self.tb[j1] - self.tb[j0]
                if da > 0 and db > 0 and 1.0 / r <= db / da <= r:
                    continue
                bad = (k if costs[k] >= costs[k + 1] else k + 1, db / da if da > 0 else math.inf)
                break
            if bad is None:
                return pairs, costs
            k, ratio = bad
            i, j = pairs.pop(k)
            costs.pop(k)
            why = (f"its pair with {self.eb[j].kind} of B at {self.tb[j]:.2f} s implied B playing {ratio:.2f}x "
                   f"A's speed next to another salient pair (beyond {r:g}x)")
            dropped[i] = why
            dropped_b[j] = why

    def _plausible_minor(self, pairs, costs, dropped, dropped_b):
        """Of two consecutive landmark pairs implying B faster than ``max_rate`` (or slower than its inverse), drop
        the costlier minor one (a knee crossing or small turn; anchors stay), until none is left. Starts and stops
        are no landmarks (the warp need not follow them): they take no part. Returns the pairs, their costs and
        what the dropped pairs add to the total (two unmatched prices less their cost)."""
        r, u = self.max_rate, self.opts.unmatched_cost
        assert r is not None  # called only with a rate bound
        soft = [(p, c) for p, c in zip(pairs, costs, strict=True) if self.ea[p[0]].kind not in ANCHOR_KINDS + ("knee",)]
        keep = [(p, c) for p, c in zip(pairs, costs, strict=True) if (p, c) not in soft]
        pairs, costs = [p for p, _ in keep], [c for _, c in keep]
        minor = [not is_salient(self.ea[i], self.opts) for i, _ in pairs]
        extra = 0.0
        k = 0
        while k < len(pairs) - 1:
            (i0, j0), (i1, j1) = pairs[k], pairs[k + 1]
            da, db = self.ta[i1] - self.ta[i0], self.tb[j1] - self.tb[j0]
            if (da > 0 and db > 0 and 1.0 / r <= db / da <= r) or not (minor[k] or minor[k + 1]):
                k += 1
                continue
            drop = k if minor[k] and (not minor[k + 1] or costs[k] >= costs[k + 1]) else k + 1
            i, j = pairs.pop(drop)
            extra += 2 * u - costs.pop(drop)
            minor.pop(drop)
            dropped[i] = dropped_b[j] = (f"its pair implied B playing {db / da if da > 0 else math.inf:.2f}x A's "
                                         f"speed next to the neighbouring pair (beyond {r:g}x)")
            k = max(0, drop - 1)
        merged = sorted(list(zip(pairs, costs, strict=True)) + soft, key=lambda pc: self.ea[pc[0][0]].frame)
        return [p for p, _ in merged], [c for _, c in merged], extra

    # -- step 2: knee crossings inside the segments ----------------------------------------------------------
    def knees(self, clock: Clock, knots: list[tuple[float, float]], pred: np.ndarray, window: np.ndarray
              ) -> tuple[list[tuple[int, int]], list[float], float, list[dict]]:
        opts, u = self.opts, self.opts.unmatched_cost
        edges_a = [-math.inf] + [a for a, _ in knots] + [math.inf]
        edges_b = [-math.inf] + [b for _, b in knots] + [math.inf]
        pairs: list[tuple[int, int]] = []
        costs: list[float] = []
        total = 0.0
        segments = []
        for s in range(len(edges_a) - 1):
            a0, a1, b0, b1 = edges_a[s], edges_a[s + 1], edges_b[s], edges_b[s + 1]
            ina = {side: idx[(self.ta[idx] > a0) & (self.ta[idx] < a1)] for side, idx in self.knee_a.items()}
            inb = {side: idx[(self.tb[idx] > b0) & (self.tb[idx] < b1)] for side, idx in self.knee_b.items()}
            n_a = sum(v.size for v in ina.values())
            n_b = sum(v.size for v in inb.values())
            if n_a == 0 or n_b == 0:
                total += u * (n_a + n_b)
                continue
            w = self.base_window
            if math.isfinite(a0) and math.isfinite(a1):
                w = max(w, opts.segment_window * (b1 - b0))
                if self.period_b:
                    w = max(self.base_window, min(w, opts.max_window_periods * self.period_b))
            best: tuple[Any, ...] | None = None
            local = local_rate(self.ta, self.tb, ina, inb)
            near = [(ka1 - ka0, kb1 - kb0) for (ka0, kb0), (ka1, kb1) in zip(knots, knots[1:], strict=False)]
            adjacent = None
            if near and not math.isfinite(a0):
                adjacent = near[0][1] / near[0][0]
            elif near and not math.isfinite(a1):
                adjacent = near[-1][1] / near[-1][0]
            # Next to an anchor, the knee crossings may pair across sides: an obstacle cleared with the other
            # lead leg puts B's left crossings where A's right ones are (the anchor fixes the phase).
            swaps = (False, True) if knots else (False,)
            for name, seg_clock in self._segment_clocks(clock, a0, a1, b0, b1, local, adjacent):
                for swap in swaps:
                    got = self._align_knees(ina, inb, seg_clock, w, swap)
                    if best is None or got[2] < best[2] - 1e-12:
                        best = (*got, name + (", sides swapped" if swap else ""))
            assert best is not None  # every segment has at least one clock
            seg_pairs, seg_costs, seg_total, seg_pred, name = best
            for i, p in seg_pred.items():
                pred[i] = p
                window[i] = w
            pairs += seg_pairs
            costs += seg_costs
            total += seg_total
            segments.append({"a_s": [_finite(a0), _finite(a1)], "b_s": [_finite(b0), _finite(b1)], "clock": name,
                             "window_s": float(w), "pairs": len(seg_pairs), "knees": [n_a, n_b]})
        return pairs, costs, float(total), segments

    def _segment_clocks(self, clock: Clock, a0: float, a1: float, b0: float, b1: float,
                        local: float | None = None, adjacent: float | None = None):
        """The candidate clocks of one segment (see the module docstring); ``local``: the segment's own gait-period
        ratio, ``adjacent``: the rate of the neighbouring segment between two anchors."""
        if math.isfinite(a0) and math.isfinite(a1):
            yield "linear", lambda t: b0 + (t - a0) * (b1 - b0) / (a1 - a0)
            w0, w1 = clock(np.array([a0, a1]))
            if w1 - w0 > 1e-9:
                yield "warp", lambda t: b0 + (clock(t) - w0) * (b1 - b0) / (w1 - w0)
        elif math.isfinite(a0) or math.isfinite(a1):
            ta, tb = (a0, b0) if math.isfinite(a0) else (a1, b1)
            w = float(clock(np.array([ta]))[0])
            yield "base", lambda t: clock(t) - w + tb
            yield "base unshifted", clock  # the landmark-free warp may hold the walking right but the anchor off
            yield "period ratio", lambda t: tb + self.rate * (t - ta)
            for nm, r in (("local period ratio", local), ("adjacent rate", adjacent)):
                if r is not None and r > 0:
                    yield nm, lambda t, r=r: tb + r * (t - ta)
        else:
            yield "base", clock

    def _align_knees(self, ina: dict, inb: dict, seg_clock: Clock, w: float, swap: bool = False):
        """Align a segment's minor events under ``seg_clock`` within the window ``w``; ``swap``: knee crossings
        pair with the other side's, each pair paying ``side_swap_cost``."""
        opts, u = self.opts, self.opts.unmatched_cost
        scale = w / math.sqrt(2 * u)
        all_a = np.sort(np.concatenate(list(ina.values())))
        all_b = np.sort(np.concatenate(list(inb.values())))
        pred_all = seg_clock(self.ta[all_a])
        pred = dict(zip(all_a.tolist(), pred_all.tolist(), strict=True))
        ia, jb = [], []
        extra = []
        for key in ina:
            other = (key[0], {"left": "right", "right": "left"}.get(key[1], key[1])) if swap else key
            ka, kb = ina[key], inb.get(other, np.empty(0, dtype=np.int64))
            if not ka.size or not kb.size:
                continue
            p = np.array([pred[i] for i in ka.tolist()])
            k, l = window_candidates(p, self.tb[kb], w)
            ia.append(ka[k])
            jb.append(kb[l])
            extra.append(np.full(k.size, opts.side_swap_cost if other != key else 0.0))
        if not ia:
            return [], [], u * (all_a.size + all_b.size), pred
        ia_g, jb_g = np.concatenate(ia), np.concatenate(jb)
        p_g = np.array([pred[i] for i in ia_g.tolist()])
        cost = (((p_g - self.tb[jb_g]) / scale) ** 2 + self.feat.cost(ia_g, jb_g, opts.feature_weight)
                + np.concatenate(extra))
        chosen, total = sparse_alignment(np.searchsorted(all_a, ia_g), np.searchsorted(all_b, jb_g), cost,
                                         all_a.size, all_b.size, u)
        return ([(int(ia_g[c]), int(jb_g[c])) for c in chosen], [float(cost[c]) for c in chosen], total, pred)

    # -- one base clock --------------------------------------------------------------------------------------
    def solve(self, clock: Clock, name: str) -> _Solution:
        pred = np.full(len(self.ea), np.nan)
        window = np.full(len(self.ea), self.base_window)
        dropped: dict[int, str] = {}
        dropped_b: dict[int, str] = {}
        sal_pairs, sal_costs, sal_total = self.salient(clock, pred, window, dropped, dropped_b)
        knots = [(self.ta[i], self.tb[j]) for i, j in sal_pairs if self.ea[i].kind in ANCHOR_KINDS]
        knee_pairs, knee_costs, knee_total, segments = self.knees(clock, knots, pred, window)
        pairs, costs = self._merge(sal_pairs, sal_costs, knee_pairs, knee_costs, dropped, dropped_b)
        total = sal_total + knee_total
        if self.max_rate is not None:
            pairs, costs, extra = self._plausible_minor(pairs, costs, dropped, dropped_b)
            marks = [p for p in pairs if self.ea[p[0]].kind in self.opts.landmark_kinds]
            total += extra + self.opts.unmatched_cost * implausible_steps(marks, self.ta, self.tb, self.max_rate)
        return _Solution(total, pairs, costs, pred, window, dropped, dropped_b, segments, name)

    def _merge(self, sal_pairs, sal_costs, knee_pairs, knee_costs, dropped, dropped_b):
        """One list of pairs, strictly increasing in both clips' frames: anchors and knee pairs first (ordered by
        construction), then the soft pairs (starts, stops) where they keep the order; of two pairs at one frame
        (a clearance peak on a knee crossing) the salient one stays."""
        fa = np.array([e.frame for e in self.ea])
        fb = np.array([e.frame for e in self.eb])
        hard = [(p, c) for p, c in zip(sal_pairs, sal_costs, strict=True) if self.ea[p[0]].kind in ANCHOR_KINDS]
        soft = [(p, c) for p, c in zip(sal_pairs, sal_costs, strict=True) if self.ea[p[0]].kind not in ANCHOR_KINDS]
        rank = {p: 0 for p, _ in hard}
        items = sorted(hard + list(zip(knee_pairs, knee_costs, strict=True)),
                       key=lambda pc: (fa[pc[0][0]], rank.get(pc[0], 1)))
        kept: list[tuple[tuple[int, int], float]] = []
        for (i, j), c in items:
            if kept and (fa[i] <= fa[kept[-1][0][0]] + 1e-6 or fb[j] <= fb[kept[-1][0][1]] + 1e-6):
                dropped[i] = dropped_b[j] = "paired at the same frame as an earlier pair"
                continue
            kept.append(((i, j), c))
        for (i, j), c in soft:
            k = int(np.searchsorted([fa[p[0]] for p, _ in kept], fa[i]))
            before_ok = k == 0 or (fa[kept[k - 1][0][0]] < fa[i] - 1e-6 and fb[kept[k - 1][0][1]] < fb[j] - 1e-6)
            after_ok = k == len(kept) or (fa[kept[k][0][0]] > fa[i] + 1e-6 and fb[kept[k][0][1]] > fb[j] + 1e-6)
            if before_ok and after_ok:
                kept.insert(k, ((i, j), c))
            else:
                dropped[i] = dropped_b[j] = "its pair would cross the order of the knee-crossing pairs"
        return [p for p, _ in kept], [c for _, c in kept]


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _offset_clocks(pair: _Pair) -> list[tuple[float, float]]:
    """Free ends: offsets ``o`` of the clocks ``t_b = o + r t_a`` pairing an event among the first
    ``end_events`` of its kind in either clip with one of the other, each with a cheap score (every event
    against its nearest partner of the same class and side, both directions), best first."""
    opts, r = pair.opts, pair.rate
    groups: dict[tuple, tuple[list[int], list[int]]] = {}
    for i, e in enumerate(pair.ea):
        groups.setdefault(_key(e), ([], []))[0].append(i)
    for j, e in enumerate(pair.eb):
        groups.setdefault(_key(e), ([], []))[1].append(j)
    offsets = set()
    for ia, jb in groups.values():
        if not ia or not jb:
            continue
        ta, tb = pair.ta[ia], pair.tb[jb]
        k = opts.end_events
        for x in (tb[None, :] - r * ta[:k, None], tb[:k, None] - r * ta[None, :]):
            offsets.update(np.round(x.reshape(-1) / 0.02).astype(np.int64).tolist())
    if not offsets:
        return []
    o = np.array(sorted(offsets), dtype=np.float64) * 0.02
    score = np.zeros(o.size)
    for key, (ia, jb) in groups.items():
        sal = key[0] != "knee"
        u = opts.salient_unmatched_cost if sal else opts.unmatched_cost
        scale = pair.sal_scale if sal else opts.time_scale_s
        ta, tb = pair.ta[ia], pair.tb[jb]
        if not ia or not jb:
            score += u * (len(ia) + len(jb))
            continue
        for src, dst, fwd in ((ta, tb, True), (tb, ta, False)):
            for lo in range(0, o.size, 256):  # chunks of clocks: memory stays O(256 x events)
                oc = o[lo:lo + 256, None]
                p = oc + r * src[None, :] if fwd else (src[None, :] - oc) / r
                near = np.clip(np.searchsorted(dst, p), 1, dst.size - 1) if dst.size > 1 else np.zeros_like(p, int)
                d = np.abs(p - dst[near])
                if dst.size > 1:
                    d = np.minimum(d, np.abs(p - dst[near - 1]))
                score[lo:lo + 256] += 0.5 * np.minimum((d / scale) ** 2, 2 * u).sum(axis=1)
    order = np.argsort(score, kind="stable")
    return [(float(o[k]), float(score[k])) for k in order]


def _offset_clock(offset: float, rate: float) -> Clock:
    """The clock ``t -> offset + rate * t`` (seconds of A to seconds of B)."""
    return lambda t: offset + rate * np.asarray(t, dtype=np.float64)


def match_events(events_a: Sequence[Event], events_b: Sequence[Event], predict_b_s: Callable[[float], float],
                 options: CorrespondenceOptions | None = None, free_ends: bool = False,
                 max_rate: float | None = None) -> EventMatch:
    """Align two clips' events (the kinds of ``options.kinds``), salient events first (see the module
    docstring); ``predict_b_s`` maps A's time (s) to B's by the landmark-free warp (called on an array where it
    accepts one).

    ``free_ends``: also try the offset clocks ``t_b = o + r t_a`` and keep the cheapest total; ``EventMatch.clock``
    says which clock won. ``max_rate``: salient pairs implying B faster than ``max_rate`` (or slower than its
    inverse) next to another lose the costlier, and each base clock pays ``unmatched_cost`` per consecutive pair
    implying it (:func:`implausible_steps`), so that a clock skipping steps loses.
    """
    opts = options or CorrespondenceOptions()
    ea = sorted((e for e in events_a if e.kind in opts.kinds), key=lambda e: e.frame)
    eb = sorted((e for e in events_b if e.kind in opts.kinds), key=lambda e: e.frame)
    pair = _Pair(ea, eb, opts, max_rate)
    warp = vector_clock(predict_b_s)
    solutions = [pair.solve(warp, "warp")]
    if free_ends and ea and eb:
        w0 = float(warp(pair.ta[:1])[0])
        for o, _ in _offset_clocks(pair)[:opts.max_clocks]:
            sol = pair.solve(_offset_clock(o, pair.rate), f"offset {o:+.2f} s, rate {pair.rate:.3f}")
            sol.shift = abs(o + pair.rate * pair.ta[0] - w0)
            solutions.append(sol)
    low = min(s.total for s in solutions)
    best = min((s for s in solutions if s.total <= low + opts.tie_cost), key=lambda s: (s.shift, s.total))
    return _result(pair, best)


def _result(pair: _Pair, sol: _Solution) -> EventMatch:
    """The winning solution as an :class:`EventMatch`, with a reason for every unmatched event."""
    ea, eb, tb = pair.ea, pair.eb, pair.tb
    paired_a = {i for i, _ in sol.pairs}
    paired_b = {j for _, j in sol.pairs}
    pred = sol.pred

    def name(e: Event) -> str:
        cls = event_class(e.kind)
        side = f" of side {e.side}" if _key(e)[1] is not None else ""
        return f"{cls} event{side}" + (" (clearance, lift or jump)" if cls == "clearance" else "")

    by_key_b: dict = {}
    for j, e in enumerate(eb):
        by_key_b.setdefault(_key(e), []).append(j)
    by_key_a: dict = {}
    for i, e in enumerate(ea):
        by_key_a.setdefault(_key(e), []).append(i)

    def why_a(i: int) -> str:
        if i in sol.dropped:
            return sol.dropped[i]
        same = by_key_b.get(_key(ea[i]), [])
        if not same:
            return f"B has no {name(ea[i])}"
        if not np.isfinite(pred[i]):
            return f"B has no {name(ea[i])} between the same anchors (salient pairs)"
        t = tb[same]
        k = int(np.clip(np.searchsorted(t, pred[i]), 1, t.size - 1)) if t.size > 1 else 0
        gap = min((t[k] - pred[i], t[k - 1] - pred[i]) if t.size > 1 else (t[0] - pred[i],), key=abs)
        if abs(gap) > sol.window[i]:
            return (f"nearest {event_class(ea[i].kind)} event of B is {gap:+.3f} s from the predicted time (beyond "
                    f"{sol.window[i]:.3f} s)")
        return "its candidates are paired with other events (order or features)"

    def why_b(j: int) -> str:
        if j in sol.dropped_b:
            return sol.dropped_b[j]
        if _key(eb[j]) not in by_key_a:
            return f"A has no {name(eb[j])}"
        same = [i for i in by_key_a[_key(eb[j])] if np.isfinite(pred[i])]
        if not same:
            return f"A has no {name(eb[j])} between the same anchors (salient pairs)"
        i = same[int(np.argmin(np.abs(pred[same] - tb[j])))]
        gap = tb[j] - pred[i]
        if abs(gap) > sol.window[i]:
            return (f"nearest {event_class(eb[j].kind)} event of A predicts {-gap:+.3f} s from it (beyond "
                    f"{sol.window[i]:.3f} s; outside A's span?)")
        return "its candidates are paired with other events (order or features)"

    return EventMatch(
        pairs=sol.pairs, cost=sol.total, events_a=ea, events_b=eb, clock=sol.name,
        unmatched_a=[(i, why_a(i)) for i in range(len(ea)) if i not in paired_a],
        unmatched_b=[(j, why_b(j)) for j in range(len(eb)) if j not in paired_b],
        pair_costs=sol.costs, segments=sol.segments,
    )
