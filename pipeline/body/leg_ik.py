"""Analytic two-bone leg IK (hip, knee, ankle), vectorised over frames (docs/design.md section 6, "Contacts").

For a hip ``h``, knee ``k``, ankle ``a`` and a goal ``g`` (world positions, ``(F, 3)``), with thigh and shank lengths
``l1 = |k - h|``, ``l2 = |a - k|``:

* the reach ``d = |g - h|`` is clipped to ``[|l1 - l2|, reach]`` (``reach`` at most ``l1 + l2``: a leg is never
  straightened past it; :func:`pelvis_drop` lowers the pelvis so that the goal is within reach);
* the **swivel** (where the knee points around the hip-goal axis) is the blended pose's: the knee's direction
  perpendicular to the hip-ankle axis (or a given direction, :func:`knee_direction`), turned with that axis onto
  the hip-goal axis;
* the knee goes to ``h + l1 (cos(alpha) u + sin(alpha) p)`` with ``cos(alpha) = (l1^2 + d^2 - l2^2) / (2 l1 d)``;
* the world rotations: ``R1`` takes the thigh frame (thigh direction, leg-plane normal) onto the new one, ``R2``
  turns the shank about the new plane normal onto the goal; the foot keeps its world orientation. The old plane's
  normal is taken on the side of the swivel (turned over where a given swivel bends a straight or hyperextended
  blended knee forward), so the knee's hinge stays where it is on the thigh.
"""

from __future__ import annotations

import numpy as np

__all__ = ["knee_direction", "pelvis_drop", "two_bone_ik"]

_EPS = 1e-12
#: Knee bend (degrees) from which the blended knee's own offset from the hip-ankle axis is trusted as its swivel.
BENT_DEG = 15.0


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > _EPS, n, 1.0), n[..., 0]


