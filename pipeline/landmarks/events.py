"""Stage 3: the timed gait events of one clip (docs/design.md section 6, "Events"; issue #16).

Five kinds, each event with a subframe time in the motion's frames, a side where it has one, and features:

* ``knee`` - a knee crossing in either direction: the left knee passing the right going forward (side
  ``left``: the left leg leads) is the paper's landmark (:mod:`pipeline.landmarks.knee_crossings`, same
  hysteresis, speed gate and minimum period); the right knee passing the left (side ``right``) is the same rule
  on ``-f``. A crossing is kept only while the leading leg swings: its foot is not planted, by the foot contacts
  of :func:`pipeline.contacts.detect.detect_contacts` (height and speed with hysteresis, minimum duration; the
  same detection the contact-preserving blends use), on at least one of the two frames around the crossing.
  Features: ``amplitude`` (the larger of the knee signal's extremes either side, leg lengths).
* ``lift`` - a foot-lift peak: a local maximum of the higher foot's height above the ground beyond ``lift_leg``
  leg lengths (an obstacle clearance), at subframe precision by a parabola through the three frames around it.
  Side: the higher foot. Features: ``amplitude`` (leg lengths), ``duration`` (seconds above half of it).
* ``jump`` - a flight phase: a run of frames where neither foot is planted (the same contacts), at least
  ``jump_min_s`` long, in which the lower foot's lowest joint (ankle or toe) rises above ``jump_height_leg`` leg
  lengths (a running stride's flight stays below it, and so do the gaps in the contacts of noisy 120 fps takes:
  at most 0.08 on the CMU obstacle walks 131_01/02, 0.35 in the generator's 30 cm jump). Its time is
  **mid-flight**: halfway between the take-off (half a frame after the later foot's last planted frame) and the
  landing (half a frame before the earlier foot's first planted frame). No side (a hop on one leg and a
  two-footed jump are both jumps, so that the same obstacle course done either way pairs). Features:
  ``duration`` (take-off to landing, seconds), ``height`` (the peak over the flight of the lower foot's lowest
  joint, leg lengths). A lift peak inside a jump's flight is the jump, not a clearance: it is not reported.
* ``turn`` - an interval where the facing heading turns faster than ``turn_deg_per_s`` for at least
  ``turn_min_s``; the event is the rate-weighted centre of the interval. Side: ``left`` (counter-clockwise seen
  from above) or ``right``. Features: ``amplitude`` (degrees turned), ``duration``.
* ``start`` / ``stop`` - the speed gate's transitions (locomotion joint faster / slower than the landmarks'
  ``min_speed_leg_per_s``), interpolated between frames, where the state before and after lasts at least
  ``gate_min_s``.

:func:`detect_events` returns a :class:`ClipEvents`; rejected knee crossings keep their reasons.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.body import facing_directions, facing_hips, find_knees, find_leg_joints, heading_angles
from pipeline.contacts.detect import detect_contacts
from pipeline.kinematics import ClipKinematics, clip_kinematics
from pipeline.landmarks import LandmarkResult, RejectedEvent
from pipeline.landmarks.knee_crossings import LandmarkOptions, classify_crossings, detect_knee_crossings
from pipeline.motion import Motion

__all__ = ["EVENT_KINDS", "ClipEvents", "Event", "EventOptions", "detect_events"]

#: Every event kind, in the order the JSON and the plot list them.
EVENT_KINDS = ("knee", "lift", "jump", "turn", "start", "stop")


@dataclass(frozen=True)
class EventOptions:
    """Thresholds of :func:`detect_events` beyond the knee crossings' (:class:`LandmarkOptions`).

    Attributes
    ----------
    lift_leg : float
        Foot-lift peaks count above this many leg lengths (a normal step lifts the ankle about 0.1).
    jump_min_s : float
        Jumps: minimum flight (neither foot planted), seconds.
    jump_height_leg : float
        Jumps: the lower foot's lowest joint must rise above this many leg lengths in the flight.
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

    lift_leg: float = 0.2
    jump_min_s: float = 0.1
    jump_height_leg: float = 0.15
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
        The paper's knee-crossing detection (left side), whose ``f``, ``speed`` and ``gate`` the events use.
    foot_height : ndarray (frames, 2)
        Left and right foot height above the clip's ground, leg lengths (NaN on excluded frames).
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
    """:func:`pipeline.body.find_leg_joints`, once per skeleton (the name search is a third of the events' cost;
    the two clips of a pair share their skeleton)."""
    key = tuple((j.name, j.parent) for j in motion.skeleton.joints)
    if key not in _LEGS:
        if len(_LEGS) > 16:
            _LEGS.clear()
        _LEGS[key] = find_leg_joints(motion)
    return _LEGS[key]


