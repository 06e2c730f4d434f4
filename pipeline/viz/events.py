"""Stage 3's figure of every event kind (``elastic-mocap landmarks --plot``; docs/design.md section 6, "Events").

Three panels over the clip's time: the knee signal with the knee crossings of both sides (kept and rejected),
the feet's heights with the clearances (at their peaks and heights; a flight also as a dotted line), and the
heading rate and the speed with turns, starts and stops.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.landmarks.events import ClipEvents
from pipeline.viz.knee_crossings import MAX_NOTES, notes_panel, number_events

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from pipeline.landmarks import RejectedEvent

__all__ = ["events_figure", "plot_events"]

_COLOURS = {"left": "tab:green", "right": "tab:purple", None: "0.3"}


def plot_events(events: ClipEvents, path: str | Path, title: str | None = None) -> Path:
    """PNG of a clip's events of every kind (see the module docstring); written atomically.

    The kept knee crossings are numbered 1..n in time order along the top of the first panel, in their side's
    colour (the left knee passing the right, and the crossings of the other direction, the right knee passing
    the left); rejected crossings are red crosses, numbered, their reasons listed (wrapped, never cut) under the
    panels. Legends stand beside the panels, off the data.
    """
    from pipeline.viz.figure import save_png

    return save_png(events_figure(events, title), path, 110)


def events_figure(events: ClipEvents, title: str | None = None) -> Figure:
    """The figure of :func:`plot_events`, not yet written."""
    from pipeline.viz.figure import fit_text, new_figure

    res = events.knees
    dt = res.frame_time_s
    t = np.arange(res.n_frames) * dt
    leg = res.leg_length if res.leg_length > 0 else 1.0
    rejected = sorted(events.rejected, key=lambda sr: sr[1].frame)
    notes = [f"{k + 1}: {r.time_s:.3f} s (frame {r.frame:.2f}, {side} leads) {r.reason}"
             for k, (side, r) in enumerate(rejected[:MAX_NOTES])]
    if len(rejected) > MAX_NOTES:
        notes.append(f"... and {len(rejected) - MAX_NOTES} more")
    n_lines = sum(fit_text(x, 10.0, 7.0).count("\n") + 1 for x in notes) + (1 if notes else 0)
    fig = new_figure((10.0, 7.5 + 0.13 * n_lines), 110)
    ratios = [2.0, 1.3, 1.3] + ([0.04 + 0.035 * n_lines] if notes else [])
    axes = fig.subplots(len(ratios), 1, height_ratios=ratios)
    ax1, ax2, ax3 = axes[:3]
    for ax in (ax2, ax3):
        ax.sharex(ax1)
    ax1.tick_params(labelbottom=False)
    ax2.tick_params(labelbottom=False)
    _draw_knees(ax1, events, t, leg, [r for _, r in rejected], title)
    _draw_clearances(ax2, events, t)
    _draw_turns_and_speed(ax3, events, t, leg)
    if notes:
        notes_panel(fig, axes[3], ["rejected crossings:"] + notes, 10.0)
    return fig


def _draw_knees(ax1: Axes, events: ClipEvents, t: np.ndarray, leg: float, rejected: list[RejectedEvent],
                title: str | None) -> None:
    """The first panel: the knee signal in leg lengths, the kept crossings of each side (numbered along the top)
    and the rejected ones (red crosses, numbered as in the notes); the title counts every kind."""
    from pipeline.viz.figure import fit_text

    res = events.knees
    ax1.plot(t, res.f / leg, color="0.2", lw=1.1, label="f = <knee L - knee R, forward> / leg")
    ax1.axhline(0, color="0.5", lw=0.6)
    knees = events.of_kind("knee")
    for side, what in (("left", "left knee passes right"), ("right", "other direction: right knee passes left")):
        ts = [e.time_s for e in knees if e.side == side]
        for k, x in enumerate(ts):
            ax1.axvline(x, color=_COLOURS[side], lw=1.0, alpha=0.8,
                        label=f"kept, {what} ({len(ts)})" if k == 0 else None)
    rej = [r.time_s for r in rejected]
    if rej:
        ax1.plot(rej, np.zeros(len(rej)), "x", color="tab:red", ms=7, mew=2, label=f"rejected, numbered ({len(rej)})")
        for k, x in enumerate(rej):
            ax1.annotate(str(k + 1), (x, 0.0), textcoords="offset points", xytext=(3, 6 + 9 * (k % 2)), color="tab:red",
                         fontsize=8)
    ax1.set_xlim(float(t[0]) if t.size else 0.0, float(t[-1]) if t.size > 1 else 1.0)
    for side in ("left", "right"):
        numbered = [(k, e) for k, e in enumerate(knees) if e.side == side]
        for k, e in numbered:
            number_events(ax1, [e.time_s], _COLOURS[side], first=k + 1)
    ax1.set_ylabel("leg lengths")
    ax1.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    c = events.counts()
    name = Path(res.source).name if res.source else "clip"
    ax1.set_title(fit_text(title or f"{name}: " + ", ".join(f"{v} {k}" for k, v in c.items()) +
                           f"; {len(rej)} rejected", 10.0, 10.0), fontsize=10)


def _draw_clearances(ax2: Axes, events: ClipEvents, t: np.ndarray) -> None:
    """The second panel: the feet's heights in leg lengths, the clearance threshold and the clearances (a flight,
    with no side, also as a dotted line)."""
    ax2.plot(t, events.foot_height[:, 0], color=_COLOURS["left"], lw=1.0, label="left foot clearance / leg")
    ax2.plot(t, events.foot_height[:, 1], color=_COLOURS["right"], lw=1.0, label="right foot clearance / leg")
    thr = events.options.get("clearance_threshold_leg")
    if thr is not None:
        ax2.axhline(float(thr), color="0.5", ls="--", lw=0.8, label="clearance threshold")
    clears = events.of_kind("clearance")
    for k, e in enumerate(clears):
        colour = _COLOURS[e.side] if e.side in _COLOURS else "tab:red"
        if e.side is None:
            ax2.axvline(e.time_s, color=colour, ls=":", lw=1.2)
        ax2.plot([e.time_s], [e.features["height"]], "^" if e.side is None else "v", color=colour, ms=8,
                 label=f"clearance ({len(clears)}; ^ flight)" if k == 0 else None)
    ax2.set_ylabel("leg lengths")
    ax2.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)


def _draw_turns_and_speed(ax3: Axes, events: ClipEvents, t: np.ndarray, leg: float) -> None:
    """The third panel: the heading rate with the turn threshold and the turns, and on a twin axis the speed in
    leg lengths per second with the starts and stops; one legend for both axes."""
    res = events.knees
    ax3.plot(t, events.heading_rate_deg_s, color="tab:orange", lw=1.0, label="heading rate (deg/s)")
    thr = float(events.options.get("turn_deg_per_s", 45.0))
    ax3.axhline(thr, color="tab:orange", ls="--", lw=0.7, label=f"turn threshold +-{thr:g} deg/s")
    ax3.axhline(-thr, color="tab:orange", ls="--", lw=0.7)
    for k, e in enumerate(events.of_kind("turn")):
        ax3.axvline(e.time_s, color="tab:orange", lw=1.5, alpha=0.7, label="turn" if k == 0 else None)
    ax3.set_ylabel("deg / s")
    ax4 = ax3.twinx()
    ax4.plot(t, res.speed / leg, color="tab:blue", lw=1.0, label="speed (leg/s, right axis)")
    for kind, mk in (("start", ">"), ("stop", "s")):
        for k, e in enumerate(events.of_kind(kind)):
            ax4.plot([e.time_s], [_speed_at(res.speed / leg, e.frame)], mk, color="tab:blue", ms=8,
                     label=kind if k == 0 else None)
    ax4.set_ylabel("leg lengths / s")
    ax3.set_xlabel("time (s)")
    h3, l3 = ax3.get_legend_handles_labels()
    h4, l4 = ax4.get_legend_handles_labels()
    # Beside the twin axes: to the right of the right-hand axis' labels.
    ax4.legend(h3 + h4, l3 + l4, loc="upper left", bbox_to_anchor=(1.08, 1.0), fontsize=7, frameon=False)


def _speed_at(speed: np.ndarray, frame: float) -> float:
    i = int(np.clip(round(frame), 0, speed.size - 1))
    v = float(speed[i])
    return v if np.isfinite(v) else 0.0
