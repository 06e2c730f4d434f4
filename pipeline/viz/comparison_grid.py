"""The metrics panel of ``compare``: grouped bars per method and blend weight tau, one panel per metric.

docs/design.md section 6's metrics (foot sliding, steps, hop, lean, drift) of the four methods at each tau; units
are read off the metric names' suffixes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.viz.figure import CYCLE, new_figure, save_png

if TYPE_CHECKING:
    from matplotlib.figure import Figure


_UNITS = (("_m_s", "m/s"), ("_deg_s", "deg/s"), ("_deg", "deg"), ("_frames", "frames"), ("_ms", "ms"),
          ("_cm", "cm"), ("_m", "m"), ("_s", "s"), ("_fraction", "fraction"))


def _metric_unit(name: str) -> str:
    for suffix, unit in _UNITS:
        if name.endswith(suffix):
            return unit
    if "steps" in name.split("_") or name.split("_")[0] in ("count", "events", "hop"):
        return "count"
    return ""


def _metric_title(name: str) -> str:
    """``"foot_sliding_m_s"`` -> ``"foot sliding"``: the name without its unit suffix, words spaced."""
    for suffix, _ in _UNITS:
        if name.endswith(suffix) and len(name) > len(suffix):
            name = name[: -len(suffix)]
            break
    return name.replace("_", " ")


#: Colours of the inputs' bars (A at tau = 0, B at tau = 1): greys, apart from the methods' colours.
INPUT_COLOURS = {"A": "0.35", "B": "0.65"}


def plot_comparison_grid(path: str | Path, metrics: Mapping[str, Mapping[float, Mapping[str, float | None]]],
                         metric_names: Sequence[str], *, dpi: float = 100, **kw) -> Path:
    """Grouped bar charts, one panel per metric: bars per method, groups per blend weight tau.

    For the ``compare`` command (docs/design.md section 6: the four methods at tau in {0.25, 0.5, 0.75}, plus 0 and 1
    as checks). A missing value (``None`` or NaN) leaves a gap marked "n/a", a zero a "0" at the foot of its bar;
    a metric with no value at all (for any method, tau or input) gets no panel. With ``inputs`` the inputs' own
    values stand beside the blends: A's bar at tau = 0 and B's at tau = 1 (grey). Units are read off the metric
    name's suffix (``_m_s`` -> m/s, ``_deg_s``, ``_deg``, ``_frames``, ``_ms``, ``_cm``, ``_m``, ``_s``); a panel's
    title is the name without it (``foot_sliding_m_s`` -> "foot sliding") unless ``labels`` gives one. The legend
    takes a free cell of the grid, or goes below it.

    Parameters
    ----------
    path : str or Path
    metrics : dict method -> dict tau -> dict metric name -> value
        E.g. ``{"linear": {0.5: {"foot_sliding_m_s": 0.12, "hop_frames": 3}}, "elastic-landmarks": {...}}``.
    metric_names : sequence of str
        Which metrics to draw, in panel order; each must occur for at least one method and tau.
    inputs : dict "A"/"B" -> dict metric name -> value, optional
        The inputs' values of the same metrics.
    title : str, optional
    labels : dict metric name -> panel title, optional
    ncols : int, optional
        Panels per row (default up to 3).
    figsize_in, dpi
        Default: 4 inches per panel column, 3 per row.

    Returns
    -------
    Path
    """
    return save_png(comparison_grid_figure(metrics, metric_names, dpi=dpi, **kw), path, dpi)


def comparison_grid_figure(
    metrics: Mapping[str, Mapping[float, Mapping[str, float | None]]],
    metric_names: Sequence[str],
    *,
    inputs: Mapping[str, Mapping[str, float | None]] | None = None,
    title: str | None = None,
    labels: Mapping[str, str] | None = None,
    ncols: int | None = None,
    figsize_in: tuple[float, float] | None = None,
    dpi: float = 100,
) -> Figure:
    """The figure of :func:`plot_comparison_grid`, not yet written."""
    names = list(metric_names)
    taus = _checked_taus(metrics, names)
    methods = list(metrics)
    ins = {k: v for k, v in (inputs or {}).items() if k in INPUT_COLOURS}
    # Empty panels go: a metric no method, tau or input has a value for (e.g. contacts of clips without feet).
    names = [n for n in names if any(np.isfinite(_value(metrics, m, t, n)) for m in methods for t in taus)
             or any(np.isfinite(_input_value(ins, w, n)) for w in ins)]
    if not names:
        raise ValueError("plot_comparison_grid: no metric has a value")
    nc = min(len(names), 3) if ncols is None else int(ncols)
    if nc < 1:
        raise ValueError(f"plot_comparison_grid: ncols must be >= 1, got {ncols!r}")
    nr = math.ceil(len(names) / nc)
    if figsize_in is None:
        figsize_in = (4.0 * nc, 0.9 + 3.0 * nr + (0.5 if len(names) == nr * nc else 0.0))
    fig = new_figure(figsize_in, dpi)
    grid = fig.add_gridspec(nr, nc)
    panels = []
    for k, name in enumerate(names):
        ax = fig.add_subplot(grid[k // nc, k % nc])
        panels.append(ax)
        _draw_panel(ax, name, (labels or {}).get(name, _metric_title(name)), metrics, taus, ins)
    _place_legend(fig, grid, panels, methods, len(names), nr, nc)
    fig.suptitle(title or "Methods compared by blend weight")
    return fig


def _checked_taus(metrics: Mapping[str, Mapping[float, Mapping[str, float | None]]],
                  metric_names: list[str]) -> list[float]:
    """The blend weights of ``metrics``, sorted, after checking that there are some and every name occurs."""
    if not isinstance(metrics, Mapping) or not metrics:
        raise ValueError("plot_comparison_grid: metrics must be a non-empty dict method -> tau -> name -> value")
    if not metric_names:
        raise ValueError("plot_comparison_grid: metric_names is empty")
    taus = sorted({float(t) for per in metrics.values() for t in per})
    if not taus:
        raise ValueError("plot_comparison_grid: no tau values in metrics")
    for n in metric_names:
        if not any(n in v for per in metrics.values() for v in per.values()):
            raise ValueError(f"plot_comparison_grid: metric {n!r} occurs for no method and tau")
    return taus


def _value(metrics: Mapping[str, Mapping[float, Mapping[str, float | None]]], method: str, tau: float,
           name: str) -> float:
    """A method's value of a metric at ``tau``; NaN where it has none."""
    per = {float(t): v for t, v in metrics[method].items()}
    v = per.get(tau, {}).get(name)
    return float("nan") if v is None else float(v)


