"""Contacts, the solve: planted feet pinned to their targets by leg IK (docs/design.md section 6).

For each foot and each interval of the output's :class:`~pipeline.contacts.schedule.ContactSchedule`:

* the foot is pinned by the **joints down on each frame** (the schedule's per-joint mask, docs/design.md
  section 6): a toe pivot by its toe, a heel strike by its ankle, a flat foot by both, with a soft minimum of their
  heights above their ground levels (all the weight on the lower, shared linearly while they are within 2 % of the
  leg; :func:`foot_weights`). The foot's correction is the weighted sum of its joints' moves onto their targets;
  vertically the lowest joint down sits on the blended ground. So a heel rise about a planted toe and a toe
  landing about a planted heel survive: a soft minimum over both joints in a heel rise would give the rising
  ankle up to half the weight over the first 2 % of the leg of its rise, while it swings forward on its arc about
  the toe, and drag the toe back;
* the horizontal **targets**: an interval is cut into runs of frames with the same joints down; the run that
  holds the interval's middle frame keeps each joint where the blend has it at the middle, each later run where
  the corrected joints are on the frame before it, each earlier run where they are on the frame after it (one
  target per interval where the joints down do not change; where they change, the correction moves by a frame's
  step of the joint that stays down, not by the change of the foot's shape since the middle frame);
* vertically the lowest joint down sits on the blended ground, except on the schedule's ``lifting`` frames (the
  low-foot phase outside the inputs' detected stances: at the foot's own height; held horizontally in a blend, and
  with one input moving no farther per frame than the input's joints do, :func:`_follow_inputs`);
* between two intervals the foot is airborne (the schedule holds it through its whole low phase), and the
  correction moves from one interval's to the next over the whole gap (smoothstep), its vertical part fading as
  the foot rises (gone at the swing's top, so a blended clearance keeps its height: :func:`eased`); before the
  first and after the last interval it eases in and out over ``ease_s`` (issue 25: a release over 0.1 s right
  after each interval put the slide on frames where the foot was still low);
* on every frame, planted or not, a foot whose lowest joint (the hard minimum over all its joints, whatever
  their state: a joint below the floor is lifted even where it is not down) would end below the blended ground is
  lifted onto it (no penetration; the blend's swinging feet can dip under the floor);
* the pelvis (the locomotion joint) is lowered where a leg cannot reach its goal without straightening beyond the
  blended leg's straightest pose (:func:`pipeline.body.leg_ik.pelvis_drop`, then a running maximum and a moving
  average over the easing window, so the drop is smooth and never too small);
* each leg is solved by :func:`pipeline.body.leg_ik.two_bone_ik` (the blended swivel where the knee is clearly bent, the
  knee's hinge direction in the thigh's frame where it is straight or hyperextended:
  :func:`pipeline.body.leg_ik.knee_direction`; foot orientation kept) and the new
  local rotations of thigh, knee and ankle are written back as Euler angles on the branch nearest the blended
  frame's own angles (the Euler filter's candidates, :func:`pipeline.unroll.euler_filter.euler_flip`). Frames
  without a correction are left as they are, bit for bit; root motion is as blended apart from the pelvis drop.
"""

from __future__ import annotations

import numpy as np

from pipeline.body.kinematics import Pose, matrix_to_euler
from pipeline.body.leg_ik import knee_direction, pelvis_drop, two_bone_ik
from pipeline.body.motion import ROTATION_CHANNELS, Motion
from pipeline.body.semantics import SIDES, locomotion_joint
from pipeline.contacts.detect import mask_intervals
from pipeline.contacts.leg_pose import leg_joint_set, leg_pose
from pipeline.contacts.schedule import ContactSchedule
from pipeline.unroll.euler_filter import euler_flip, is_tait_bryan

__all__ = ["EASE_S", "foot_weights", "preserve_contacts", "write_rotation"]

#: Easing window of every correction, seconds.
EASE_S = 0.1
_AXIS = {"X": 0, "Y": 1, "Z": 2}


