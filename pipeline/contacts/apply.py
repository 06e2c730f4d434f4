"""Contacts in the blend and retime stages: detect on the inputs, schedule on the output, solve
(docs/design.md section 6, "Contacts")."""

from __future__ import annotations

import numpy as np

from pipeline.body.motion import Motion
from pipeline.body.semantics import locomotion_joint
from pipeline.contacts.detect import ContactOptions, FootContacts, detect_contacts
from pipeline.contacts.leg_pose import leg_joint_set, leg_pose
from pipeline.contacts.preserve import preserve_contacts
from pipeline.contacts.schedule import merge_schedule

__all__ = ["CONTACT_MODES", "preserve_blend", "preserve_retime"]

CONTACT_MODES = ("preserve", "off")


def preserve_blend(out: Motion, a: Motion, b: Motion, tau: float, frames_a: np.ndarray, frames_b: np.ndarray,
                   up_axis: str = "Y", options: ContactOptions | None = None,
                   inputs: tuple[FootContacts, FootContacts] | None = None) -> tuple[Motion, dict]:
    """A blend's output with the inputs' contacts kept: ``frames_a``/``frames_b`` are the inputs' (fractional)
    frames shown at each output frame (gamma_tau). Where the inputs disagree, the blend weight and the blend's
    foot heights decide (:func:`pipeline.contacts.schedule.merge_schedule`; no detection on the blend). A pair
    whose legs are not found is left as blended (the record says why). ``inputs``: A's and B's contacts
    (:func:`detect_contacts` with ``options``) where the caller has them."""
    if inputs is not None:
        ca, cb = inputs
    else:
        try:
            ca = detect_contacts(a, up_axis, options)
        except ValueError as e:  # no legs found by name: nothing to keep
            return out, {"skipped": str(e)}
        cb = detect_contacts(b, up_axis, options)
    # The blend's legs once, for the schedule's low-foot phase and for the solve.
    pose = leg_pose(out, leg_joint_set(out, ca.legs, [locomotion_joint(out, up_axis=up_axis)]))
    schedule = merge_schedule([ca, cb], [frames_a, frames_b], [1.0 - tau, tau], out.frame_time_s,
                              positions=pose.positions)
    return preserve_contacts(out, schedule, pose=pose)


def preserve_retime(out: Motion, b: Motion, warp_frames: np.ndarray, up_axis: str = "Y",
                    options: ContactOptions | None = None) -> tuple[Motion, dict]:
    """A retime's output with B's contacts kept: ``warp_frames[k]`` is B's frame shown at output frame ``k`` (the
    blend's schedule with one input)."""
    cb = detect_contacts(b, up_axis, options)
    pose = leg_pose(out, leg_joint_set(out, cb.legs, [locomotion_joint(out, up_axis=up_axis)]))
    schedule = merge_schedule([cb], [warp_frames], [1.0], out.frame_time_s, positions=pose.positions)
    return preserve_contacts(out, schedule, pose=pose)
