"""Stage 3: the timed gait events of one clip (docs/design.md section 6, "Events"; issues #16, #24).

Five kinds, each event with a subframe time in the motion's frames, a side where it has one, and features:

* ``knee`` - a knee crossing in either direction: the left knee passing the right going forward (side
  ``left``: the left leg leads) is the paper's landmark (:mod:`pipeline.landmarks.knee_crossings`, same speed gate
  and minimum period); the right knee passing the left (side ``right``) is the same rule on ``-f``. Gated (issue
  #24): the hysteresis is ``knee_hysteresis`` of the clip's knee amplitude (the 95th percentile of ``|f|`` where
  the speed gate is open), never less than the paper's ``hysteresis_leg``; no crossing while the heading turns
  faster than ``turn_gate_deg_s`` (the faster of the knee signal's forward direction and the facing smoothed as
  for the turns: a turn-around rotates the direction ``f`` is projected on, and the knees "cross" in it); and
  the leading foot must be airborne by the
  clip-relative contacts of :func:`pipeline.contacts.detect.detect_contacts` on both frames around the crossing
  (rejected "not in swing" otherwise). Features: ``amplitude`` (the larger of the knee signal's extremes either
  side, leg lengths). The left-leading gated crossings are also :attr:`ClipEvents.knees`' ``events_frame``: the
  one list the CLI, every selection and ``compare`` use (:func:`gated_knee_crossings`).
* ``clearance`` - an obstacle step or a jump (:mod:`pipeline.landmarks.clearance`): a foot's lowest point above the
  clip's floor peaking above both an absolute guard and a multiple of the clip's median swing clearance, or a
  flight (neither foot planted) whose lower foot does; timed at the height peak; side the foot, None for a
  flight; features ``height``, ``duration``, ``flight`` (1 or 0), ``ratio``.
* ``turn`` - an interval where the facing heading turns faster than ``turn_deg_per_s`` for at least
  ``turn_min_s``; the event is the rate-weighted centre of the interval. Side: ``left`` (counter-clockwise seen
  from above) or ``right``. Features: ``amplitude`` (degrees turned), ``duration``.
* ``start`` / ``stop`` - the speed gate's transitions (locomotion joint faster / slower than the landmarks'
  ``min_speed_leg_per_s``), interpolated between frames, where the state before and after lasts at least
  ``gate_min_s``.

:func:`detect_events` returns a :class:`ClipEvents`; rejected knee crossings keep their reasons.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from pipeline.body.kinematics import ClipKinematics, clip_kinematics
from pipeline.body.motion import Motion
from pipeline.body.semantics import (
    facing_directions,
    facing_hips,
    find_knees,
    find_leg_joints,
    heading_angles,
    horizontal_axes,
    locomotion_joint,
    travel_directions,
)
from pipeline.contacts.detect import ContactOptions, detect_contacts
from pipeline.landmarks import LandmarkResult, RejectedEvent
from pipeline.landmarks.clearance import ClearanceOptions, clearance_events
from pipeline.landmarks.knee_crossings import LandmarkOptions, classify_crossings, detect_knee_crossings

__all__ = ["EVENT_KINDS", "ClipEvents", "Event", "EventOptions", "detect_events", "gated_knee_crossings"]

#: Every event kind, in the order the JSON and the plot list them.
EVENT_KINDS = ("knee", "clearance", "turn", "start", "stop")


@dataclass(frozen=True)
class EventOptions:
    """Thresholds of :func:`detect_events` beyond the knee crossings' (:class:`LandmarkOptions`).

    Attributes
    ----------
    clearance_ratio, clearance_min_leg, clearance_fallback_leg, clearance_straightness, flight_min_s
        Clearances (:class:`pipeline.landmarks.clearance.ClearanceOptions`: ``ratio``, ``min_height_leg``,
        ``fallback_height_leg``, ``min_straightness``, ``flight_min_s``).
    clearance_peak_fraction : float
        Clearances: timed at the centre of the run above this fraction of the peak (``peak_fraction``).
    knee_hysteresis : float
        Knee crossings: the hysteresis as a fraction of the clip's knee amplitude (at least ``hysteresis_leg``).
    turn_gate_deg_s : float
        Knee crossings: none while the facing heading turns faster than this (degrees per second).
    turn_deg_per_s : float
        Turns: the facing heading's rate must exceed this (degrees per second).
    turn_min_s : float
        Minimum duration of a turn.
    gate_min_s : float
        Starts and stops: the state before and after lasts at least this long.
    facing_smooth_s : float
        Smoothing of the heading for turns (seconds; less than the knee crossings' 0.5 s, so that a turn on the
        spot keeps its rate).
    """

    clearance_ratio: float = 3.0
    clearance_min_leg: float = 0.2
    clearance_fallback_leg: float = 0.35
    clearance_straightness: float = 0.5
    flight_min_s: float = 0.1
    clearance_peak_fraction: float = 0.95
    knee_hysteresis: float = 0.1
    turn_gate_deg_s: float = 100.0
    turn_deg_per_s: float = 45.0
    turn_min_s: float = 0.2
    gate_min_s: float = 0.3
    facing_smooth_s: float = 0.15


@dataclass(frozen=True)
class Event:
    """One timed event: kind, subframe frame (the motion's numbering), time, side (or None), features."""

    kind: str
    frame: float
    time_s: float
    side: str | None
    features: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "frame": float(self.frame), "time_s": float(self.time_s), "side": self.side,
                "features": {k: float(v) for k, v in self.features.items()}}

    def shifted(self, frames: float, frame_time_s: float) -> Event:
        """The event with its frame moved by ``-frames`` (e.g. into a curve that dropped a T-pose frame)."""
        fr = self.frame - frames
        return Event(self.kind, fr, self.time_s, self.side, dict(self.features))


