"""Contacts, detection: when each foot is planted (docs/design.md section 6, "Contacts").

Per clip and per foot (its ankle and toe, or the one of them the skeleton has;
:func:`pipeline.body.semantics.find_leg_joints`):

* every foot joint ``j`` has a **ground level** ``g_j``: the 5th percentile of its height over the clip, both feet
  pooled (an ankle stands higher than a toe, so each joint role has its own level);
* a joint is **down** from a frame where its height above ``g_j`` is below ``height_on_leg`` and its horizontal
  speed below ``speed_on_leg_s`` (both in leg lengths, per second for the speed) until a frame where the height
  exceeds ``height_off_leg`` or the speed exceeds ``speed_off_leg_s`` (hysteresis on the height: its "off" bound
  is wider; the speed bound is one, 0.1 leg lengths per second, since a wider one let a 120 fps foot that starts
  its swing slowly stay down two frames into it);
* each joint's down runs then get their edges on the frames where it stops and starts moving
  (:func:`_refine_edges`: the window speed and the thresholds lag there by a frame or two at 120 fps, and at 30 fps
  the step into the first still frame is a whole frame's motion);
* a **foot is planted** where any of its joints is down (a heel rise keeps the toe planted); gaps shorter than
  ``min_duration_s`` are closed, then intervals shorter than it are dropped.

A frame's speed is the larger of the horizontal (up axis left out) mean speeds over ``speed_window_s`` before and
after it (capture noise at 120 fps averages out; the edge refinement then takes back the first and last still
frames, which this speed rejects). The generator's truth (:mod:`pipeline.synth.gait`) is the stance of its phase
schedule: the toe stays down through the whole stance (``foot_contacts``), the ankle until the heel rise begins
(``ankle_contacts``), after which it rises on an arc about the planted toe. Detection agrees with the feet's
stances to a frame at 30, 60 and 120 fps, and each joint's down runs with its own truth to 1.2 frames (the
per-joint masks are what the IK pins a foot by: :mod:`pipeline.contacts.preserve`). Everything is in the clip's
unit, relative to its leg length (:meth:`pipeline.body.semantics.LegJoints.leg_length`), so no unit guess is needed.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from pipeline.body.motion import Motion
from pipeline.body.semantics import SIDES, LegJoints, find_leg_joints, horizontal_axes

__all__ = ["ContactOptions", "FootContacts", "detect_contacts", "mask_intervals"]

_AXIS = {"X": 0, "Y": 1, "Z": 2}


@dataclass(frozen=True)
class ContactOptions:
    """Thresholds of :func:`detect_contacts` (lengths in leg lengths, speeds in leg lengths per second).

    The speed bounds are fractions of the clip's own swing speed (``speed_on_swing``, ``speed_off_swing``: of the
    median horizontal speed of the foot joints while clearly airborne), held between the guards
    ``speed_min_leg_s`` and ``speed_max_leg_s``; a clip without a swing (a standing take) uses the guards'
    lower bound ``speed_on_leg_s`` / ``speed_off_leg_s`` (the absolute rule). Heights are above each joint role's
    floor, estimated from the contacts of a first, absolute pass (issue #24).
    """

    height_on_leg: float = 0.05
    height_off_leg: float = 0.12
    speed_on_leg_s: float = 0.1
    speed_off_leg_s: float = 0.1
    edge_speed_leg_s: float = 0.025
    min_duration_s: float = 0.05
    speed_window_s: float = 1.0 / 60.0
    ground_percentile: float = 5.0
    relative: bool = True
    speed_on_swing: float = 0.08
    speed_off_swing: float = 0.12
    speed_min_leg_s: float = 0.1
    speed_max_leg_s: float = 0.6
    airborne_leg: float = 0.05
    floor_percentile: float = 10.0
    landing_edge: float = 1.0


@dataclass
class FootContacts:
    """A clip's contacts: per side the planted mask and intervals, and the per-joint signals behind them."""

    up_axis: str
    frame_time_s: float
    leg_length: float  # file units
    legs: LegJoints
    #: side -> foot joint indices (toe first, then ankle, those that exist)
    joints: dict[str, list[int]]
    #: side -> (F, k) joint heights above their ground levels, file units
    heights: dict[str, np.ndarray]
    #: side -> (F, k) horizontal speeds, file units per second
    speeds: dict[str, np.ndarray]
    #: side -> (F, k) bool, each joint down
    down: dict[str, np.ndarray]
    #: side -> (F,) bool, the foot planted
    planted: dict[str, np.ndarray]
    #: side -> (k,) ground level (world height, file units) of each foot joint
    ground: dict[str, np.ndarray]
    options: ContactOptions = field(default_factory=ContactOptions)
    #: the clip's swing speed (file units per second; None: no swing, the absolute bounds were used)
    swing_speed: float | None = None
    #: the speed bounds used, on and off (file units per second)
    speed_bounds: tuple[float, float] = (0.0, 0.0)

    def intervals(self, side: str) -> list[list[int]]:
        """The planted intervals of one foot, ``[[first, last], ...]`` (inclusive frames)."""
        return mask_intervals(self.planted[side])

    def summary(self, meters_per_unit: float | None = None) -> dict:
        """JSON-friendly: intervals (frames and seconds) and ground levels per foot."""
        dt = self.frame_time_s
        out: dict = {"up_axis": self.up_axis, "leg_length": self.leg_length, "feet": {},
                     "swing_speed_leg_s": None if self.swing_speed is None else self.swing_speed / self.leg_length,
                     "speed_bounds_leg_s": [b / self.leg_length for b in self.speed_bounds]}
        if meters_per_unit is not None:
            out["meters_per_unit"] = meters_per_unit
        for s in SIDES:
            iv = self.intervals(s)
            out["feet"][s] = {
                "intervals_frame": iv,
                "intervals_s": [[round(a * dt, 9), round(b * dt, 9)] for a, b in iv],
                "planted_fraction": float(self.planted[s].mean()) if self.planted[s].size else 0.0,
                "ground": [float(g) for g in self.ground[s]],
            }
        return out


def mask_intervals(mask: np.ndarray) -> list[list[int]]:
    """Runs of True in a boolean (F,) array as ``[[start, end], ...]`` (inclusive)."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [[int(a), int(b) - 1] for a, b in zip(d[::2], d[1::2], strict=True)]


def _hysteresis(low_on: np.ndarray, high_off: np.ndarray) -> np.ndarray:
    """Down from a frame with ``low_on`` until a frame with ``high_off`` (per column of (F, k) arrays): each frame
    takes the state of the last frame at or before it with either (``low_on`` wins where both hold), else up."""
    F = len(low_on)
    event = low_on | high_off
    idx = np.where(event, np.arange(F)[:, None], -1)
    last = np.maximum.accumulate(idx, axis=0)
    cols = np.arange(low_on.shape[1])[None, :]
    return (last >= 0) & low_on[np.maximum(last, 0), cols]


def _speed(p: np.ndarray, dt: float, h: int) -> np.ndarray:
    """Per frame, the larger of the mean speeds over the ``h`` frames before and after it ((F, k, 2) -> (F, k))."""
    F = len(p)
    idx = np.arange(F)
    back = np.linalg.norm(p - p[np.maximum(idx - h, 0)], axis=-1) / (np.minimum(idx, h)[:, None].clip(1) * dt)
    ahead = np.minimum(F - 1 - idx, h)[:, None].clip(1)
    fwd = np.linalg.norm(p[np.minimum(idx + h, F - 1)] - p, axis=-1) / (ahead * dt)
    return np.maximum(back, fwd)


def _refine_edges(down: np.ndarray, p: np.ndarray, low: np.ndarray, dt: float, floor_speed: float,
                  landing_speed: float = 0.0, height: np.ndarray | None = None) -> np.ndarray:
    """Each run of ``down`` (F, k) with its edges on the frames where the joint stops and starts moving.

    The window speeds and thresholds that make detection robust lag at the edges (a 120 fps foot that starts
    moving smoothly stays under the speed bound for a frame or two; at 30 fps the step into the first still frame
    is a whole frame's motion). Per run, with ``th`` the larger of ``floor_speed`` and twice the run's median speed
    (its own noise): edge frames whose instant speed (central difference over one frame each side) is above
    ``th`` are dropped, then the run takes in a neighbouring frame (``low``: under the "off" height bound) while the
    one-frame step between it and the run is under ``th / 2`` (the foot is where the run has it). At a run's
    first frames (a landing), with ``height`` (F, k) given, a frame faster than ``th`` but not than
    ``landing_speed`` is dropped only while the joint still comes down (it sinks faster than ``th`` to the next
    frame): a foot on the floor that still slides a little (real landings: 0.1-0.45 leg lengths per second) has
    landed, a foot easing down onto it (the generator's minimum-jerk landing) has not yet (issue #24). With
    ``height`` the speeds and steps are 3-D (the height joins the horizontal position): a joint rising off the
    floor or sinking onto it moves, whether or not it moves forward."""
    F = len(p)
    out = down.copy()
    if F < 3:
        return out
    if height is not None:
        # The edges see the joint's vertical motion too: a foot that leaves or meets the floor straight up or down
        # (a jump in place: no horizontal speed at all) stayed "down" through the whole hysteresis band, 0.07 s
        # into the generator's flight at take-off and at landing, and a blend pinned it there (issue #24).
        p = np.concatenate([p, height[:, :, None]], axis=-1)
    step = np.linalg.norm(np.diff(p, axis=0), axis=-1) / dt  # (F - 1, k): frame f to f + 1
    v = np.zeros(p.shape[:2])
    v[1:-1] = np.linalg.norm(p[2:] - p[:-2], axis=-1) / (2.0 * dt)
    v[0], v[-1] = step[0], step[-1]
    for c in range(down.shape[1]):
        for s, e in mask_intervals(down[:, c]):
            th = max(floor_speed, 2.0 * float(np.median(v[s:e + 1, c])))
            a, b = s, e
            while a < b and v[a, c] > th and (height is None or v[a, c] > landing_speed
                                              or (height[a, c] - height[a + 1, c]) / dt > th):
                a += 1
            while b > a and v[b, c] > th:
                b -= 1
            out[s:a, c] = False
            out[b + 1:e + 1, c] = False
            while a > 0 and not out[a - 1, c] and low[a - 1, c] and step[a - 1, c] <= 0.5 * th:
                a -= 1
                out[a, c] = True
            while b < F - 1 and not out[b + 1, c] and low[b + 1, c] and step[b, c] <= 0.5 * th:
                b += 1
                out[b, c] = True
    return out


def clean_mask(mask: np.ndarray, min_frames: int) -> np.ndarray:
    """Close gaps shorter than ``min_frames`` (inside the clip), then drop runs shorter than it."""
    m = np.asarray(mask, dtype=bool).copy()
    if min_frames <= 1:
        return m
    runs = mask_intervals(m)
    for (_, e0), (s1, _) in zip(runs[:-1], runs[1:], strict=True):
        if s1 - e0 - 1 < min_frames:
            m[e0 + 1:s1] = True
    for s, e in mask_intervals(m):
        if e - s + 1 < min_frames:
            m[s:e + 1] = False
    return m


def _floor_levels(pos: np.ndarray, feet: dict, roles: dict, up: int, down: dict[str, np.ndarray] | None,
                  percentile: float, down_percentile: float = 10.0) -> dict[str, float]:
    """Ground level per joint role (toe, ankle), both feet pooled: the ``down_percentile``-th percentile of the
    role's joints' heights over the frames ``down`` holds them down (the floor estimated from the contacts: where
    the planted feet stand, a low percentile so that a toe planted on tiptoe or a foot sliding on its edge does
    not raise it), else (no ``down``, or none down) the ``percentile``-th percentile of its height over the
    clip."""
    levels: dict[str, float] = {}
    for role in ("toe", "ankle"):
        hs, hd = [], []
        for s in SIDES:
            for c, (j, r) in enumerate(zip(feet[s], roles[s], strict=True)):
                if r != role:
                    continue
                hs.append(pos[:, j, up])
                if down is not None:
                    hd.append(pos[down[s][:, c], j, up])
        if not hs:
            continue
        planted = np.concatenate(hd) if hd else np.empty(0)
        levels[role] = (float(np.percentile(planted, down_percentile)) if planted.size
                        else float(np.percentile(np.concatenate(hs), percentile)))
    return levels


def _swing_speed(heights: dict, speeds: dict, planted: dict, leg: float, options: ContactOptions,
                 dt: float) -> float | None:
    """The clip's swing speed (file units per second): the median horizontal speed of the foot joints over the
    frames where their foot is not planted and the joint stands more than ``airborne_leg`` leg lengths above its
    floor (clearly airborne); None when there are fewer than 0.1 s of such frames (a standing take)."""
    vals = []
    for s in SIDES:
        air = (~planted[s])[:, None] & (heights[s] > options.airborne_leg * leg)
        vals.append(speeds[s][air])
    v = np.concatenate(vals) if vals else np.empty(0)
    if v.size * dt < 0.1:
        return None
    return float(np.median(v))


def _detect_pass(pos: np.ndarray, feet: dict, roles: dict, levels: dict, up: int, horiz, leg: float, dt: float,
                 options: ContactOptions, speed_on: float, speed_off: float, min_frames: int):
    """One detection with the given floor ``levels`` and speed bounds (file units per second): per side the joint
    heights, speeds, down masks, the planted mask and the ground levels."""
    heights, speeds, down, planted, ground = {}, {}, {}, {}, {}
    for s in SIDES:
        fj = feet[s]
        g = np.array([levels[r] for r in roles[s]])
        h = pos[:, fj, up] - g
        p = pos[:, fj][:, :, horiz]
        if len(p) > 1:
            v = _speed(p, dt, max(1, int(round(options.speed_window_s / dt))))
        else:
            v = np.zeros(h.shape)
        d = _hysteresis((h < options.height_on_leg * leg) & (v < speed_on),
                        (h > options.height_off_leg * leg) | (v > speed_off))
        if len(p) > 1:
            d = _refine_edges(d, p, h < options.height_off_leg * leg, dt, options.edge_speed_leg_s * leg,
                              options.landing_edge * speed_on, h if options.relative else None)
        heights[s], speeds[s], down[s], ground[s] = h, v, d, g
        planted[s] = clean_mask(np.asarray(d.any(axis=1)), min_frames)
    return heights, speeds, down, planted, ground


def detect_contacts(
    motion: Motion,
    up_axis: str = "Y",
    options: ContactOptions | None = None,
    *,
    joints: Mapping[str, str] | None = None,
    positions: np.ndarray | None = None,
) -> FootContacts:
    """Contact intervals of both feet of ``motion`` (see the module docstring).

    Two passes (issue #24): the absolute rule (ground levels at a low percentile, speed bounds
    ``speed_on_leg_s`` / ``speed_off_leg_s``) gives first contacts; from them the floor of each joint role (the
    median height of its joints while down) and the clip's swing speed (:func:`_swing_speed`); the second pass
    detects with heights above that floor and speed bounds ``speed_on_swing`` / ``speed_off_swing`` times the
    swing speed, each held within ``[speed_min_leg_s, speed_max_leg_s]`` leg lengths per second.

    Parameters
    ----------
    joints : mapping, optional
        Name overrides for :func:`pipeline.body.semantics.find_leg_joints` (``left_ankle``, ``right_toe``, ...).
    positions : ndarray (F, J, 3), optional
        The clip's world joint positions if the caller has them (those of the legs and their ancestors are read;
        by default :func:`pipeline.contacts.leg_pose.leg_pose` computes just those).
    """
    options = options or ContactOptions()
    legs = find_leg_joints(motion, joints)
    if positions is None:
        from pipeline.contacts.leg_pose import leg_joint_set, leg_pose

        positions = leg_pose(motion, leg_joint_set(motion, legs)).positions
    pos = positions
    up = _AXIS[up_axis.upper()]
    horiz = horizontal_axes(up_axis)
    leg = legs.leg_length(pos)
    dt = motion.frame_time_s
    feet = {s: legs.foot(s) for s in SIDES}
    roles = {s: [("toe" if j == legs.toe[s] else "ankle") for j in feet[s]] for s in SIDES}
    min_frames = max(1, int(round(options.min_duration_s / dt)))
    levels = _floor_levels(pos, feet, roles, up, None, options.ground_percentile)
    on, off = options.speed_on_leg_s * leg, options.speed_off_leg_s * leg
    res = _detect_pass(pos, feet, roles, levels, up, horiz, leg, dt, options, on, off, min_frames)
    swing = None
    if options.relative:
        levels = _floor_levels(pos, feet, roles, up, res[2], options.ground_percentile, options.floor_percentile)
        h2 = {s: pos[:, feet[s], up] - np.array([levels[r] for r in roles[s]]) for s in SIDES}
        swing = _swing_speed(h2, res[1], res[3], leg, options, dt)
        if swing is not None:
            lo, hi = options.speed_min_leg_s * leg, options.speed_max_leg_s * leg
            on = float(np.clip(options.speed_on_swing * swing, lo, hi))
            off = max(on, float(np.clip(options.speed_off_swing * swing, lo, hi)))
        res = _detect_pass(pos, feet, roles, levels, up, horiz, leg, dt, options, on, off, min_frames)
    heights, speeds, down, planted, ground = res
    return FootContacts(up_axis.upper(), dt, leg, legs, feet, heights, speeds, down, planted, ground, options,
                        swing_speed=swing, speed_bounds=(on, off))
