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
    """The output's planted mask per side and the ground level of each foot joint (world height, file units)."""

    legs: LegJoints
    joints: dict[str, list[int]]
    planted: dict[str, np.ndarray]
    ground: dict[str, np.ndarray]
    leg_length: float
    frame_time_s: float
    up_axis: str

    def intervals(self, side: str) -> list[list[int]]:
        return mask_intervals(self.planted[side])


def state_at(planted: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """An input's planted state at fractional ``frames`` (nearest frame)."""
    idx = np.clip(np.round(np.asarray(frames, dtype=np.float64)).astype(np.int64), 0, len(planted) - 1)
    return np.asarray(planted, dtype=bool)[idx]


def merge_schedule(inputs: Sequence[FootContacts], frames: Sequence[np.ndarray], weights: Sequence[float],
                   frame_time_s: float, output: FootContacts | None = None) -> ContactSchedule:
    """The output's schedule from the inputs' contacts shown at ``frames`` (one array of input frames per output
    frame, per input) with blend ``weights`` (summing to 1); the output's skeleton is the first input's.
    ``output``: the contacts detected on the uncorrected output, which decide where the inputs disagree."""
    first = inputs[0]
    min_frames = max(1, int(round(first.options.min_duration_s / frame_time_s)))
    planted, ground = {}, {}
    for s in SIDES:
        states = [state_at(c.planted[s], f) for c, f in zip(inputs, frames, strict=True)]
        both, either = np.logical_and.reduce(states), np.logical_or.reduce(states)
        if output is None:
            vote = sum(w * st for st, w in zip(states, weights, strict=True))
            mask = vote > 0.5 - 1e-12
        else:
            mask = both | (either & output.planted[s])
        planted[s] = clean_mask(mask, min_frames)
        ground[s] = sum(w * c.ground[s] for c, w in zip(inputs, weights, strict=True))
    leg = float(sum(w * c.leg_length for c, w in zip(inputs, weights, strict=True)))
    return ContactSchedule(first.legs, first.joints, planted, ground, leg, frame_time_s, first.up_axis)