@dataclass
class ClipEvents:
    """Events of one clip, sorted by frame, and the signals they came from.

    Attributes
    ----------
    events : list of Event
    rejected : list of (side, RejectedEvent)
        Knee crossings that are not events, and why.
    knees : LandmarkResult
        The paper's knee-crossing detection (left side), whose ``f``, ``speed`` and ``gate`` the events use, with
        its ``events_frame`` the gated left-leading crossings (and ``rejected`` every left one that is not).
    foot_height : ndarray (frames, 2)
        Left and right foot clearance (its lowest joint's height above the floor of the contacts, the signal of
        the clearances), leg lengths (NaN on excluded frames).
    heading_rate_deg_s : ndarray (frames,)
    options : dict
        The :class:`EventOptions` used.
    planted : ndarray (frames, 2) of bool
        Left and right foot planted (:func:`pipeline.contacts.detect.detect_contacts`; False on excluded frames).
    """

    events: list[Event]
    rejected: list[tuple[str, RejectedEvent]]
    knees: LandmarkResult
    foot_height: np.ndarray
    heading_rate_deg_s: np.ndarray
    options: dict = field(default_factory=dict)
    planted: np.ndarray | None = None

    @property
    def source(self) -> str | None:
        return self.knees.source

    @property
    def frame_time_s(self) -> float:
        return self.knees.frame_time_s

    def of_kind(self, kind: str) -> list[Event]:
        return [e for e in self.events if e.kind == kind]

    def counts(self) -> dict[str, int]:
        return {k: len(self.of_kind(k)) for k in EVENT_KINDS}

    def to_dict(self) -> dict[str, Any]:
        return {
            "clip": self.source, "n_frames": self.knees.n_frames, "frame_time_s": self.frame_time_s,
            "first_frame": self.knees.first_frame, "leg_length": float(self.knees.leg_length),
            "counts": self.counts(), "events": [e.to_dict() for e in self.events],
            "rejected": [{"kind": "knee", "side": s, "frame": r.frame, "time_s": r.time_s, "reason": r.reason}
                         for s, r in self.rejected],
            "options": dict(self.options),
        }


_LEGS: dict[tuple, object] = {}


