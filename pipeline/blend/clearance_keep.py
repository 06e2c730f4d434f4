"""Stage 5b: a blend keeps its inputs' obstacle clearances (docs/design.md section 6, "Clearances in a blend";
issue #24).

Joint angles blended at tau lose height over an obstacle in three ways: a step-over blended with a jump (the hips
stand halfway up the jump, the foot halfway between a knee lift and a straight leg: a 35 cm step and a 30 cm jump
cleared 26 cm); an obstacle cleared with the left leg in one clip and the right in the other (the lifted foot
averages with the planted one: both feet 12 cm up, nothing clears a 35 cm obstacle); and whatever the contacts'
solve takes off. So, after the contacts' solve (``blend.contacts: preserve``), each pair of clearances the inputs
share is checked on the output and its foot raised where it is short:

* the inputs' clearances (:func:`pipeline.landmarks.clearance.clearance_events`, on each input's own contacts:
  relative to that clip's median swing) are shown at the output's frames through the blend's timing; a clearance
  of A and one of B are a **pair** when each is the other's nearest and they are shown within half the longer's
  duration of each other (the landmarks put matched clearances on one output frame);
* the **target** is the blend of the two heights, ``(1 - tau) h_a + tau h_b`` (leg lengths of each clip, so the
  inputs' scales drop out), at least the lower of the two;
* the **foot**: the one both clear with (the same side, or the side of a step-over paired with a jump, both feet
  for two jumps); where the two clips lead with different legs, the dominant input's (the larger weight, A at
  tau = 1/2), with a warning naming the frames: a blend cannot step over with half a left and half a right leg.
  There, before the contacts' solve, the output's legs are **held** to the dominant input's
  (:func:`hold_dominant_legs`: every leg joint's local rotation turned towards the dominant's at the frame it
  shows, fully from ``HOLD_MARGIN_S`` before its clearing foot lifts off to as long after it lands, eased in and
  out over ``HOLD_RAMP_S``): its support foot then stands, and the contacts plant it, where the blend would have
  both feet half up;
* the output's foot (its lowest joint above the blended ground of the inputs' contacts) is measured around the
  pair's frame, its highest point within half a duration; where it is below the target by ``delta``, the foot is
  lifted by ``delta s((h - h_lo) / (h_top - h_lo))`` on the run of frames around it where it stands above
  ``h_lo`` (a quarter of its top; ``s`` the smoothstep): the top rises by exactly ``delta``, the rest of the swing
  in proportion, nothing where the foot is low (so the contacts' planted frames stay as they are), C1 in time;
* the leg follows by the two-bone IK of the contacts (:func:`pipeline.body.leg_ik.two_bone_ik`, the foot's world
  orientation kept, the knee's swivel from :func:`pipeline.body.leg_ik.knee_direction`), written back on the Euler
  branch nearest the blended angles.

Nothing is changed where the output already clears its target; the record lists every pair, its target, what the
output had and the lift. :func:`shared_clearances` finds the pairs once for both steps.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.body.kinematics import euler_to_matrix
from pipeline.body.leg_ik import knee_direction, two_bone_ik
from pipeline.body.motion import ROTATION_CHANNELS, Motion
from pipeline.body.semantics import SIDES, find_leg_joints, horizontal_axes, locomotion_joint
from pipeline.contacts.detect import ContactOptions, FootContacts, detect_contacts, mask_intervals
from pipeline.contacts.leg_pose import leg_joint_set, leg_pose
from pipeline.contacts.preserve import write_rotation
from pipeline.landmarks.clearance import clearance_events

__all__ = ["HOLD_MARGIN_S", "HOLD_RAMP_S", "LOW_OF_TOP", "SharedClearances", "hold_dominant_legs", "keep_clearances",
           "shared_clearances"]

#: The lift covers the run of frames where the foot stands above this fraction of its top (the swing's upper part).
LOW_OF_TOP = 0.25
#: Legs held to the dominant input's from this long before its clearing foot lifts off to as long after it lands (s)
HOLD_MARGIN_S = 0.1
#: ... eased in and out over this long (s).
HOLD_RAMP_S = 0.15
_AXIS = {"X": 0, "Y": 1, "Z": 2}


def _smooth(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _clearances(motion: Motion, up_axis: str, options: ContactOptions | None = None
                ) -> tuple[FootContacts, list[tuple[float, str | None, dict]]]:
    """An input's contacts (with the job's ``contacts`` options) and clearance events (frames of the input)."""
    positions = leg_pose(motion, leg_joint_set(motion, find_leg_joints(motion))).positions
    contacts = detect_contacts(motion, up_axis, options, positions=positions)
    h0, h1 = horizontal_axes(up_axis)
    found, _ = clearance_events(contacts, positions, (h0, h1))
    return contacts, found


def _pairs(ev_a: list, ev_b: list, out_a: np.ndarray, out_b: np.ndarray, dt: float) -> list[tuple[int, int]]:
    """Mutually nearest clearances of A and B (output frames ``out_a``, ``out_b``) within half the longer's duration."""
    pairs: list[tuple[int, int]] = []
    if not ev_a or not ev_b:
        return pairs
    for i, fa in enumerate(out_a):
        j = int(np.argmin(np.abs(out_b - fa)))
        if int(np.argmin(np.abs(out_a - out_b[j]))) != i:
            continue
        tol = 0.5 * max(ev_a[i][2]["duration"], ev_b[j][2]["duration"]) / dt
        if abs(out_b[j] - fa) <= tol:
            pairs.append((i, j))
    return pairs