def _frames(e1: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Orthonormal frames (F, 3, 3) with columns ``e1``, ``n``, ``e1 x n``."""
    return np.stack([e1, n, np.cross(e1, n)], axis=-1)


def _min_rotation(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The smallest rotations (F, 3, 3) taking unit vectors ``x`` onto unit vectors ``y`` (Rodrigues)."""
    v = np.cross(x, y)
    c = np.einsum("fi,fi->f", x, y)
    K = np.zeros(x.shape[:-1] + (3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    scale = 1.0 / np.maximum(1.0 + c, 1e-9)
    return np.eye(3) + K + K @ K * scale[:, None, None]


def _smooth(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _offset(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray) -> np.ndarray:
    """The knee's offset (F, 3) from the hip-ankle axis."""
    axis, _ = _unit(ankle - hip)
    return (knee - hip) - np.einsum("fi,fi->f", knee - hip, axis)[:, None] * axis


def knee_direction(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray, W_thigh: np.ndarray,
                   bent_deg: float = BENT_DEG) -> np.ndarray | None:
    """An anatomically stable swivel for :func:`two_bone_ik`: unit world directions (F, 3) the knee points to.

    The blended knee's offset from the hip-ankle axis is a good swivel only while the knee is clearly bent: for a
    straight knee it is tiny and for a (slightly) hyperextended one, as captures and blends have in mid-swing, it
    points backwards, so an IK that bends such a knee bends it the wrong way and flips it over when the blend bends
    forward again (a pop of ~70 degrees in one frame on Bandai normal_001 against dataset-2 normal_001). The
    knee's hinge does not move in the thigh's frame, so the direction a knee bends, perpendicular to the thigh, is
    one constant vector in that frame: ``ref``, the median over the frames bent more than ``bent_deg`` (forward, by
    definition of "forward") of the offset's direction in the thigh's frame, made perpendicular to the thigh. The
    swivel is the blended offset's direction where the knee bends forward by ``bent_deg`` or more, ``W_thigh ref``
    where it is straight or bent backwards, and in between a smoothstep blend of the two (continuous where the
    offset flips through zero). ``None`` when no frame is bent by ``bent_deg`` (the blended offsets are used).
    ``W_thigh``: the thigh's world rotations (F, 3, 3); all positions (F, 3).
    """
    tv, _ = _unit(knee - hip)
    sv, _ = _unit(ankle - knee)
    bend = np.degrees(np.arccos(np.clip(np.einsum("fi,fi->f", tv, sv), -1.0, 1.0)))
    off, _ = _unit(_offset(hip, knee, ankle))
    bent = bend > bent_deg
    if not bent.any():
        return None
    t_loc = np.einsum("fji,fj->fi", W_thigh, tv)  # the thigh's direction in its own frame (a constant)
    o_loc = np.einsum("fji,fj->fi", W_thigh, off)
    o_loc = o_loc - np.einsum("fi,fi->f", o_loc, t_loc)[:, None] * t_loc
    ref, _ = _unit(np.median(_unit(o_loc[bent])[0], axis=0)[None])
    ref_w = np.einsum("fij,j->fi", W_thigh, ref[0])
    forward = np.einsum("fi,fi->f", off, ref_w) > 0.0
    w = np.where(forward, _smooth(bend / bent_deg), 0.0)[:, None]
    out, _ = _unit(w * off + (1.0 - w) * ref_w)
    return out


def two_bone_ik(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray, goal: np.ndarray,
                reach: np.ndarray | float | None = None,
                swivel: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World rotations that take the leg's ankle to ``goal`` (all ``(F, 3)``).

    Returns ``(R1, R2, knee_new)``: the thigh's new world rotation is ``R1 W_thigh``, the shank's ``R2 R1 W_shank``
    (``R1``, ``R2``: ``(F, 3, 3)``), and the knee's new position. ``reach`` (default ``l1 + l2``) bounds the
    hip-goal distance used. ``swivel`` (F, 3): the direction the knee points, around the hip-ankle axis (default
    the blended knee's offset from that axis; :func:`knee_direction` for one that never flips). A straight old leg
    (a T-pose) has no plane of its own; it takes the plane of the swivel and the hip-ankle axis.
    """
    tv, l1 = _unit(knee - hip)
    _, l2 = _unit(ankle - knee)
    axis_old, _ = _unit(ankle - hip)
    u, d = _unit(goal - hip)
    full = l1 + l2
    top = full if reach is None else np.minimum(np.broadcast_to(reach, full.shape), full)
    d = np.clip(d, np.abs(l1 - l2) + 1e-9 * full, top)
    # Swivel: the knee's offset from the hip-ankle axis (or the given one), turned with that axis onto the hip-goal
    # axis.
    perp = _offset(hip, knee, ankle) if swivel is None else swivel
    turn = _min_rotation(axis_old, u)
    p = np.einsum("fij,fj->fi", turn, perp)
    p = p - np.einsum("fi,fi->f", p, u)[:, None] * u
    p, pn = _unit(p)
    bad = pn < 1e-9 * full
    if bad.any():  # a straight blended leg has no swivel: keep the nearest frame's
        good = np.flatnonzero(~bad)
        if good.size:
            near = good[np.clip(np.searchsorted(good, np.flatnonzero(bad)), 0, good.size - 1)]
            p[bad] = p[near]
    cos_a = np.clip((l1 ** 2 + d ** 2 - l2 ** 2) / (2.0 * l1 * d), -1.0, 1.0)
    sin_a = np.sqrt(1.0 - cos_a ** 2)
    knee_new = hip + l1[:, None] * (cos_a[:, None] * u + sin_a[:, None] * p)
    n_old, n_len = _unit(np.cross(tv, axis_old))
    # A straight old leg (a T-pose) has no plane of its own: its normal from the swivel turned back onto the old
    # axis (for a bent leg the two agree: tv = cos axis + sin perp gives tv x axis = sin perp x axis).
    straight = n_len < 1e-6
    if straight.any():
        back = np.einsum("fji,fj->fi", turn[straight], p[straight])
        n_old[straight] = _unit(np.cross(back, axis_old[straight]))[0]
    if swivel is not None:
        # The old leg plane's normal on the side of the given swivel: where it disagrees with the blended knee's (a
        # straight or hyperextended knee, given a forward swivel), the blended plane's normal is turned over, so
        # that R1 keeps the knee's hinge on the thigh (otherwise it turns the thigh half a turn about itself).
        # Flipping keeps the normal perpendicular to both old bones, so R2 stays a turn about the new normal.
        n_sw = np.cross(perp - np.einsum("fi,fi->f", perp, axis_old)[:, None] * axis_old, axis_old)
        n_old = np.where((np.einsum("fi,fi->f", n_old, n_sw) < 0.0)[:, None], -n_old, n_old)
    tv_new, _ = _unit(knee_new - hip)
    # The new plane's normal from the swivel: tv_new x u = sin(alpha) p x u, and p x u stays defined where the leg
    # is straightened to its full length (sin(alpha) = 0: a T-pose frame makes the straightest pose the full leg).
    n_new, _ = _unit(np.cross(p, u))
    R1 = _frames(tv_new, n_new) @ np.swapaxes(_frames(tv, n_old), -1, -2)
    s1, _ = _unit(np.einsum("fij,fj->fi", R1, ankle - knee))
    target = hip + d[:, None] * u
    s_new, _ = _unit(target - knee_new)
    R2 = _frames(s_new, n_new) @ np.swapaxes(_frames(s1, n_new), -1, -2)
    return R1, R2, knee_new


def pelvis_drop(hips: np.ndarray, goals: np.ndarray, reach: np.ndarray, up: np.ndarray) -> np.ndarray:
    """How far (``(F,)``, >= 0) to lower the pelvis along the unit ``up`` so that every leg reaches its goal.

    ``hips``, ``goals``: ``(legs, F, 3)``; ``reach``: ``(legs,)`` or ``(legs, F)``. For a leg with horizontal
    distance ``r`` and height ``z`` from hip to goal, lowering by ``delta`` gives ``(z - delta)^2 + r^2 = reach^2``;
    a goal beyond ``reach`` horizontally lowers the pelvis to the goal's height (the leg then points at it).
    """
    v = hips - goals
    z = np.einsum("lfi,i->lf", v, up)
    r2 = np.einsum("lfi,lfi->lf", v, v) - z ** 2
    R = np.broadcast_to(np.asarray(reach, dtype=np.float64).reshape(len(hips), -1), z.shape)
    delta = z - np.sqrt(np.clip(R ** 2 - r2, 0.0, None))
    return np.clip(delta, 0.0, None).max(axis=0)