def _input_value(ins: Mapping[str, Mapping[str, float | None]], who: str, name: str) -> float:
    """Input ``who``'s ("A" or "B") value of a metric; NaN where it has none."""
    v = ins.get(who, {}).get(name)
    return float("nan") if v is None else float(v)


def _draw_panel(ax: Any, name: str, title: str, metrics: Mapping[str, Mapping[float, Mapping[str, float | None]]],
                taus: list[float], ins: Mapping[str, Mapping[str, float | None]]) -> None:
    """One metric's panel: a group of bars (one a method) per tau, the inputs' grey bars at its ends."""
    methods = list(metrics)
    width = 0.8 / len(methods)
    # Groups: A (tau = 0) where it has a value, the blends' taus, B (tau = 1) likewise (a measure of the blend
    # against its inputs, lean excess or drift, has none for the inputs).
    own = {w: _input_value(ins, w, name) for w in ins if np.isfinite(_input_value(ins, w, name))}
    groups = ([("A", 0.0)] if "A" in own else []) + [(None, t) for t in taus] + \
        ([("B", 1.0)] if "B" in own else [])
    xs = np.arange(len(groups))
    vals = np.array([[_value(metrics, m, t, name) for _, t in groups] for m in methods])  # (methods, groups)
    every = np.concatenate([vals.ravel(), np.array(list(own.values()), dtype=np.float64)])
    top = float(np.nanmax(np.abs(every))) if np.any(np.isfinite(every)) else 1.0
    top = top if top > 0 else 1.0
    blend = np.array([who is None for who, _ in groups])
    for i, m in enumerate(methods):
        pos = xs - 0.4 + (i + 0.5) * width
        v = vals[i]
        ok = np.isfinite(v) & blend
        ax.bar(pos[ok], v[ok], width * 0.92, color=CYCLE[i % len(CYCLE)], label=m)
        for p_ in pos[~np.isfinite(v) & blend]:
            ax.text(p_, 0.02 * top, "n/a", rotation=90, ha="center", va="bottom", fontsize=7, color="0.4")
        for p_ in pos[ok & (v == 0)]:  # a zero is a value: say so where its bar has no height
            ax.text(p_, 0.01 * top, "0", ha="center", va="bottom", fontsize=6, color=CYCLE[i % len(CYCLE)])
    for g, (who, _) in enumerate(groups):
        if who is None:
            continue
        ax.bar([xs[g]], [own[who]], 0.5, color=INPUT_COLOURS[who], label=f"{who} (input)")
        if own[who] == 0:
            ax.text(xs[g], 0.01 * top, "0", ha="center", va="bottom", fontsize=6, color=INPUT_COLOURS[who])
    ax.set_xticks(xs, [f"{t:g}" if who is None else f"{who}" for who, t in groups])
    ax.set_xlabel("blend weight $\\tau$ (A = 0, B = 1)" if ins else "blend weight $\\tau$")
    ax.set_ylabel(_metric_unit(name) or "value")
    ax.set_title(title, fontsize=10)
    ax.axhline(0.0, color="0.5", lw=0.7)
    ax.grid(True, axis="y", color="0.92", lw=0.6)
    ax.set_axisbelow(True)


def _place_legend(fig: Figure, grid: Any, panels: list[Any], methods: list[str], n_panels: int, nr: int,
                  nc: int) -> None:
    """One legend for all panels (methods, then the inputs): in a free cell of the grid, else below it."""
    handles: dict[str, Any] = {}
    for ax in panels:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
    order = [m for m in methods if m in handles] + [f"{w} (input)" for w in INPUT_COLOURS if f"{w} (input)" in handles]
    if n_panels < nr * nc:  # a free cell of the grid holds the legend, off every panel
        free = fig.add_subplot(grid[nr - 1, n_panels % nc:])
        free.set_axis_off()
        free.legend([handles[k] for k in order], order, loc="center", fontsize=9, frameon=False)
    else:
        fig.legend([handles[k] for k in order], order, loc="outside lower center", ncols=min(len(order), 6),
                   fontsize=9, frameon=False)
