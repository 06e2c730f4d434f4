"""Walk cycles that loop without a seam (docs/design.md section 10, "Cycles"; issue #19).

:mod:`.cycle` chooses the gait cycle(s) between same-side knee crossings, :mod:`.closing` closes the joint-angle
curve by the projection onto closed curves in SRV space, :mod:`.root_motion` makes the root travel or stay in place,
:mod:`.assemble` rolls the cycle back to a motion (once or repeated), :mod:`.seam` measures the seam and the
feet, and :mod:`.job` runs them as ``elastic-mocap loop``.
"""

from pipeline.loop.cycle import CycleSpan, NoCycleError
from pipeline.loop.job import LoopResult, loop_clip, loop_job

__all__ = ["CycleSpan", "LoopResult", "NoCycleError", "loop_clip", "loop_job"]
