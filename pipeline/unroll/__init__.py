"""Stage 2, unroll: a clip as a curve in R^d and back (docs/design.md section 5).

Modules: :mod:`~pipeline.unroll.curve` (the curve type, Motion <-> JointCurve), :mod:`~pipeline.unroll.euler_filter`
(continuous Euler branches), :mod:`~pipeline.unroll.expmap` (the exp-map chart), :mod:`~pipeline.unroll.root_heading`
(the root's heading split off), :mod:`~pipeline.unroll.pair_lift` (a pair on one channel set and B on A's branches)
and :mod:`~pipeline.unroll.diagnostics` (joint energy shares, joints near gimbal lock).
"""

from pipeline.unroll.curve import JointCurve, UnrollOptions, roll, unroll
from pipeline.unroll.pair_lift import unroll_pair

__all__ = ["JointCurve", "UnrollOptions", "roll", "unroll", "unroll_pair"]
