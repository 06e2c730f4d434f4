"""Loop, stage 1: which gait cycle(s) of a clip to loop (docs/design.md section 10, "Cycles"; issue #19).

A cycle runs between two knee crossings of the same side (:mod:`pipeline.landmarks.events`: the ``knee`` events,
each with its side), ``N`` cycles between crossing ``i`` and crossing ``i + N`` of one side, with exactly ``N``
crossings of the other side between them (no crossing missed). Candidates are refused where the span, widened
by ``margin_s``, touches a start, a stop, a turn or a clearance (an obstacle step or a jump is not the typical gait),
or where the speed gate is closed on any of its frames. A walk that turns all along (every candidate near a turn,
and near nothing else) still loops: the closest of those candidates is kept, with a warning naming the turn (the
loop then turns the same every cycle; issue #24: every shared walk of at least 2.5 s loops).

The cycle is the frames ``start .. end - 1`` of the curve; frame ``end`` is where the motion has come round again,
the frame that the loop replaces by ``start``. A loop may begin at any of its frames: ``start`` is the frame of
the first cycle (from its first crossing on) where the curve moves slowest (speed over ``+-0.05 s``), where a
pose step hides best and a velocity difference is smallest (in a walk, near a foot contact, about a quarter cycle
after the crossing), and ``end`` is searched within ``search_s`` of ``start`` plus the crossings' distance
(rounded). Of all candidates, the one whose ends are closest in the distance below is kept.

**End distance.** ``D^2 = |c(end) - c(start)|^2 + (tau |v(end) - v(start)|)^2`` on the unrolled (matching) curve
``c``, with ``v`` the velocity over ``+-velocity_s`` and ``tau = 0.1 s``: the pose gap and the velocity gap, in
radians. Why not the SRV distance of short windows around the ends: the SRV is blind to translation, so two windows
at different poses that move alike are at distance zero, yet the pose gap is the larger part of a seam and the
part that the closing projection (:mod:`pipeline.loop.closing`) must spread over the cycle; the velocity term is
what the SRV distance would see, the kink that no closure removes. Both gaps are measured where the seam is.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from pipeline.errors import InputError, MocapError
from pipeline.landmarks.events import ClipEvents

__all__ = ["BLOCKING_KINDS", "CycleSpan", "NoCycleError", "choose_cycles", "end_distance"]

#: Event kinds a cycle keeps away from.
BLOCKING_KINDS = ("start", "stop", "turn", "clearance")
#: Time scale of the velocity term of the end distance, seconds.
TAU_S = 0.1


class NoCycleError(MocapError):
    """A clip without a usable gait cycle (too few knee crossings, or every candidate near a start, stop or turn)."""


@dataclass(frozen=True)
class CycleSpan:
    """The chosen span: curve frames ``start .. end - 1`` (``end`` comes round to ``start``).

    Attributes
    ----------
    start, end : int
        Curve frames (add the curve's ``first_frame`` for the clip's frames).
    side : str
        The side of the bounding knee crossings.
    crossings : tuple of float
        The two bounding crossings, curve frames (subframe).
    n_cycles : int
    distance : float
        The end distance ``D`` (radians) of the chosen ends.
    candidates : list of dict
        Every candidate: its crossings and either its distance or why it was refused.
    """

    start: int
    end: int
    side: str
    crossings: tuple[float, float]
    n_cycles: int
    distance: float
    candidates: list[dict] = field(default_factory=list)

    @property
    def n_frames(self) -> int:
        return self.end - self.start


def _velocity(c: np.ndarray, frames: np.ndarray, w: int, dt: float) -> np.ndarray:
    """Velocity (k, d) of the curve ``c`` at ``frames``: the difference over ``+-w`` frames (one-sided at the
    clip's ends)."""
    n = c.shape[0]
    lo = np.clip(frames - w, 0, n - 1)
    hi = np.clip(frames + w, 0, n - 1)
    return (c[hi] - c[lo]) / (np.maximum(hi - lo, 1) * dt)[:, None]


def end_distance(c: np.ndarray, frame_time_s: float, starts: np.ndarray, ends: np.ndarray,
                 velocity_s: float = 0.05) -> np.ndarray:
    """``D`` (radians) for every pair of ``starts`` (m,) and ``ends`` (k,) frames of the curve ``c`` (n, d): (m, k)."""
    s, e = np.asarray(starts, dtype=np.int64), np.asarray(ends, dtype=np.int64)
    w = max(1, int(round(velocity_s / frame_time_s)))
    vs, ve = _velocity(c, s, w, frame_time_s), _velocity(c, e, w, frame_time_s)
    dp = c[e][None, :, :] - c[s][:, None, :]
    dv = ve[None, :, :] - vs[:, None, :]
    return np.sqrt(np.sum(dp * dp, axis=-1) + TAU_S ** 2 * np.sum(dv * dv, axis=-1))


def _blockers(events: ClipEvents, first: int) -> list[tuple[float, float, str]]:
    """The frames (curve numbering, from - to) that a cycle keeps away from, each with its name: starts and stops
    at their time, turns and lifts over their duration."""
    out = []
    for e in events.events:
        if e.kind in BLOCKING_KINDS:
            half = 0.5 * e.features.get("duration", 0.0) / events.frame_time_s
            out.append((e.frame - first - half, e.frame - first + half, f"{e.kind} at {e.time_s:.2f} s"))
    return out


def choose_cycles(c: np.ndarray, frame_time_s: float, events: ClipEvents, first_frame: int = 0, n_cycles: int = 1,
                  margin_s: float = 0.2, search_s: float = 0.05) -> CycleSpan:
    """The span of ``n_cycles`` consecutive gait cycles with the closest ends (see the module docstring).

    Parameters
    ----------
    c : ndarray (n, d)
        The clip's unrolled curve (its matching values).
    events : ClipEvents
        The clip's events (:func:`pipeline.landmarks.events.detect_events`), in the clip's frames.
    first_frame : int
        Clip frames the curve dropped at its start (a T-pose): curve frame = clip frame - ``first_frame``.

    Raises
    ------
    NoCycleError
        With the reason: fewer than two same-side crossings ``n_cycles`` apart, or every candidate refused.
    """
    if n_cycles < 1:
        raise InputError(f"cycles must be >= 1, got {n_cycles}")
    n = c.shape[0]
    dt = frame_time_s
    src = events.source or "the clip"
    knees = [e for e in events.of_kind("knee") if 0 <= e.frame - first_frame <= n - 1]
    w = max(1, int(round(0.05 / dt)))
    ctx = _Search(c, dt, n_cycles, np.asarray(events.knees.gate, dtype=bool)[first_frame:first_frame + n],
                  _blockers(events, first_frame), margin_s / dt, max(1, int(round(search_s / dt))),
                  np.linalg.norm(_velocity(c, np.arange(n), w, dt), axis=1))
    candidates: list[dict] = []
    best: CycleSpan | None = None
    turning: list[tuple] = []  # candidates refused only for a turn, the fallback
    for side in ("left", "right"):
        own = [e.frame - first_frame for e in knees if e.side == side]
        other = np.array([e.frame - first_frame for e in knees if e.side != side])
        for i in range(len(own) - n_cycles):
            t0, t1 = own[i], own[i + n_cycles]
            cand: dict = {"side": side, "crossings_frame": [t0 + first_frame, t1 + first_frame]}
            candidates.append(cand)
            span = _candidate_span(ctx, cand, t0, t1, other, turning)
            if span is not None and (best is None or span.distance < best.distance):
                best = span
    if best is None:
        best, chosen = _closest_turning(ctx, turning)
        if best is not None:
            chosen["distance"] = best.distance
            warnings.warn(f"{src}: every gait cycle is near a turn; looping the closest one (frames "
                          f"{best.start + first_frame}-{best.end + first_frame}, {chosen['refused']}): the loop "
                          "turns the same every cycle", UserWarning, stacklevel=2)
    if best is None:
        raise _no_cycle_error(src, knees, candidates, n_cycles)
    return CycleSpan(best.start, best.end, best.side, best.crossings, n_cycles, best.distance, candidates)


@dataclass(frozen=True)
class _Search:
    """What every candidate of :func:`choose_cycles` is judged with: the curve ``c`` and its frame time, the cycles
    asked for, the speed gate and the curve's speed per curve frame, the blockers, the margin and the ends' search
    radius (frames)."""

    c: np.ndarray
    dt: float
    n_cycles: int
    gate: np.ndarray
    blockers: list[tuple[float, float, str]]
    margin: float
    r: int
    speed: np.ndarray


def _candidate_span(ctx: _Search, cand: dict, t0: float, t1: float, other: np.ndarray,
                    turning: list[tuple]) -> CycleSpan | None:
    """The span of the candidate between crossings ``t0`` and ``t1`` (curve frames) with its closest ends, or None
    with ``cand["refused"]`` saying why; its distance goes into ``cand``. A candidate refused only for turns joins
    ``turning`` (the fallback)."""
    n, r, n_cycles = ctx.c.shape[0], ctx.r, ctx.n_cycles
    between = int(np.sum((other > t0) & (other < t1)))
    if between != n_cycles:
        cand["refused"] = f"{between} crossings of the other side between them (expected {n_cycles})"
        return None
    length = int(round(t1 - t0))
    first = int(round(t0))
    # The seam where the motion is slowest over the first cycle (from the crossing on).
    phase = np.arange(first, min(first + int(round((t1 - t0) / n_cycles)), n - 1 - length + r))
    if phase.size == 0 or length < 4:
        cand["refused"] = "too close to the end of the clip"
        return None
    start = int(phase[np.argmin(ctx.speed[phase])])
    ends = np.arange(start + length - r, start + length + r + 1)
    ends = ends[(ends > start + 3) & (ends < n)]
    lo_f, hi_f = min(t0, start), int(ends[-1])
    hit = [why for lo, hi, why in ctx.blockers if hi >= lo_f - ctx.margin and lo <= hi_f + ctx.margin]
    if hit:
        cand["refused"] = f"near a {hit[0]}"
        if all(why.startswith("turn ") for why in hit):
            turning.append((cand, start, ends, t0, t1))
        return None
    if not ctx.gate[int(np.floor(lo_f)):hi_f + 1].all():
        cand["refused"] = "the locomotion joint stands still in it (speed gate)"
        return None
    span = _closest_ends(ctx, start, ends, cand["side"], t0, t1)
    cand["distance"] = span.distance
    return span


def _closest_ends(ctx: _Search, start: int, ends: np.ndarray, side: str, t0: float, t1: float) -> CycleSpan:
    """The span from ``start`` to whichever of ``ends`` is closest to it in the end distance."""
    d = end_distance(ctx.c, ctx.dt, np.array([start]), ends)[0]
    k = int(np.argmin(d))
    return CycleSpan(start, int(ends[k]), side, (float(t0), float(t1)), ctx.n_cycles, float(d[k]))


def _closest_turning(ctx: _Search, turning: list[tuple]) -> tuple[CycleSpan | None, dict]:
    """Of the candidates refused only for turns, the closest whose span the speed gate lets through, and its
    candidate record (None and an empty record where there is none)."""
    best: CycleSpan | None = None
    chosen: dict = {}
    for cand, start, ends, t0, t1 in turning:
        if not ctx.gate[int(np.floor(min(t0, start))):int(ends[-1]) + 1].all():
            continue
        span = _closest_ends(ctx, start, ends, cand["side"], t0, t1)
        if best is None or span.distance < best.distance:
            best, chosen = span, cand
    return best, chosen


def _no_cycle_error(src: str, knees: list, candidates: list[dict], n_cycles: int) -> NoCycleError:
    """Why no cycle loops: too few crossings of one side, or the first candidates' refusals."""
    counts = {s: sum(e.side == s for e in knees) for s in ("left", "right")}
    if not candidates:
        return NoCycleError(
            f"{src}: no gait cycle to loop: {len(knees)} knee crossing(s) ({counts['left']} left, "
            f"{counts['right']} right); {n_cycles} cycle(s) need {n_cycles + 1} crossings of one side")
    reasons = "; ".join(f"{c_['crossings_frame'][0]:.0f}-{c_['crossings_frame'][1]:.0f}: {c_['refused']}"
                        for c_ in candidates[:4])
    return NoCycleError(f"{src}: no gait cycle to loop away from starts, stops, turns and clearances: all "
                        f"{len(candidates)} candidate(s) refused (frames {reasons})")
