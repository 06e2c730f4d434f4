"""Stage 3: landmarks, the paper's knee crossings (DESIGN.md section 6), and manual landmark files.

(Work in progress: knee finding.)
"""

from __future__ import annotations

import re

from pipeline.motion import Skeleton

__all__ = ["KNEE_NAME_EXAMPLES", "NoKneesError", "find_knees"]

#: Names the knee finder recognises (examples of its patterns; left side, the right side alike).
KNEE_NAME_EXAMPLES = (
    "LeftKnee", "LeftLeg", "mixamorig:LeftLeg", "LowerLeg_L", "L_Knee", "LeftLowerLeg", "LeftShin",
    "Bip01 L Calf", "shin.L", "knee_left",
)

_PARTS = ("knee", "lowerleg", "lowleg", "shin", "calf", "leg")
_LEFT = re.compile(r"^(?:left|l)(" + "|".join(_PARTS) + r")$|^(" + "|".join(_PARTS) + r")(?:left|l)$")
_RIGHT = re.compile(r"^(?:right|r)(" + "|".join(_PARTS) + r")$|^(" + "|".join(_PARTS) + r")(?:right|r)$")


class NoKneesError(ValueError):
    """No (or only one) knee joint could be found, or a named knee does not exist."""


def _norm(name: str) -> str:
    base = re.split(r"[:|]", name)[-1].lower()
    s = re.sub(r"[^a-z0-9]", "", base)
    # Drop a rig prefix such as 3ds Max's "Bip01" ("Bip01 L Calf" -> "lcalf").
    return re.sub(r"^[a-z]*\d+", "", s)


def _side_match(name: str, pattern: re.Pattern) -> int | None:
    """Rank of the matched part (lower is better: knee before lowerleg ... before leg), None if no match."""
    m = pattern.match(_norm(name))
    if not m:
        return None
    part = m.group(1) or m.group(2)
    return _PARTS.index(part)


def find_knees(skeleton: Skeleton, left: str | None = None, right: str | None = None,
               source: str | None = None) -> tuple[int, int]:
    """Indices of the left and right knee joints.

    Names are compared without namespace (``mixamorig:``), case and separators, and without a rig prefix such as
    ``Bip01``: ``left``/``l`` (or a trailing ``left``/``l``) with ``knee``, ``lowerleg``, ``lowleg``, ``shin``,
    ``calf`` or ``leg`` (``LeftLeg`` is the shin in Mixamo and HumanIK skeletons; ``LeftUpLeg`` is not matched).
    Where several joints match one side, the more specific part wins (``knee`` before ... ``leg``), then the first
    in skeleton order. ``left``/``right`` name the joints explicitly.

    Raises
    ------
    NoKneesError
        Naming the patterns it looked for and the clip's joints.
    """
    clip = source or "clip"
    out = []
    for side, given, pat in (("left", left, _LEFT), ("right", right, _RIGHT)):
        if given is not None:
            try:
                out.append(skeleton.index(given))
            except KeyError:
                raise NoKneesError(f"{clip}: no joint named {given!r} ({side} knee); joints: "
                                   f"{', '.join(skeleton.names)}") from None
            continue
        ranked = [(r, i) for i, j in enumerate(skeleton.joints) if (r := _side_match(j.name, pat)) is not None]
        if not ranked:
            examples = ", ".join(KNEE_NAME_EXAMPLES)
            raise NoKneesError(
                f"{clip}: no {side} knee joint found (looked for names like {examples}, and the right-side "
                f"equivalents); joints: {', '.join(skeleton.names)}; name the knees with left_knee/right_knee"
            )
        out.append(min(ranked)[1])
    if out[0] == out[1]:
        raise NoKneesError(f"{clip}: left and right knee are the same joint {skeleton.joints[out[0]].name!r}")
    return out[0], out[1]