def _leg_joints(motion: Motion):
    """:func:`pipeline.body.semantics.find_leg_joints`, once per skeleton (the name search is a third of the events'
    cost; the two clips of a pair share their skeleton)."""
    key = tuple((j.name, j.parent) for j in motion.skeleton.joints)
    if key not in _LEGS:
        if len(_LEGS) > 16:
            _LEGS.clear()
        _LEGS[key] = find_leg_joints(motion)
    return _LEGS[key]


def _leg_names(motion: Motion, legs) -> dict[str, str]:
    """The found leg joints as :func:`pipeline.body.semantics.find_leg_joints` overrides, so that the contacts'
    detection skips the name search (every role it finds, and the neck)."""
    names = motion.skeleton.names
    out = {"neck": names[legs.neck]}
    for role in ("hip", "knee", "ankle", "toe"):
        for side, j in getattr(legs, role).items():
            if j is not None:
                out[f"{side}_{role}"] = names[j]
    return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive index ranges where ``mask`` is True."""
    m = np.concatenate([[False], mask.astype(bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1, strict=True))


def knee_hysteresis(f: np.ndarray, gate: np.ndarray, leg: float, lopts: LandmarkOptions,
                    eopts: EventOptions) -> float:
    """The knee crossings' hysteresis (file units): ``knee_hysteresis`` times the clip's knee amplitude (the 95th
    percentile of ``|f|`` over the frames where the speed gate is open, every frame if it never is), at least the
    paper's ``hysteresis_leg`` leg lengths."""
    ok = np.isfinite(f)
    use = ok & gate if np.any(ok & gate) else ok
    amp = float(np.percentile(np.abs(f[use]), 95.0)) if np.any(use) else 0.0
    return max(lopts.hysteresis_leg * leg, eopts.knee_hysteresis * amp)


def _knee_events(f: np.ndarray, speed: np.ndarray, leg: float, dt: float, lopts: LandmarkOptions,
                 planted: np.ndarray, first: int, hysteresis: float, knee_rate: np.ndarray,
                 eopts: EventOptions) -> tuple[list[Event], list[tuple[str, RejectedEvent]]]:
    """Knee crossings of both sides (``planted`` (frames, 2): the left and right feet's contacts; ``knee_rate``:
    the heading rate of the knee signal's forward direction, degrees per second); gated as the module docstring
    says (hysteresis ``hysteresis`` file units, the turn gate, the leading foot airborne)."""
    events: list[Event] = []
    rejected: list[tuple[str, RejectedEvent]] = []
    n = f.size
    opts = replace(lopts, hysteresis_leg=hysteresis / leg)
    for side, sign, col in (("left", 1.0, 0), ("right", -1.0, 1)):
        kept, rej = classify_crossings(sign * f, speed, leg, dt, opts)
        rejected += [(side, RejectedEvent(r.frame + first, (r.frame + first) * dt, r.reason)) for r in rej]
        for t in kept:
            i0 = int(np.clip(np.floor(t), 0, n - 1))
            i1 = min(i0 + 1, n - 1)
            fr = t + first
            turn = float(max(abs(knee_rate[i0]), abs(knee_rate[i1])))
            if turn > eopts.turn_gate_deg_s:
                rejected.append((side, RejectedEvent(float(fr), float(fr * dt), (
                    f"turning: the heading turns at {turn:.0f} deg/s (turn_gate_deg_s {eopts.turn_gate_deg_s:g})"))))
                continue
            if planted[i0, col] or planted[i1, col]:
                rejected.append((side, RejectedEvent(
                    float(fr), float(fr * dt),
                    f"not in swing: the {side} foot is planted (foot contacts) on frame "
                    f"{(i0 if planted[i0, col] else i1) + first}")))
                continue
            i = int(np.floor(t))
            lo, hi = max(0, i - int(0.5 / dt)), min(f.size, i + int(0.5 / dt) + 2)
            amp = float(np.nanmax(np.abs(f[lo:hi]))) / leg
            events.append(Event("knee", float(t + first), float((t + first) * dt), side, {"amplitude": amp}))
    return events, rejected


