"""Motion-quality metrics (docs/design.md section 6), in SI units via the clip's unit.

What is measured (every figure JSON-serialisable; lengths in metres, times in seconds or frames, angles in
degrees):

* **Ground and contact.** A foot is a toe joint and/or an ankle joint found by name
  (:func:`pipeline.body.semantics.find_leg_joints`). The ground level is the 5th percentile, over frames and both feet,
  of each foot's lowest point (the lower of its toe and ankle heights). A foot is in contact in a frame when its toe
  *or* its ankle is less than 3% of the leg length above the ground; there is no speed criterion (docs/design.md
  section 6). The leg length is the mean over both legs of |hip - knee| + |knee - ankle| (median over frames;
  :meth:`pipeline.body.semantics.LegJoints.leg_length`).
* **Foot sliding** (m/s): the mean horizontal speed of the foot joints while in contact, taken over the frame
  intervals ``k -> k+1`` at whose both ends that joint (toe or ankle) is in contact, so that a toe pivoting in
  place during heel-off counts as still and the swing never leaks in through a finite difference. Because
  contact has no speed criterion, the low first and last frames of every swing (and the heel's first rise about
  the planted toe) count as contact: perfectly planted synthetic walks (``pipeline.synth.gait``) measure 0.05-0.12 m/s
  at 60 and 120 fps (the default gait 0.076 m/s at 120 fps, 0.054 at 60) and about 0.03 m/s at 30 fps (the
  default gait 0.028; ``walk_30fps``, a longer stride, 0.067). Compare sliding between clips at the same frame
  rate (as ``compare`` does: every output is at A's rate); :func:`contact_quality` measures planted feet on the
  joints detected down instead (an untouched synthetic walk: under 0.2 mm/s).
* **Hop**: frames in which neither foot is in contact.
* **Lean**: tilt of the torso (pelvis -> neck) from vertical, per frame; max and mean.
* **Steps**: knee-crossing events (given as input, e.g. from :mod:`pipeline.landmarks.knee_crossings`) whose swing
  amplitude exceeds 30% of the clip's median amplitude. The amplitude of an event is the smaller of the knee
  signal's excursions on either side of it (its trough since the previous event, its peak before the next one),
  where the knee signal is f(t) = <p_leftknee - p_rightknee, forward>, forward = (smoothed right-to-left hip
  vector) x up (:func:`pipeline.body.semantics.knee_signal` on :func:`pipeline.body.semantics.facing_directions`, as
  the landmark
  stage), so a jitter through zero (an extra small step) has a small amplitude even when a full swing follows it.
* **Drift** (:func:`end_pose_drift`): the output's last pose against the blend (1 - tau) A + tau B of the inputs'
  last poses (B's angles on A's branch), the geodesic rotation angle per joint, degrees.
* **Contact quality** (:func:`contact_quality`, issue 17): on the contacts each clip itself shows
  (:mod:`pipeline.contacts.detect`), planted-foot sliding (m/s) and height above the ground (cm) of the joints
  down on each frame (a toe pivot: the toe; a flat foot: both; a heel strike: the ankle), penetration below it
  (cm, over all the foot's joints), and the largest joint angular speed (deg/s, a pop detector).
* **Landmark residuals** (:func:`landmark_residuals`): phi(theta0_i) - theta1_i in B's frames and in ms.

Units: :func:`pipeline.body.units.guess_unit` (also used by the USD export for ``metersPerUnit``) guesses the file unit
from the skeleton height; every function accepts an explicit ``meters_per_unit``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.body.kinematics import (
    forward_kinematics,
    local_rotations,
    rotation_angle_between,
)
from pipeline.body.motion import ROTATION_CHANNELS, Motion, same_layout
from pipeline.body.semantics import SIDES, facing_directions, find_leg_joints, knee_signal
from pipeline.body.units import guess_unit
from pipeline.errors import InputError

if TYPE_CHECKING:
    from pipeline.contacts.detect import FootContacts

__all__ = [
    "CONTACT_FRACTION",
    "GROUND_PERCENTILE",
    "STEP_AMPLITUDE_FRACTION",
    "clip_metrics",
    "compare_metrics",
    "contact_qualities",
    "contact_quality",
    "contact_mask",
    "end_pose_drift",
    "foot_sliding",
    "intervals",
    "landmark_residuals",
    "max_angular_speed_deg_s",
    "step_amplitudes",
    "torso_lean_deg",
]

#: Ground level = this percentile of the feet's lowest points (docs/design.md section 6).
GROUND_PERCENTILE = 5.0
#: Contact when toe or ankle is below this fraction of the leg length above the ground (docs/design.md section 6).
CONTACT_FRACTION = 0.03
#: A knee crossing is a step when its amplitude exceeds this fraction of the clip's median (docs/design.md section 6).
STEP_AMPLITUDE_FRACTION = 0.3

_UP = {"X": 0, "Y": 1, "Z": 2}


# ---------------------------------------------------------------------------------------------------------------
# Pure functions over arrays


def intervals(mask: np.ndarray | np.bool_) -> list[list[int]]:
    """Runs of True in a boolean (F,) array as ``[[start, end], ...]`` (inclusive frame indices)."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [[int(a), int(b) - 1] for a, b in zip(d[::2], d[1::2], strict=True)]


