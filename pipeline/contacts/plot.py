"""Contacts, the figure of ``elastic-mocap contacts --plot``: both feet's height and speed with the intervals."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.body import SIDES
from pipeline.contacts.detect import FootContacts

__all__ = ["plot_contacts"]


def plot_contacts(c: FootContacts, path: str | Path, title: str = "") -> Path:
    """Write a PNG: per foot, joint heights above the ground and speeds (leg lengths), planted intervals shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.arange(len(c.planted[SIDES[0]])) * c.frame_time_s
    fig, axes = plt.subplots(2, 2, figsize=(12, 6), sharex=True)
    for col, s in enumerate(SIDES):
        for row, (sig, label) in enumerate(((c.heights[s], "height above ground (leg lengths)"),
                                             (c.speeds[s], "horizontal speed (leg lengths / s)"))):
            ax = axes[row, col]
            ax.plot(t, sig / c.leg_length, lw=1)
            for a, b in c.intervals(s):
                ax.axvspan(a * c.frame_time_s, b * c.frame_time_s, color="tab:green", alpha=0.2, lw=0)
            ax.set_ylabel(label, fontsize=8)
            ax.set_title(f"{s} foot" if row == 0 else "", fontsize=9)
        axes[1, col].set_xlabel("time (s)")
    fig.suptitle(title or "contacts (shaded: planted)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)
