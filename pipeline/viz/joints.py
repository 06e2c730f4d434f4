"""Which joints a figure draws how: the side of a limb, the feet, the up axis, the travel direction.

Name rules for the figures (:func:`limb_side`, :func:`find_feet` with :data:`FOOT_NAME_PATTERNS`) and the
clip's principal horizontal travel direction with the joint that carries it (:func:`forward_axis_of`), the
frame in which stick figures and foot paths are laid out. Nothing here draws.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

import numpy as np

from pipeline.body.kinematics import forward_kinematics
from pipeline.body.motion import Motion
from pipeline.errors import InputError

_UP = {"X": 0, "Y": 1, "Z": 2}

#: Foot joint spellings per side, in order of preference (toe before ankle: the toe is what touches the ground
#: last, and docs/design.md section 6 measures contact at "toe or ankle"). Matched on the name after any ``prefix:``,
#: case-insensitively, ignoring ``_``, spaces and ``-``.
FOOT_NAME_PATTERNS = {
    "left": ("LeftToeBase", "LeftToe", "Toes_L", "Toe_L", "L_Toe", "LeftFoot", "LeftAnkle", "Foot_L", "L_Foot",
             "Ankle_L", "L_Ankle"),
    "right": ("RightToeBase", "RightToe", "Toes_R", "Toe_R", "R_Toe", "RightFoot", "RightAnkle", "Foot_R",
              "R_Foot", "Ankle_R", "R_Ankle"),
}


def up_index(up_axis: str) -> int:
    """Coordinate index (0, 1, 2) of the up axis ``"X"``, ``"Y"`` or ``"Z"`` (any case)."""
    try:
        return _UP[up_axis.upper()]
    except (KeyError, AttributeError):
        raise ValueError(f"up_axis must be 'X', 'Y' or 'Z', got {up_axis!r}") from None


def _norm_name(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.rsplit(":", 1)[-1].lower())


def limb_side(name: str) -> str:
    """``"left"``, ``"right"`` or ``"centre"`` from a joint name.

    Left: the name (after any ``prefix:``) contains ``Left``, starts with ``L_``/``L `` or ends with ``_L``/`` L``,
    or has a `` L `` word (``Bip01 L Thigh``); right likewise with ``Right``/``R``.
    """
    n = name.rsplit(":", 1)[-1]
    low = n.lower()
    for side, word, letter in (("left", "left", "L"), ("right", "right", "R")):
        if word in low:
            return side
        if re.search(rf"(^|[ _.\-]){letter}([ _.\-]|$)", n):
            return side
    return "centre"


def forward_axis_of(motion: Motion, up_axis: str = "Y") -> np.ndarray:
    """Principal horizontal travel direction of a clip, a unit 3-vector with zero up component.

    Takes the first joint (depth first) whose world position moves horizontally (the root, or e.g. Bandai's
    ``Hips`` below a static ``joint_Root``), and returns the first principal axis of its horizontal positions
    (largest-variance direction), signed so that the clip's net displacement along it is positive. A clip that
    does not move horizontally gets the fallback below.

    Parameters
    ----------
    motion : Motion
    up_axis : "X", "Y" or "Z"

    Returns
    -------
    ndarray, shape (3,)
        For ``up_axis="Y"`` the fallback is ``(0, 0, 1)`` (+Z, BVH's usual facing); for Z-up it is ``(0, 1, 0)``;
        for X-up ``(0, 0, 1)``.
    """
    pos = forward_kinematics(motion).positions if motion.n_frames >= 2 else None
    return forward_and_mover(pos, up_index(up_axis))[0]


def forward_and_mover(pos: np.ndarray | None, ax: int) -> tuple[np.ndarray, int]:
    """(forward axis, locomotion joint) from world positions ``(F, J, 3)``; see :func:`forward_axis_of`.

    The locomotion joint is the first joint that moves horizontally, else joint 0.
    """
    fallback = np.zeros(3)
    fallback[2 if ax != 2 else 1] = 1.0
    if pos is None or pos.shape[0] < 2 or pos.shape[1] == 0:
        return fallback, 0
    horiz = [c for c in range(3) if c != ax]
    extent = float(np.ptp(pos[:, :, horiz].reshape(-1, 2), axis=0).max())
    # Relative tolerance: rounding in the FK of a static joint must not count as travel.
    tol = 1e-9 * max(extent, float(np.abs(pos).max()), 1e-12)
    for j in range(pos.shape[1]):
        h = pos[:, j, horiz]
        if float(np.ptp(h, axis=0).max()) <= tol:
            continue
        _, _, vt = np.linalg.svd(h - h.mean(axis=0), full_matrices=False)
        d2 = vt[0]
        if float((h[-1] - h[0]) @ d2) < 0:
            d2 = -d2
        out = np.zeros(3)
        out[horiz] = d2
        return out / np.linalg.norm(out), j
    return fallback, 0


def find_feet(motion: Motion, foot_names: Mapping[str, str] | Sequence[str] | None = None) -> dict[str, int]:
    """Joint index of the left and right foot (toe preferred, else ankle) by :data:`FOOT_NAME_PATTERNS`.

    Parameters
    ----------
    motion : Motion
    foot_names : {"left": name, "right": name} or (left, right), optional
        Explicit joint names; they override the patterns.

    Raises
    ------
    ValueError
        If a foot cannot be found (the message lists the joints and suggests ``foot_names``).
    """
    sk = motion.skeleton
    if foot_names is not None:
        if isinstance(foot_names, Mapping):
            given = {"left": foot_names["left"], "right": foot_names["right"]}
        else:
            left, right = foot_names
            given = {"left": left, "right": right}
        try:
            return {s: sk.index(n) for s, n in given.items()}
        except KeyError as e:
            raise InputError(f"{motion.source or 'clip'}: {e.args[0]}") from None
    names = [_norm_name(n) for n in sk.names]
    out = {}
    for side, patterns in FOOT_NAME_PATTERNS.items():
        for p in patterns:
            want = _norm_name(p)
            if want in names:
                out[side] = names.index(want)
                break
        else:
            raise InputError(
                f"{motion.source or 'clip'}: no {side} foot joint found (tried {', '.join(patterns)}); "
                f"joints are {sk.names}; pass foot_names={{'left': ..., 'right': ...}}"
            )
    return out
