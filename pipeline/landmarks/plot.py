"""Stage 3's figure: a clip's knee signal, speed gate and knee-crossing events (``elastic-mocap landmarks
--plot``; docs/design.md section 6, "Knee crossings")."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from pipeline.landmarks import LandmarkResult

__all__ = ["plot_landmarks"]


def plot_landmarks(result: LandmarkResult, path: str | Path, title: str | None = None) -> Path:
    """PNG of a clip's knee signal, speed gate and events (kept and rejected); written atomically.

    Top: ``f`` in leg lengths with the +-hysteresis band, kept events (green lines) and rejected candidates (red
    crosses, numbered; the reasons are listed below the axes). Bottom: the locomotion joint's speed in leg
    lengths per second, the gate threshold, and the frames where the gate is closed (grey).
    """
    from matplotlib.figure import Figure

    from pipeline.atomic import write_bytes_atomic

    dt = result.frame_time_s
    t = np.arange(result.n_frames) * dt
    leg = result.leg_length if result.leg_length and math.isfinite(result.leg_length) else 1.0
    n_rej = len(result.rejected)
    fig = Figure(figsize=(10, 5.5 + 0.18 * min(n_rej, 12)), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=[2, 1])
    f = result.f / leg
    ax1.plot(t, f, color="0.2", lw=1.2, label="f = <knee L - knee R, forward> / leg")
    hyst = float(result.options.get("hysteresis_leg", 0.02))
    ax1.axhspan(-hyst, hyst, color="tab:orange", alpha=0.15, label=f"hysteresis +-{hyst:g}")
    ax1.axhline(0, color="0.5", lw=0.6)
    for k, e in enumerate(result.events_s):
        ax1.axvline(e, color="tab:green", lw=1.0, alpha=0.8, label="kept event" if k == 0 else None)
        ax2.axvline(e, color="tab:green", lw=1.0, alpha=0.5)
    for k, r in enumerate(result.rejected):
        ax1.plot([r.time_s], [0.0], "x", color="tab:red", ms=8, mew=2, label="rejected" if k == 0 else None)
        ax1.annotate(str(k + 1), (r.time_s, 0.0), textcoords="offset points", xytext=(3, 6), color="tab:red",
                     fontsize=8)
    ax1.set_ylabel("leg lengths")
    ax1.legend(loc="upper right", fontsize=8, ncols=2)
    name = Path(result.source).name if result.source else "clip"
    ax1.set_title(title or f"{name}: {result.n_events} knee crossing(s), {n_rej} rejected "
                           f"(knees {', '.join(result.knees)})", fontsize=10)
    sp = result.speed / leg
    ax2.plot(t, sp, color="tab:blue", lw=1.2, label=f"speed of {result.locomotion_joint or '-'}")
    thr = float(result.options.get("min_speed_leg_per_s", 0.1))
    ax2.axhline(thr, color="tab:blue", ls="--", lw=0.8, label=f"gate {thr:g} leg/s")
    closed = ~np.asarray(result.gate, dtype=bool)
    if closed.any() and t.size:
        top = float(np.nanmax(sp)) if np.any(np.isfinite(sp)) else 1.0
        ax2.fill_between(t, 0, max(top, thr) * 1.05, where=closed, color="0.6", alpha=0.3, step="mid",
                         label="gate closed")
    ax2.set_ylabel("leg lengths / s")
    ax2.set_xlabel("time (s)")
    ax2.legend(loc="upper right", fontsize=8)
    if n_rej:
        lines = [f"{k + 1}: {r.time_s:.3f} s (frame {r.frame:.2f}) {r.reason}" for k, r in
                 enumerate(result.rejected[:12])]
        if n_rej > 12:
            lines.append(f"... and {n_rej - 12} more")
        fig.text(0.01, 0.0, "\n".join(lines), fontsize=7, va="bottom", ha="left", color="tab:red")
        fig.get_layout_engine().set(rect=(0, 0.02 + 0.025 * min(n_rej + 1, 13), 1, 1 - 0.02 - 0.025 *
                                          min(n_rej + 1, 13)))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return write_bytes_atomic(path, buf.getvalue())
