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
  tau = 1/2), with a warning naming the frames: a blend cannot step over with half a left and half a right leg;
* the output's foot (its lowest joint above the blended ground of the inputs' contacts) is measured around the
  pair's frame, its highest point within half a duration; where it is below the target by ``delta``, the foot is
  lifted by ``delta s((h - h_lo) / (h_top - h_lo))`` on the run of frames around it where it stands above
  ``h_lo`` (a quarter of its top; ``s`` the smoothstep): the top rises by exactly ``delta``, the rest of the swing
  in proportion, nothing where the foot is low (so the contacts' planted frames stay as they are), C1 in time;
* the leg follows by the two-bone IK of the contacts (:func:`pipeline.body.leg_ik.two_bone_ik`, the foot's world
  orientation kept, the knee's swivel from :func:`pipeline.body.leg_ik.knee_direction`), written back on the Euler
  branch nearest the blended angles.

Nothing is changed where the output already clears its target; the record lists every pair, its target, what the
output had and the lift.
"""

from __future__ import annotations

import warnings

import numpy as np

from pipeline.body.leg_ik import knee_direction, two_bone_ik
from pipeline.body.motion import Motion
from pipeline.body.semantics import SIDES, find_leg_joints, horizontal_axes, locomotion_joint
from pipeline.contacts.detect import FootContacts, detect_contacts
from pipeline.contacts.leg_pose import leg_joint_set, leg_pose
from pipeline.contacts.preserve import write_rotation
from pipeline.landmarks.clearance import clearance_events

__all__ = ["LOW_OF_TOP", "keep_clearances"]

#: The lift covers the run of frames where the foot stands above this fraction of its top (the swing's upper part).
LOW_OF_TOP = 0.25
_AXIS = {"X": 0, "Y": 1, "Z": 2}


def _smooth(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _clearances(motion: Motion, up_axis: str) -> tuple[FootContacts, list[tuple[float, str | None, dict]]]:
    """An input's contacts and clearance events (frames of the input)."""
    positions = leg_pose(motion, leg_joint_set(motion, find_leg_joints(motion))).positions
    contacts = detect_contacts(motion, up_axis, positions=positions)
    found, _ = clearance_events(contacts, positions, tuple(horizontal_axes(up_axis)))
    return contacts, found


def _pairs(ev_a: list, ev_b: list, out_a: np.ndarray, out_b: np.ndarray, dt: float) -> list[tuple[int, int]]:
    """Mutually nearest clearances of A and B (output frames ``out_a``, ``out_b``) within half the longer's duration."""
    pairs = []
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


def keep_clearances(out: Motion, a: Motion, b: Motion, tau: float, frames_a: np.ndarray, frames_b: np.ndarray,
                    up_axis: str = "Y") -> tuple[Motion, dict]:
    """The blend ``out`` (A's skeleton) with the clearances A and B share kept (module docstring).

    ``frames_a``, ``frames_b``: the inputs' (fractional) frames shown at each output frame (gamma_tau, increasing).
    Returns the motion and a record: ``pairs`` (each with A's and B's frames, the output frame, the feet, the target,
    the output's top before and the lift, in the output's units), ``lifted_frames``.
    """
    try:
        ca, ev_a = _clearances(a, up_axis)
        cb, ev_b = _clearances(b, up_axis)
    except ValueError as e:  # no legs found by name: nothing to keep
        return out, {"skipped": str(e)}
    record: dict = {"pairs": [], "lifted_frames": 0}
    F = out.n_frames
    idx = np.arange(F, dtype=np.float64)
    out_a = np.interp([e[0] for e in ev_a], frames_a, idx) if ev_a else np.empty(0)
    out_b = np.interp([e[0] for e in ev_b], frames_b, idx) if ev_b else np.empty(0)
    pairs = _pairs(ev_a, ev_b, out_a, out_b, out.frame_time_s)
    if not pairs:
        return out, record
    up = _AXIS[up_axis.upper()]
    up_vec = np.eye(3)[up]
    loco = locomotion_joint(out, up_axis=up_axis)
    pose = leg_pose(out, leg_joint_set(out, ca.legs, [loco]))
    P, W = pose.positions, pose.rotations
    leg = ca.legs.leg_length(P)
    lead = 1 if tau > 0.5 else 0
    lifts = {s: np.zeros(F) for s in SIDES}
    for i, j in pairs:
        (fa, sa, xa), (fb, sb, xb) = ev_a[i], ev_b[j]
        target = max((1.0 - tau) * xa["height"] + tau * xb["height"], min(xa["height"], xb["height"])) * leg
        centre = (1.0 - tau) * out_a[i] + tau * out_b[j]
        half = 0.5 * max(xa["duration"], xb["duration"]) / out.frame_time_s
        feet, crossed = _feet(sa, sb, lead)
        entry = {"a_frame": float(fa), "b_frame": float(fb), "out_frame": float(centre), "feet": feet,
                 "target": float(target), "sides": [sa, sb], "top": {}, "lift": {}}
        if crossed:
            warnings.warn(
                f"blend: the clearance at A frame {fa:.0f} ({sa} foot) and B frame {fb:.0f} ({sb} foot) lead with "
                f"different legs; the output clears with the {feet[0]} leg of {'AB'[lead]} (the larger weight)",
                UserWarning, stacklevel=3)
        # The blended ground, as the contacts' solve has it (pipeline.contacts.schedule.merge_schedule).
        ground = {s: (1.0 - tau) * ca.ground[s] + tau * cb.ground[s] for s in SIDES}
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
