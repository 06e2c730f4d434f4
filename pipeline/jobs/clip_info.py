"""What ``elastic-mocap inspect`` reports about a clip, as a JSON-friendly dict, and its text rendering."""

from __future__ import annotations

import warnings
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.body.kinematics import clip_kinematics, skeleton_height
from pipeline.body.semantics import locomotion_joint
from pipeline.body.units import guess_unit
from pipeline.config import Config
from pipeline.io.load import load_clip
from pipeline.jobs.options import unroll_options
from pipeline.jobs.validate import check_frame_time
from pipeline.unroll.curve import unroll
from pipeline.unroll.diagnostics import joint_energy_shares, near_gimbal_lock


def clip_info(path: str | Path, cfg: Config | None = None) -> dict[str, Any]:
    """Parse one clip and describe it: skeleton, timing, unit guess, travel, curve make-up and warnings."""
    cfg = cfg or Config()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        motion = load_clip(path, cfg)
        check_frame_time(motion)  # a corrupt Frame Time sizes the stages' windows (issue 26): say so instead
        sk = motion.skeleton
        kinematics = clip_kinematics(motion)  # for the travel below and for unroll
        pose = kinematics.pose
        options = unroll_options(cfg)  # the clip's up axis and locomotion joint, as unroll reads them
        horiz = [i for i in range(3) if i != "XYZ".index(options.up_axis)]
        loco = locomotion_joint(motion, options.locomotion_joint, up_axis=options.up_axis)
        travel = 0.0
        if loco >= 0 and motion.n_frames:
            track = pose.positions[:, loco][:, horiz]
            travel = float(np.linalg.norm(track[-1] - track[0]))
        try:
            unit, mpu = guess_unit(motion, options.up_axis)
        except ValueError:  # no vertical extent (a single joint): nothing to guess from
            unit, mpu = "unknown", 1.0
        shares: dict[str, float] = {}
        if motion.n_frames >= 3:
            curve = unroll(motion, options, kinematics=kinematics)
            shares = joint_energy_shares(curve)
        locked = near_gimbal_lock(motion)
    orders = Counter(j.rotation_order or "-" for j in sk.joints)
    top = sorted(shares.items(), key=lambda kv: -kv[1])[:5]
    return {
        "file": str(path),
        "frames": motion.n_frames,
        "fps": round(motion.fps, 6),
        "frame_time_s": motion.frame_time_s,
        "duration_s": round(motion.duration_s, 6),
        "joints": len(sk),
        "roots": [sk.joints[i].name for i in sk.roots],
        "channels": sk.n_channels,
        "rotation_orders": dict(sorted(orders.items())),
        "joint_orders": {j.original_name: j.rotation_order for j in sk.joints},
        "unit_guess": unit,
        "meters_per_unit": mpu,
        "skeleton_height": round(skeleton_height(motion, options.up_axis), 6),
        "locomotion_joint": sk.joints[loco].name if loco >= 0 else None,
        "travel": round(travel, 6),
        "travel_m": round(travel * mpu, 6),
        "energy_shares_top": {k: round(v, 4) for k, v in top},
        "near_gimbal_lock": [
            {"joint": g.joint, "order": g.order, "min_margin_deg": round(g.min_margin_deg, 3), "frames": g.frames}
            for g in locked
        ],
        "warnings": [str(w.message) for w in caught],
    }


def human_fps(fps: float) -> str:
    """A frame rate as a person writes it: ``120`` for the 120.0048 of a ``0.008333`` s frame time (a rate within
    1e-4 of a whole number is that number), else up to three decimals (``29.97``, ``23.976``)."""
    if fps > 0 and abs(fps - round(fps)) <= 1e-4 * fps:
        return str(round(fps))
    return f"{fps:.3f}".rstrip("0").rstrip(".")


def format_clip_info(info: dict[str, Any]) -> str:
    """A short human-readable block for one clip."""
    orders = ", ".join(f"{k} x{v}" for k, v in info["rotation_orders"].items())
    lines = [
        f"{info['file']}",
        f"  frames {info['frames']} at {human_fps(info['fps'])} fps, duration {info['duration_s']:.3f} s",
        f"  joints {info['joints']} (roots: {', '.join(info['roots'])}), channels {info['channels']}",
        f"  rotation orders: {orders}",
        f"  unit guess: {info['unit_guess']} ({info['meters_per_unit']} m/unit), "
        f"height {info['skeleton_height']:.3f} units",
        f"  locomotion joint {info['locomotion_joint'] or '- (no joint travels)'}: travel {info['travel']:.2f} "
        f"units ({info['travel_m']:.2f} m)",
    ]
    if info["energy_shares_top"]:
        top = ", ".join(f"{k} {100 * v:.1f}%" for k, v in info["energy_shares_top"].items())
        lines.append(f"  largest shares of ||q||^2: {top}")
    if info["near_gimbal_lock"]:
        locks = ", ".join(f"{g['joint']} ({g['order']}, {g['min_margin_deg']:.1f} deg from lock, {g['frames']} frames)"
                          for g in info["near_gimbal_lock"])
        lines.append(f"  near gimbal lock: {locks}")
    for w in info["warnings"]:
        lines.append(f"  warning: {w}")
    return "\n".join(lines)
