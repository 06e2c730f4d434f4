"""Diagnostics of a clip's joint-space curve for ``inspect`` and the match results (docs/design.md section 5, "Channels
and branches"): each joint's share of ||q||^2 of the curve's SRV (eq. 2.2; :func:`joint_energy_shares`) and the
joints whose middle Euler angle comes near gimbal lock (:func:`near_gimbal_lock`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from pipeline.body.motion import Motion
from pipeline.unroll.curve import JointCurve, rotation_columns
from pipeline.unroll.euler_filter import is_tait_bryan

__all__ = ["GimbalLock", "joint_energy_shares", "near_gimbal_lock"]



def joint_energy_shares(curve: JointCurve, which: Literal["matching", "values"] = "matching") -> dict[str, float]:
    """Each joint's share of ||q||^2, the squared SRV norm of the curve (docs/design.md eq. 2.2).

    With ``t_k = k / (n - 1)``, ``h = 1 / (n - 1)``, ``v_k = (c_{k+1} - c_k) / h`` and ``q_k = v_k / sqrt|v_k|``,
    ``||q||^2 = sum_k h |v_k|`` splits over columns as ``h sum_k v_kc^2 / |v_k|``; a joint's share is the sum of
    its columns' parts over the total (shares add up to 1; all 0 for a still curve).
    """
    c = curve.matching_values if which == "matching" else curve.values
    out = {curve.skeleton.joints[j].name: 0.0 for j in curve.joints}
    if c.shape[0] < 2 or c.shape[1] == 0:
        return out
    h = 1.0 / (c.shape[0] - 1)
    v = np.diff(c, axis=0) / h
    speed = np.linalg.norm(v, axis=1)
    moving = speed > 0
    per_col = h * np.sum(v[moving] ** 2 / speed[moving, None], axis=0)
    total = float(per_col.sum())
    for i, col in enumerate(curve.columns):
        out[col.name] += float(per_col[i])
    if total > 0:
        out = {k: val / total for k, val in out.items()}
    return out


@dataclass(frozen=True)
class GimbalLock:
    """A joint whose middle Euler angle comes near gimbal lock.

    Attributes
    ----------
    joint : str
    order : str
    min_margin_deg : float
        Smallest distance of the middle angle from the lock (+-90 degrees for Tait-Bryan orders, 0 or 180 for
        proper Euler orders), over all frames.
    frames : int
        Number of frames within the margin.
    """

    joint: str
    order: str
    min_margin_deg: float
    frames: int


def _lock_margin(mid_deg: np.ndarray, order: str) -> np.ndarray:
    if is_tait_bryan(order):
        return np.abs(np.mod(mid_deg, 180.0) - 90.0)
    return np.abs(np.mod(mid_deg + 90.0, 180.0) - 90.0)


def near_gimbal_lock(clip: Motion | JointCurve, margin_deg: float = 15.0) -> list[GimbalLock]:
    """Joints whose middle Euler angle comes within ``margin_deg`` of gimbal lock on some frame.

    For a :class:`Motion` the file's angles are checked; for an Euler :class:`JointCurve` the curve's own angles
    (the heading joint's ``R_local``). The distance to the lock does not depend on the branch: ``180 - b`` and
    ``b + 360 k`` are as far from +-90 as ``b``. Sorted by skeleton order.
    """
    out: list[Any] = []
    if isinstance(clip, JointCurve):
        if clip.rotation != "euler":
            return out
        sk = clip.skeleton
        for j in clip.joints:
            cols = clip.joint_columns(j)
            order = sk.joints[j].rotation_order
            if len(cols) != 3 or len(order) != 3:
                continue
            marg = _lock_margin(np.rad2deg(clip.values[:, cols[1]]), order)
            if marg.size and marg.min() < margin_deg:
                out.append(GimbalLock(sk.joints[j].name, order, float(marg.min()), int(np.sum(marg < margin_deg))))
        return out
    sk = clip.skeleton
    for j, joint in enumerate(sk.joints):
        order = joint.rotation_order
        if len(order) != 3 or not (is_tait_bryan(order) or order[0] == order[2]):
            continue
        mid = clip.values[:, rotation_columns(sk, j)[1]]
        marg = _lock_margin(mid, order)
        if marg.size and marg.min() < margin_deg:
            out.append(GimbalLock(joint.name, order, float(marg.min()), int(np.sum(marg < margin_deg))))
    return out
