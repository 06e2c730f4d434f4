"""The metrics panel of ``compare``: grouped bars per method and blend weight tau, one panel per metric.

docs/design.md section 6's metrics (foot sliding, steps, hop, lean, drift) of the four methods at each tau; units
are read off the metric names' suffixes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from pipeline.viz.figure import CYCLE, new_figure, save_png


def _metric_unit(name: str) -> str:
    for suffix, unit in (("_m_s", "m/s"), ("_deg", "deg"), ("_frames", "frames"), ("_ms", "ms"), ("_m", "m"),
                         ("_s", "s"), ("_fraction", "fraction")):
        if name.endswith(suffix):
            return unit
    if name.split("_")[0] in ("steps", "count", "events", "hop"):
        return "count"
    return ""


def _metric_title(name: str) -> str:
    """``"foot_sliding_m_s"`` -> ``"foot sliding"``: the name without its unit suffix, words spaced."""
    for suffix in ("_m_s", "_deg", "_frames", "_ms", "_m", "_s", "_fraction"):
        if name.endswith(suffix) and len(name) > len(suffix):
            name = name[: -len(suffix)]
            break
    return name.replace("_", " ")


def plot_comparison_grid(
    path: str | Path,
    metrics: Mapping[str, Mapping[float, Mapping[str, float | None]]],
    metric_names: Sequence[str],
    *,
    title: str | None = None,
    labels: Mapping[str, str] | None = None,
    ncols: int | None = None,
    figsize_in: tuple[float, float] | None = None,
    dpi: float = 100,
) -> Path:
    """Grouped bar charts, one panel per metric: bars per method, groups per blend weight tau.

    For the ``compare`` command (docs/design.md section 6: the four methods at tau in {0.25, 0.5, 0.75}, plus 0 and 1
    as checks). A missing value (``None`` or NaN) leaves a gap marked "n/a". Units are read off the metric name's
    suffix (``_m_s`` -> m/s, ``_deg``, ``_frames``, ``_ms``, ``_m``, ``_s``); a panel's title is the name
    without it (``foot_sliding_m_s`` -> "foot sliding") unless ``labels`` gives one.

    Parameters
    ----------
    path : str or Path
    metrics : dict method -> dict tau -> dict metric name -> value
        E.g. ``{"linear": {0.5: {"foot_sliding_m_s": 0.12, "hop_frames": 3}}, "elastic-landmarks": {...}}``.
    metric_names : sequence of str
        Which metrics to draw, in panel order; each must occur for at least one method and tau.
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
    if not isinstance(metrics, Mapping) or not metrics:
        raise ValueError("plot_comparison_grid: metrics must be a non-empty dict method -> tau -> name -> value")
    names = list(metric_names)
    if not names:
        raise ValueError("plot_comparison_grid: metric_names is empty")
    methods = list(metrics)
    taus = sorted({float(t) for per in metrics.values() for t in per})
    if not taus:
        raise ValueError("plot_comparison_grid: no tau values in metrics")
    for n in names:
        if not any(n in v for per in metrics.values() for v in per.values()):
            raise ValueError(f"plot_comparison_grid: metric {n!r} occurs for no method and tau")

    def value(method: str, tau: float, name: str) -> float:
        per = {float(t): v for t, v in metrics[method].items()}
        v = per.get(tau, {}).get(name)
        return float("nan") if v is None else float(v)

    nc = min(len(names), 3) if ncols is None else int(ncols)
    if nc < 1:
        raise ValueError(f"plot_comparison_grid: ncols must be >= 1, got {ncols!r}")
    nr = math.ceil(len(names) / nc)
    if figsize_in is None:
        figsize_in = (4.0 * nc, 0.9 + 3.0 * nr)
    fig = new_figure(figsize_in, dpi)
    axes = fig.subplots(nr, nc, squeeze=False)
    width = 0.8 / len(methods)
    xs = np.arange(len(taus))
    for k, name in enumerate(names):
        ax = axes[k // nc, k % nc]
        vals = np.array([[value(m, t, name) for t in taus] for m in methods])  # (methods, taus)
        top = np.nanmax(np.abs(vals)) if np.any(np.isfinite(vals)) else 1.0
        top = top if top > 0 else 1.0
        for i, m in enumerate(methods):
            pos = xs - 0.4 + (i + 0.5) * width
            v = vals[i]
            ok = np.isfinite(v)
            ax.bar(pos[ok], v[ok], width * 0.92, color=CYCLE[i % len(CYCLE)], label=m)
            for p_ in pos[~ok]:
                ax.text(p_, 0.02 * top, "n/a", rotation=90, ha="center", va="bottom", fontsize=7, color="0.4")
        ax.set_xticks(xs, [f"{t:g}" for t in taus])
        ax.set_xlabel("blend weight $\\tau$")
        unit = _metric_unit(name)
        ax.set_ylabel(unit or "value")
        ax.set_title((labels or {}).get(name, _metric_title(name)), fontsize=10)
        ax.axhline(0.0, color="0.5", lw=0.7)
        ax.grid(True, axis="y", color="0.92", lw=0.6)
        ax.set_axisbelow(True)
    for k in range(len(names), nr * nc):
        axes[k // nc, k % nc].set_axis_off()
    handles, labs = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labs, loc="outside lower center", ncols=min(len(methods), 4), fontsize=9)
    fig.suptitle(title or "Methods compared by blend weight")
    return save_png(fig, path, dpi)
