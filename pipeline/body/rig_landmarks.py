"""Body landmarks every rig has, and the skeleton-independent curve they trace (issue #28).

Two takes from different rigs (CMU's 31 joints, Bandai's 22, Mixamo's 65; other names, rotation orders, units and
frame rates) share no joint angles, but both have a pelvis, hips, knees, ankles, toes, wrists and a head. Their
positions in the walker's own frame, scaled by the leg length, are comparable across rigs:

    x_l(t) = R(t)^T (p_l(t) - p_pelvis(t)) / L

with ``R(t)`` the facing frame from the hips (forward ``(p_lefthip - p_righthip) x up`` made horizontal and
smoothed; lateral ``up x forward``; up), ``p_pelvis`` the locomotion joint, and ``L`` the clip's leg length
(:meth:`pipeline.body.semantics.LegJoints.leg_length`). This is the data term of a retime across skeletons; the
landmarks of the energy are the events (knee crossings, clearances, turns), which the body module finds on any rig.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.body.kinematics import ClipKinematics, clip_kinematics
from pipeline.body.motion import Motion
from pipeline.body.semantics import SIDES, _side_part, facing_directions, find_leg_joints, locomotion_joint
from pipeline.errors import MocapError

#: Smoothing of the facing heading (seconds), as :mod:`pipeline.unroll.positions` smooths it.
FACING_SMOOTH_S = 0.15
#: Spellings of the wrist (preferred) and the hand, and of the head (normalised names, as the leg joints').
_WRIST_PARTS = ("wrist", "hand")
_HEAD_NAMES = ("head",)
_AXIS = {"X": 0, "Y": 1, "Z": 2}


class LandmarkJointsError(MocapError):
    """A clip whose legs (or body) cannot be identified for a retime across skeletons."""


@dataclass(frozen=True)
class BodyLandmarks:
    """The joint index of each named body landmark of one clip (``left_knee``, ``head``, ...), its pelvis (the
    locomotion joint) and its leg length (file units)."""

    joints: dict[str, int]
    pelvis: int
    leg_length: float


def find_body_landmarks(motion: Motion, up_axis: str = "Y", kinematics: ClipKinematics | None = None
                        ) -> BodyLandmarks:
    """The body landmarks of ``motion`` by name: hips, knees, ankles, toes
    (:func:`pipeline.body.semantics.find_leg_joints`;
    a rig without them is refused, naming what is missing), and, where the rig has them, wrists and the head.

    Raises
    ------
    LandmarkJointsError
        Naming the clip and the leg joints that could not be found.
    """
    try:
        legs = find_leg_joints(motion)
    except ValueError as exc:
        raise LandmarkJointsError(f"cannot retime across skeletons: {exc}") from None
    found: dict[str, int] = {}
    for side in SIDES:
        for role in ("hip", "knee", "ankle", "toe"):
            j = getattr(legs, role)[side]
            if j is not None:
                found[f"{side}_{role}"] = j
        for part in _WRIST_PARTS:
            hit = next((i for i, jt in enumerate(motion.skeleton.joints) if _side_part(jt.name, side, part)), None)
            if hit is not None:
                found[f"{side}_wrist"] = hit
                break
    names = [jt.name.rsplit(":", 1)[-1].lower() for jt in motion.skeleton.joints]
    head = next((i for i, n in enumerate(names) if n in _HEAD_NAMES), None)
    found["head"] = head if head is not None else legs.neck
    kin = kinematics if kinematics is not None else clip_kinematics(motion)
    pelvis = max(locomotion_joint(motion, up_axis=up_axis), 0)
    return BodyLandmarks(joints=found, pelvis=pelvis, leg_length=legs.leg_length(kin.pose.positions))


def common_landmarks(a: BodyLandmarks, b: BodyLandmarks) -> list[str]:
    """The landmark names both clips have, in a fixed order (legs first)."""
    return [name for name in a.joints if name in b.joints]


def landmark_curve(motion: Motion, body: BodyLandmarks, names: list[str], first_frame: int, n_frames: int,
                   up_axis: str = "Y", kinematics: ClipKinematics | None = None) -> np.ndarray:
    """The ``(n_frames, 3 len(names))`` curve of the named landmarks in the walker's own frame, in leg lengths
    (module docstring), over frames ``first_frame .. first_frame + n_frames - 1`` of the clip."""
    kin = kinematics if kinematics is not None else clip_kinematics(motion)
    pos = kin.pose.positions[first_frame:first_frame + n_frames]
    u = _AXIS[up_axis.upper()]
    up_v = np.zeros(3)
    up_v[u] = 1.0
    fwd = facing_directions(pos, body.joints["left_hip"], body.joints["right_hip"], motion.frame_time_s, up_axis,
                            FACING_SMOOTH_S)
    lat = np.cross(up_v[None, :], fwd)
    rel = pos[:, [body.joints[n] for n in names]] - pos[:, body.pelvis:body.pelvis + 1]
    local = np.stack([np.einsum("fjc,fc->fj", rel, fwd), np.einsum("fjc,fc->fj", rel, lat), rel[:, :, u]], axis=2)
    scale = body.leg_length if body.leg_length > 0 else 1.0
    return local.reshape(n_frames, -1) / scale
