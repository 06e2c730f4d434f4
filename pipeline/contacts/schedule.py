"""Contacts through the warp: the output's contact schedule from its inputs' contacts (docs/design.md section 6).

Each output frame shows a (fractional) frame of each input: a retime shows B's frame ``warp[k]``, a blend shows A's
and B's frames through gamma_tau. An input's contact state at a fractional frame is that of its nearest frame.

**Merge rule.** Where both inputs plant a foot, it is planted in the output; where neither does, it is not; where
they disagree (one input's foot is down while the other's steps, as at the edges of a stance or where the inputs
fall out of step), the blend's own motion decides: the output's foot is planted there where the detection of
:mod:`.detect`, run on the uncorrected blend, finds it down. Without the blend's detection (``output=None``) the
weighted vote decides, ``(1 - tau) planted_A + tau planted_B >= 1/2``. (A pure vote at tau = 1/2 would pin a foot
that the blend carries through a whole step, where one input stands and the other walks: a correction of a stride
and a pelvis dropped by a third of the leg.) Gaps and intervals shorter than the detection's minimum duration are
then cleaned as in detection. Each output
interval's ground level is the inputs' ground levels blended with the same weights.

**Which joints are down.** The solver pins a planted foot by the joints that are down on each frame (a toe pivot:
the toe; a flat foot: both; a heel strike: the ankle; docs/design.md section 6), so the schedule carries a per-joint
mask too: each joint's state in each input (:attr:`~pipeline.contacts.detect.FootContacts.down`) at the frame the
output shows, merged by the same rule (the blend's own detection of that joint decides a disagreement), cleaned the
same way, and kept only on the foot's planted frames. An input whose foot has other joints than the first input's
(a toe missing) counts each joint as down where its foot is planted.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.body import SIDES, LegJoints
from pipeline.contacts.detect import FootContacts, clean_mask, mask_intervals

__all__ = ["ContactSchedule", "merge_schedule", "state_at"]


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

    def intervals(self, side: str) -> list[list[int]]:
        return mask_intervals(self.planted[side])


def state_at(planted: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """An input's planted state at fractional ``frames`` (nearest frame)."""
    idx = np.clip(np.round(np.asarray(frames, dtype=np.float64)).astype(np.int64), 0, len(planted) - 1)
    return np.asarray(planted, dtype=bool)[idx]


def _merged(states: list[np.ndarray], weights: Sequence[float], output: np.ndarray | None,
            min_frames: int) -> np.ndarray:
    """The merge rule of the module docstring over the inputs' ``states`` (F,) at the output's frames, with the
    blend's own state ``output`` (or the weighted vote without it), cleaned."""
    both, either = np.logical_and.reduce(states), np.logical_or.reduce(states)
    if output is None:
        mask = sum(w * st for st, w in zip(states, weights, strict=True)) > 0.5 - 1e-12
    else:
        mask = both | (either & output)
    return clean_mask(mask, min_frames)


def _joint_down(c: FootContacts, side: str, k: int) -> np.ndarray:
    """An input's (F, k) per-joint down mask, or its planted mask for every joint where its foot has other joints
    than ``k``."""
    if c.down[side].shape[1] == k:
        return c.down[side]
    return np.repeat(c.planted[side][:, None], k, axis=1)


def merge_schedule(inputs: Sequence[FootContacts], frames: Sequence[np.ndarray], weights: Sequence[float],
                   frame_time_s: float, output: FootContacts | None = None) -> ContactSchedule:
    """The output's schedule from the inputs' contacts shown at ``frames`` (one array of input frames per output
    frame, per input) with blend ``weights`` (summing to 1); the output's skeleton is the first input's.
    ``output``: the contacts detected on the uncorrected output, which decide where the inputs disagree."""
    first = inputs[0]
    min_frames = max(1, int(round(first.options.min_duration_s / frame_time_s)))
    planted, ground, down = {}, {}, {}
    for s in SIDES:
        states = [state_at(c.planted[s], f) for c, f in zip(inputs, frames, strict=True)]
        planted[s] = _merged(states, weights, None if output is None else output.planted[s], min_frames)
        ground[s] = sum(w * c.ground[s] for c, w in zip(inputs, weights, strict=True))
        k = len(first.joints[s])
        per = [_joint_down(c, s, k) for c in inputs]
        out_down = None if output is None else _joint_down(output, s, k)
        down[s] = np.stack([
            _merged([state_at(d[:, j], f) for d, f in zip(per, frames, strict=True)], weights,
                    None if out_down is None else out_down[:, j], min_frames)
            for j in range(k)], axis=1) & planted[s][:, None]
    leg = float(sum(w * c.leg_length for c, w in zip(inputs, weights, strict=True)))
    return ContactSchedule(first.legs, first.joints, planted, ground, leg, frame_time_s, first.up_axis, down)
