"""Contacts through the warp: the output's contact schedule from its inputs' contacts (docs/design.md section 6;
issue 25).

Each output frame shows a (fractional) frame of each input: a retime shows B's frame ``warp[k]``, a blend shows A's
and B's frames through gamma_tau. An input's contact state at a fractional frame is that of its nearest frame, so
the stance boundaries are carried through the timing.

**Merge rule** (it never consults its own result: no detection runs on the output). Per foot:

* the **dominant input** (the larger blend weight; A at tau = 1/2) plants the foot where it is planted: where the
  inputs' step counts differ, or one stands while the other walks, the output follows it for that stretch;
* each input's stance is first extended through that input's own low-foot phase (the rule below, on its own
  feet), then shown at the output's frames;
* an interval of another input that overlaps the dominant's stances for at least half its length and holds no
  whole swing of the dominant is the **same step**, planted a little earlier or later: the output's stance runs
  from the weighted mean of the two starts to that of the two ends (the blend weights; stance boundaries carried
  through the timing). An interval that is no such step is a step the dominant input does not take, and is left
  as blended; a dominant stance inside which the other input takes a whole step (one stands while the other
  walks) is planted only where both inputs plant (the blend carries the foot through that step);
* with the output's uncorrected foot positions (``positions``), each interval is **extended through the low-foot
  phase**: frame by frame outwards while the foot's lowest joint stays under ``LOW_OF_CLEARANCE`` of the
  output's swing clearance (the 95th percentile of that height) and slower than ``FAST_OF_SWING`` of its swing
  speed (a foot that drags through its swing is not extended); on those frames the lowest joint is the one down
  (a toe pivoting at toe-off, a heel landing). Without it the IK released a foot that was still on the floor,
  and the blend's toe slid there (issue 25: 81-96 % of the measured sliding was on unpinned low frames);
* **guard** (docs/design.md section 9: a weighted vote once pinned a foot the blend carries through a whole step,
  a 50 cm correction): a frame whose joints down are farther than ``MAX_SHIFT_OF_LEG`` leg lengths (horizontally)
  from where the output has them at the interval's middle frame is not pinned; the interval keeps the run of
  frames around its middle within that bound.

Low-foot frames outside every input's detected stance are ``lifting``: the solve leaves the foot's height as
blended there and, in a blend, holds it horizontally; with one input (a retime, a loop) it lets the foot move as
far per frame as the input's joints do through the warp (``step_limit``), so an untouched clip retimed onto itself
is not changed. Gaps and intervals shorter than the detection's minimum duration are
cleaned as in detection. Each output
interval's ground level is the inputs' ground levels blended with the weights.

**Which joints are down.** The solver pins a planted foot by the joints that are down on each frame (a toe pivot:
the toe; a flat foot: both; a heel strike: the ankle; docs/design.md section 6), so the schedule carries a per-joint
mask too: where the dominant input plants the foot, its joints down (shown at that frame); where only another
input does, that input's; on an extended frame, or where no joint is down, the output's lowest joint. An input
whose foot has other joints than the first input's (a toe missing) counts each joint as down where its foot is
planted.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.body.semantics import SIDES, LegJoints
from pipeline.contacts.detect import FootContacts, clean_mask, mask_intervals

__all__ = ["FAST_OF_SWING", "LOW_OF_CLEARANCE", "MAX_SHIFT_OF_LEG", "ContactSchedule", "merge_schedule", "state_at"]

#: The low-foot phase: the lowest joint under this fraction of the output's swing clearance (95th percentile).
LOW_OF_CLEARANCE = 0.3
#: ... and slower than this fraction of its swing speed (median foot speed above that band).
FAST_OF_SWING = 0.4
#: Guard: no joint is pinned farther than this many leg lengths from where the output has it mid-interval.
MAX_SHIFT_OF_LEG = 0.15


@dataclass
class ContactSchedule:
    """The output's planted mask per side, which foot joints are down, and the ground level of each foot joint
    (world height, file units)."""

    legs: LegJoints
    #: side -> foot joint indices (toe first, then ankle, those that exist)
    joints: dict[str, list[int]]
    #: side -> (F,) bool, the foot planted
    planted: dict[str, np.ndarray]
    #: side -> (k,) ground level of each foot joint
    ground: dict[str, np.ndarray]
    leg_length: float
    frame_time_s: float
    up_axis: str
    #: side -> (F, k) bool, each foot joint down (only on planted frames)
    down: dict[str, np.ndarray]
    #: side -> (F,) bool, planted frames of the low-foot phase outside every input's detected stance: the foot keeps
    #: its own height there (it is lifting or landing), held horizontally, or with one input moving no faster than
    #: the input's does (``step_limit``); ``None``: no such frames
    lifting: dict[str, np.ndarray] | None = None
    #: side -> (F, k) the input's foot joints' step onto each output frame (their horizontal speed, per output frame
    #: through the warp; file units of the output's leg), with one input; ``None``: the foot is held there
    step_limit: dict[str, np.ndarray] | None = None

    def intervals(self, side: str) -> list[list[int]]:
        return mask_intervals(self.planted[side])


def state_at(planted: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """An input's planted state at fractional ``frames`` (nearest frame)."""
    idx = np.clip(np.round(np.asarray(frames, dtype=np.float64)).astype(np.int64), 0, len(planted) - 1)
    return np.asarray(planted, dtype=bool)[idx]


