"""The elastic Karcher mean with landmarks of a folder of clips (``elastic-mocap mean``; docs/design.md section 10).

Modules: :mod:`~pipeline.mean.clipset` (the clips, the skeleton check, the starting clip, the curves),
:mod:`~pipeline.mean.align_unit` (one clip aligned to the estimate: the executors' work unit),
:mod:`~pipeline.mean.average` (SRV, warp and root-motion averages), :mod:`~pipeline.mean.estimate` (the estimate
as curve and motion), :mod:`~pipeline.mean.karcher` (the iteration), :mod:`~pipeline.mean.job` (:func:`mean_clips`)
and :mod:`~pipeline.mean.outputs` (the mean's files and the per-clip summary).
"""

from pipeline.mean.clipset import MeanError
from pipeline.mean.job import MeanResult, mean_clips

__all__ = ["MeanError", "MeanResult", "mean_clips"]
