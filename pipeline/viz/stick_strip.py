"""Stick-figure strips: side views of a few poses per clip laid out along the travel (the paper's Figs 6.8-6.11).

Poses come from forward kinematics (bones and End Sites), drawn in the plane of the clip's forward axis and the
up axis, left limbs blue and right limbs vermilion; lengths in metres when the clip's unit is recognised.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.body.kinematics import end_site_positions, forward_kinematics
from pipeline.body.motion import Motion
from pipeline.viz.figure import SIDE_COLOURS, check_motions, display_scales, fit_text, new_figure, save_png

if TYPE_CHECKING:
    from matplotlib.figure import Figure
from pipeline.viz.joints import forward_and_mover, limb_side, up_index


def _bones(motion: Motion, pts: np.ndarray) -> list[tuple[int, int, str]]:
    """Line segments to draw as (from point, to point, side), over the columns of ``pts`` (F, J + E, 3).

    Parent -> child joint links, then joint -> End Site links (End Site columns follow the joints, in
    :func:`~pipeline.body.kinematics.end_site_positions` order). A link whose length changes over the clip by more than
    5% of the figure's height is left out: it is an animated translation, not a bone (Bandai's static
    ``joint_Root`` on the floor and its 6-channel ``Hips`` would otherwise be joined by a line sweeping across the
    strip).
    """
    sk = motion.skeleton
    nj = len(sk)
    links = []
    for j, joint in enumerate(sk.joints):
        if joint.parent >= 0:
            side = limb_side(joint.name)
            if side == "centre":
                side = limb_side(sk.joints[joint.parent].name)
            links.append((joint.parent, j, side))
    col = nj
    for j, joint in enumerate(sk.joints):
        for _ in joint.end_sites:
            links.append((j, col, limb_side(joint.name)))
            col += 1
    if not links:
        return []
    height = float(np.ptp(pts[..., :].reshape(-1, 3), axis=0).max()) if pts.size else 0.0
    a = np.array([lk[0] for lk in links])
    b = np.array([lk[1] for lk in links])
    length = np.linalg.norm(pts[:, b] - pts[:, a], axis=-1)  # (F, links)
    rigid = np.ptp(length, axis=0) <= 0.05 * max(height, 1e-12)
    return [lk for lk, ok in zip(links, rigid, strict=True) if ok]


def plot_stick_strip(path: str | Path, motions: Mapping[str, Motion], *, dpi: float = 100, **kw) -> Path:
    """One row of side-view stick figures per motion (the paper's Figs 6.8-6.11), written as a PNG.

    Each row shows ``n_poses`` frames evenly spaced over the clip (first and last included), drawn from
    :func:`~pipeline.body.kinematics.forward_kinematics` (parent -> child bones, End Sites included) in the plane of
    the clip's forward axis (:func:`forward_axis_of`) and the up axis, each labelled with its time. The x-axis is
    either true distance or none: where every row's poses stand apart at their actual positions along the travel
    (measured from the clip's start) and their time labels do not touch, the poses stand there and the axis is
    the distance in metres (file units when the unit is unknown); otherwise (a clip in place, many poses) the
    poses stand in equal slots, each centred on its own locomotion joint, and the axis has no distance on it.
    Heights are measured from the clip's lowest drawn point. All rows share one scale (equal aspect, same box,
    same data range). Left limbs are blue, right limbs vermilion (:func:`limb_side`).

    Parameters
    ----------
    path : str or Path
    motions : dict name -> Motion
        Row label -> clip (e.g. ``{"A": a, "B": b, "elastic-landmarks tau=0.5": out}``).
    n_poses : int >= 1
    up_axis : "X", "Y" or "Z"
    title : str, optional
    min_gap : float, optional
        Smallest forward distance between consecutive poses for the true-distance layout, in the display unit;
        default 0.35 of the tallest clip's height.
    layout : "auto", "distance" or "slots"
        Force one layout (``"distance"`` still falls back to slots where poses would overlap).
    figsize_in : (width, height), optional
        Default: 12 inches wide, rows as tall as equal aspect needs (1 to 4 inches each).
    dpi : float

    Returns
    -------
    Path
    """
    return save_png(stick_strip_figure(motions, dpi=dpi, **kw), path, dpi)


def stick_strip_figure(
    motions: Mapping[str, Motion],
    *,
    n_poses: int = 8,
    up_axis: str = "Y",
    title: str | None = None,
    min_gap: float | None = None,
    layout: str = "auto",
    figsize_in: tuple[float, float] | None = None,
    dpi: float = 100,
) -> Figure:
    """The figure of :func:`plot_stick_strip`, not yet written; ``fig.strip_layout`` says which layout it has
    (``"distance"`` or ``"slots"``)."""
    check_motions(motions, "plot_stick_strip")
    if int(n_poses) != n_poses or n_poses < 1:
        raise ValueError(f"plot_stick_strip: n_poses must be a positive integer, got {n_poses!r}")
    if layout not in ("auto", "distance", "slots"):
        raise ValueError(f"plot_stick_strip: layout must be 'auto', 'distance' or 'slots', got {layout!r}")
    n_poses = int(n_poses)
    ax_up = up_index(up_axis)
    unit, scale = display_scales(motions)

    rows = []
    for name, m in motions.items():
        pose = forward_kinematics(m)
        pts = np.concatenate([pose.positions, end_site_positions(m, pose)], axis=1) * scale[name]  # (F, J+E, 3)
        fwd, mover = forward_and_mover(pose.positions, ax_up)
        frames = np.unique(np.round(np.linspace(0, m.n_frames - 1, n_poses)).astype(int))
        # Forward coordinate from the locomotion joint's start; height from the clip's lowest point, so that
        # clips placed differently in their files line up in the strip.
        x0 = float(pts[0, mover] @ fwd)
        x = pts[frames] @ fwd - x0
        y = pts[frames][:, :, ax_up] - float(pts[:, :, ax_up].min())
        travel = pts[frames, mover] @ fwd - x0
        rows.append((name, m, frames, x, y, travel, _bones(m, pts)))
    body = max(max(float(np.ptp(r[4])) for r in rows), 1e-9)
    gap = 0.35 * body if min_gap is None else float(min_gap)
    apart = all(float(np.diff(r[5]).min()) >= gap for r in rows if r[2].size > 1)
    if layout != "slots" and apart:
        fig = _draw(rows, "distance", body, unit, n_poses, title, figsize_in, dpi)
        if layout == "distance" or not _labels_overlap(fig):
            return fig
    return _draw(rows, "slots", body, unit, n_poses, title, figsize_in, dpi)


def _labels_overlap(fig: Figure) -> bool:
    """Whether two time labels of a row touch (drawn extents, in pixels)."""
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]  # the Agg canvas new_figure makes
    fig.draw_without_rendering()
    for ax in fig.axes:
        boxes = sorted((t.get_window_extent(renderer) for t in ax.texts), key=lambda b: b.x0)
        if any(b.x0 < a.x1 + 2 for a, b in zip(boxes, boxes[1:], strict=False)):
            return True
    return False


def _draw(rows: list, layout: str, body: float, unit: str, n_poses: int, title: str | None,
          figsize_in: tuple[float, float] | None, dpi: float) -> Figure:
    """Draw the strip in one layout: ``"distance"`` (poses where they stand along the travel) or ``"slots"``."""
    from matplotlib.ticker import MaxNLocator

    placed = []
    if layout == "distance":
        for name, m, frames, x, y, _travel, segs in rows:
            placed.append((name, m, frames, x, y, segs))
    else:
        # Each pose centred on its locomotion joint, in slots as wide as the widest pose plus a margin.
        rel = [(r, r[3] - r[5][:, None]) for r in rows]
        half = max(float(np.abs(xr).max()) for _, xr in rel)
        slot = 2 * half + 0.3 * body
        for (name, m, frames, _x, y, _travel, segs), xr in rel:
            placed.append((name, m, frames, xr + slot * np.arange(len(frames))[:, None], y, segs))
    xmin = min(float(p[3].min()) for p in placed)
    xmax = max(float(p[3].max()) for p in placed)
    ymax = max(float(p[4].max()) for p in placed)
    pad = 0.06 * body

    n_rows = len(placed)
    if figsize_in is None:
        # Equal aspect: a row is as tall as its data's height/length ratio makes it at ~11 inches of plot width.
        row_in = 11.0 * (ymax + pad + 0.14 * body) / (xmax - xmin + 2 * pad)
        figsize_in = (12.0, 1.2 + n_rows * (0.3 + min(max(row_in, 1.0), 4.0)))
    fig = new_figure(figsize_in, dpi)
    fig.strip_layout = layout  # type: ignore[attr-defined]  # read by the tests and the caller
    # Not shared axes but equal limits and equal aspect with adjustable="datalim": every row has the same box
    # and the same data range, so the same scale, and a row fills the width it is given instead of shrinking.
    axes = fig.subplots(n_rows, 1, squeeze=False)[:, 0]
    for ax, (name, m, frames, x, y, segs) in zip(axes, placed, strict=True):
        nj = len(m.skeleton)
        # Dots only on joints that belong to a drawn bone (a static floor-level root would float alone).
        used = sorted({i for a, b, _ in segs for i in (a, b) if i < nj}) or list(range(nj))
        for k in range(len(frames)):
            for a, b, s in segs:
                ax.plot([x[k, a], x[k, b]], [y[k, a], y[k, b]], color=SIDE_COLOURS[s],
                        lw=1.6 if s != "centre" else 1.3, solid_capstyle="round")
            ax.plot(x[k, used], y[k, used], "o", color="0.25", ms=1.6, zorder=3)
            ax.text(float(np.median(x[k, used])), -0.04 * body, f"{frames[k] * m.frame_time_s:.2f} s",
                    ha="center", va="top", fontsize=7, color="0.3", gid="time-label")
        ax.axhline(0.0, color="0.75", lw=0.8, zorder=0)
        ax.set_title(f"{name}: {m.n_frames} frames, {m.duration_s:.2f} s", loc="left", fontsize=9)
        ax.set_ylabel(f"height ({unit})", fontsize=8)
        # The common range as data limits (not fixed limits, which "datalim" would override with a warning).
        ax.update_datalim([(xmin - pad, -0.14 * body), (xmax + pad, ymax + pad)])
        ax.margins(0.0)
        ax.autoscale_view()
        ax.set_aspect("equal", adjustable="datalim")
        ax.tick_params(labelsize=8)
        heights = np.asarray(MaxNLocator(4).tick_values(0.0, ymax))
        ax.set_yticks(heights[(heights >= 0) & (heights <= ymax + pad)])  # no negative heights under the floor
        if layout == "slots":
            ax.set_xticks([])
        elif ax is not axes[-1]:
            ax.tick_params(labelbottom=False)
    if layout == "distance":
        axes[-1].set_xlabel(f"distance along each clip's travel direction from its start ({unit})")
    else:
        axes[-1].set_xlabel("poses in time order, evenly spaced (no distance: the clips' travel is not to scale)")
    axes[0].plot([], [], color=SIDE_COLOURS["left"], label="left limbs")
    axes[0].plot([], [], color=SIDE_COLOURS["right"], label="right limbs")
    fig.legend(loc="outside lower right", fontsize=8, ncols=2, frameon=False)
    fig.suptitle(fit_text(title or f"Stick figures, side view, {n_poses} poses per clip", figsize_in[0], 12.0))
    return fig
