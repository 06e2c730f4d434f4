"""Stage 5a: retime clip B onto clip A through a matched warp (docs/design.md section 6, "Retime B onto A").

B∘phi is sampled at A's frame times: rotations through the C^2 cubic spline of their quaternions (slerp between
neighbouring frames on request, :func:`sample_motion`), converted back to each joint's channel order and put on the
Euler branch nearest the previous output frame; position channels (translation tracks) through the same spline.
The output keeps B's skeleton and B's world placement and plays at A's frame rate.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

from pipeline.body.kinematics import (
    EULER_ORDERS,
    euler_to_quat_wxyz,
    matrix_from_quat_wxyz,
    matrix_to_euler,
    rotation_groups,
    slerp_wxyz,
)
from pipeline.body.motion import Motion
from pipeline.errors import InputError
from pipeline.unroll.euler_filter import euler_filter


def _continuous_quats(quats: np.ndarray) -> np.ndarray:
    """Quaternions (frames, ..., 4) with each frame's sign chosen nearest the previous frame's (q and -q are one
    rotation; a spline through the components needs them on one sheet)."""
    q = quats.copy()
    for k in range(1, q.shape[0]):
        flip = np.sum(q[k] * q[k - 1], axis=-1) < 0.0
        q[k][flip] *= -1.0
    return q


def sample_motion(motion: Motion, frames: np.ndarray, method: str = "cubic") -> np.ndarray:
    """Channel values of ``motion`` at fractional ``frames`` ``(m,)``.

    ``method="cubic"`` (the default): every channel through the C^2 cubic spline through B's frames (scipy's
    not-a-knot ``CubicSpline``), rotations through the spline of their quaternions' components (on one sheet),
    renormalised. ``"slerp"``: slerp between neighbouring frames for rotations, linear otherwise.

    Why cubic: slerp is continuous but its angular velocity jumps at every source frame, so a clip played slower
    than it was captured (B's frames farther apart than the output's) moves in straight pieces with a kink at each
    of B's frames; its joints' jerk was 5.8x the input's (scaled) on a 1 s Bandai walk played at 0.37x. The
    spline's acceleration is continuous. At integer frames both reproduce the stored rotations (up to rounding),
    on the stored branch.

    Returns ``(m, channels)``.
    """
    if method not in ("cubic", "slerp"):
        raise ValueError(f"method must be 'cubic' or 'slerp', got {method!r}")
    s = np.clip(np.asarray(frames, dtype=np.float64), 0.0, motion.n_frames - 1)
    lo = np.minimum(np.floor(s).astype(np.int64), max(motion.n_frames - 2, 0))
    hi = np.minimum(lo + 1, motion.n_frames - 1)
    w = s - lo
    vals = motion.values
    cubic = method == "cubic" and motion.n_frames >= 3
    knots = np.arange(motion.n_frames, dtype=np.float64)
    if cubic:
        out = CubicSpline(knots, vals, axis=0)(s)
    else:
        out = vals[lo] * (1.0 - w)[:, None] + vals[hi] * w[:, None]
    nearest = np.round(s).astype(np.int64)
    # Rotations of 3-axis joints are interpolated as rotations: the blend of Euler angles is not the rotation in
    # between. Columns of all such joints of one order are handled together.
    for order, (joints, cols) in rotation_groups(motion.skeleton).items():
        if order not in EULER_ORDERS:
            continue
        ang = vals[:, cols]  # (frames, joints, 3)
        quats = euler_to_quat_wxyz(ang, order)
        if cubic:
            q = CubicSpline(knots, _continuous_quats(quats), axis=0)(s)
            q /= np.linalg.norm(q, axis=-1, keepdims=True)
        else:
            q = slerp_wxyz(quats[lo], quats[hi], np.broadcast_to(w[:, None], quats[lo].shape[:-1]))
        eul = matrix_to_euler(matrix_from_quat_wxyz(q), order)
        out[:, cols], _, _ = euler_filter(eul, [order] * len(joints), reference_deg=ang[nearest[0]])
    return out


def retime(motion_b: Motion, warp_frames: np.ndarray, frame_time_s: float) -> Motion:
    """B shown at A's frames: ``warp_frames[k]`` is B's fractional frame at A's frame ``k``.

    Parameters
    ----------
    motion_b : Motion
        The clip to retime (its skeleton and world placement are kept).
    warp_frames : ndarray (n_a,)
        Non-decreasing B frames, from :meth:`pipeline.match.pair.MatchResult.warp_frames`.
    frame_time_s : float
        A's frame time: the output plays at A's rate.
    """
    s = np.asarray(warp_frames, dtype=np.float64)
    if s.ndim != 1 or s.size < 1:
        raise ValueError("warp_frames must be a non-empty 1-D array")
    if np.any(np.diff(s) < -1e-9):
        raise ValueError("warp_frames must be non-decreasing")
    values = sample_motion(motion_b, s)
    out = motion_b.with_values(values, frame_time_s=frame_time_s)
    return out


def crop_frames(n_frames: int, frame_time_s: float, start_s: float | None, end_s: float | None,
                first_frame: int = 0, source: str = "the clip") -> np.ndarray:
    """Indices of the frames whose time on the file's timeline, ``(k + first_frame) * frame_time_s`` (a dropped
    leading T-pose shifts them), lies in ``[start_s, end_s]``.

    Warns when the range reaches beyond the clip (naming ``source``); a ValueError if fewer than two frames are kept.
    """
    t = (np.arange(n_frames) + first_frame) * frame_time_s
    lo = -np.inf if start_s is None else start_s
    hi = np.inf if end_s is None else end_s
    first, last = (first_frame * frame_time_s, t[-1]) if n_frames else (0.0, 0.0)
    if start_s is not None and not first - 1e-9 <= start_s <= last + 1e-9:
        warnings.warn(f"--start {start_s:g} s is outside {source} ({first:.3f}-{last:.3f} s)", stacklevel=3)
    if end_s is not None and not first - 1e-9 <= end_s <= last + 1e-9:
        warnings.warn(f"--end {end_s:g} s is outside {source} ({first:.3f}-{last:.3f} s); the output ends at "
                      f"{min(max(end_s, first), last):.3f} s", stacklevel=3)
    keep = np.flatnonzero((t >= lo - 1e-9) & (t <= hi + 1e-9))
    if keep.size < 2:
        raise InputError(f"--start/--end keep {keep.size} frame(s) of {source} ({first:.3f}-{last:.3f} s); "
                         "need at least 2")
    return keep


def warp_table(warp_frames: np.ndarray, frame_time_a_s: float, frame_time_b_s: float,
               a_frames: np.ndarray | None = None) -> dict:
    """The A-frame -> B-frame map as a JSON-friendly dict (frames and seconds of each clip's file).

    ``a_frames`` are A's file frames the rows belong to (default 0, 1, ...; a crop or a dropped T-pose frame
    shifts them); ``warp_frames`` are B's (fractional) file frames.
    """
    s = np.asarray(warp_frames, dtype=np.float64)
    a = np.arange(s.size) if a_frames is None else np.asarray(a_frames, dtype=np.int64)
    return {
        "a_frame": [int(k) for k in a],
        "a_time_s": [round(int(k) * frame_time_a_s, 9) for k in a],
        "b_frame": [round(float(x), 9) for x in s],
        "b_time_s": [round(float(x) * frame_time_b_s, 9) for x in s],
    }


def warp_table_bytes(table: dict, path: Path) -> bytes:
    """The warp table encoded for ``path``: CSV when it ends in ``.csv``, JSON otherwise."""
    if Path(path).suffix.lower() == ".csv":
        rows = ["a_frame,a_time_s,b_frame,b_time_s"]
        for row in zip(table["a_frame"], table["a_time_s"], table["b_frame"], table["b_time_s"], strict=True):
            rows.append(",".join(repr(v) if isinstance(v, float) else str(v) for v in row))
        return ("\n".join(rows) + "\n").encode()
    return (json.dumps(table, indent=1) + "\n").encode()