def _feet(side_a: str | None, side_b: str | None, lead: int) -> tuple[list[str], bool]:
    """The feet that clear in the output, and whether the clips lead with different legs."""
    if side_a is None and side_b is None:
        return list(SIDES), False
    if side_a is None or side_b is None or side_a == side_b:
        return [side_a or side_b], False  # type: ignore[list-item]
    return [(side_a, side_b)[lead]], True


def _lift_curve(h: np.ndarray, centre: float, half: float, target: float) -> tuple[np.ndarray, float]:
    """The lift (F,) that raises the top of ``h`` near ``centre`` (within ``half`` frames) to ``target``, and the
    top it had (module docstring)."""
    F = h.size
    lo, hi = max(0, int(np.floor(centre - half))), min(F, int(np.ceil(centre + half)) + 1)
    lift = np.zeros(F)
    if hi - lo < 1:
        return lift, float("nan")
    k = lo + int(np.argmax(h[lo:hi]))
    top = float(h[k])
    delta = target - top
    if delta <= 0 or top <= 0:
        return lift, top
    floor = LOW_OF_TOP * top
    a = k
    while a > 0 and h[a - 1] > floor:
        a -= 1
    b = k
    while b < F - 1 and h[b + 1] > floor:
        b += 1
    lift[a:b + 1] = delta * _smooth((h[a:b + 1] - floor) / (top - floor))
    return lift, top


@dataclass
class SharedClearances:
    """The clearances a blend's inputs share (:func:`shared_clearances`): each input's contacts and clearance
    events (its own frames), the events' output frames, the pairs ``(i, j)`` and the blend's weight."""

    contacts: tuple[FootContacts, FootContacts]
    events: tuple[list, list]
    out_frames: tuple[np.ndarray, np.ndarray]
    pairs: list[tuple[int, int]]
    tau: float

    @property
    def lead(self) -> int:
        """The dominant input: 0 (A) for tau <= 1/2, else 1."""
        return 1 if self.tau > 0.5 else 0

    def crossed(self) -> list[tuple[int, int]]:
        """The pairs whose clips clear with different legs."""
        return [(i, j) for i, j in self.pairs if _feet(self.events[0][i][1], self.events[1][j][1], self.lead)[1]]


def shared_clearances(a: Motion, b: Motion, tau: float, frames_a: np.ndarray, frames_b: np.ndarray,
                      n_out: int, frame_time_s: float, up_axis: str = "Y", options: ContactOptions | None = None
                      ) -> SharedClearances | None:
    """The pairs of clearances of A and B (module docstring); ``frames_a``, ``frames_b``: the inputs'
    (fractional) frames shown at each of the ``n_out`` output frames (increasing); ``options``: the inputs'
    contact detection (the ``contacts`` section). None where the legs are not found."""
    try:
        ca, ev_a = _clearances(a, up_axis, options)
        cb, ev_b = _clearances(b, up_axis, options)
    except ValueError:  # no legs found by name: nothing to keep
        return None
    idx = np.arange(n_out, dtype=np.float64)
    out_a = np.interp([e[0] for e in ev_a], frames_a, idx) if ev_a else np.empty(0)
    out_b = np.interp([e[0] for e in ev_b], frames_b, idx) if ev_b else np.empty(0)
    return SharedClearances((ca, cb), (ev_a, ev_b), (out_a, out_b), _pairs(ev_a, ev_b, out_a, out_b, frame_time_s),
                            float(tau))