def contact_mask(heights_m: np.ndarray, ground_m: float, threshold_m: float) -> np.ndarray:
    """Contact of each joint in each frame: ``height - ground < threshold`` (same shape as ``heights_m``)."""
    return (np.asarray(heights_m) - ground_m) < threshold_m


def foot_sliding(horizontal_m: np.ndarray, in_contact: np.ndarray, frame_time_s: float) -> tuple[float, int]:
    """Mean horizontal speed (m/s) over intervals ``k -> k+1`` with contact at both ends.

    Parameters
    ----------
    horizontal_m : (F, K, 2)
        Horizontal coordinates of K joints, metres.
    in_contact : (F, K) bool
    frame_time_s : float

    Returns
    -------
    (speed_m_s, n_intervals)
        ``nan`` speed when no interval qualifies.
    """
    p = np.asarray(horizontal_m, dtype=np.float64)
    c = np.asarray(in_contact, dtype=bool)
    if len(p) < 2:
        return float("nan"), 0
    both = c[1:] & c[:-1]
    step = np.linalg.norm(np.diff(p, axis=0), axis=-1)
    n = int(both.sum())
    if n == 0:
        return float("nan"), 0
    return float(step[both].sum() / (n * frame_time_s)), n


def torso_lean_deg(pelvis: np.ndarray, neck: np.ndarray, up_axis: str = "Y") -> np.ndarray:
    """Angle (degrees, per frame) between the pelvis -> neck vector and the up axis."""
    v = np.asarray(neck, dtype=np.float64) - np.asarray(pelvis, dtype=np.float64)
    up = v[:, _UP[up_axis.upper()]]
    norm = np.linalg.norm(v, axis=-1)
    cos = np.clip(up / np.where(norm > 0, norm, 1.0), -1.0, 1.0)
    return np.degrees(np.arccos(cos))


def step_amplitudes(signal: np.ndarray, events: Sequence[float]) -> np.ndarray:
    """Swing amplitude of each knee-crossing event (``events`` in frames, subframe allowed, increasing).

    The amplitude is ``min(peak after, -trough before)``: the highest ``f`` between the event and the next one
    (or the clip's end) and the lowest ``f`` between the previous event (or the clip's start) and this one.
    Where a side is cut by the clip's start or end it is ignored (the other side alone counts); a lone event with
    both sides cut uses the larger side.
    """
    f = np.asarray(signal, dtype=np.float64)
    ev = np.asarray(events, dtype=np.float64)
    n = len(f)
    out = np.empty(len(ev))
    for i, t in enumerate(ev):
        lo = 0 if i == 0 else int(math.ceil(ev[i - 1]))
        hi = n - 1 if i == len(ev) - 1 else int(math.floor(ev[i + 1]))
        k = int(math.floor(t))
        before = f[lo:k + 1]
        after = f[min(k + 1, n - 1):hi + 1]
        trough = max(0.0, -float(before.min())) if len(before) else 0.0
        peak = max(0.0, float(after.max())) if len(after) else 0.0
        sides = []
        if i > 0:
            sides.append(trough)
        if i < len(ev) - 1:
            sides.append(peak)
        out[i] = min(sides) if sides else max(trough, peak)
    return out


