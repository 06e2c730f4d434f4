"""How smooth a written motion is, judged from its joints' positions alone (issue #23).

A retime's warp may be smooth on paper and still stutter on screen (or the other way round), so this measure
does not look at the warp: it reads the joints' world positions of the written clip (forward kinematics of the
BVH as parsed back), and compares their accelerations and jerks with the input's.

For a clip with world positions p_j(k) (joint j, frame k, metres) and frame time dt:

    a_j(k) = |p_j(k+1) - 2 p_j(k) + p_j(k-1)| / dt^2                       (acceleration, m/s^2)
    J_j(k) = |p_j(k+2) - 3 p_j(k+1) + 3 p_j(k) - p_j(k-1)| / dt^3          (jerk, m/s^3)

and the clip's figure is the median over joints and frames. A retime that plays B at a mean speed ratio
r = (B's seconds shown) / (the output's seconds) scales a motion's acceleration by r^2 and its jerk by r^3 where
the warp is uniform, so the output is compared with the input scaled that way: ``jerk_ratio`` =
median J(out) / (r^3 median J(B)), ``accel_ratio`` likewise with r^2. A smooth retime of a walk is near 1; a warp
whose speed jumps from frame to frame adds s' and s'' terms to every joint's jerk and shows as a ratio well
above 1 (issue #23 measured 4.8 on a Bandai pair before smoothing). The speed ratio's rate of change comes from
the warp table (``speed_rate``), the one figure here that is about the warp itself.
"""

from __future__ import annotations

import warnings

import numpy as np

from pipeline.body.kinematics import forward_kinematics
from pipeline.body.motion import Motion

#: A retime whose scaled jerk exceeds this multiple of the input's is warned about (issue #23).
JERK_RATIO_WARN = 1.25


def joint_positions_m(motion: Motion, meters_per_unit: float) -> np.ndarray:
    """World positions of every joint (frames, joints, 3) in metres."""
    return forward_kinematics(motion).positions * float(meters_per_unit)


