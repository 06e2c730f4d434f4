"""Foot trajectories: each foot's height over time and its path seen from above, one row per clip.

Height is measured above the clip's ground level as in docs/design.md section 6's contact metric (5th percentile of
the lower foot); the top view is in the clip's own travel frame. Lengths in metres when the unit is recognised.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.body.kinematics import forward_kinematics
from pipeline.body.motion import Motion
from pipeline.viz.figure import SIDE_COLOURS, check_motions, display_scales, fit_text, new_figure, save_png

if TYPE_CHECKING:
    from matplotlib.figure import Figure
from pipeline.viz.joints import find_feet, forward_and_mover, up_index


def plot_foot_trajectories(path: str | Path, motions: Mapping[str, Motion], *, dpi: float = 100, **kw) -> Path:
    """Write :func:`foot_trajectories_figure` as a PNG (atomically); the keywords are its own."""
    return save_png(foot_trajectories_figure(motions, dpi=dpi, **kw), path, dpi)


def foot_trajectories_figure(
    motions: Mapping[str, Motion],
    *,
    up_axis: str = "Y",
    foot_names: Mapping[str, str] | Sequence[str] | None = None,
    contact_threshold: float | None = None,
    title: str | None = None,
    figsize_in: tuple[float, float] | None = None,
    dpi: float = 100,
) -> Figure:
    """Left and right foot: height over time and horizontal path seen from above, one row per motion.

    The foot is the toe joint, else the ankle (:func:`find_feet`). Height is measured above the clip's ground
    level, the 5th percentile of the lower foot's height (as in docs/design.md section 6's contact metric). The top
    view is in the clip's own travel frame: forward (:func:`forward_axis_of`) against lateral (``up x forward``,
    positive to the figure's left), both from the root's start. Rows share their axes so clips compare at a
    glance. With ``contact_threshold`` a dashed line marks the contact height, and samples below it are drawn as
    dots in the top view (a foot that slides shows as a smear of dots instead of a single spot).

    Each row's clip is named over its first panel; what each column shows is said once, over the top row.

    Parameters
    ----------
    motions : dict name -> Motion
    up_axis : "X", "Y" or "Z"
    foot_names : {"left": name, "right": name} or (left, right), optional
        Joint names, the same in every clip; default by name patterns (:data:`FOOT_NAME_PATTERNS`).
    contact_threshold : float, optional
        Contact height in the display unit (metres when the unit is recognised).
    title : str, optional
    figsize_in, dpi
        Default size: 11 inches wide, 2.6 inches per row.

    Returns
    -------
    Figure
    """
    check_motions(motions, "plot_foot_trajectories")
    ax_up = up_index(up_axis)
    if contact_threshold is not None and not math.isfinite(contact_threshold):
        raise ValueError(f"contact_threshold must be finite, got {contact_threshold!r}")
    unit, scale = display_scales(motions)
    rows = [_foot_row(m, foot_names, ax_up, scale[name]) for name, m in motions.items()]
    n_rows = len(rows)
    if figsize_in is None:
        figsize_in = (11.0, 0.8 + 2.6 * n_rows)
    fig = new_figure(figsize_in, dpi)
    axes = fig.subplots(n_rows, 2, squeeze=False, width_ratios=(1.0, 1.25))
    for r in range(1, n_rows):
        axes[r, 0].sharex(axes[0, 0])
        axes[r, 0].sharey(axes[0, 0])
        axes[r, 1].sharex(axes[0, 1])
        axes[r, 1].sharey(axes[0, 1])
    for r, (name, (t, data, _)) in enumerate(zip(motions, rows, strict=True)):
        _draw_row(axes[r], name, t, data, contact_threshold, unit, first=r == 0, last=r == n_rows - 1,
                  width_in=figsize_in[0])
    # One legend for the figure, below the panels: the colours mean the same in every row.
    h0, l0 = axes[0, 0].get_legend_handles_labels()
    h1, l1 = axes[0, 1].get_legend_handles_labels()
    fig.legend(h0 + h1, l0 + l1, loc="outside lower center", ncols=min(len(l0 + l1), 5), fontsize=8,
               frameon=False)
    jnames = rows[0][2]
    feet_label = f"{jnames['left']} / {jnames['right']}"
    columns = f"left: foot height above the ground ({feet_label}); right: foot paths seen from above"
    fig.suptitle(fit_text(f"{title or 'Foot trajectories'}\n{columns}", figsize_in[0], 12.0))
    return fig


_FootData = dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]


def _foot_row(m: Motion, foot_names: Mapping[str, str] | Sequence[str] | None, ax_up: int,
              scale: float) -> tuple[np.ndarray, _FootData, dict[str, str]]:
    """One clip's times (s), each foot's (height above the ground, forward, lateral) in display units and the feet's
    joint names: ground the 5th percentile of the lower foot, forward and lateral from the root's start."""
    up_vec = np.zeros(3)
    up_vec[ax_up] = 1.0
    feet = find_feet(m, foot_names)
    pos = forward_kinematics(m).positions * scale
    fwd, mover = forward_and_mover(pos, ax_up)
    lat = np.cross(up_vec, fwd)
    start = pos[0, mover]
    h = {s: pos[:, j, ax_up] for s, j in feet.items()}
    ground = float(np.percentile(np.minimum(h["left"], h["right"]), 5.0))
    t = np.arange(m.n_frames) * m.frame_time_s
    data = {s: (h[s] - ground, (pos[:, j] - start) @ fwd, (pos[:, j] - start) @ lat) for s, j in feet.items()}
    return t, data, {s: m.skeleton.names[j] for s, j in feet.items()}


def _draw_row(axes: np.ndarray, name: str, t: np.ndarray, data: _FootData, contact_threshold: float | None,
              unit: str, *, first: bool, last: bool, width_in: float) -> None:
    """One clip's row: its feet's heights over time (left panel) and paths from above (right panel); the legend's
    labels on the first row only, the axes' names on the last."""
    ah, at = axes
    for s in ("left", "right"):
        hh, f, l_ = data[s]
        ah.plot(t, hh, color=SIDE_COLOURS[s], lw=1.3, label=f"{s} foot")
        at.plot(f, l_, color=SIDE_COLOURS[s], lw=1.0)
        if contact_threshold is not None:
            c = hh < contact_threshold
            at.plot(f[c], l_[c], "o", color=SIDE_COLOURS[s], ms=2.5, alpha=0.6,
                    label=f"{s} foot in contact" if first else None)
    if contact_threshold is not None:
        ah.axhline(contact_threshold, color="0.3", ls="--", lw=0.9,
                   label=f"contact threshold {contact_threshold:.3g} {unit}" if first else None)
    ah.axhline(0.0, color="0.75", lw=0.8, zorder=0)
    # The clip's name once per row, over its first panel; what each column shows, once, under the suptitle
    # (titles per panel ran into each other with long names).
    ah.set_title(fit_text(name, width_in * 0.45, 9.0), loc="left", fontsize=9, fontweight="bold")
    ah.set_ylabel(f"height ({unit})", fontsize=9)
    at.set_ylabel(f"lateral ({unit}), + = left", fontsize=9)
    ah.grid(True, color="0.92", lw=0.6)
    at.grid(True, color="0.92", lw=0.6)
    if last:
        ah.set_xlabel("time (s)")
        at.set_xlabel(f"forward, along the travel ({unit})")