def landmark_residuals(phi: np.ndarray, theta0: Sequence[float] | np.ndarray, theta1: Sequence[float] | np.ndarray,
                       n_frames_b: int,
                       frame_time_b_s: float) -> dict[str, Any]:
    """Residuals ``phi(theta0_i) - theta1_i`` of a warp at its landmarks, in B's frames and milliseconds.

    ``phi`` holds node values at ``t_k = k / (len(phi) - 1)`` (piecewise linear, docs/design.md section 4);
    ``theta0``, ``theta1`` are normalised times; one unit of normalised time on B is ``n_frames_b - 1`` frames.
    """
    phi = np.asarray(phi, dtype=np.float64)
    t = np.linspace(0.0, 1.0, len(phi))
    r = np.interp(np.asarray(theta0, dtype=np.float64), t, phi) - np.asarray(theta1, dtype=np.float64)
    frames = r * (n_frames_b - 1)
    ms = frames * frame_time_b_s * 1000.0
    return {
        "frames": frames.tolist(),
        "ms": ms.tolist(),
        "max_abs_frames": float(np.abs(frames).max()) if len(frames) else 0.0,
        "max_abs_ms": float(np.abs(ms).max()) if len(ms) else 0.0,
    }


def end_pose_drift(out: Motion, a: Motion, b: Motion, tau: float) -> dict[str, Any]:
    """Geodesic angle (degrees) per joint between ``out``'s last pose and ``(1 - tau) A_last + tau B_last``.

    The target is the blend of the last frames' angles with B's angles first moved onto A's branch: of B's two
    Euler triples of the same rotation (``(x, y, z)`` and ``(x + 180, 180 - y, z + 180)`` for three distinct axes),
    each lifted by whole turns to the nearest of A's (the torus lift of docs/design.md section 5), the nearer one.
    Each joint's drift is then the angle of the rotation from the target to ``out``'s last rotation
    (:func:`pipeline.body.kinematics.rotation_angle_between`), so an Euler branch or a whole turn is no drift. Position
    channels are left out: the root's end position is integrated root motion, not a blend of end positions.
    """
    from pipeline.body.kinematics import euler_to_matrix

    for name, other in (("b", b), ("out", out)):
        diff = same_layout(a.skeleton, other.skeleton)
        if diff is not None:
            raise InputError(f"drift: clip {name} does not have A's layout: {diff}")
    if min(out.n_frames, a.n_frames, b.n_frames) == 0:
        raise InputError("drift needs at least one frame in every clip")
    sk = a.skeleton
    per: dict[str, float] = {}
    for j, joint in enumerate(sk.joints):
        chans = [c for c in joint.channels if c in ROTATION_CHANNELS]
        if not chans:
            continue
        cols = [sk.channel_index(j, c) for c in chans]
        order = "".join(c[0] for c in chans)
        la, lb, lo = a.values[-1, cols], b.values[-1, cols], out.values[-1, cols]
        candidates = [lb]
        if len(set(order)) == 3:
            candidates.append(lb + np.array([180.0, 0.0, 180.0]) - np.array([0.0, 2.0 * lb[1] - 180.0, 0.0]))
        lifted = [c - 360.0 * np.round((c - la) / 360.0) for c in candidates]
        lb = min(lifted, key=lambda c: float(np.sum((c - la) ** 2)))
        target = euler_to_matrix((1.0 - tau) * la + tau * lb, order)
        per[joint.name] = float(np.rad2deg(rotation_angle_between(target, euler_to_matrix(lo, order))))
    d = np.array(list(per.values()))
    names = list(per)
    return {
        "per_joint_deg": per,
        "max_abs_deg": float(d.max()) if len(d) else 0.0,
        "mean_abs_deg": float(d.mean()) if len(d) else 0.0,
        "worst_joint": names[int(d.argmax())] if len(d) else None,
    }


# ---------------------------------------------------------------------------------------------------------------
# Clip-level metrics


def _finite(x: float) -> float | None:
    """JSON has no NaN: report a missing figure as null."""
    return None if not math.isfinite(x) else float(x)