def _hold_weight(shared: SharedClearances, dominant_frames: np.ndarray, n_out: int, frame_time_s: float
                 ) -> np.ndarray:
    """(n_out,) the weight of the dominant input's legs: 1 over each crossed pair's hold, eased over the ramps."""
    d = shared.lead
    c = shared.contacts[d]
    idx = np.arange(n_out, dtype=np.float64)
    w = np.zeros(n_out)
    margin = HOLD_MARGIN_S / c.frame_time_s
    ramp = max(1.0, HOLD_RAMP_S / frame_time_s)
    for pair in shared.crossed():
        frame, side, _ = shared.events[d][pair[d]]
        k = int(round(frame))
        swing = next(((s0, s1) for s0, s1 in mask_intervals(~c.planted[side]) if s0 <= k <= s1), (k, k))
        lo, hi = np.interp([swing[0] - margin, swing[1] + margin], dominant_frames, idx)
        ramp_in = np.clip((idx - (lo - ramp)) / ramp, 0.0, 1.0)
        ramp_out = np.clip(((hi + ramp) - idx) / ramp, 0.0, 1.0)
        w = np.maximum(w, _smooth(np.minimum(ramp_in, ramp_out)))
    return w


def _local_rotations(motion: Motion, joint: int, frames: np.ndarray) -> np.ndarray:
    """(n, 3, 3) the joint's local rotations at fractional ``frames`` (between two frames, the slerp)."""
    j = motion.skeleton.joints[joint]
    cols = [motion.skeleton.channel_index(joint, ch) for ch in j.channels if ch in ROTATION_CHANNELS]
    f = np.clip(np.asarray(frames, dtype=np.float64), 0.0, motion.n_frames - 1)
    i0 = np.floor(f).astype(np.int64)
    i1 = np.minimum(i0 + 1, motion.n_frames - 1)
    R0 = euler_to_matrix(motion.values[i0][:, cols], j.rotation_order)
    R1 = euler_to_matrix(motion.values[i1][:, cols], j.rotation_order)
    return _toward(R0, R1, f - i0)