def _pair(axes: list[int]) -> tuple[int, int]:
    """The two horizontal axes as the pair :func:`clearance_events` takes."""
    a, b = axes
    return a, b


def _clearance_events(contacts, pos: np.ndarray, up_axis: str, dt: float, eopts: EventOptions, first: int
                      ) -> tuple[list[Event], dict]:
    """Clearances (:func:`pipeline.landmarks.clearance.clearance_events`) as events in the motion's frames."""
    copts = ClearanceOptions(ratio=eopts.clearance_ratio, min_height_leg=eopts.clearance_min_leg,
                             fallback_height_leg=eopts.clearance_fallback_leg,
                             min_straightness=eopts.clearance_straightness, flight_min_s=eopts.flight_min_s,
                             peak_fraction=eopts.clearance_peak_fraction)
    found, stats = clearance_events(contacts, pos, _pair(horizontal_axes(up_axis)), copts)
    return [Event("clearance", float(t + first), float((t + first) * dt), side, feats) for t, side, feats in found
            ], stats


def _turn_events(rate_deg: np.ndarray, dt: float, eopts: EventOptions, first: int) -> list[Event]:
    out: list[Event] = []
    for sign, side in ((1.0, "left"), (-1.0, "right")):
        r = sign * rate_deg
        for lo, hi in _runs(r > eopts.turn_deg_per_s):
            dur = (hi - lo + 1) * dt
            if dur < eopts.turn_min_s:
                continue
            w = r[lo:hi + 1]
            t = float(np.sum(w * np.arange(lo, hi + 1)) / np.sum(w))
            out.append(Event("turn", t + first, (t + first) * dt, side,
                             {"amplitude": float(np.sum(w) * dt), "duration": float(dur)}))
    return out


def _gate_events(speed: np.ndarray, threshold: float, dt: float, eopts: EventOptions, first: int) -> list[Event]:
    gate = speed > threshold
    out: list[Event] = []
    runs = _runs(gate)
    need = eopts.gate_min_s / dt
    for lo, hi in runs:
        if hi - lo + 1 < need:
            continue
        if lo > 0 and not np.any(gate[max(0, lo - int(need)):lo]):
            a, b = speed[lo - 1], speed[lo]
            t = lo - 1 + (threshold - a) / (b - a) if b != a else float(lo)
            out.append(Event("start", t + first, (t + first) * dt, None, {}))
        if hi < gate.size - 1 and not np.any(gate[hi + 1:hi + 1 + int(need)]):
            a, b = speed[hi], speed[hi + 1]
            t = hi + (a - threshold) / (a - b) if b != a else float(hi)
            out.append(Event("stop", t + first, (t + first) * dt, None, {}))
    return out