def clip_metrics(
    motion: Motion,
    *,
    meters_per_unit: float | None = None,
    events: Sequence[float] | None = None,
    up_axis: str = "Y",
    joints: Mapping[str, str] | None = None,
    per_frame: bool = False,
) -> dict[str, Any]:
    """All single-clip metrics of docs/design.md section 6 as a JSON-serialisable dict.

    Parameters
    ----------
    motion : Motion
    meters_per_unit : float, optional
        Default :func:`guess_unit`.
    events : sequence of float, optional
        Knee-crossing frames (subframe allowed); without them the ``steps`` entry is ``None``.
    up_axis : str
    joints : mapping, optional
        Name overrides for :func:`pipeline.body.semantics.find_leg_joints`.
    per_frame : bool
        Also return the per-frame lean (``lean_deg["per_frame"]``); off by default to keep reports small.

    Returns
    -------
    dict
        ``unit``, ``meters_per_unit``, ``frames``, ``fps``, ``joints`` (names used), ``leg_length_m``,
        ``ground_m``, ``contact_threshold_m``, ``contact`` (per foot: intervals, fraction), ``foot_sliding_m_s``
        (and per foot), ``hop`` (frames, fraction, intervals), ``lean_deg`` (max, mean, optionally per frame),
        ``steps`` (events, amplitudes, median, threshold, count, sub-threshold events).
    """
    if meters_per_unit is None:
        unit, mpu = guess_unit(motion, up_axis)
    else:
        unit, mpu = "given", float(meters_per_unit)
    ax = _UP[up_axis.upper()]
    legs = find_leg_joints(motion, joints)
    pos = forward_kinematics(motion).positions * mpu  # metres
    n = motion.n_frames
    if n == 0:
        raise InputError(f"{motion.source or 'clip'}: no frames to measure")

    leg_len = legs.leg_length(pos)
    lowest = np.stack([pos[:, legs.foot(s), ax].min(axis=1) for s in SIDES], axis=1)  # (F, 2)
    ground = float(np.percentile(lowest, GROUND_PERCENTILE))
    threshold = CONTACT_FRACTION * leg_len

    contact, sliding, per_foot_sliding, hop = _contacts(pos, legs, ax, ground, threshold, motion.frame_time_s)
    pelvis = 0.5 * (pos[:, legs.hip["left"]] + pos[:, legs.hip["right"]])
    lean = torso_lean_deg(pelvis, pos[:, legs.neck], up_axis)
    steps = None if events is None else _steps(pos, legs, events, motion.frame_time_s, up_axis)
    return {
        "source": motion.source,
        "unit": unit,
        "meters_per_unit": mpu,
        "frames": n,
        "fps": float(motion.fps),
        "joints": legs.names(motion),
        "leg_length_m": leg_len,
        "ground_m": ground,
        "contact_threshold_m": threshold,
        "contact": contact,
        "foot_sliding_m_s": sliding,
        "foot_sliding_per_foot_m_s": per_foot_sliding,
        "hop": {"frames": int(hop.sum()), "fraction": float(hop.mean()), "intervals": intervals(hop)},
        "lean_deg": {"max": float(lean.max()), "mean": float(lean.mean()),
                     **({"per_frame": lean.tolist()} if per_frame else {})},
        "steps": steps,
    }


def _contacts(pos: np.ndarray, legs, ax: int, ground: float, threshold: float, dt: float):
    """Per foot the contact intervals and fraction (height above ``ground`` under ``threshold``), the mean
    sliding speed over both feet's contact frames (None without any), per foot, and the hop mask (no foot
    down): ``(contact, sliding, per_foot_sliding, hop)``."""
    horiz = [c for c in range(3) if c != ax]
    contact: dict[str, Any] = {}
    sliding_num, sliding_den = 0.0, 0
    foot_in_contact = {}
    per_foot_sliding = {}
    for s in SIDES:
        fj = legs.foot(s)
        c = contact_mask(pos[:, fj, ax], ground, threshold)  # (F, k)
        foot_in_contact[s] = c.any(axis=1)
        speed, k = foot_sliding(pos[:, fj][:, :, horiz], c, dt)
        per_foot_sliding[s] = _finite(speed)
        if k:
            sliding_num += speed * k
            sliding_den += k
        contact[s] = {"intervals": intervals(foot_in_contact[s]),
                      "fraction": float(foot_in_contact[s].mean())}
    hop = ~(foot_in_contact["left"] | foot_in_contact["right"])
    sliding = _finite(sliding_num / sliding_den) if sliding_den else None
    return contact, sliding, per_foot_sliding, hop


def _steps(pos: np.ndarray, legs, events: Sequence[float], dt: float, up_axis: str) -> dict[str, Any]:
    """The steps entry: each event's swing amplitude on the knee signal, and those above
    ``STEP_AMPLITUDE_FRACTION`` of the median counted."""
    ev = sorted(float(e) for e in events)
    # The landmark stage's knee signal, on its facing direction (heading smoothed over 0.5 s), so that steps
    # are counted on the signal the landmarks come from.
    forward = facing_directions(pos, legs.hip["left"], legs.hip["right"], dt, up_axis, 0.5)
    f = knee_signal(pos, (legs.knee["left"], legs.knee["right"]), forward)
    amp = step_amplitudes(f, ev)
    med = float(np.median(amp)) if len(amp) else float("nan")
    thr = STEP_AMPLITUDE_FRACTION * med
    keep = amp > thr
    return {
        "events": ev,
        "amplitudes_m": amp.tolist(),
        "median_amplitude_m": _finite(med),
        "threshold_m": _finite(thr),
        "count": int(keep.sum()),
        "sub_threshold_events": [e for e, k in zip(ev, keep, strict=True) if not k],
    }


