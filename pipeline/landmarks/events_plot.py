"""Stage 3's figure of every event kind (``elastic-mocap landmarks --plot``; docs/design.md section 6, "Events").

Three panels over the clip's time: the knee signal with the knee crossings of both sides (kept and rejected),
the feet's heights with the lift peaks and the jumps (mid-flight, at the flight's height), and the heading rate
and the speed with turns, starts and stops.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from pipeline.landmarks.events import ClipEvents

__all__ = ["plot_events"]

_COLOURS = {"left": "tab:green", "right": "tab:purple", None: "0.3"}


def plot_events(events: ClipEvents, path: str | Path, title: str | None = None) -> Path:
    """PNG of a clip's events of every kind (see the module docstring); written atomically."""
    from matplotlib.figure import Figure

    from pipeline.atomic import write_bytes_atomic

    res = events.knees
    dt = res.frame_time_s
    t = np.arange(res.n_frames) * dt
    leg = res.leg_length if res.leg_length > 0 else 1.0
    fig = Figure(figsize=(10, 7.5), layout="constrained")
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True, height_ratios=[2, 1.3, 1.3])
    ax1.plot(t, res.f / leg, color="0.2", lw=1.1, label="f = <knee L - knee R, forward> / leg")
    ax1.axhline(0, color="0.5", lw=0.6)
    for side in ("left", "right"):
        ts = [e.time_s for e in events.of_kind("knee") if e.side == side]
        for k, x in enumerate(ts):
            ax1.axvline(x, color=_COLOURS[side], lw=1.0, alpha=0.8,
                        label=f"knee crossing, {side} leads" if k == 0 else None)
    rej = [r.time_s for _, r in events.rejected]
    if rej:
        ax1.plot(rej, np.zeros(len(rej)), "x", color="tab:red", ms=7, mew=2, label="rejected crossing")
    ax1.set_ylabel("leg lengths")
    ax1.legend(loc="upper right", fontsize=7, ncols=2)
    c = events.counts()
    name = Path(res.source).name if res.source else "clip"
    ax1.set_title(title or f"{name}: " + ", ".join(f"{v} {k}" for k, v in c.items()) + f"; {len(rej)} rejected",
                  fontsize=10)
    ax2.plot(t, events.foot_height[:, 0], color=_COLOURS["left"], lw=1.0, label="left foot height / leg")
    ax2.plot(t, events.foot_height[:, 1], color=_COLOURS["right"], lw=1.0, label="right foot height / leg")
    ax2.axhline(float(events.options.get("lift_leg", 0.2)), color="0.5", ls="--", lw=0.8, label="lift threshold")
    for e in events.of_kind("lift"):
        ax2.plot([e.time_s], [e.features["amplitude"]], "v", color=_COLOURS[e.side], ms=8)
    for k, e in enumerate(events.of_kind("jump")):
        ax2.axvline(e.time_s, color="tab:red", ls=":", lw=1.2)
        ax2.plot([e.time_s], [e.features["height"]], "^", color="tab:red", ms=8, label="jump" if k == 0 else None)
    ax2.set_ylabel("leg lengths")
    ax2.legend(loc="upper right", fontsize=7)
    ax3.plot(t, events.heading_rate_deg_s, color="tab:orange", lw=1.0, label="heading rate (deg/s)")
    thr = float(events.options.get("turn_deg_per_s", 45.0))
    ax3.axhline(thr, color="tab:orange", ls="--", lw=0.7)
    ax3.axhline(-thr, color="tab:orange", ls="--", lw=0.7)
    for e in events.of_kind("turn"):
        ax3.axvline(e.time_s, color="tab:orange", lw=1.5, alpha=0.7)
    ax3.set_ylabel("deg / s")
    ax4 = ax3.twinx()
    ax4.plot(t, res.speed / leg, color="tab:blue", lw=1.0, label="speed (leg/s)")
    for kind, mk in (("start", ">"), ("stop", "s")):
        for e in events.of_kind(kind):
            ax4.plot([e.time_s], [_speed_at(res.speed / leg, e.frame)], mk, color="tab:blue", ms=8)
    ax4.set_ylabel("leg lengths / s")
    ax3.set_xlabel("time (s)")
    ax3.legend(loc="upper left", fontsize=7)
    ax4.legend(loc="upper right", fontsize=7)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return write_bytes_atomic(path, buf.getvalue())


def _speed_at(speed: np.ndarray, frame: float) -> float:
    i = int(np.clip(round(frame), 0, speed.size - 1))
    v = float(speed[i])
    return v if np.isfinite(v) else 0.0