def acceleration_jerk(positions_m: np.ndarray, frame_time_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame, per-joint acceleration (F-2, J) and jerk (F-3, J) magnitudes by finite differences (module doc)."""
    p = np.asarray(positions_m, dtype=np.float64)
    acc = np.linalg.norm(np.diff(p, n=2, axis=0), axis=-1) / frame_time_s**2
    jerk = np.linalg.norm(np.diff(p, n=3, axis=0), axis=-1) / frame_time_s**3
    return acc, jerk


def speed_rate(a_time_s: np.ndarray, b_time_s: np.ndarray) -> np.ndarray:
    """The warp's speed ratio's rate of change per output step (per second of A): |d/dt (db/da)|."""
    a = np.asarray(a_time_s, dtype=np.float64)
    b = np.asarray(b_time_s, dtype=np.float64)
    if a.size < 3:
        return np.zeros(0)
    s = np.diff(b) / np.diff(a)
    return np.abs(np.diff(s)) / (0.5 * (a[2:] - a[:-2]))


def _median(x: np.ndarray) -> float:
    return float(np.median(x)) if x.size else float("nan")


def retime_quality(out: Motion, b: Motion, b_span: tuple[int, int], *, meters_per_unit: float,
                   a_time_s: np.ndarray, b_time_s: np.ndarray, label: str = "the retime",
                   warn: bool = True) -> dict:
    """Acceleration and jerk of a retimed clip against its input's, scaled for the retime (module doc).

    Parameters
    ----------
    out : Motion
        The written output (parse the written file back, so the figure is the file's).
    b : Motion
        The input clip B.
    b_span : (int, int)
        B's frames (inclusive) the output shows: the input is measured over them.
    meters_per_unit : float
    a_time_s, b_time_s : ndarray
        The warp table's times (the output's frames and B's seconds shown there): the mean speed ratio from its
        ends, and the speed-rate figures.
    label : str
        How warnings name the output.

    Returns
    -------
    dict
        ``accel_median_m_s2``, ``jerk_median_m_s3`` (output), ``input_accel_median_m_s2``,
        ``input_jerk_median_m_s3``, ``mean_speed_ratio``, ``accel_ratio``, ``jerk_ratio``,
        ``speed_rate_p99_per_s``, ``speed_rate_max_per_s``, ``worst_jerk_frames``.
    """
    b0, b1 = b_span
    acc_o, jerk_o = acceleration_jerk(joint_positions_m(out, meters_per_unit), out.frame_time_s)
    pb = joint_positions_m(b, meters_per_unit)[b0:b1 + 1]
    acc_b, jerk_b = acceleration_jerk(pb, b.frame_time_s)
    shown_s = float(b_time_s[-1] - b_time_s[0])
    out_s = float(a_time_s[-1] - a_time_s[0])
    r = shown_s / out_s if out_s > 0 else float("nan")
    rec: dict = {
        "accel_median_m_s2": _median(acc_o), "jerk_median_m_s3": _median(jerk_o),
        "input_accel_median_m_s2": _median(acc_b), "input_jerk_median_m_s3": _median(jerk_b),
        "mean_speed_ratio": r,
    }
    rec["accel_ratio"] = rec["accel_median_m_s2"] / (r**2 * rec["input_accel_median_m_s2"])
    rec["jerk_ratio"] = rec["jerk_median_m_s3"] / (r**3 * rec["input_jerk_median_m_s3"])
    rate = speed_rate(a_time_s, b_time_s)
    rec["speed_rate_p99_per_s"] = float(np.percentile(rate, 99)) if rate.size else 0.0
    rec["speed_rate_max_per_s"] = float(rate.max()) if rate.size else 0.0
    per_frame = np.median(jerk_o, axis=1) if jerk_o.size else np.zeros(0)
    # jerk index k spans frames k-1 .. k+2 of the difference; name the frame in its middle (k + 1)
    rec["worst_jerk_frames"] = [int(k) + 1 for k in np.argsort(per_frame)[::-1][:3]]
    if warn and np.isfinite(rec["jerk_ratio"]) and rec["jerk_ratio"] > JERK_RATIO_WARN:
        warnings.warn(
            f"{label} is jerkier than its input: joints' median jerk {rec['jerk_ratio']:.2f}x the input's (scaled "
            f"by the mean speed ratio {r:.2f} cubed; bound {JERK_RATIO_WARN:g}x), worst at output frames "
            f"{', '.join(str(f) for f in sorted(rec['worst_jerk_frames']))}: check the warp there (--plot)",
            UserWarning, stacklevel=2)
    return rec


def blend_quality(out: Motion, a: Motion, b: Motion, *, meters_per_unit: float) -> dict:
    """Acceleration and jerk of a blend against its inputs', each input scaled to the blend's duration.

    A blend of duration T plays A's motion at the mean speed ratio r_A = T_A / T and B's at r_B = T_B / T (its
    timing interpolates theirs), so the blend is compared with the worse (larger) of r_A^3 median J(A) and
    r_B^3 median J(B) (module doc): ``jerk_ratio`` and ``accel_ratio`` near or below 1 mean the blend moves no
    more abruptly than its jerkier input would at the blend's tempo.
    """
    acc_o, jerk_o = acceleration_jerk(joint_positions_m(out, meters_per_unit), out.frame_time_s)
    t_out = (out.n_frames - 1) * out.frame_time_s
    refs_acc, refs_jerk = [], []
    for clip in (a, b):
        acc, jerk = acceleration_jerk(joint_positions_m(clip, meters_per_unit), clip.frame_time_s)
        r = (clip.n_frames - 1) * clip.frame_time_s / t_out if t_out > 0 else float("nan")
        refs_acc.append(r**2 * _median(acc))
        refs_jerk.append(r**3 * _median(jerk))
    return {"accel_median_m_s2": _median(acc_o), "jerk_median_m_s3": _median(jerk_o),
            "accel_ratio": _median(acc_o) / max(refs_acc), "jerk_ratio": _median(jerk_o) / max(refs_jerk)}