def _toward(R0: np.ndarray, R1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``R0`` turned by the fraction ``w`` (per row) of the way to ``R1`` (the geodesic)."""
    rel = Rotation.from_matrix(np.swapaxes(R0, -1, -2) @ R1).as_rotvec()
    return R0 @ Rotation.from_rotvec(rel * np.asarray(w, dtype=np.float64)[:, None]).as_matrix()


def hold_dominant_legs(out: Motion, shared: SharedClearances | None, dominant: Motion, dominant_frames: np.ndarray
                       ) -> tuple[Motion, dict]:
    """The blend ``out`` with its legs held to the ``dominant`` input's (shown at ``dominant_frames``) around each
    pair of clearances the clips clear with different legs (module docstring); a warning names each such pair.
    Returns the motion and a record (``pairs``: A's and B's frames and sides; ``held_frames``)."""
    record: dict = {"pairs": [], "held_frames": 0}
    if shared is None or not shared.crossed():
        return out, record
    d = shared.lead
    for i, j in shared.crossed():
        (fa, sa, _), (fb, sb, _) = shared.events[0][i], shared.events[1][j]
        record["pairs"].append({"a_frame": float(fa), "b_frame": float(fb), "sides": [sa, sb]})
        warnings.warn(
            f"blend: the clearance at A frame {fa:.0f} ({sa} foot) and B frame {fb:.0f} ({sb} foot) lead with "
            f"different legs; the output clears with the {(sa, sb)[d]} leg of {'AB'[d]} (the larger weight), its "
            "legs held to it there", UserWarning, stacklevel=3)
    w = _hold_weight(shared, dominant_frames, out.n_frames, out.frame_time_s)
    f = np.flatnonzero(w > 0)
    if f.size == 0:
        return out, record
    legs = shared.contacts[0].legs
    values = out.values.copy()
    for side in SIDES:
        for joint in (legs.hip[side], legs.knee[side], legs.ankle[side], legs.toe[side]):
            if joint is None:
                continue
            jt = out.skeleton.joints[joint]
            cols = [out.skeleton.channel_index(joint, ch) for ch in jt.channels if ch in ROTATION_CHANNELS]
            if len(cols) != 3:
                continue
            mine = euler_to_matrix(out.values[f][:, cols], jt.rotation_order)
            theirs = _local_rotations(dominant, joint, np.asarray(dominant_frames, dtype=np.float64)[f])
            write_rotation(values, out, joint, f, _toward(mine, theirs, w[f]))
    record["held_frames"] = int(f.size)
    return out.with_values(values), record


def keep_clearances(out: Motion, shared: SharedClearances | None, up_axis: str = "Y") -> tuple[Motion, dict]:
    """The blend ``out`` (A's skeleton) with the clearances of ``shared`` (:func:`shared_clearances`) kept
    (module docstring). Returns the motion and a record: ``pairs`` (each with A's and B's frames, the output
    frame, the feet, the target, the output's top before and the lift, in the output's units), ``lifted_frames``.
    """
    record: dict = {"pairs": [], "lifted_frames": 0}
    if shared is None or not shared.pairs:
        return out, record
    (ca, cb), (ev_a, ev_b), (out_a, out_b), tau = shared.contacts, shared.events, shared.out_frames, shared.tau
    F = out.n_frames
    up = _AXIS[up_axis.upper()]
    up_vec = np.eye(3)[up]
    loco = locomotion_joint(out, up_axis=up_axis)
    pose = leg_pose(out, leg_joint_set(out, ca.legs, [loco]))
    P, W = pose.positions, pose.rotations
    leg = ca.legs.leg_length(P)
    lifts = {s: np.zeros(F) for s in SIDES}
    # The blended ground, as the contacts' solve has it (pipeline.contacts.schedule.merge_schedule).
    ground = {s: (1.0 - tau) * ca.ground[s] + tau * cb.ground[s] for s in SIDES}
    for i, j in shared.pairs:
        (fa, sa, xa), (fb, sb, xb) = ev_a[i], ev_b[j]
        target = max((1.0 - tau) * xa["height"] + tau * xb["height"], min(xa["height"], xb["height"])) * leg
        centre = (1.0 - tau) * out_a[i] + tau * out_b[j]
        half = 0.5 * max(xa["duration"], xb["duration"]) / out.frame_time_s
        feet, _ = _feet(sa, sb, shared.lead)
        entry: dict[str, Any] = {"a_frame": float(fa), "b_frame": float(fb), "out_frame": float(centre), "feet": feet,
                 "target": float(target), "sides": [sa, sb], "top": {}, "lift": {}}
        for s in feet:
            h = (P[:, ca.joints[s], up] - ground[s]).min(axis=1)
            lift, top = _lift_curve(h, centre, half, target)
            lifts[s] = np.maximum(lifts[s], lift)
            entry["top"][s] = top
            entry["lift"][s] = float(lift.max())
        record["pairs"].append(entry)
    if not any(v.any() for v in lifts.values()):
        return out, record
    values = out.values.copy()
    sk = out.skeleton
    legs = ca.legs
    changed = np.zeros(F, dtype=bool)
    for s in SIDES:
        f = np.flatnonzero(lifts[s] > 0)
        th, kn, an = legs.hip[s], legs.knee[s], legs.ankle[s]
        if f.size == 0 or an is None or sk.joints[an].parent != kn or sk.joints[kn].parent != th:
            continue
        changed[f] = True
        goal = P[f, an] + lifts[s][f, None] * up_vec
        swivel = knee_direction(P[:, th], P[:, kn], P[:, an], W[:, th])
        R1, R2, _ = two_bone_ik(P[f, th], P[f, kn], P[f, an], goal, None, None if swivel is None else swivel[f])
        W_th = R1 @ W[f, th]
        W_kn = R2 @ (R1 @ W[f, kn])
        parent = sk.joints[th].parent
        W_par = W[f, parent] if parent >= 0 else np.broadcast_to(np.eye(3), W_th.shape)
        for jnt, R in ((th, np.swapaxes(W_par, -1, -2) @ W_th), (kn, np.swapaxes(W_th, -1, -2) @ W_kn),
                       (an, np.swapaxes(W_kn, -1, -2) @ W[f, an])):
            write_rotation(values, out, jnt, f, R)
    record["lifted_frames"] = int(changed.sum())
    return out.with_values(values), record