def _leg_names(motion: Motion, legs) -> dict[str, str]:
    """The found leg joints as :func:`pipeline.body.find_leg_joints` overrides, so that the contacts' detection
    skips the name search (every role it finds, and the neck)."""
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


def _knee_events(f: np.ndarray, speed: np.ndarray, leg: float, dt: float, lopts: LandmarkOptions,
                 planted: np.ndarray, first: int) -> tuple[list[Event], list[tuple[str, RejectedEvent]]]:
    """Knee crossings of both sides (``planted`` (frames, 2): the left and right feet's contacts); a crossing
    whose leading foot is planted on both frames around it is rejected (not in swing)."""
    events: list[Event] = []
    rejected: list[tuple[str, RejectedEvent]] = []
    n = f.size
    for side, sign, col in (("left", 1.0, 0), ("right", -1.0, 1)):
        kept, rej = classify_crossings(sign * f, speed, leg, dt, lopts)
        rejected += [(side, RejectedEvent(r.frame + first, (r.frame + first) * dt, r.reason)) for r in rej]
        for t in kept:
            i0 = int(np.clip(np.floor(t), 0, n - 1))
            i1 = min(i0 + 1, n - 1)
            if planted[i0, col] and planted[i1, col]:
                fr = t + first
                rejected.append((side, RejectedEvent(
                    float(fr), float(fr * dt),
                    f"not in swing: the {side} foot is planted (foot contacts) on frames {i0 + first}-{i1 + first}")))
                continue
            i = int(np.floor(t))
            lo, hi = max(0, i - int(0.5 / dt)), min(f.size, i + int(0.5 / dt) + 2)
            amp = float(np.nanmax(np.abs(f[lo:hi]))) / leg
            events.append(Event("knee", float(t + first), float((t + first) * dt), side, {"amplitude": amp}))
    return events, rejected


def _jump_events(planted: np.ndarray, foot_low: np.ndarray, dt: float, eopts: EventOptions, first: int
                 ) -> tuple[list[Event], list[tuple[int, int]]]:
    """Jumps (see the module docstring) and their flights (inclusive frame ranges, neither foot planted);
    ``foot_low`` (frames, 2): each foot's lowest joint above its ground, leg lengths."""
    n = planted.shape[0]
    out: list[Event] = []
    flights: list[tuple[int, int]] = []
    lower = np.min(foot_low, axis=1)
    for lo, hi in _runs(~np.any(planted, axis=1)):
        if lo == 0 or hi == n - 1:
            continue  # no take-off or no landing inside the clip
        up, down = lo - 0.5, hi + 0.5
        height = float(np.max(lower[lo:hi + 1]))
        if (down - up) * dt < eopts.jump_min_s or not height > eopts.jump_height_leg:
            continue
        t = 0.5 * (up + down)
        flights.append((int(lo), int(hi)))
        out.append(Event("jump", float(t + first), float((t + first) * dt), None,
                         {"duration": float((down - up) * dt), "height": height}))
    return out, flights


