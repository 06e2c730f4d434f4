"""Stage 2's Euler filter: each joint's angle triples on continuous branches (docs/design.md section 5, "Channels and
branches").

A rotation has two Euler triples per Tait-Bryan order, ``(a, b, c)`` and its flip ``(a + 180, 180 - b, c + 180)``
(``(a + 180, -b, c + 180)`` for proper Euler orders), each up to multiples of 360 degrees per angle.
:func:`euler_filter` picks, per joint and frame, the candidate nearest the previous frame (what Blender's
``to_euler(order, prev)`` and Maya's Euler filter do), and returns the chosen whole turns and branches, so that
:mod:`pipeline.unroll.curve` can restore the input numbers exactly. Joints with one or two rotation channels are only
unwrapped by 360 degrees (:func:`unwrap_deg`). The retime stage uses the same filter on its slerped rotations.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["euler_filter", "euler_flip", "is_tait_bryan", "to_first_turn", "unwrap_deg"]


def is_tait_bryan(order: str) -> bool:
    """Three distinct axes (``"ZXY"``), as opposed to a proper Euler order (``"ZXZ"``) or fewer axes."""
    return len(order) == 3 and len(set(order)) == 3


def euler_flip(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """The other Euler branch of the same rotations: ``(a + 180, 180 - b, c + 180)`` (degrees, ``(..., 3)``).

    For a Tait-Bryan order ``ijk`` (three distinct axes), ``R_i(pi) R_j(x) = R_j(-x) R_i(pi)`` and
    ``R_i(pi) R_k(pi) = R_j(pm pi)``, so ``R_i(a + pi) R_j(pi - b) R_k(c + pi) = R_i(a) R_j(b) R_k(c)``; for a
    proper Euler order ``iji`` the middle angle is negated instead: ``(a + 180, -b, c + 180)``.
    """
    a = np.asarray(angles_deg, dtype=np.float64)
    order = order.upper()
    if len(order) != 3:
        raise ValueError(f"euler_flip needs a three-axis order, got {order!r}")
    if is_tait_bryan(order):
        mid = 180.0 - a[..., 1]
    elif order[0] == order[2] and order[0] != order[1]:
        mid = -a[..., 1]
    else:
        raise ValueError(f"order {order!r} has no second Euler branch")
    return np.stack([a[..., 0] + 180.0, mid, a[..., 2] + 180.0], axis=-1)


def euler_filter(
    angles_deg: np.ndarray,
    orders: Sequence[str],
    reference_deg: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Euler filter (docs/design.md section 5): each frame's triple on the branch nearest the previous frame.

    For every joint and frame, the candidates are the input triple and its flip (:func:`euler_flip`), each with
    every angle moved by the multiple of 360 degrees nearest the previous filtered frame; the candidate with the
    smaller squared distance wins (ties keep the input branch). Frame 0 is kept as it is, or, with
    ``reference_deg``, chosen the same way relative to that reference.

    Parameters
    ----------
    angles_deg : ndarray (frames, joints, 3)
    orders : sequence of str, one per joint
        Axis orders; a joint whose order has no second branch is only unwrapped by 360 degrees.
    reference_deg : ndarray (joints, 3), optional

    Returns
    -------
    filtered_deg : ndarray (frames, joints, 3)
        ``candidate + 360 k``.
    k : ndarray (frames, joints, 3) of int64
    branch : ndarray (frames, joints) of int8
    """
    a = np.asarray(angles_deg, dtype=np.float64)
    F, J = a.shape[0], a.shape[1]
    flip, flippable = _flipped_candidates(a, orders)
    k = np.zeros(a.shape, dtype=np.int64)
    branch = np.zeros((F, J), dtype=np.int8)
    if F == 0:
        return a.copy(), k, branch
    ref = None if reference_deg is None else np.asarray(reference_deg, dtype=np.float64)
    branch = _branches(a, flip, flippable, ref)
    chosen = np.where(branch[..., None] == 1, flip, a)
    # Whole turns: frame 0 is kept (or put nearest the reference), then each frame takes the multiple of 360 per
    # angle nearest the previous filtered frame, k_f = k_{f-1} + round((c_{f-1} - c_f) / 360).
    k0 = np.zeros((J, 3)) if ref is None else np.round((ref - chosen[0]) / 360.0)
    steps = np.round((chosen[:-1] - chosen[1:]) / 360.0)
    kf = np.empty(a.shape)
    kf[0] = k0
    np.cumsum(steps, axis=0, out=kf[1:])
    kf[1:] += k0
    k = kf.astype(np.int64)
    return chosen + 360.0 * kf, k, branch


