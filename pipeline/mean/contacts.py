"""Mean, the feet: the clips' foot contacts kept on the mean (docs/design.md section 10, "Contacts"), as a blend
keeps its two inputs' (:func:`pipeline.contacts.apply.preserve_blend`), with n inputs of weight 1/n.

Each clip's planted intervals (:func:`pipeline.contacts.detect.detect_contacts`) are carried onto the mean's
frames through the clip's final warp, merged (:func:`pipeline.contacts.schedule.merge_schedule`, issue 25: the
first clip's stances, each step's edges averaged over the clips that take the same step, held through the mean's
low-foot phase), and the mean's feet are pinned there by the
two-bone leg IK (:func:`pipeline.contacts.preserve.preserve_contacts`: one target per interval on the mean
ground, eased in and out). Averaging angles of feet planted at other places in other clips leaves the mean's
planted feet sliding a little; this removes it (three Bandai walks cut to their common steps: 6.3 cm/s of
sliding before, 0.1 after; synthetic walks: 0.7 cm/s before). It is off by default (``mean.contacts``): the
detected contacts include the heel rise of late stance, and pinning the ankle there moves the leg by centimetres
even where the mean was exact (the mean of identical synthetic walks: a knee moved 12 cm).
"""

from __future__ import annotations

import numpy as np

from pipeline.body.motion import Motion
from pipeline.body.semantics import locomotion_joint
from pipeline.contacts.detect import detect_contacts
from pipeline.contacts.leg_pose import leg_joint_set, leg_pose
from pipeline.contacts.preserve import preserve_contacts
from pipeline.contacts.schedule import merge_schedule


def preserve_mean(mean: Motion, clips: list[Motion], frames: list[np.ndarray], up_axis: str = "Y"
                  ) -> tuple[Motion, dict]:
    """The mean with the clips' contacts kept; ``frames[i]`` is clip i's (fractional) frame at each mean frame.
    A family whose legs are not found is left as averaged (the record says why)."""
    try:
        contacts = [detect_contacts(c, up_axis) for c in clips]
    except ValueError as exc:  # no legs found by name: nothing to keep
        return mean, {"skipped": str(exc)}
    pose = leg_pose(mean, leg_joint_set(mean, contacts[0].legs, [locomotion_joint(mean, up_axis=up_axis)]))
    n = len(clips)
    schedule = merge_schedule(contacts, frames, [1.0 / n] * n, mean.frame_time_s, positions=pose.positions)
    return preserve_contacts(mean, schedule, pose=pose)
