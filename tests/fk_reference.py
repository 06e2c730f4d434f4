"""Forward kinematics written for the tests, on scipy's Rotation: an FK path that shares no code with
pipeline.body.kinematics, so that measures of the package (jerk, knee crossings) can be checked against it."""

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


def knee_zero_crossings(positions: np.ndarray, names: list[str], knees: tuple[str, str],
                        hips: tuple[str, str]) -> np.ndarray:
    """Fractional frames where <p_left_knee - p_right_knee, forward> changes sign (either way), forward the
    horizontal (Y up) direction (p_left_hip - p_right_hip) x up: the knee crossings, without gates.
    ``positions`` (frames, joints, 3) with the joints' ``names``."""
    idx = [names.index(n) for n in (*knees, *hips)]
    p = positions
    across = p[:, idx[2]] - p[:, idx[3]]
    fwd = np.cross(across, [0.0, 1.0, 0.0])
    fwd[:, 1] = 0.0
    fwd /= np.linalg.norm(fwd, axis=1, keepdims=True)
    f = np.einsum("fc,fc->f", p[:, idx[0]] - p[:, idx[1]], fwd)
    k = np.flatnonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0)
    return k + f[k] / (f[k] - f[k + 1])