def _flipped_candidates(a: np.ndarray, orders: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Every frame's flipped triple (:func:`euler_flip`) at once, and which joints have a second branch (joints
    without one get their own triple: never strictly nearer, so never chosen)."""
    flippable = np.array([len(o) == 3 and (is_tait_bryan(o) or (o[0] == o[2] and o[0] != o[1])) for o in orders])
    proper = np.array([len(o) == 3 and not is_tait_bryan(o) for o in orders])
    flip = a.copy()
    flip[..., 0] += 180.0
    flip[..., 2] += 180.0
    flip[..., 1] = np.where(proper[None, :], -a[..., 1], 180.0 - a[..., 1])
    flip[:, ~flippable] = a[:, ~flippable]
    return flip, flippable


def _wrapped_sq(d: np.ndarray) -> np.ndarray:
    """Squared distance (3, ...) -> (...) after the best whole-turn shift of every angle: the shift that brings a
    candidate nearest the previous frame only depends on the angles modulo 360. (d is a temporary: updated in
    place.)"""
    d -= 360.0 * np.round(d / 360.0)
    d *= d
    return d[0] + d[1] + d[2]


def _branches(a: np.ndarray, flip: np.ndarray, flippable: np.ndarray, ref: np.ndarray | None) -> np.ndarray:
    """The branch (0: the input triple, 1: its flip) per frame and joint, (F, J) int8, each frame's nearest the
    previous frame's choice (ties keep the input branch); frame 0's nearest ``ref`` where given, else 0."""
    F, J = a.shape[0], a.shape[1]
    branch = np.zeros((F, J), dtype=np.int8)
    # Component-major copies (3, F, J): the distances below then sum three contiguous planes, the same
    # additions in the same order as a sum over the last axis of (F, J, 3), about twice as fast.
    cands = (np.moveaxis(a, -1, 0).copy(), np.moveaxis(flip, -1, 0).copy())

    def dist(p: int, q: int) -> np.ndarray:
        """(F - 1, J): candidate q at frame f against candidate p at frame f - 1."""
        return _wrapped_sq(cands[q][:, 1:] - cands[p][:, :-1])

    if ref is not None:
        d0 = [_wrapped_sq(cands[q][:, 0] - np.broadcast_to(ref, (J, 3)).T) for q in (0, 1)]
        branch[0] = (d0[1] < d0[0]) & flippable
    # The branch is a two-state recurrence over frames (ties keep the input branch): branch[f] = after1[f] if
    # branch[f - 1] else after0[f]. Per frame and joint that map is a constant (after0 == after1: the chain
    # restarts there), the identity or a negation, so branch[f] = (value at the last restart r <= f) XOR (parity
    # of the negations in (r, f]): solved for all frames at once with cumulative sums (booleans only, exact).
    if F > 1:
        after0 = (dist(0, 1) < dist(0, 0)) & flippable  # (F - 1, J): the next branch when the previous is 0
        after1 = (dist(1, 1) < dist(1, 0)) & flippable  # ... when it is 1
        restart = np.ones((F, J), dtype=bool)
        restart[1:] = after0 == after1
        start_val = branch.astype(bool)  # frame 0's branch
        start_val[1:] = after0
        negate = np.zeros((F, J), dtype=np.int64)
        negate[1:] = after0 & ~after1
        n_neg = np.cumsum(negate, axis=0)
        last = np.maximum.accumulate(np.where(restart, np.arange(F)[:, None], 0), axis=0)
        cols = np.arange(J)[None, :]
        odd = ((n_neg - n_neg[last, cols]) % 2).astype(bool)
        branch = (start_val[last, cols] ^ odd).astype(np.int8)
    return branch


def unwrap_deg(x: np.ndarray, reference: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per-column 360-degree unwrap of ``(frames, n)`` (for joints with one or two rotation channels)."""
    x = np.asarray(x, dtype=np.float64)
    if x.shape[0] == 0:
        return x.copy(), np.zeros(x.shape, dtype=np.int64)
    # Cumulative nearest multiple: k_f = k_{f-1} + round((x_{f-1} - x_f) / 360) keeps each step within 180.
    steps = np.round((x[:-1] - x[1:]) / 360.0)
    k0 = np.zeros((1, x.shape[1])) if reference is None else np.round((reference - x[0]) / 360.0)[None, :]
    k = np.concatenate([k0, k0 + np.cumsum(steps, axis=0)], axis=0)
    return x + 360.0 * k, k.astype(np.int64)


def to_first_turn(deg: np.ndarray) -> np.ndarray:
    """Shift each column by a multiple of 360 so that its frame 0 lies in (-180, 180]."""
    if deg.shape[0] == 0:
        return deg
    k = np.ceil((deg[0] - 180.0) / 360.0)
    return deg - 360.0 * k[None, :]

