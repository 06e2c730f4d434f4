"""Stage 3's matched curve in position space (``match.space: positions``; docs/design.md section 6, "Matching
channels"; issue #16).

Registration curves (Kovar and Gleicher 2003) match motions as point clouds of joint positions, not as joint
angles. Here each frame's matched vector is every joint's position in the walker's own frame:

    x_j(t) = R(t)^T (p_j(t) - p_root(t)) / L

with ``p_root`` the locomotion joint (the one that carries the travel; the skeleton's root if none moves), ``R(t)``
the facing frame from the hips (forward ``(p_lefthip - p_righthip) x up`` made horizontal and smoothed as the
events smooth it, lateral ``up x forward``, up), and ``L`` the clip's leg length. So a global heading, a travel
path and the figure's size drop out: two takes that differ only by where they face and how tall the performer is
give the same curve. The root joint itself (always at the origin) is left out. The curve is low-passed as the
angle curve is (``unroll.smooth_hz``). Only matching sees it: retime and blends still resample and interpolate
the joint angles (``JointCurve.values``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pipeline.body.kinematics import ClipKinematics, clip_kinematics
from pipeline.body.motion import Motion
from pipeline.body.semantics import facing_directions, facing_hips, find_knees, leg_length
from pipeline.errors import InputError
from pipeline.unroll.curve import JointCurve, smooth_matching

__all__ = ["FACING_SMOOTH_S", "position_curve", "with_position_space"]

#: Smoothing of the facing heading (seconds): the events' turn smoothing, so that a turn on the spot turns the frame.
FACING_SMOOTH_S = 0.15

_AXIS = {"X": 0, "Y": 1, "Z": 2}


def position_curve(motion: Motion, curve: JointCurve, kinematics: ClipKinematics | None = None,
                   left_knee: str | None = None, right_knee: str | None = None) -> np.ndarray:
    """The ``(frames, 3 (J - 1))`` position-space values of ``curve``'s frames of ``motion`` (module docstring).

    Raises :class:`~pipeline.body.semantics.LandmarkError` (via :func:`pipeline.body.semantics.find_knees`) when the
    skeleton has no knees to find the hips by.
    """
    kin = kinematics if kinematics is not None else clip_kinematics(motion)
    pos_all = kin.pose.positions
    first, n = curve.first_frame, curve.n_frames
    pos = pos_all[first:first + n]
    up = curve.up_axis.upper()
    u = _AXIS[up]
    knees = find_knees(motion.skeleton, left_knee, right_knee, source=motion.source)
    root = max(curve.locomotion_joint, 0)
    scale = leg_length(motion, knees, positions=pos_all)
    hips = facing_hips(motion.skeleton, knees)
    up_v = np.zeros(3)
    up_v[u] = 1.0
    if hips is None:
        fwd = np.zeros((n, 3))
        fwd[:, (u + 1) % 3] = 1.0
    else:
        fwd = facing_directions(pos, hips[0], hips[1], curve.frame_time_s, up, FACING_SMOOTH_S)
    lat = np.cross(up_v[None, :], fwd)
    rel = pos - pos[:, root:root + 1]
    local = np.stack([np.einsum("fjc,fc->fj", rel, fwd), np.einsum("fjc,fc->fj", rel, lat), rel[:, :, u]], axis=2)
    keep = [j for j in range(pos.shape[1]) if j != root]
    values = local[:, keep].reshape(n, -1) / (scale if scale > 0 else 1.0)
    return smooth_matching(values, curve.frame_time_s, curve.smooth_hz, curve.source)


def with_position_space(a: Motion, b: Motion, ca: JointCurve, cb: JointCurve, space: str,
                        kinematics: tuple[ClipKinematics | None, ClipKinematics | None] | None = None,
                        left_knee: str | None = None, right_knee: str | None = None) -> tuple[JointCurve, JointCurve]:
    """The curves with their matching values replaced by :func:`position_curve` for ``space == "positions"``;
    ``"angles"`` (the default of ``match.space``) returns them unchanged."""
    if space in ("angles", "landmarks"):  # landmarks: the curves were built so (pipeline.unroll.cross_rig)
        return ca, cb
    if space != "positions":
        raise InputError(f"match.space must be 'angles', 'positions' or 'landmarks', got {space!r}")
    kin = kinematics if kinematics is not None else (None, None)
    return tuple(replace(c, matching_values=position_curve(m, c, k, left_knee, right_knee))  # type: ignore[return-value]
                 for m, c, k in zip((a, b), (ca, cb), kin, strict=True))