def _lift_events(foot_h: np.ndarray, dt: float, eopts: EventOptions, first: int,
                 flights: list[tuple[int, int]] = ()) -> list[Event]:
    """Lift peaks (see the module docstring), none inside a jump's ``flights`` (inclusive frame ranges)."""
    top = np.max(foot_h, axis=1)
    out: list[Event] = []
    n = top.size
    for i in range(1, n - 1):
        if not (top[i] > eopts.lift_leg and top[i] >= top[i - 1] and top[i] > top[i + 1]):
            continue
        y0, y1, y2 = top[i - 1], top[i], top[i + 1]
        den = y0 - 2 * y1 + y2
        off = 0.5 * (y0 - y2) / den if den < 0 else 0.0
        t = i + float(np.clip(off, -0.5, 0.5))
        half = 0.5 * y1
        lo = i
        while lo > 0 and top[lo - 1] > half:
            lo -= 1
        hi = i
        while hi < n - 1 and top[hi + 1] > half:
            hi += 1
        # One peak per excursion above half height (a plateau's wobble is not a second clearance).
        if out and out[-1].features["_lo"] == lo:
            if y1 <= out[-1].features["amplitude"]:
                continue
            out.pop()
        side = "left" if foot_h[i, 0] >= foot_h[i, 1] else "right"
        out.append(Event("lift", float(t + first), float((t + first) * dt), side,
                         {"amplitude": float(y1), "duration": float((hi - lo + 1) * dt), "_lo": float(lo)}))
    return [Event(e.kind, e.frame, e.time_s, e.side, {k: v for k, v in e.features.items() if k != "_lo"})
            for e in out if not any(lo <= e.frame - first <= hi for lo, hi in flights)]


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
                  kinematics: ClipKinematics | None = None) -> ClipEvents:
    """Every event of a clip (see the module docstring), sorted by frame.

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
    u = "XYZ".index(lopts.up_axis)
    legs = _leg_joints(m)
    n = pos.shape[0]
    foot_h = np.empty((n, 2))
    foot_low = np.empty((n, 2))
    for c, side in enumerate(("left", "right")):
        heights = pos[:, legs.foot(side), u]
        above = heights - np.percentile(heights, 2.0, axis=0)[None, :]
        foot_h[:, c] = np.max(above, axis=1) / leg
        foot_low[:, c] = np.min(above, axis=1) / leg
    contacts = detect_contacts(m, lopts.up_axis, positions=pos, joints=_leg_names(m, legs))
    planted = np.column_stack([contacts.planted["left"], contacts.planted["right"]])
    f = knees.f[first:]
    speed = knees.speed[first:]
    events, rejected = _knee_events(f, speed, leg, dt, lopts, planted, first)
    jumps, flights = _jump_events(planted, foot_low, dt, eopts, first)
    events += jumps + _lift_events(foot_h, dt, eopts, first, flights)
    lk, rk = find_knees(m.skeleton, lopts.left_knee, lopts.right_knee, source=m.source)
    hips = facing_hips(m.skeleton, (lk, rk))
    rate = np.zeros(n)
    if hips is not None and n > 2:
        fwd = facing_directions(pos, hips[0], hips[1], dt, lopts.up_axis, eopts.facing_smooth_s)
        rate = np.degrees(np.gradient(heading_angles(fwd, lopts.up_axis), dt))
        events += _turn_events(rate, dt, eopts, first)
    if lopts.min_speed_leg_per_s > 0:
        events += _gate_events(speed, lopts.min_speed_leg_per_s * leg, dt, eopts, first)
    events.sort(key=lambda e: (e.frame, EVENT_KINDS.index(e.kind)))

    def full(x: np.ndarray, fill=np.nan) -> np.ndarray:
        if not first:
            return x
        return np.concatenate([np.full((first,) + x.shape[1:], fill, dtype=x.dtype), x])

    opts = {k: getattr(eopts, k) for k in eopts.__dataclass_fields__}
    return ClipEvents(events, rejected, knees, full(foot_h), full(rate), opts, full(planted, False))