def detect_events(motion: Motion, options: LandmarkOptions | None = None, event_options: EventOptions | None = None,
                  kinematics: ClipKinematics | None = None, *,
                  contact_options: ContactOptions | None = None) -> ClipEvents:
    """Every event of a clip (see the module docstring), sorted by frame.

    ``contact_options``: the foot contacts' thresholds (the job's ``contacts`` section, issue #27), which gate the knee
    crossings (a crossing needs a planted foot) and set the clearances' swing frames; default
    :class:`~pipeline.contacts.detect.ContactOptions`.

    Raises what :func:`~pipeline.landmarks.knee_crossings.detect_knee_crossings` raises (no knees, too short).
    """
    lopts = options or LandmarkOptions()
    eopts = event_options or EventOptions()
    if kinematics is None:
        kinematics = clip_kinematics(motion)
    knees = detect_knee_crossings(motion, lopts, kinematics)
    first, dt, leg = knees.first_frame, knees.frame_time_s, knees.leg_length
    m = motion.with_values(motion.values[first:]) if first else motion
    pos = kinematics.pose_from(first).positions
    legs = _leg_joints(m)
    n = pos.shape[0]
    contacts = detect_contacts(m, lopts.up_axis, contact_options, positions=pos, joints=_leg_names(m, legs))
    planted = np.column_stack([contacts.planted["left"], contacts.planted["right"]])
    foot_h = np.column_stack([contacts.heights[s].min(axis=1) for s in ("left", "right")]) / leg  # clearance
    f = knees.f[first:]
    speed = knees.speed[first:]
    lk, rk = find_knees(m.skeleton, lopts.left_knee, lopts.right_knee, source=m.source)
    hips = facing_hips(m.skeleton, (lk, rk))
    rate = np.zeros(n)
    knee_rate = np.zeros(n)
    if hips is not None and n > 2:
        fwd = facing_directions(pos, hips[0], hips[1], dt, lopts.up_axis, eopts.facing_smooth_s)
        rate = np.degrees(np.gradient(heading_angles(fwd, lopts.up_axis), dt))
        if lopts.heading == "facing":
            kf = facing_directions(pos, hips[0], hips[1], dt, lopts.up_axis, lopts.facing_smooth_s)
            knee_rate = np.degrees(np.gradient(heading_angles(kf, lopts.up_axis), dt))
    if lopts.heading == "travel" and n > 2:  # the knee signal's forward direction is the travel's
        loc = locomotion_joint(m, lopts.locomotion_joint, lopts.up_axis)
        if loc >= 0:
            kf = travel_directions(pos[:, loc], dt, lopts.up_axis, lopts.facing_smooth_s)
            knee_rate = np.degrees(np.gradient(heading_angles(kf, lopts.up_axis), dt))
    hyst = knee_hysteresis(f, knees.gate[first:], leg, lopts, eopts)
    # The turn gate reads the faster of the two headings' rates: the knee signal's forward direction (smoothed
    # over facing_smooth_s, which lags a turn) and the facing smoothed as for the turns (0.15 s, which does not).
    gate_rate = np.maximum(np.abs(knee_rate), np.abs(rate))
    events, rejected = _knee_events(f, speed, leg, dt, lopts, planted, first, hyst, gate_rate, eopts)
    clear, clear_stats = _clearance_events(contacts, pos, lopts.up_axis, dt, eopts, first)
    events += clear
    if hips is not None and n > 2:
        events += _turn_events(rate, dt, eopts, first)
    if lopts.min_speed_leg_per_s > 0:
        events += _gate_events(speed, lopts.min_speed_leg_per_s * leg, dt, eopts, first)
    events.sort(key=lambda e: (e.frame, EVENT_KINDS.index(e.kind)))

    def full(x: np.ndarray, fill=np.nan) -> np.ndarray:
        if not first:
            return x
        return np.concatenate([np.full((first,) + x.shape[1:], fill, dtype=x.dtype), x])

    opts = {k: getattr(eopts, k) for k in eopts.__dataclass_fields__}
    opts.update(knee_hysteresis_leg=hyst / leg, median_swing_clearance_leg=clear_stats["median_swing_leg"],
                clearance_threshold_leg=clear_stats["threshold_leg"])
    left = np.array([e.frame for e in events if e.kind == "knee" and e.side == "left"], dtype=np.float64)
    gated = replace(knees, events_frame=left, events_s=left * dt,
                    rejected=sorted([r for sd, r in rejected if sd == "left"], key=lambda r: r.frame),
                    options={**knees.options, "gated": True, "knee_hysteresis_leg": hyst / leg,
                             "turn_gate_deg_s": eopts.turn_gate_deg_s})
    return ClipEvents(events, rejected, gated, full(foot_h), full(rate), opts, full(planted, False))


def gated_knee_crossings(motion: Motion, options: LandmarkOptions | None = None,
                         kinematics: ClipKinematics | None = None,
                         event_options: EventOptions | None = None, *,
                         contact_options: ContactOptions | None = None) -> LandmarkResult:
    """The clip's gated left-leading knee crossings (:func:`detect_events`' ``knees``): the one list of knee
    landmarks that the CLI, every selection (``first:K``, ``all``, ``common-prefix``) and ``compare`` use."""
    return detect_events(motion, options, event_options, kinematics, contact_options=contact_options).knees

