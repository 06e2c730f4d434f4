"""Contacts: forward kinematics of the legs only (docs/design.md section 3's FK on the joints contacts need).

Detection and the solve read the world positions of the hips, knees, ankles and toes and the world rotations of
the thighs, shanks, ankles and their parents. :func:`leg_pose` computes ``R_w[j] = R_w[parent] R_local[j]`` and
``p_w[j] = p_w[parent] + R_w[parent] t_local[j]`` for those joints and their ancestors only (a third of a
30-joint skeleton); every other joint is left at zero. The numbers equal :func:`pipeline.body.kinematics.
forward_kinematics`'s for the joints it computes (the same products).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from pipeline.body.kinematics import Pose, euler_to_matrix, local_translations
from pipeline.body.motion import ROTATION_CHANNELS, Motion
from pipeline.body.semantics import LegJoints

__all__ = ["leg_joint_set", "leg_pose"]


def leg_joint_set(motion: Motion, legs: LegJoints, extra: Iterable[int] = ()) -> list[int]:
    """The legs' joints (hips, knees, ankles, toes), ``extra`` joints and all their ancestors, depth first."""
    sk = motion.skeleton
    want = {j for side in legs.hip for j in (legs.hip[side], legs.knee[side], legs.ankle[side], legs.toe[side])
            if j is not None} | {j for j in extra if j >= 0}
    closed: set[int] = set()
    for j in want:
        while j >= 0 and j not in closed:
            closed.add(j)
            j = sk.joints[j].parent
    return sorted(closed)


def leg_pose(motion: Motion, joints: list[int]) -> Pose:
    """World positions and rotations of ``joints`` (ancestor-closed, depth first; :func:`leg_joint_set`), zero
    for the other joints."""
    sk = motion.skeleton
    F, J = motion.n_frames, len(sk.joints)
    t_loc = local_translations(motion)
    P = np.zeros((F, J, 3))
    W = np.zeros((F, J, 3, 3))
    for j in joints:
        joint = sk.joints[j]
        chans = [c for c in joint.channels if c in ROTATION_CHANNELS]
        if chans:
            cols = [sk.channel_index(j, c) for c in chans]
            R = euler_to_matrix(motion.values[:, cols], joint.rotation_order)
        else:
            R = np.broadcast_to(np.eye(3), (F, 3, 3))
        p = joint.parent
        if p < 0:
            W[:, j] = R
            P[:, j] = t_loc[:, j]
        else:
            W[:, j] = W[:, p] @ R
            P[:, j] = P[:, p] + np.einsum("fij,fj->fi", W[:, p], t_loc[:, j])
    return Pose(positions=P, rotations=W)
