"""A clip's length unit, guessed from its skeleton's height (docs/design.md section 6).

BVH files carry no unit. The metrics (:mod:`pipeline.metrics.clip`), the USD export (``metersPerUnit``), the figures
and the player all need one, so the guess lives with the body, below every one of them.
"""

from __future__ import annotations

import math

from pipeline.body.kinematics import skeleton_height
from pipeline.body.motion import Motion
from pipeline.errors import InputError

__all__ = ["KNOWN_UNITS", "TYPICAL_HEIGHT_M", "guess_unit"]

#: Units a BVH file is commonly written in: name -> metres per unit. "cmu" is the CMU database's unit
#: (CMU mocap FAQ: multiply by (1/0.45) * 2.54 / 100 = 0.056444 to get metres).
KNOWN_UNITS: dict[str, float] = {
    "m": 1.0,
    "cmu": 0.056444,
    "in": 0.0254,
    "cm": 0.01,
    "mm": 0.001,
}

#: Assumed standing height of a captured human, metres: the anchor of :func:`guess_unit`.
TYPICAL_HEIGHT_M = 1.7


def guess_unit(motion: Motion, up_axis: str = "Y") -> tuple[str, float]:
    """Guess the length unit of a clip from its skeleton height: ``(name, meters_per_unit)``.

    The unit chosen is the one of :data:`KNOWN_UNITS` whose implied height ``h * meters_per_unit`` is nearest to
    :data:`TYPICAL_HEIGHT_M` on a log scale, where ``h`` is :func:`pipeline.body.kinematics.skeleton_height` (first
    frame). The resulting bands, in file units: ``h < 7.2`` metres; ``7.2 - 44.9`` CMU units (the CMU skeletons
    are 25-35 units tall); ``44.9 - 106.7`` inches (a 1.5-2 m person is 59-79 in); ``106.7 - 537.6``
    centimetres (150-200 cm); above that millimetres. Give the unit explicitly where a clip is not a human.

    Raises
    ------
    ValueError
        If the skeleton has no vertical extent (a single joint, or everything at one height).
    """
    h = skeleton_height(motion, up_axis=up_axis)
    if not (math.isfinite(h) and h > 0):
        raise InputError(
            f"cannot guess the unit of {motion.source or 'a clip'}: skeleton height is {h}; give the unit explicitly"
        )
    best = min(KNOWN_UNITS.items(), key=lambda kv: abs(math.log(h * kv[1] / TYPICAL_HEIGHT_M)))
    return best[0], best[1]
