"""Stage 2's root heading split ``R_root = R_up(h) R_local`` (docs/design.md section 5, "Root heading").

The heading ``h(t)`` about the up axis comes from the facing direction of the hips or the direction of travel
(:mod:`pipeline.body.semantics`), measured from the heading joint's own rest facing; the curve then carries
``R_local = R_up(-h) R`` and the heading belongs to root motion only. The split is made on the locomotion joint
(else the first root) when it has a three-axis (Tait-Bryan) rotation and its ancestors do not rotate, so that
``R_up(h)`` about the world up axis is a rotation about a fixed axis of its parent frame.
"""

from __future__ import annotations

import numpy as np

from pipeline.body.kinematics import Pose, rotation_angle_between
from pipeline.body.motion import Motion
from pipeline.body.semantics import (
    ancestors,
    facing_directions,
    facing_hips,
    find_knees,
    heading_angles,
    travel_directions,
)
from pipeline.unroll.euler_filter import is_tait_bryan

__all__ = ["split_heading"]

_AXIS = {"X": 0, "Y": 1, "Z": 2}


def split_heading(
    motion: Motion,
    rotations: np.ndarray,
    pose: Pose,
    loc: int,
    loc_positions: np.ndarray,
    heading: str = "facing",
    up_axis: str = "Y",
    left_knee: str | None = None,
    right_knee: str | None = None,
    smooth_s: float = 0.5,
) -> tuple[np.ndarray, int, np.ndarray, str | None]:
    """The heading track of ``R_root = R_up(h) R_local``, or why there is none.

    Parameters
    ----------
    motion : Motion
        The clip as the curve sees it (a dropped T-pose frame already removed).
    rotations : ndarray (F, J, 3, 3)
        Its local rotations.
    pose : Pose
        Its world pose.
    loc : int
        Locomotion joint (-1: none), with its world positions ``loc_positions (F, 3)``.
    heading : "facing", "travel" or "off"
    up_axis, left_knee, right_knee, smooth_s
        As in :class:`pipeline.unroll.curve.UnrollOptions` (``smooth_s`` is ``facing_smooth_s``).

    Returns
    -------
    heading_rad : ndarray (F,)
        Continuous, frame 0 in (-pi, pi] about the rest facing; zeros without a split.
    joint : int
        Joint whose rotation is split (-1: none).
    axis : ndarray (3,)
        The up axis in that joint's parent frame.
    reason : str or None
        Why no split was possible (None when it was made, or with ``heading="off"``).
    """
    sk = motion.skeleton
    h = np.zeros(motion.n_frames)
    h_axis = np.zeros(3)
    if heading == "off":
        return h, -1, h_axis, None
    cand, reason = _split_joint(motion, rotations, loc)
    forward = None
    if reason is None:
        forward, reason = _forward_track(motion, pose, loc, loc_positions, heading, up_axis, left_knee, right_knee,
                                         smooth_s)
    if reason is not None:
        return h, -1, h_axis, reason
    assert forward is not None
    parent = sk.joints[cand].parent
    up_vec = np.eye(3)[_AXIS[up_axis]]
    R_pw = np.eye(3) if parent < 0 else pose.rotations[0, parent]
    h_axis = R_pw.T @ up_vec
    return _heading_from_rest(rotations[:, cand], forward, R_pw, h_axis, up_axis), cand, h_axis, None


def _split_joint(motion: Motion, R_loc: np.ndarray, loc: int) -> tuple[int, str | None]:
    """The joint whose rotation takes the split (the locomotion joint, else the first root) and why it cannot
    (None when it can): it needs a three-axis rotation and ancestors that do not rotate."""
    sk = motion.skeleton
    cand = loc if loc >= 0 else (sk.roots[0] if sk.roots else -1)
    reason = None
    if cand < 0:
        reason = "the skeleton has no joints"
    elif not is_tait_bryan(sk.joints[cand].rotation_order):
        reason = f"joint {sk.joints[cand].name!r} has no three-axis rotation"
    else:
        anc = ancestors(sk, cand)
        static = all(np.max(rotation_angle_between(R_loc[:1, a], R_loc[:, a])) < 1e-9 for a in anc)
        if not static:
            reason = f"an ancestor of {sk.joints[cand].name!r} rotates"
    return cand, reason


def _forward_track(motion: Motion, pose: Pose, loc: int, loc_positions: np.ndarray, heading: str, up: str,
                   left_knee: str | None, right_knee: str | None,
                   smooth_s: float) -> tuple[np.ndarray | None, str | None]:
    """The world forward direction per frame (F, 3), from the hips' facing or the travel (``heading``), or why
    there is none."""
    sk = motion.skeleton
    if heading == "facing":
        try:
            hips = facing_hips(sk, find_knees(sk, left_knee, right_knee, source=motion.source))
            if hips is None:
                raise ValueError("the knees have no separate hip joints")
            return facing_directions(pose.positions, hips[0], hips[1], motion.frame_time_s, up, smooth_s), None
        except ValueError as exc:
            return None, f"no facing direction ({str(exc).splitlines()[0]})"
    if loc < 0:
        return None, "no locomotion joint for heading: travel"
    return travel_directions(loc_positions, motion.frame_time_s, up, smooth_s), None


def _heading_from_rest(R_joint: np.ndarray, forward: np.ndarray, R_pw: np.ndarray, h_axis: np.ndarray,
                       up: str) -> np.ndarray:
    """The heading h(t) of ``forward`` about the up axis ``h_axis`` (in the parent frame ``R_pw``), measured from
    the split joint's rest facing (local rotations ``R_joint`` (F, 3, 3)); frame 0 in (-pi, pi]."""
    # Heading is measured from the joint's own rest facing, so that R_local = R_up(-h) R keeps no constant yaw (a
    # skeleton facing +X at rest would otherwise carry 90 degrees of yaw in R_local, gimbal lock for a ZYX root).
    # The rest facing is the joint-frame direction that the world facing maps to on average, made horizontal in
    # the parent frame.
    f_joint = np.einsum("fba,fb->a", R_joint, forward @ R_pw)
    f_rest = f_joint - (f_joint @ h_axis) * h_axis
    n = np.linalg.norm(f_rest)
    if n < 1e-9:
        f_rest = forward[0] @ R_pw
        f_rest = f_rest - (f_rest @ h_axis) * h_axis
        n = np.linalg.norm(f_rest)
    h_rest = heading_angles((R_pw @ (f_rest / n))[None, :], up)[0]
    h = heading_angles(forward, up)
    return h - 2 * np.pi * np.round((h[0] - h_rest) / (2 * np.pi)) - h_rest
