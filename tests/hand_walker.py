"""A hand-made walker for the figures' tests: a 9-joint skeleton in metres, Y up, built without the generator."""

from __future__ import annotations

import numpy as np

from pipeline.body.motion import EndSite, Joint, Motion, Skeleton

ROOT6 = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")


def walker(n_frames: int = 60, fps: float = 30.0, speed_m_s: float = 1.2, heading_deg: float = 0.0,
           names: dict[str, str] | None = None) -> Motion:
    """A hand-made walker: hips translating along ``heading`` (0 = +Z), legs swinging in antiphase, in metres."""
    nm = {"Hips": "Hips", "LeftUpLeg": "LeftUpLeg", "LeftLeg": "LeftLeg", "LeftFoot": "LeftFoot",
          "RightUpLeg": "RightUpLeg", "RightLeg": "RightLeg", "RightFoot": "RightFoot", "Spine": "Spine"}
    nm.update(names or {})
    joints = (
        Joint(nm["Hips"], -1, (0.0, 0.0, 0.0), ROOT6),
        Joint(nm["LeftUpLeg"], 0, (0.1, 0.0, 0.0), ("Xrotation",)),
        Joint(nm["LeftLeg"], 1, (0.0, -0.45, 0.0), ("Xrotation",)),
        Joint(nm["LeftFoot"], 2, (0.0, -0.45, 0.0), (), end_sites=(EndSite((0.0, -0.05, 0.12)),)),
        Joint(nm["RightUpLeg"], 0, (-0.1, 0.0, 0.0), ("Xrotation",)),
        Joint(nm["RightLeg"], 4, (0.0, -0.45, 0.0), ("Xrotation",)),
        Joint(nm["RightFoot"], 5, (0.0, -0.45, 0.0), (), end_sites=(EndSite((0.0, -0.05, 0.12)),)),
        Joint(nm["Spine"], 0, (0.0, 0.1, 0.0), ("Xrotation",), end_sites=(EndSite((0.0, 0.6, 0.0)),)),
    )
    sk = Skeleton(joints)
    t = np.arange(n_frames) / fps
    w = 2 * np.pi * 0.9 * t  # 0.9 strides per second
    v = np.zeros((n_frames, sk.n_channels))
    h = np.deg2rad(heading_deg)
    dist = speed_m_s * t
    v[:, 0] = dist * np.sin(h)
    v[:, 1] = 0.98 + 0.02 * np.cos(2 * w)
    v[:, 2] = dist * np.cos(h)
    v[:, 5] = heading_deg  # Yrotation of the root turns the body to face the travel
    v[:, 6] = -25 * np.sin(w)  # left thigh
    v[:, 7] = 30 * np.maximum(0.0, np.sin(w + 1.0))  # left knee
    v[:, 8] = 25 * np.sin(w)  # right thigh
    v[:, 9] = 30 * np.maximum(0.0, -np.sin(w + 1.0))  # right knee
    v[:, 10] = 5.0 + 2 * np.sin(2 * w)  # spine lean
    return Motion(sk, v, 1.0 / fps, source="walker")