def _smooth(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def eased(corr: np.ndarray, planted: np.ndarray, ease: int, height: np.ndarray | None = None,
          up: int | None = None) -> np.ndarray:
    """``corr`` (F, 3) kept on planted frames, moved from one interval's to the next over the whole gap between
    them, eased from and to zero over ``ease`` frames before the first and after the last interval.

    With ``height`` (F,: the foot's lowest joint above its ground, as blended) and the ``up`` axis, the vertical
    part carried into a gap fades as the foot rises: each edge's share is weighted by ``(h_peak - h) / (h_peak -
    h_edge)`` (clipped to [0, 1]; ``h_peak`` the gap's highest), so it is whole at its own edge and gone at the
    swing's top. Why (issue #24): where the dominant input still stands while the blend's foot already lifts
    (an obstacle step blended with a jump), its stance ends with the foot pulled down several centimetres, and that
    pull, carried across the gap, lowered the step's top by as much (a 35 cm step-over blended with a 30 cm jump
    cleared 22-26 cm)."""
    F = len(corr)
    out = np.zeros_like(corr)
    ivs = mask_intervals(planted)
    for s, e in ivs:
        out[s:e + 1] = corr[s:e + 1]
    if not ivs or ease < 1:
        return out
    s0 = ivs[0][0]
    n = min(ease, s0)
    t = np.arange(s0 - n, s0)
    out[t] = corr[s0] * _smooth((t - (s0 - ease - 1)) / (ease + 1))[:, None]
    e1 = ivs[-1][1]
    n = min(ease, F - 1 - e1)
    t = np.arange(e1 + 1, e1 + 1 + n)
    out[t] = corr[e1] * (1.0 - _smooth((t - e1) / (ease + 1)))[:, None]
    for (_, e0), (s1, _) in zip(ivs[:-1], ivs[1:], strict=True):
        # Between two intervals the foot is airborne (the schedule holds it through its low phase): the correction
        # moves from one interval's to the next over the whole gap, so the leg's angles change as slowly as they
        # can (a release over 0.1 s after a 10 cm correction raised the knee's angular speed past the inputs').
        t = np.arange(e0 + 1, s1)
        g = s1 - e0 - 1
        u = _smooth((t - e0) / (g + 1))
        out[t] = corr[e0] + u[:, None] * (corr[s1] - corr[e0])
        if height is not None and up is not None and t.size:
            h = height[t]
            out[t, up] = (corr[e0, up] * (1.0 - u) * _edge_share(h, float(height[e0]))
                          + corr[s1, up] * u * _edge_share(h, float(height[s1])))
    return out


def _edge_share(h: np.ndarray, edge: float) -> np.ndarray:
    """A gap edge's share of its vertical correction on the gap's frames of height ``h``: 1 at the edge's own
    height ``edge``, 0 at the gap's top (:func:`eased`)."""
    span = float(h.max()) - edge
    return np.clip((float(h.max()) - h) / span, 0.0, 1.0) if span > 0 else np.ones_like(h)


def foot_weights(h: np.ndarray, soft: float, down: np.ndarray | None = None) -> np.ndarray:
    """The soft minimum's weights (F, k) of a foot's joints' heights ``h`` (F, k): all on the lower joint, shared
    linearly while the two are within ``soft`` of each other.

    With ``down`` (F, k) bool, the soft minimum is among the joints down on each frame: on a frame where one
    joint of two is down, all the weight is on it; where both or neither are, on both as without ``down``."""
    if h.shape[1] != 2:
        return np.ones((len(h), 1))
    w_first = np.clip(0.5 + (h[:, 1] - h[:, 0]) / (2.0 * soft), 0.0, 1.0)
    w = np.stack([w_first, 1.0 - w_first], axis=1)
    if down is None:
        return w
    one = down.sum(axis=1) == 1
    return np.where(one[:, None], down.astype(np.float64), w)


def _set_runs(down: np.ndarray) -> list[tuple[int, int]]:
    """Runs ``(first, last)`` (relative frames) of an interval's frames with the same joints down (``down`` (n, k);
    a frame with none down counts as all down, as in :func:`foot_weights`)."""
    rows = down.copy()
    rows[~rows.any(axis=1)] = True
    cuts = [0, *(np.flatnonzero(np.any(rows[1:] != rows[:-1], axis=1)) + 1).tolist(), len(rows)]
    return [(a, b - 1) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]


def _foot_correction(P: np.ndarray, joints: list[int], ground: np.ndarray, planted: np.ndarray,
                     down: np.ndarray, up: int, soft: float, lifting: np.ndarray | None = None,
                     step_limit: np.ndarray | None = None) -> np.ndarray:
    """Per frame (F, 3): the move of the foot onto its interval's targets (zero outside the intervals), weighted by
    the joints ``down`` (F, k) on each frame.

    Horizontally, the run of frames with the same joints down that holds the interval's middle frame takes the
    joints' positions there as targets; each later run the joints' corrected positions on the last frame before
    it, each earlier run those on the first frame after it. Where the joints down change (a heel rise, a heel
    strike), the correction so moves by a frame's step of the joint that stays down, not by the change of the
    foot's shape since the middle frame. Vertically the lowest joint down sits on the ground."""
    F = len(P)
    h = P[:, joints, up] - ground  # (F, k)
    w = foot_weights(h, soft, down)
    horiz = [c for c in range(3) if c != up]
    corr = np.zeros((F, 3))

    def pin(a: int, b: int, target: np.ndarray) -> None:
        d = target[None] - P[a:b + 1, joints]  # (n, k, 3): each joint back to its target
        corr[a:b + 1, horiz] = np.einsum("nk,nki->ni", w[a:b + 1], d)[:, horiz]

    for s, e in mask_intervals(planted):
        mid = (s + e) // 2
        runs = [(s + a, s + b) for a, b in _set_runs(down[s:e + 1])]
        i = next(r for r, (a, b) in enumerate(runs) if a <= mid <= b)
        pin(*runs[i], P[mid, joints])
        for a, b in runs[i + 1:]:
            pin(a, b, P[a - 1, joints] + corr[a - 1])
        for a, b in reversed(runs[:i]):
            pin(a, b, P[b + 1, joints] + corr[b + 1])
        corr[s:e + 1, up] = -np.einsum("nk,nk->n", w[s:e + 1], h[s:e + 1])
    if lifting is not None:
        corr[lifting, up] = 0.0  # the low-foot phase: the foot at its own height
        if step_limit is not None:
            _follow_inputs(corr, P[:, joints], w, planted, lifting, np.einsum("fk,fk->f", w, step_limit), horiz)
    return corr


def _follow_inputs(corr: np.ndarray, q: np.ndarray, w: np.ndarray, planted: np.ndarray, lifting: np.ndarray,
                   limit: np.ndarray, horiz: list[int]) -> None:
    """On each run of low-foot frames next to a stance, the foot moves (horizontally) as the output moves it but no
    farther per frame than the inputs' feet do (``limit``, the output frame's step of the inputs' feet), outwards
    from the stance's own correction. In place on ``corr``; ``q`` (F, k, 3): the foot's joints, ``w`` (F, k) their
    weights on each frame (a frame's step is that of its own joints, where the joints down change). An
    input's own low phase so stays as it is (an identity retime moves nothing), and a blend's foot that slides
    where the inputs' feet pivot is held (issue 25)."""
    F = len(corr)
    for a, b in mask_intervals(lifting):
        after = a > 0 and planted[a - 1] and not lifting[a - 1]  # leaving the stance before it: walk forwards
        before = b < F - 1 and planted[b + 1] and not lifting[b + 1]  # landing into a stance after it: backwards
        if after == before:  # held between two stance frames, or alone: as pinned
            continue
        order, prev = (range(a, b + 1), -1) if after else (range(b, a - 1, -1), 1)
        for k in order:
            j = k + prev
            step = (w[k] @ (q[k] - q[j]))[horiz]
            n = float(np.linalg.norm(step))
            allowed = step if n <= limit[k if after else j] else step * (limit[k if after else j] / n)
            corr[k, horiz] = corr[j, horiz] + allowed - step


def preserve_contacts(motion: Motion, schedule: ContactSchedule, ease_s: float = EASE_S,
                      pose: Pose | None = None) -> tuple[Motion, dict]:
    """``motion`` with its planted feet on their targets (see the module docstring); returns it and a record.
    ``pose``: ``motion``'s :func:`pipeline.contacts.leg_pose.leg_pose` (with the locomotion joint) if the caller
    has it."""
    up = _AXIS[schedule.up_axis]
    up_vec = np.eye(3)[up]
    loco = locomotion_joint(motion, up_axis=schedule.up_axis)
    if pose is None:
        pose = leg_pose(motion, leg_joint_set(motion, schedule.legs, [loco]))
    P, W = pose.positions, pose.rotations
    ease = max(1, int(round(ease_s / motion.frame_time_s)))
    chains, goals, hips, reach, corrs = _leg_goals(motion, P, schedule, ease)
    record: dict = {"intervals": {s: schedule.intervals(s) for s in SIDES}, "ease_s": ease_s}
    if not chains:
        record["solved_legs"] = []
        return motion, record
    drop = pelvis_drop(np.stack(hips), np.stack(goals), np.stack(reach), up_vec)
    if drop.any():
        drop = _widened_smoothed(drop, ease)
    shift = drop[:, None] * up_vec
    values = motion.values.copy()
    changed_any = drop > 0
    for (s, th, kn, an), goal, rch in zip(chains, goals, reach, strict=True):
        changed = np.any(corrs[s] != 0.0, axis=1) | (drop > 0)
        changed_any |= changed
        if changed.any():
            _solve_leg(values, motion, P, W, (th, kn, an), goal, rch, shift, np.flatnonzero(changed))
    if drop.any() and loco >= 0:
        _shift_locomotion_joint(values, motion, W, loco, shift)
    record.update({
        "solved_legs": [c[0] for c in chains],
        "frames_changed": int(changed_any.sum()),
        "max_correction": float(max(np.linalg.norm(c, axis=1).max() for c in corrs.values())),
        "max_pelvis_drop": float(drop.max()),
    })
    return motion.with_values(values), record


def _leg_goals(motion: Motion, P: np.ndarray, schedule: ContactSchedule,
               ease: int) -> tuple[list, list, list, list, dict[str, np.ndarray]]:
    """Per leg with a hip-knee-ankle chain: the chain ``(side, hip, knee, ankle)``, the ankle's goal (F, 3), the
    hip's position, the leg's reach (F,) and the foot's eased correction (F, 3), never below the floor."""
    sk = motion.skeleton
    legs = schedule.legs
    up = _AXIS[schedule.up_axis]
    soft = 0.02 * schedule.leg_length
    chains, goals, hips, reach, corrs = [], [], [], [], {}
    for s in SIDES:
        th, kn, an = legs.hip[s], legs.knee[s], legs.ankle[s]
        if an is None or sk.joints[an].parent != kn or sk.joints[kn].parent != th:
            continue
        fj = schedule.joints[s]
        lifting = None if schedule.lifting is None else schedule.lifting[s]
        limit = None if schedule.step_limit is None else schedule.step_limit[s]
        h = P[:, fj, up] - schedule.ground[s]
        c = eased(_foot_correction(P, fj, schedule.ground[s], schedule.planted[s], schedule.down[s], up, soft,
                                   lifting, limit), schedule.planted[s], ease, h.min(axis=1), up)
        # Never below the floor: a foot whose lowest joint would end under the ground is lifted onto it (all its
        # joints, down or not).
        low = h.min(axis=1) + c[:, up]  # the lowest joint, hard minimum: none ends below the floor
        c[:, up] += np.clip(-low, 0.0, None)
        corrs[s] = c
        full = np.linalg.norm(P[:, kn] - P[:, th], axis=-1) + np.linalg.norm(P[:, an] - P[:, kn], axis=-1)
        straightest = float(np.max(np.linalg.norm(P[:, an] - P[:, th], axis=-1)))
        reach.append(np.minimum(straightest, full))
        chains.append((s, th, kn, an))
        goals.append(P[:, an] + c)
        hips.append(P[:, th])
    return chains, goals, hips, reach, corrs


def _widened_smoothed(drop: np.ndarray, ease: int) -> np.ndarray:
    """The pelvis drop held at its running maximum over +-``ease`` frames, then averaged over as many: it eases in
    and out instead of following each frame's need."""
    k = 2 * ease + 1
    pad = np.pad(drop, ease, mode="edge")
    runmax = np.lib.stride_tricks.sliding_window_view(pad, k).max(axis=1)
    return np.convolve(np.pad(runmax, ease, mode="edge"), np.ones(k) / k, mode="valid")


def _solve_leg(values: np.ndarray, motion: Motion, P: np.ndarray, W: np.ndarray, chain: tuple[int, int, int],
               goal: np.ndarray, rch: np.ndarray, shift: np.ndarray, f: np.ndarray) -> None:
    """Two-bone IK of one leg (hip, knee, ankle) at frames ``f``, the pelvis lowered by ``shift``: the ankle onto
    ``goal`` within the reach ``rch``, the three joints' new local rotations written into ``values``."""
    th, kn, an = chain
    # The knee's swivel from its hinge in the thigh's frame where the blended knee is straight or hyperextended
    # (a swinging leg lifted off the floor would otherwise bend backwards and flip; leg_ik.knee_direction).
    swivel = knee_direction(P[:, th], P[:, kn], P[:, an], W[:, th])
    R1, R2, _ = two_bone_ik(P[f, th] - shift[f], P[f, kn] - shift[f], P[f, an] - shift[f], goal[f], rch[f],
                            None if swivel is None else swivel[f])
    W_th = R1 @ W[f, th]
    W_kn = R2 @ (R1 @ W[f, kn])
    parent = motion.skeleton.joints[th].parent
    W_par = W[f, parent] if parent >= 0 else np.broadcast_to(np.eye(3), W_th.shape)
    new_local = {
        th: np.swapaxes(W_par, -1, -2) @ W_th,
        kn: np.swapaxes(W_th, -1, -2) @ W_kn,
        an: np.swapaxes(W_kn, -1, -2) @ W[f, an],
    }
    for j, R in new_local.items():
        _write_rotation(values, motion, j, f, R)


def _shift_locomotion_joint(values: np.ndarray, motion: Motion, W: np.ndarray, loco: int, shift: np.ndarray) -> None:
    """Lower the locomotion joint by the world ``shift`` (F, 3) through its position channels, in its parent's
    frame."""
    sk = motion.skeleton
    joint = sk.joints[loco]
    parent = joint.parent
    local = -shift if parent < 0 else np.einsum("fji,fj->fi", W[:, parent], -shift)
    for axis, name in enumerate(("Xposition", "Yposition", "Zposition")):
        if name in joint.position_channels:
            values[:, sk.channel_index(loco, name)] += local[:, axis]


def _write_rotation(values: np.ndarray, motion: Motion, joint: int, frames: np.ndarray, R: np.ndarray) -> None:
    """Write local rotations ``R`` of ``joint`` at ``frames`` as Euler angles on the branch nearest the old ones.

    The Euler filter's choice (:mod:`pipeline.unroll.euler_filter`) with every frame's own blended angles as its
    reference: of the triple and its flip (:func:`~pipeline.unroll.euler_filter.euler_flip`), each angle moved by
    the whole turns nearest the old angle, the nearer candidate (ties keep the first)."""
    sk = motion.skeleton
    j = sk.joints[joint]
    chans = [c for c in j.channels if c in ROTATION_CHANNELS]
    if len(chans) != 3:
        return  # a leg joint with fewer rotation channels cannot take a general rotation: left as blended
    cols = [sk.channel_index(joint, c) for c in chans]
    order = j.rotation_order
    old = values[frames][:, cols]
    candidates = [matrix_to_euler(R, order)]  # (n, 3)
    if is_tait_bryan(order) or (order[0] == order[2] and order[0] != order[1]):
        candidates.append(euler_flip(candidates[0], order))
    lifted = [c - 360.0 * np.round((c - old) / 360.0) for c in candidates]
    best = lifted[0]
    if len(lifted) == 2:
        flip = np.sum((lifted[1] - old) ** 2, axis=1) < np.sum((lifted[0] - old) ** 2, axis=1)
        best = np.where(flip[:, None], lifted[1], lifted[0])
    values[np.ix_(frames, np.asarray(cols))] = best


#: The leg IK's write-back, for other solves on the legs (:mod:`pipeline.blend.clearance_keep`).
write_rotation = _write_rotation