def _out_of_step(lead: np.ndarray, others: list[np.ndarray]) -> np.ndarray:
    """(F,) bool: the frames of ``lead``'s intervals inside which another input lifts the foot and plants it again
    (a whole swing of it inside one stance: one input stands while the other steps)."""
    out = np.zeros_like(lead)
    for a, b in mask_intervals(lead):
        for o in others:
            if any(s > a and e < b for s, e in mask_intervals(~o[a:b + 1]) for s, e in [(s + a, e + a)]):
                out[a:b + 1] = True
    return out


def _same_step(lead: np.ndarray, other: np.ndarray, a0: int, a1: int) -> tuple[int, int] | None:
    """``other``'s interval that is the same step as ``lead``'s interval ``[a0, a1]``: the one overlapping it the
    most, if it overlaps ``lead``'s stances for at least half its length and holds no whole swing of ``lead``
    (else ``None``)."""
    best, most = None, 0
    for a, b in mask_intervals(other):
        shared = min(b, a1) - max(a, a0) + 1
        if shared <= 0 or shared <= most:
            continue
        if any(s > 0 and e < b - a for s, e in mask_intervals(~lead[a:b + 1])):
            continue
        if 2 * int(lead[a:b + 1].sum()) >= b - a + 1:
            best, most = (a, b), shared
    return best


def _joint_down(c: FootContacts, side: str, k: int) -> np.ndarray:
    """An input's (F, k) per-joint down mask, or its planted mask for every joint where its foot has other joints
    than ``k``."""
    if c.down[side].shape[1] == k:
        return c.down[side]
    return np.repeat(c.planted[side][:, None], k, axis=1)


def _lowest(h: np.ndarray) -> np.ndarray:
    """(F, k) bool: the lowest joint of each frame."""
    return np.arange(h.shape[1])[None, :] == np.argmin(h, axis=1)[:, None]


def _low_phase(h: dict[str, np.ndarray], v: dict[str, np.ndarray], leg: float) -> dict[str, np.ndarray]:
    """Per side (F,) bool: the foot's lowest joint under ``LOW_OF_CLEARANCE`` of the clip's swing clearance (the
    95th percentile of that height, both feet; at least 1 % of the leg) and slower than ``FAST_OF_SWING`` of its
    swing speed (the median foot speed above that band). ``h``: side -> (F, k) joint heights above their ground;
    ``v``: side -> (F,) the foot's speed (its slowest joint's)."""
    low = {s: h[s].min(axis=1) for s in SIDES}
    band = max(LOW_OF_CLEARANCE * float(np.percentile(np.concatenate(list(low.values())), 95.0)), 0.01 * leg)
    air = np.concatenate([v[s][low[s] > band] for s in SIDES])
    swing = float(np.median(air)) if air.size else float("inf")
    return {s: (low[s] < band) & (v[s] < FAST_OF_SWING * swing) for s in SIDES}


