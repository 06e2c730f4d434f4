"""Loop, stage 5: the closed cycle back to a motion, once or repeated (docs/design.md section 5, "Round trip").

The cycle's :class:`~pipeline.unroll.curve.JointCurve` carries the closed joint angles, the closed translation
tracks, the cycle's heading and the locomotion joint's world path; :func:`pipeline.unroll.curve.roll` turns it
into Euler channels (unroll's inverse), and the locomotion joint's position channels are then set so that its
world position is the path (through its parents' pose). :func:`repeat_motion` lays ``n`` copies end to end, each
placed by :func:`pipeline.loop.root_motion.repeat_transform` (what a game engine or a DCC does with the cycle's
root motion), for the seam checks and for an animator's look at the seams.
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np

from pipeline.body.kinematics import euler_to_matrix, forward_kinematics, matrix_to_euler, place_joint
from pipeline.body.motion import Motion
from pipeline.loop.root_motion import CycleRoot, repeat_transform
from pipeline.unroll.curve import JointCurve, roll, rotation_columns
from pipeline.unroll.euler_filter import euler_filter
from pipeline.unroll.expmap import axis_angle_matrix

__all__ = ["cycle_curve", "repeat_motion", "to_motion"]


def cycle_curve(curve: JointCurve, start: int, values: np.ndarray, translations: np.ndarray,
                root: CycleRoot) -> JointCurve:
    """The cycle's curve: ``values`` (L, d) and ``translations`` (L, k) closed, the root from ``root``; the
    channels outside the curve are the input's over the cycle's frames."""
    L = values.shape[0]
    return replace(
        curve, values=values, matching_values=values, translations=translations,
        heading_rad=root.heading if curve.heading_joint >= 0 else curve.heading_rad[start:start + L].copy(),
        locomotion_positions=root.positions, source_values=curve.source_values[start:start + L].copy(),
        wrap_counts=curve.wrap_counts[start:start + L], branch=curve.branch[start:start + L],
        _unrolled_values=None, _unrolled_heading=None, _unrolled_translations=None,
    )


def repeat_motion(cycle: Motion, curve: JointCurve, root: CycleRoot, n: int) -> Motion:
    """``n`` copies of the cycle end to end, copy ``k`` turned and moved by ``k`` times the per-cycle turn and
    travel (:func:`pipeline.loop.root_motion.repeat_transform`): the heading joint's rotation turned about the up
    axis of its parent frame (Euler-filtered across the copies), the locomotion joint placed on the moved path."""
    sk = cycle.skeleton
    L = cycle.n_frames
    values = np.concatenate([cycle.values] * n, axis=0)
    out = cycle.with_values(values)
    hj, loco = curve.heading_joint, curve.locomotion_joint
    if hj >= 0 and root.turn_rad != 0.0:
        cols = rotation_columns(sk, hj)
        order = sk.joints[hj].rotation_order
        R = euler_to_matrix(values[:, cols], order)
        turns = np.repeat(np.arange(n) * root.turn_rad, L)
        deg, _, _ = euler_filter(matrix_to_euler(axis_angle_matrix(curve.heading_axis, turns) @ R, order)[:, None],
                                 [order])
        values[:, cols] = deg[:, 0] + 360.0 * np.round((values[0, cols] - deg[0, 0]) / 360.0)
        out = cycle.with_values(values)
    if loco < 0:
        return out
    world = forward_kinematics(cycle).positions[:, loco]
    placed = np.concatenate([repeat_transform(root, curve.up_axis, k)[1](world) for k in range(n)], axis=0)
    return place_joint(out, loco, placed)


def to_motion(curve: JointCurve, template: Motion) -> Motion:
    """The curve as a motion on ``template``'s skeleton (roll, then the locomotion joint on its world path)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = roll(curve, template)
    return place_joint(out, curve.locomotion_joint, curve.locomotion_positions)