def compare_metrics(
    out: Motion,
    a: Motion,
    b: Motion,
    tau: float,
    *,
    meters_per_unit: float | None = None,
    events: Mapping[str, Sequence[float] | None] | None = None,
    phi: np.ndarray | None = None,
    theta0: Sequence[float] | np.ndarray = (),
    theta1: Sequence[float] | np.ndarray = (),
    up_axis: str = "Y",
    joints: Mapping[str, str] | None = None,
    frames: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict[str, Any]:
    """Metrics of a blend ``out`` of ``a`` and ``b`` at ``tau``, reported against the inputs.

    ``frames`` (A's and B's fractional frames shown at each output frame) adds ``sliding``: the sliding where a
    viewer expects a planted foot, against the worse input (:func:`pipeline.metrics.sliding.sliding_record`, issue 25);
    ``contacts`` measures on each clip's own detected contacts.

    ``events`` maps ``"out"``, ``"a"``, ``"b"`` to knee-crossing frames. ``phi`` (warp node values) with
    ``theta0``/``theta1`` adds landmark residuals (in B's frames and ms). Returns ``{"out", "a", "b"}``
    (:func:`clip_metrics` of each), ``lean`` (out's max against the inputs' range, and the excess above it),
    ``foot_sliding`` and ``hop`` (out against the inputs' tau-blend), ``drift`` (:func:`end_pose_drift`) and
    ``landmarks``.
    """
    events = dict(events or {})
    per = {
        name: clip_metrics(m, meters_per_unit=meters_per_unit, events=events.get(name), up_axis=up_axis,
                           joints=joints)
        for name, m in (("out", out), ("a", a), ("b", b))
    }
    lean_in = [per["a"]["lean_deg"]["max"], per["b"]["lean_deg"]["max"]]
    lean_out = per["out"]["lean_deg"]["max"]
    lo, hi = min(lean_in), max(lean_in)

    def blend(x: float | None, y: float | None) -> float | None:
        return None if x is None or y is None else (1.0 - tau) * x + tau * y

    sl = {k: per[k]["foot_sliding_m_s"] for k in per}
    hops = {k: per[k]["hop"]["frames"] for k in per}
    result: dict[str, Any] = {
        "tau": float(tau),
        **per,
        "lean": {
            "out_max_deg": lean_out,
            "inputs_range_deg": [lo, hi],
            "excess_deg": max(0.0, lean_out - hi, lo - lean_out),
        },
        "foot_sliding": {"out_m_s": sl["out"], "a_m_s": sl["a"], "b_m_s": sl["b"],
                         "inputs_blend_m_s": blend(sl["a"], sl["b"])},
        "hop": {"out_frames": hops["out"], "a_frames": hops["a"], "b_frames": hops["b"],
                "out_fraction": per["out"]["hop"]["fraction"]},
        "drift": end_pose_drift(out, a, b, tau),
        "landmarks": None,
    }
    result["contacts"] = contact_qualities(out, a, b, meters_per_unit=per["out"]["meters_per_unit"],
                                           up_axis=up_axis)
    result["contacts"]["measured_on"] = "each clip's own detected contacts (pipeline.contacts.detect)"
    if frames is not None:
        from pipeline.metrics.sliding import sliding_record

        result["sliding"] = sliding_record(out, [a, b], list(frames), [1.0 - tau, tau],
                                           per["out"]["meters_per_unit"], up_axis)
    steps = {k: (per[k]["steps"] or {}).get("count") for k in per}
    result["steps"] = {"out": steps["out"], "a": steps["a"], "b": steps["b"],
                       "out_sub_threshold": (per["out"]["steps"] or {}).get("sub_threshold_events")}
    if phi is not None:
        result["landmarks"] = landmark_residuals(phi, theta0, theta1, b.n_frames, b.frame_time_s)
    return result


# ---------------------------------------------------------------------------------------------------------------
# Contact quality (issue 17): measured on the contacts the clip itself shows (pipeline.contacts.detect)


def max_angular_speed_deg_s(motion: Motion, rotations: np.ndarray | None = None) -> float:
    """The largest joint angular speed (degrees per second): the geodesic angle between consecutive local
    rotations of any joint over the frame time (a pop detector; branch-free). ``rotations``: the motion's
    :func:`pipeline.body.kinematics.local_rotations` if the caller has them."""
    if motion.n_frames < 2:
        return 0.0
    R = local_rotations(motion) if rotations is None else rotations
    return float(np.rad2deg(rotation_angle_between(R[:-1], R[1:]).max()) / motion.frame_time_s)


def contact_quality(motion: Motion, *, meters_per_unit: float | None = None, up_axis: str = "Y",
                    contacts: FootContacts | None = None, positions: np.ndarray | None = None,
                    rotations: np.ndarray | None = None) -> dict[str, Any]:
    """Planted-foot sliding (m/s), height above the ground and penetration (cm), and the largest joint angular
    speed (deg/s) of one clip, on its own contacts (:func:`pipeline.contacts.detect_contacts`).

    A planted foot is measured by the joints that are down (:attr:`pipeline.contacts.detect.FootContacts.down`),
    as the IK pins it (:func:`pipeline.contacts.preserve.foot_weights`, docs/design.md section 6): a toe pivot by
    its toe, a heel strike by its ankle, a flat foot by the soft minimum of both heights above their ground levels
    (the weight moves from one joint to the other over 2 % of the leg). **Sliding**: the mean horizontal speed of
    that point over the frame steps with the foot planted at both ends, weighted by the joints down at both ends
    (a heel rising about its planted toe moves forward on its arc, and is not the foot sliding). **Height**: the
    median height of that point over the planted frames. **Penetration**: the deepest a planted foot's lowest
    joint (the soft minimum over all its joints, down or not, as the IK's lift onto the ground) goes below its
    ground.

    ``contacts`` (:class:`pipeline.contacts.detect.FootContacts`, ``detect_contacts(motion, up_axis)``),
    ``positions`` (F, J, 3; ``forward_kinematics(motion).positions``) and ``rotations`` (F, J, 3, 3;
    ``local_rotations(motion)``) are used as given where the caller already has them for this same motion (each
    is computed here otherwise).
    """
    from pipeline.body.semantics import horizontal_axes
    from pipeline.contacts.detect import detect_contacts
    from pipeline.contacts.preserve import foot_weights

    mpu = guess_unit(motion, up_axis)[1] if meters_per_unit is None else float(meters_per_unit)
    c = detect_contacts(motion, up_axis) if contacts is None else contacts
    pos = forward_kinematics(motion).positions if positions is None else positions
    horiz = horizontal_axes(up_axis)
    soft = 0.02 * c.leg_length
    dist, steps, depth = 0.0, 0, 0.0
    lows = []
    for s in SIDES:
        h, planted = c.heights[s], c.planted[s]
        down = c.down[s] & planted[:, None]
        p = pos[:, c.joints[s]][:, :, horiz]
        both = planted[1:] & planted[:-1]
        wm = foot_weights(0.5 * (h[1:] + h[:-1]), soft, down[1:] & down[:-1])
        step = np.linalg.norm(np.einsum("fk,fki->fi", wm, np.diff(p, axis=0)), axis=-1)
        dist += float(step[both].sum())
        steps += int(both.sum())
        lows.append((foot_weights(h, soft, down) * h).sum(axis=1)[planted])
        if planted.any():
            depth = max(depth, float(-(foot_weights(h, soft) * h).sum(axis=1)[planted].min()))
    planted_low = np.concatenate(lows)
    height = float(np.median(planted_low)) if planted_low.size else float("nan")
    return {
        "foot_sliding_m_s": _finite(dist * mpu / (steps * motion.frame_time_s)) if steps else None,
        "planted_height_cm": _finite(height * mpu * 100.0),
        "penetration_cm": depth * mpu * 100.0,
        "max_angular_speed_deg_s": max_angular_speed_deg_s(motion, rotations),
        "contact_intervals": {s: c.intervals(s) for s in SIDES},
    }


def contact_qualities(out: Motion, a: Motion, b: Motion, *, meters_per_unit: float | None = None,
                      up_axis: str = "Y") -> dict[str, dict[str, Any] | None]:
    """:func:`contact_quality` of a blend and of its inputs, measured the same way (``None`` for a clip whose
    legs are not found)."""
    result: dict[str, dict[str, Any] | None] = {}
    for name, m in (("out", out), ("a", a), ("b", b)):
        try:
            result[name] = contact_quality(m, meters_per_unit=meters_per_unit, up_axis=up_axis)
        except ValueError:  # no hips, knees or feet found by name
            result[name] = None
    return result
