"""Loop, stage 4: how big the seam is, and whether the feet slide there (docs/design.md section 10; issue #19).

**Pose change.** Each frame's joint positions relative to the locomotion joint, in the walker's heading frame
(rotated by ``-h`` about the up axis, so that a turning cycle's seam is not counted as a change): the change from
one frame to another is the mean over joints of the distance between those relative positions (file units).
The seam is the change from the cycle's last frame to its first; the scale it is judged against is the median
change from frame to frame of the input over the span.

**Feet.** On the cycle repeated (:mod:`pipeline.loop.job` repeats it with the travel of
:mod:`pipeline.loop.root_motion`), the planted feet's sliding (:func:`pipeline.metrics.clip.contact_quality`, m/s) and,
for every seam, the speed of each foot planted on both sides of it (m/s).
"""

from __future__ import annotations

import numpy as np

from pipeline.body.kinematics import forward_kinematics
from pipeline.body.motion import Motion
from pipeline.body.semantics import SIDES, horizontal_axes
from pipeline.contacts.detect import FootContacts, detect_contacts

__all__ = ["pose_change", "relative_positions", "seam_foot_speeds"]


def _subtree(motion: Motion, loco: int) -> list[int]:
    """Joint ``loco`` and its descendants (every joint for -1): the body that moves with the locomotion joint (its
    ancestors, a static ``joint_Root`` say, stay behind as the walker travels)."""
    parents = [j.parent for j in motion.skeleton.joints]
    keep = []
    for j in range(len(parents)):
        a = j
        while a >= 0 and a != loco:
            a = parents[a]
        if loco < 0 or a == loco:
            keep.append(j)
    return keep


def relative_positions(motion: Motion, loco: int, heading_rad: np.ndarray, up_axis: str = "Y",
                       positions: np.ndarray | None = None) -> np.ndarray:
    """Positions (F, J', 3) of joint ``loco`` (the locomotion joint; -1: every joint, about the world origin) and
    its descendants relative to it, rotated by ``-heading_rad`` (F,) about the up axis. ``positions``: the
    motion's ``forward_kinematics(motion).positions`` if the caller has them."""
    if positions is None:
        positions = forward_kinematics(motion).positions
    pos = positions[:, _subtree(motion, loco)]
    rel = pos - pos[:, :1] if loco >= 0 else pos.copy()
    u = "XYZ".index(up_axis)
    a, b = (u + 1) % 3, (u + 2) % 3
    c, s = np.cos(-heading_rad)[:, None], np.sin(-heading_rad)[:, None]
    out = rel.copy()
    out[..., a] = c * rel[..., a] - s * rel[..., b]
    out[..., b] = s * rel[..., a] + c * rel[..., b]
    return out


def pose_change(rel_a: np.ndarray, rel_b: np.ndarray) -> np.ndarray:
    """Mean over joints of ``|rel_b - rel_a|`` per frame pair (broadcasting over leading axes; file units)."""
    return np.mean(np.linalg.norm(np.asarray(rel_b) - np.asarray(rel_a), axis=-1), axis=-1)


def seam_foot_speeds(repeated: Motion, cycle_frames: int, meters_per_unit: float, up_axis: str = "Y", *,
                     contacts: FootContacts | None = None, positions: np.ndarray | None = None) -> dict:
    """Per foot, the largest horizontal speed (m/s) of its lowest joint over the seams of ``repeated`` (the cycle
    of ``cycle_frames`` frames, repeated) where the foot is planted on both sides; None for a foot never planted
    across a seam.

    ``contacts`` (``detect_contacts(repeated, up_axis)``) and ``positions`` (``forward_kinematics(repeated)
    .positions``): those of :func:`pipeline.metrics.clip.contact_quality` on the same motion, if the caller has them.
    """
    c = detect_contacts(repeated, up_axis) if contacts is None else contacts
    pos = forward_kinematics(repeated).positions if positions is None else positions
    hz = horizontal_axes(up_axis)
    dt = repeated.frame_time_s
    out: dict = {}
    seams = np.arange(cycle_frames, repeated.n_frames, cycle_frames)
    for s in SIDES:
        speeds = []
        for k in seams:
            if c.planted[s][k - 1] and c.planted[s][k]:
                lowest = c.joints[s][int(np.argmin(c.heights[s][k]))]
                d = pos[k, lowest, hz] - pos[k - 1, lowest, hz]
                speeds.append(float(np.linalg.norm(d)) * meters_per_unit / dt)
        out[s] = max(speeds) if speeds else None
    return out