def _output_signals(P: np.ndarray, joints: dict[str, list[int]], ground: dict[str, np.ndarray], up: int,
                    dt: float) -> tuple[dict, dict]:
    """Per side the output's joint heights above their ground (F, k) and the foot's speed (F,: the slowest joint's
    horizontal speed, the larger step either side)."""
    horiz = [c for c in range(3) if c != up]
    h, v = {}, {}
    for s in SIDES:
        h[s] = P[:, joints[s], up] - ground[s]
        p = P[:, joints[s]][:, :, horiz]
        step = (np.linalg.norm(np.diff(p, axis=0), axis=-1) / dt).min(axis=1) if len(p) > 1 else np.zeros(0)
        v[s] = np.maximum(np.concatenate([step[:1], step]), np.concatenate([step, step[-1:]])) if step.size \
            else np.zeros(len(p))
    return h, v


def _input_stance(c: FootContacts, k: int) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """An input's planted mask and (F, k) joints down per side, each stance extended through the input's own
    low-foot phase (:func:`_low_phase`; the lowest joint down on the frames added)."""
    low = _low_phase(c.heights, {s: c.speeds[s].min(axis=1) for s in SIDES}, c.leg_length)
    planted, down = {}, {}
    for s in SIDES:
        d = _joint_down(c, s, k)
        grown = _extend(c.planted[s], low[s])
        lowest = _lowest(c.heights[s]) if c.heights[s].shape[1] == k else np.ones((len(grown), k), dtype=bool)
        planted[s] = grown
        down[s] = np.where((grown & ~c.planted[s])[:, None], lowest, d & c.planted[s][:, None])
    return planted, down


def _extend(planted: np.ndarray, low: np.ndarray) -> np.ndarray:
    """``planted`` with each interval grown outwards over the consecutive ``low`` frames next to it."""
    out = planted.copy()
    F = len(out)
    for a, b in mask_intervals(planted):
        while a > 0 and low[a - 1] and not out[a - 1]:
            a -= 1
            out[a] = True
        while b < F - 1 and low[b + 1] and not out[b + 1]:
            b += 1
            out[b] = True
    return out


def _guard(planted: np.ndarray, down: np.ndarray, P: np.ndarray, joints: list[int], up: int,
           limit: float) -> np.ndarray:
    """Each interval cut to the run around its middle frame where the joints down stay within ``limit``
    (horizontally) of where the output has them at the middle."""
    horiz = [c for c in range(3) if c != up]
    out = planted.copy()
    for a, b in mask_intervals(planted):
        mid = (a + b) // 2
        p = P[a:b + 1][:, joints][:, :, horiz]
        d = np.linalg.norm(p - p[mid - a][None], axis=-1)  # (n, k)
        far = np.where(down[a:b + 1], d, 0.0).max(axis=1) > limit
        if not far.any():
            continue
        rel = np.flatnonzero(far)
        lo = rel[rel < mid - a]
        hi = rel[rel > mid - a]
        first = a + (lo.max() + 1 if lo.size else 0)
        last = a + (hi.min() - 1 if hi.size else b - a)
        out[a:b + 1] = False
        out[first:last + 1] = True
    return out


