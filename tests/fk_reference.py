"""Forward kinematics written for the tests, on scipy's Rotation: an FK path that shares no code with
pipeline.body.kinematics, so that measures of the package (jerk, knee crossings) and the generator's files can be
checked against it."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.body.motion import Motion


def world_positions(motion: Motion) -> np.ndarray:
    """World positions (frames, joints, 3) in file units: R_w = R_w(parent) R_local, p = p(parent) + R_w(parent) t."""
    sk = motion.skeleton
    n = motion.n_frames
    rots: list[Rotation] = []
    out = np.zeros((n, len(sk.joints), 3))
    for j, joint in enumerate(sk.joints):
        offset = np.tile(np.asarray(joint.offset, dtype=np.float64), (n, 1))
        for k, ax in enumerate("XYZ"):
            if f"{ax}position" in joint.channels:
                offset[:, k] = motion.values[:, sk.channel_index(j, f"{ax}position")]
        order = "".join(c[0] for c in joint.channels if c.endswith("rotation"))
        if order:
            cols = [sk.channel_index(j, f"{ax}rotation") for ax in order]
            local = Rotation.from_euler(order.upper(), motion.values[:, cols], degrees=True)
        else:
            local = Rotation.identity(n)
        if joint.parent < 0:
            rots.append(local)
            out[:, j] = offset
        else:
            rots.append(rots[joint.parent] * local)
            out[:, j] = out[:, joint.parent] + rots[joint.parent].apply(offset)
    return out


def joint_names(motion: Motion) -> list[str]:
    """The joints' names in the skeleton's order (the second axis of :func:`world_positions`)."""
    return [j.name for j in motion.skeleton.joints]


def positions_by_name(motion: Motion) -> dict[str, np.ndarray]:
    """World positions (frames, 3) of every joint, by name (:func:`world_positions`)."""
    p = world_positions(motion)
    return {name: p[:, j] for j, name in enumerate(joint_names(motion))}


def knee_difference(positions: np.ndarray, names: list[str], knees: tuple[str, str] = ("LeftLeg", "RightLeg"),
                    hips: tuple[str, str] = ("LeftUpLeg", "RightUpLeg")) -> np.ndarray:
    """f(t) = <p_left_knee - p_right_knee, forward> per frame, forward the horizontal (Y up) direction
    (p_left_hip - p_right_hip) x up. ``positions`` (frames, joints, 3) with the joints' ``names``."""
    idx = [names.index(n) for n in (*knees, *hips)]
    p = positions
    across = p[:, idx[2]] - p[:, idx[3]]
    fwd = np.cross(across, [0.0, 1.0, 0.0])
    fwd[:, 1] = 0.0
    fwd /= np.linalg.norm(fwd, axis=1, keepdims=True)
    return np.einsum("fc,fc->f", p[:, idx[0]] - p[:, idx[1]], fwd)


def knee_zero_crossings(positions: np.ndarray, names: list[str], knees: tuple[str, str],
                        hips: tuple[str, str]) -> np.ndarray:
    """Fractional frames where :func:`knee_difference` changes sign (either way): the knee crossings, without
    gates."""
    f = knee_difference(positions, names, knees, hips)
    k = np.flatnonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0)
    return k + f[k] / (f[k] - f[k + 1])
