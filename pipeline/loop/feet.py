"""Loop, stage 6: planted feet kept planted through the seam (docs/design.md section 6, "Contacts").

The cycle with its travel is laid three times end to end (:func:`pipeline.loop.assemble.repeat_motion`); its
contact schedule is the input's own (:func:`pipeline.contacts.detect_contacts` on the clip, each output frame
showing input frame ``start + k mod L``), so a stance that crosses the seam is one interval of the repeat; the
legs are pinned by :func:`pipeline.contacts.preserve_contacts` (one target per interval, two-bone IK, eased), and
the middle copy's legs, which have both seams inside their neighbours' stances, are the cycle's. Pinning is done
on the travelling cycle (an in-place cycle's feet slide with the treadmill by design); its leg rotations and the
pelvis drop are then carried onto the cycle in either root mode.
"""

from __future__ import annotations

import numpy as np

from pipeline.body.kinematics import forward_kinematics, place_joint
from pipeline.body.motion import Motion
from pipeline.body.semantics import locomotion_joint
from pipeline.contacts import detect_contacts, merge_schedule, preserve_contacts
from pipeline.contacts.leg_pose import leg_joint_set, leg_pose
from pipeline.loop.assemble import repeat_motion
from pipeline.loop.root_motion import CycleRoot
from pipeline.unroll.curve import JointCurve, rotation_columns

__all__ = ["pin_feet"]

#: Copies of the cycle laid end to end for the solve (the middle one is kept).
COPIES = 3


def pin_feet(cycles: list[Motion], travel: Motion, inp: Motion, start: int, curve: JointCurve, root: CycleRoot
             ) -> tuple[list[Motion], dict]:
    """Pin the planted feet of the travelling cycle ``travel`` (L frames of ``inp``'s frames ``start ..``) and carry
    the legs onto every motion of ``cycles`` (the same cycle with other root motion); returns them and a record.
    A clip whose legs are not found is left as it is (the record says why)."""
    up = curve.up_axis
    L = travel.n_frames
    try:
        contacts = detect_contacts(inp, up)
    except ValueError as exc:  # no legs found by name
        return cycles, {"skipped": str(exc)}
    rep = repeat_motion(travel, curve, root, COPIES)
    frames = np.tile(np.arange(start, start + L, dtype=np.float64), COPIES)
    # The blend's and retime's schedule (one input): the repeat's feet extend each stance through its low phase.
    pose = leg_pose(rep, leg_joint_set(rep, contacts.legs, [locomotion_joint(rep, up_axis=up)]))
    schedule = merge_schedule([contacts], [frames], [1.0], travel.frame_time_s, positions=pose.positions)
    fixed, record = preserve_contacts(rep, schedule, pose=pose)
    mid = slice(L, 2 * L)
    sk = travel.skeleton
    cols = [c for j in range(len(sk.joints)) if j != curve.heading_joint for c in rotation_columns(sk, j)]
    loco = curve.locomotion_joint
    drop = None
    if loco >= 0:  # forward kinematics works frame by frame: the middle copy's frames alone give the same numbers
        drop = (forward_kinematics(fixed.with_values(fixed.values[mid])).positions[:, loco]
                - forward_kinematics(rep.with_values(rep.values[mid])).positions[:, loco])
    out: list[Motion] = []
    for i, m in enumerate(cycles):
        same = next((k for k in range(i) if cycles[k] is m), None)
        if same is not None:  # the same motion twice (the travelling cycle in travel mode): pinned once
            out.append(out[same])
            continue
        values = m.values.copy()
        values[:, cols] = fixed.values[mid][:, cols]
        pinned = m.with_values(values)
        if drop is not None and np.any(drop):
            pinned = place_joint(pinned, loco, forward_kinematics(m).positions[:, loco] + drop)
        out.append(pinned)
    return out, {k: v for k, v in record.items() if k != "intervals"}
