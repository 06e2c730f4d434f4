"""Figures a person can look at: warps, stick-figure strips, foot trajectories, metric grids, signals.

Every ``plot_*`` function takes data (Motions, arrays), draws one figure and writes it as a PNG **atomically**
(:func:`pipeline.io.atomic.write_bytes_atomic`: a reader never sees half a file), byte-identical for identical data
and exactly ``figsize_in * dpi`` pixels (:mod:`pipeline.viz.figure`); beside it a ``*_figure`` function returns
the matplotlib Figure unwritten (the tests check its artists: legends off the data, texts inside the figure, titles
apart). Matplotlib is loaded by the first figure drawn, not by importing this package.

Lengths are shown in metres when :func:`pipeline.body.units.guess_unit` recognises the clip's unit, else in file
units (the axis label says which). Times are in seconds. Warps and landmarks use the normalised time of
docs/design.md section 4 (``t in [0, 1]`` over a clip, ``phi`` maps A's time to B's time) and are drawn in seconds.

Modules, one figure (or one shared job) each:

- :mod:`~pipeline.viz.warp`: :func:`plot_warp`, a warp with its landmarks, naming its method;
- :mod:`~pipeline.viz.retime_warp`: :func:`plot_retime_warp`, ``retime --plot``: the warp against the identity and
  B's speed ratio with the ``max_speed_ratio`` limits;
- :mod:`~pipeline.viz.stick_strip`: :func:`plot_stick_strip`, side-view stick figures along the travel;
- :mod:`~pipeline.viz.foot_trajectories`: :func:`plot_foot_trajectories`, foot heights and paths from above;
- :mod:`~pipeline.viz.comparison_grid`: :func:`plot_comparison_grid`, the metrics per method and tau;
- :mod:`~pipeline.viz.signal`: :func:`plot_signal`, a time series with events;
- :mod:`~pipeline.viz.joints`: which joints are feet, which side a limb is on, the travel direction;
- :mod:`~pipeline.viz.figure`: the figure, its PNG bytes and the colours, shared by all.
"""

from pipeline.viz.comparison_grid import plot_comparison_grid
from pipeline.viz.figure import SIDE_COLOURS
from pipeline.viz.foot_trajectories import plot_foot_trajectories
from pipeline.viz.joints import FOOT_NAME_PATTERNS, find_feet, forward_axis_of, limb_side
from pipeline.viz.retime_warp import plot_retime_warp
from pipeline.viz.signal import plot_signal
from pipeline.viz.stick_strip import plot_stick_strip
from pipeline.viz.warp import plot_warp

__all__ = [
    "FOOT_NAME_PATTERNS",
    "SIDE_COLOURS",
    "find_feet",
    "forward_axis_of",
    "limb_side",
    "plot_comparison_grid",
    "plot_foot_trajectories",
    "plot_retime_warp",
    "plot_signal",
    "plot_stick_strip",
    "plot_warp",
]
