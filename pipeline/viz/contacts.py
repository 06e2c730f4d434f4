"""Contacts, the figure of ``elastic-mocap contacts --plot``: both feet's height and speed with the intervals."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.body.semantics import SIDES
from pipeline.contacts.detect import FootContacts

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["contacts_figure", "plot_contacts"]

#: Line colours of the foot joints (the toe, the ankle), the same on both feet.
JOINT_COLOURS = {"toe": "#0072B2", "ankle": "#E69F00"}


def _roles(c: FootContacts, side: str) -> list[str]:
    """``"toe"`` or ``"ankle"`` for each column of ``c.heights[side]`` (:attr:`FootContacts.joints` order)."""
    return ["toe" if j == c.legs.toe[side] else "ankle" for j in c.joints[side]]


def contacts_figure(c: FootContacts, title: str = "", joint_names: Sequence[str] | None = None) -> Figure:
    """The figure of :func:`plot_contacts`, not yet written."""
    from pipeline.viz.figure import fit_text, new_figure

    t = np.arange(len(c.planted[SIDES[0]])) * c.frame_time_s
    fig = new_figure((12, 6.4), 100)
    axes = fig.subplots(2, 2, sharex=True)
    opts = c.options
    for col, s in enumerate(SIDES):
        for row, (sig, label, thr) in enumerate((
                (c.heights[s], "height above ground (leg lengths)", opts.height_on_leg),
                (c.speeds[s], "horizontal speed (leg lengths / s)", opts.speed_on_leg_s))):
            ax = axes[row, col]
            for k, role in enumerate(_roles(c, s)):
                j = c.joints[s][k]
                who = f" ({joint_names[j]})" if joint_names is not None else ""
                ax.plot(t, sig[:, k] / c.leg_length, lw=1, color=JOINT_COLOURS[role], label=f"{role}{who}")
            ax.axhline(thr, color="0.35", ls="--", lw=0.8, label="threshold to plant (height, speed)")
            for k, (a, b) in enumerate(c.intervals(s)):
                ax.axvspan(a * c.frame_time_s, b * c.frame_time_s, color="tab:green", alpha=0.2, lw=0,
                           label="planted (shaded)" if k == 0 else None)
            ax.set_ylabel(label, fontsize=8)
            if row == 0:
                ax.set_title(f"{s} foot", fontsize=9)
            else:
                ax.tick_params(labelbottom=True)
        axes[1, col].set_xlabel("time (s)")
    handles, labels = [], []
    for ax in axes.ravel():  # every joint of both feet, once (names differ per side)
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 4), fontsize=8, frameon=False)
    fig.suptitle(fit_text(title or "contacts (shaded: planted)", 12.0, 12.0))
    return fig


def plot_contacts(c: FootContacts, path: str | Path, title: str = "",
                  joint_names: Sequence[str] | None = None) -> Path:
    """Write a PNG (atomically): per foot, the toe's and ankle's heights above the ground and speeds (leg
    lengths), with the planting thresholds and the planted intervals shaded; a legend below the panels names
    the lines (with the joints' names when ``joint_names``, the skeleton's names, is given)."""
    from pipeline.viz.figure import save_png

    return save_png(contacts_figure(c, title, joint_names), path, 100)