def merge_schedule(inputs: Sequence[FootContacts], frames: Sequence[np.ndarray], weights: Sequence[float],
                   frame_time_s: float, positions: np.ndarray | None = None) -> ContactSchedule:
    """The output's schedule from the inputs' contacts shown at ``frames`` (one array of input frames per output
    frame, per input) with blend ``weights`` (summing to 1); the output's skeleton is the first input's.
    ``positions`` (F, J, 3): the uncorrected output's world joint positions (its legs read), for the low-foot
    extension and the guard (module docstring); without them the inputs' stances alone."""
    first = inputs[0]
    min_frames = max(1, int(round(first.options.min_duration_s / frame_time_s)))
    lead = int(np.argmax(np.asarray(weights, dtype=np.float64) - 1e-9 * np.arange(len(weights))))
    up = {"X": 0, "Y": 1, "Z": 2}[first.up_axis]
    ground: dict[str, np.ndarray] = {s: sum(w * c.ground[s] for c, w in zip(inputs, weights, strict=True))  # type: ignore[misc]
                                     for s in SIDES}
    leg = float(sum(w * c.leg_length for c, w in zip(inputs, weights, strict=True)))
    if positions is not None:
        heights, speeds = _output_signals(positions, first.joints, ground, up, frame_time_s)
        out_low = _low_phase(heights, speeds, leg)
    stances = [[_input_stance(c, len(first.joints[s])) for s in SIDES] for c in inputs]
    planted, down, lifting, limit = {}, {}, {}, {}
    for si, s in enumerate(SIDES):
        k = len(first.joints[s])
        states = [state_at(st[si][0][s], f) for st, f in zip(stances, frames, strict=True)]
        downs = [np.stack([state_at(st[si][1][s][:, j], f) for j in range(k)], axis=1)
                 for st, f in zip(stances, frames, strict=True)]
        lead_st = states[lead]
        # Where the other input steps inside one of the dominant's stances, the blend carries the foot through
        # that step: there the foot is planted only where every input plants it (the blend's foot is still).
        others = [st for i, st in enumerate(states) if i != lead and weights[i] > 0.0]
        odd = _out_of_step(lead_st, others)
        lead_st = lead_st & ~(odd & ~np.logical_and.reduce([lead_st, *others]))
        mask = np.zeros_like(lead_st)
        dn = np.zeros_like(downs[lead])
        for a0, a1 in mask_intervals(lead_st):
            ends, ws = [(a0, a1)], [float(weights[lead])]
            for i, st in enumerate(states):
                if i != lead and weights[i] > 0.0:
                    match = _same_step(lead_st, st, a0, a1)
                    if match is not None:
                        ends.append(match)
                        ws.append(float(weights[i]))
                        span = slice(match[0], match[1] + 1)
                        dn[span] |= np.where(lead_st[span, None], False, downs[i][span])
            # The stance's boundaries carried through the timing: the inputs' edges of this step, weighted.
            w = np.asarray(ws) / sum(ws)
            first_f = int(np.round(w @ np.array([e[0] for e in ends], dtype=np.float64)))
            last_f = int(np.round(w @ np.array([e[1] for e in ends], dtype=np.float64)))
            mask[first_f:last_f + 1] = True
        dn = np.where(lead_st[:, None], downs[lead], dn) & mask[:, None]
        mask = clean_mask(mask, min_frames)
        if positions is not None:
            grown = _extend(mask, out_low[s])
            lowest = _lowest(heights[s])
            dn = np.where((grown & ~mask)[:, None] | ~dn.any(axis=1, keepdims=True), lowest, dn)
            mask = _guard(grown, dn & grown[:, None], positions, first.joints[s], up, MAX_SHIFT_OF_LEG * leg)
            mask = clean_mask(mask, min_frames)
        else:
            dn = np.where(~dn.any(axis=1, keepdims=True), True, dn)
        planted[s] = mask
        down[s] = dn & mask[:, None]
        detected = np.logical_or.reduce([state_at(c.planted[s], f) for c, f in zip(inputs, frames, strict=True)])
        lifting[s] = mask & ~detected
        limit[s] = _input_steps(inputs, frames, weights, s, leg, k)
    # One input (a retime, a loop): its own low-foot motion is the reference, and the foot follows it there (an
    # identity retime moves nothing). A blend holds the foot on those frames: its inputs' feet pivot or land
    # where the blend's slides, and letting it move as fast as the faster input's slid 1.3-2.6x the worse input
    # on five of the 30 shared blends.
    single = sum(1 for w in weights if w > 0.0) == 1
    return ContactSchedule(first.legs, first.joints, planted, ground, leg, frame_time_s, first.up_axis, down,
                           lifting, limit if single else None)


def _input_steps(inputs: Sequence[FootContacts], frames: Sequence[np.ndarray], weights: Sequence[float], side: str,
                 leg: float, k: int) -> np.ndarray:
    """(F, k) how far the inputs' foot joints move onto each output frame: per input each joint's horizontal speed
    at the frame shown times the input time the output frame step covers (the warp's local slope), scaled to the
    output's leg; weighted by the weights."""
    out = 0.0
    for c, f, w in zip(inputs, frames, weights, strict=True):
        f = np.asarray(f, dtype=np.float64)
        sp = c.speeds[side]
        if sp.shape[1] != k:  # a foot with other joints than the output's: its slowest joint for each
            sp = np.repeat(sp.min(axis=1, keepdims=True), k, axis=1)
        idx = np.clip(np.round(f).astype(np.int64), 0, len(sp) - 1)
        span = np.abs(np.diff(f, prepend=f[:1])) if len(f) else np.zeros(0)
        out = out + w * sp[idx] * (span * c.frame_time_s * leg / c.leg_length)[:, None]
    return np.asarray(out, dtype=np.float64)
