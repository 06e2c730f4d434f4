"""Mean, the estimate: the current mean motion as arrays, as a joint-space curve and as a :class:`Motion`.

The Karcher iteration (:mod:`pipeline.mean.karcher`) keeps the estimate as arrays on its own frames (at the
starting clip's frame time): the weighted joint-angle curve (what is averaged in SRV space), the heading about the
up axis, the locomotion joint's horizontal path and height, and the other moving position channels.
:func:`build_estimate` turns them into what the alignments need and the outputs write:

* the curve: the starting clip's curve with these values (so the same columns, weights and heading split), and
  matching values made from them as :func:`pipeline.unroll.curve.assemble_curve` makes a clip's;
* the motion: the curve rolled back to Euler angles on the starting clip's skeleton (:func:`pipeline.unroll.curve.roll`,
  unroll's inverse: continuous angles, the heading joint as ``R_up(h) R_local``), channels outside the curve taken
  from the starting clip resampled in normalised time (they are constant or outside the ``unroll.channels``
  preset), and the locomotion joint placed on the mean root path.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

import numpy as np

from pipeline.body.kinematics import place_joint
from pipeline.body.motion import Motion
from pipeline.body.semantics import heading_plane_axes
from pipeline.unroll.curve import JointCurve, roll, smooth_matching


def averaging_weights(curve: JointCurve) -> np.ndarray:
    """Per column, the weight the averaged curve carries: the channel weight, or 1 where it is 0 (a channel the
    matcher ignores is still averaged, through the warps the others chose)."""
    w = np.asarray(curve.weights, dtype=np.float64)
    return np.where(w > 0, w, 1.0)


@dataclass
class Estimate:
    """The current mean motion (module docstring). ``weighted`` is (n, d): the angles times
    :func:`averaging_weights`; ``heading`` (n,), ``horiz`` (n, 2), ``height`` (n,), ``translations`` (n, k)."""

    weighted: np.ndarray
    heading: np.ndarray
    horiz: np.ndarray
    height: np.ndarray
    translations: np.ndarray
    curve: JointCurve
    motion: Motion

    @property
    def n_frames(self) -> int:
        return int(self.weighted.shape[0])


def clip_tracks(curve: JointCurve) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A clip's curve as the estimate's arrays: weighted values, heading, horizontal path, height, translations."""
    h = heading_plane_axes(curve.up_axis)
    up = "XYZ".index(curve.up_axis)
    heading = curve.heading_rad if curve.heading_joint >= 0 else np.zeros(curve.n_frames)
    return (curve.values * averaging_weights(curve)[None, :], np.asarray(heading, dtype=np.float64),
            curve.locomotion_positions[:, h], curve.locomotion_positions[:, up], curve.translations)


def build_estimate(template: Motion, ref_curve: JointCurve, weighted: np.ndarray, heading: np.ndarray,
                   horiz: np.ndarray, height: np.ndarray, translations: np.ndarray) -> Estimate:
    """The estimate from its arrays (module docstring); ``template`` is the starting clip without the frames its
    curve dropped, ``ref_curve`` its curve."""
    n = weighted.shape[0]
    values = weighted / averaging_weights(ref_curve)[None, :]
    world = np.zeros((n, 3))
    world[:, heading_plane_axes(ref_curve.up_axis)] = horiz
    world[:, "XYZ".index(ref_curve.up_axis)] = height
    matching = smooth_matching(values, ref_curve.frame_time_s, ref_curve.smooth_hz, "the mean") * ref_curve.weights
    curve = replace(
        ref_curve, values=values, matching_values=matching, wrap_counts=np.zeros(values.shape, dtype=np.int64),
        branch=np.zeros((n, ref_curve.branch.shape[1]), dtype=np.int8), translations=translations,
        locomotion_positions=world, heading_rad=heading if ref_curve.heading_joint >= 0 else np.zeros(n),
        first_frame=0, source="mean", _unrolled_values=None, _unrolled_heading=None, _unrolled_translations=None,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        motion = place_joint(roll(curve, template), curve.locomotion_joint, world)
    motion.source = "mean"
    return Estimate(weighted, heading, horiz, height, translations, curve, motion)
