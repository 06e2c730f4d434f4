"""A time series with event markers and reference lines (e.g. a knee signal with its crossings and thresholds)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from pipeline.viz.figure import CYCLE, new_figure, save_png


def plot_signal(
    path: str | Path,
    t_s: np.ndarray,
    series: Mapping[str, np.ndarray],
    events: Mapping[str, Sequence[float]] | None = None,
    title: str | None = None,
    ylabel: str | None = None,
    *,
    hlines: Mapping[str, float] | None = None,
    figsize_in: tuple[float, float] = (10.0, 3.6),
    dpi: float = 100,
) -> Path:
    """A time-series plot with vertical event markers (e.g. the knee signal and its crossings).

    Parameters
    ----------
    path : str or Path
    t_s : array, shape (n,)
        Sample times in seconds (finite, non-decreasing).
    series : dict label -> array of shape (n,)
        One line each; NaN samples leave gaps.
    events : dict label -> sequence of times in seconds, optional
        Each set drawn as vertical lines of one colour and line style, with a legend entry (and its count).
    title, ylabel : str, optional
        ``ylabel`` should carry the unit, e.g. ``"knee separation (m)"``.
    hlines : dict label -> value, optional
        Horizontal reference lines (thresholds, hysteresis bands).
    figsize_in, dpi

    Returns
    -------
    Path
    """
    t = np.asarray(t_s, dtype=np.float64)
    if t.ndim != 1 or t.size < 1 or not np.all(np.isfinite(t)):
        raise ValueError(f"plot_signal: t_s must be a finite 1-D array, got shape {t.shape}")
    if np.any(np.diff(t) < 0):
        raise ValueError("plot_signal: t_s must be non-decreasing")
    if not isinstance(series, Mapping) or not series:
        raise ValueError("plot_signal: series must be a non-empty dict label -> array")
    ys = {}
    for name, y in series.items():
        a = np.asarray(y, dtype=np.float64)
        if a.shape != t.shape:
            raise ValueError(f"plot_signal: series {name!r} has shape {a.shape}, t_s has {t.shape}")
        ys[name] = a
    evs: dict[str, np.ndarray] = {}
    for name, e in (events or {}).items():
        a = np.asarray(e, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"plot_signal: events {name!r} must be finite times in seconds")
        evs[name] = a

    fig = new_figure(figsize_in, dpi)
    ax = fig.subplots()
    for k, (name, y) in enumerate(ys.items()):
        ax.plot(t, y, color=CYCLE[k % len(CYCLE)], lw=1.4, label=name)
    styles = ("-", "--", ":", "-.")
    for k, (name, times) in enumerate(evs.items()):
        c = CYCLE[(len(ys) + k) % len(CYCLE)]
        ls = styles[k % len(styles)]
        for i, x in enumerate(times):
            ax.axvline(x, color=c, ls=ls, lw=1.0, alpha=0.85, label=f"{name} ({times.size})" if i == 0 else None)
        if times.size == 0:
            ax.plot([], [], color=c, ls=ls, label=f"{name} (0)")
    for name, v in (hlines or {}).items():
        ax.axhline(float(v), color="0.35", ls=(0, (4, 3)), lw=0.9, label=name)
    # Default x margins kept: an event at the first or last sample stays visible off the frame's edge.
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel or "value")
    ax.grid(True, color="0.92", lw=0.6)
    fig.legend(loc="outside right upper", fontsize="small", frameon=False)  # beside the plot, never over data
    if title:
        ax.set_title(title)
    return save_png(fig, path, dpi)
