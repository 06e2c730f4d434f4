"""Stage 3's figure: a clip's knee signal, speed gate and knee-crossing events (``elastic-mocap landmarks
--plot`` with manual landmarks; docs/design.md section 6, "Knee crossings")."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.landmarks import LandmarkResult

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["landmarks_figure", "notes_panel", "other_way_crossings", "plot_landmarks"]

#: Rejected events listed by reason under the panels; the rest are counted.
MAX_NOTES = 12


def other_way_crossings(f: np.ndarray, first_frame: int = 0) -> np.ndarray:
    """Subframe frames where ``f`` changes sign from + to - (the right knee passing the left going forward: the
    crossings of the other direction, never the paper's landmarks), by linear interpolation; NaN frames skipped."""
    f = np.asarray(f, dtype=np.float64)
    out = []
    for i in range(max(first_frame, 0), f.size - 1):
        a, b = f[i], f[i + 1]
        if np.isfinite(a) and np.isfinite(b) and a > 0 >= b:
            out.append(i + a / (a - b))
    return np.asarray(out, dtype=np.float64)


def notes_panel(fig: Figure, ax, lines: list[str], width_in: float, colour: str = "tab:red") -> None:
    """Write ``lines`` (wrapped to the figure's width, never cut) into ``ax``, an empty panel under the plots."""
    from pipeline.viz.figure import fit_text

    ax.set_axis_off()
    if lines:
        ax.text(0.0, 1.0, "\n".join(fit_text(x, width_in, 7.0) for x in lines), transform=ax.transAxes, va="top",
                ha="left", fontsize=7, color=colour)


def _note_lines(rejected) -> list[str]:
    lines = [f"{k + 1}: {r.time_s:.3f} s (frame {r.frame:.2f}) {r.reason}" for k, r in enumerate(rejected[:MAX_NOTES])]
    if len(rejected) > MAX_NOTES:
        lines.append(f"... and {len(rejected) - MAX_NOTES} more")
    return lines


def number_events(ax, times_s, colour: str, first: int = 1) -> None:
    """Number events ``first, first + 1, ...`` just inside the top of ``ax`` at their times (x in data, y in axes
    coordinates); the labels carry the gid ``"event-number"``."""
    tr = ax.get_xaxis_transform()
    for k, x in enumerate(times_s):
        ax.text(float(x), 0.98, f"{k + first}", transform=tr, ha="center", va="top", fontsize=7, color=colour,
                fontweight="bold", bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8},
                gid="event-number")


def landmarks_figure(result: LandmarkResult, title: str | None = None) -> Figure:
    """The figure of :func:`plot_landmarks`, not yet written."""
    from pipeline.viz.figure import fit_text, new_figure

    dt = result.frame_time_s
    t = np.arange(result.n_frames) * dt
    leg = result.leg_length if result.leg_length and math.isfinite(result.leg_length) else 1.0
    n_rej = len(result.rejected)
    notes = _note_lines(result.rejected)
    n_lines = sum(fit_text(x, 10.0, 7.0).count("\n") + 1 for x in notes)
    fig = new_figure((10.0, 5.5 + 0.13 * n_lines), 110)
    ratios = [2.0, 1.0] + ([0.04 + 0.042 * n_lines] if notes else [])
    axes = fig.subplots(len(ratios), 1, height_ratios=ratios)
    ax1, ax2 = axes[0], axes[1]
    ax2.sharex(ax1)
    ax1.tick_params(labelbottom=False)
    f = result.f / leg if result.f.size else result.f
    signals = bool(np.any(np.isfinite(f)))  # manual landmarks come without the knee signal and the gate
    if signals:
        ax1.plot(t, f, color="0.2", lw=1.2, label="f = <knee L - knee R, forward> / leg")
        hyst = float(result.options.get("hysteresis_leg", 0.02))
        ax1.axhspan(-hyst, hyst, color="tab:orange", alpha=0.15, label=f"hysteresis +-{hyst:g}")
    else:
        for ax in (ax1, ax2):
            ax.text(0.5, 0.5, f"no knee signal: {result.method} landmarks", transform=ax.transAxes, ha="center",
                    va="center", fontsize=9, color="0.4")
    ax1.axhline(0, color="0.5", lw=0.6)
    for k, e in enumerate(result.events_s):
        ax1.axvline(e, color="tab:green", lw=1.0, alpha=0.8,
                    label=f"kept event, numbered ({result.n_events})" if k == 0 else None)
        ax2.axvline(e, color="tab:green", lw=1.0, alpha=0.5)
    other = other_way_crossings(result.f, result.first_frame) * dt if signals else np.zeros(0)
    if other.size:
        ax1.plot(other, np.zeros(other.size), "o", mfc="white", mec="tab:purple", ms=6, mew=1.4,
                 label=f"other direction (right knee passes left; {other.size})", gid="other-direction")
    for k, r in enumerate(result.rejected):
        ax1.plot([r.time_s], [0.0], "x", color="tab:red", ms=8, mew=2, label="rejected, numbered" if k == 0 else None)
        ax1.annotate(str(k + 1), (r.time_s, 0.0), textcoords="offset points", xytext=(3, 6 + 9 * (k % 2)),
                     color="tab:red", fontsize=8)
    ax1.set_xlim(float(t[0]) if t.size else 0.0, float(t[-1]) if t.size > 1 else 1.0)
    number_events(ax1, result.events_s, "tab:green")
    ax1.set_ylabel("leg lengths")
    ax1.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)  # beside, off the data
    name = Path(result.source).name if result.source else "clip"
    what = f"knee crossing(s), {n_rej} rejected (knees {', '.join(result.knees)})" if signals else \
        f"{result.method} landmark(s)"
    ax1.set_title(fit_text(title or f"{name}: {result.n_events} {what}", 10.0, 10.0), fontsize=10)
    sp = result.speed / leg
    if signals:
        ax2.plot(t, sp, color="tab:blue", lw=1.2, label=f"speed of {result.locomotion_joint or '-'}")
        thr = float(result.options.get("min_speed_leg_per_s", 0.1))
        ax2.axhline(thr, color="tab:blue", ls="--", lw=0.8, label=f"gate {thr:g} leg/s")
    closed = ~np.asarray(result.gate, dtype=bool)
    if signals and closed.any() and t.size:
        top = float(np.nanmax(sp)) if np.any(np.isfinite(sp)) else 1.0
        ax2.fill_between(t, 0, max(top, thr) * 1.05, where=closed, color="0.6", alpha=0.3, step="mid",
                         label="gate closed")
    ax2.set_ylabel("leg lengths / s")
    ax2.set_xlabel("time (s)")
    if signals:
        ax2.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    if notes:
        notes_panel(fig, axes[2], ["rejected:"] + notes, 10.0)
    return fig


def plot_landmarks(result: LandmarkResult, path: str | Path, title: str | None = None) -> Path:
    """PNG of a clip's knee signal, speed gate and events (kept and rejected); written atomically.

    Top: ``f`` in leg lengths with the +-hysteresis band, kept events (green lines, numbered 1..n along the top),
    the crossings of the other direction (``f`` from + to -: the right knee passing the left; open circles) and
    rejected candidates (red crosses, numbered; the reasons are listed, wrapped, under the panels). Bottom: the
    locomotion joint's speed in leg lengths per second, the gate threshold, and the frames where the gate is
    closed (grey). Legends stand beside the panels, off the data.
    """
    from pipeline.viz.figure import save_png

    return save_png(landmarks_figure(result, title), path, 110)
