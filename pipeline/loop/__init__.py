"""Walk cycles that loop without a seam (docs/design.md section 10, "Cycles"; issue #19).

:mod:`.cycle` chooses the gait cycle(s) between same-side knee crossings, :mod:`.closing` closes the joint-angle
curve by the projection onto closed curves in SRV space, :mod:`.root_motion` makes the root travel or stay in place,
:mod:`.assemble` rolls the cycle back to a motion (once or repeated), :mod:`.seam` measures the seam and the
feet, :mod:`.feet` pins the planted feet through the seam, :mod:`.job` runs them as ``elastic-mocap loop`` and
:mod:`.outputs` writes its files.

>>> from pipeline.loop import loop_job, write_loop_outputs
>>> out = loop_job("walk.bvh", root="in-place")                    # doctest: +SKIP
>>> write_loop_outputs(out, "cycle.bvh", usd_path="cycle.usda")    # doctest: +SKIP
"""

from pipeline.loop.cycle import CycleSpan, NoCycleError
from pipeline.loop.job import LoopResult, loop_clip, loop_job
from pipeline.loop.outputs import LoopOutput, write_loop_outputs

__all__ = ["CycleSpan", "LoopOutput", "LoopResult", "NoCycleError", "loop_clip", "loop_job", "write_loop_outputs"]
