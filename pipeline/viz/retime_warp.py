"""The figure of ``elastic-mocap retime --plot``: the warp against the identity and B's speed ratio over time.

Top: ``phi`` (docs/design.md section 4: A's time -> B's time) over the matched span in the clips' own seconds,
against the uniform stretch (the diagonal from the span's start to its end), with the matched landmarks. Bottom:
B's speed ratio ``phi'`` (B's seconds played per second of A, per A frame step, as the sidecar's ``speed``
record measures it) on a log scale, with ``match.max_speed_ratio`` and its inverse drawn and the steps beyond
them marked: where B would fast-forward or freeze. A smooth warp (``match.smoothing: rate``) is drawn over the
landmark energy's optimum it replaced (thin), and the panel's title gives the speed ratio's largest rate of change
and the joints' jerk against the input's (:mod:`pipeline.metrics.smoothness`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.viz.figure import CYCLE, fit_text, new_figure, png_bytes, save_png
from pipeline.viz.warp import _warp_inputs

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["plot_retime_warp", "retime_method", "retime_result_png", "retime_warp_figure", "speed_ratio"]


def speed_ratio(grid: np.ndarray, phi: np.ndarray, n_frames_a: int, n_frames_b: int, frame_time_a_s: float,
                frame_time_b_s: float) -> np.ndarray:
    """B's speed ratio per A frame step (``n_frames_a - 1`` values): B's seconds per A's second, as
    :func:`pipeline.match.pair.speed_report` measures it."""
    fa = np.arange(n_frames_a, dtype=np.float64)
    w = np.interp(fa / max(n_frames_a - 1, 1), grid, phi) * (n_frames_b - 1)
    return np.diff(w) * frame_time_b_s / frame_time_a_s


def retime_warp_figure(
    grid: np.ndarray,
    phi: np.ndarray,
    theta_a: Sequence[float] = (),
    theta_b: Sequence[float] = (),
    *,
    n_frames_a: int,
    n_frames_b: int,
    frame_time_a_s: float,
    frame_time_b_s: float,
    method: str,
    max_speed_ratio: float,
    a_start_s: float = 0.0,
    b_start_s: float = 0.0,
    title: str | None = None,
    optimum_phi: np.ndarray | None = None,
    note: str | None = None,
    figsize_in: tuple[float, float] = (8.0, 7.5),
    dpi: float = 100,
) -> Figure:
    """The figure of :func:`plot_retime_warp` (see the module docstring), not yet written."""
    g, p, ta, tb = _warp_inputs(grid, phi, theta_a, theta_b, n_frames_a, n_frames_b, frame_time_a_s,
                                frame_time_b_s, "plot_retime_warp")
    if not (max_speed_ratio > 1 and math.isfinite(max_speed_ratio)):
        raise ValueError(f"plot_retime_warp: max_speed_ratio must be a number > 1, got {max_speed_ratio!r}")
    if not method:
        raise ValueError("plot_retime_warp: name the method")

    dur_a = (n_frames_a - 1) * frame_time_a_s
    dur_b = (n_frames_b - 1) * frame_time_b_s
    fig = new_figure(figsize_in, dpi)
    ax, sp = fig.subplots(2, 1, sharex=True, height_ratios=(1.6, 1.0))
    opt = None if optimum_phi is None else np.asarray(optimum_phi)
    _draw_warp(ax, g, p, ta, tb, opt, (a_start_s, dur_a), (b_start_s, dur_b), method)
    ratio = speed_ratio(g, p, n_frames_a, n_frames_b, frame_time_a_s, frame_time_b_s)
    raw = None if opt is None else speed_ratio(g, opt.astype(np.float64, copy=False), n_frames_a, n_frames_b,
                                               frame_time_a_s, frame_time_b_s)
    t_mid = a_start_s + (np.arange(ratio.size) + 0.5) * frame_time_a_s
    _draw_speed(sp, t_mid, ratio, raw, float(max_speed_ratio))
    sp.set_xlim(a_start_s, a_start_s + dur_a)
    sp.set_title(fit_text(f"speed ratio: {float(ratio.min()):.2f}x to {float(ratio.max()):.2f}x"
                          + (f"; {note}" if note else ""), figsize_in[0], 10.0), fontsize=10)
    handles, labels = [], []
    for a in (ax, sp):
        h, lab = a.get_legend_handles_labels()
        handles += h
        labels += lab
    fig.legend(handles, labels, loc="outside lower center", ncols=2, fontsize="small", frameon=False)
    fig.suptitle(fit_text(title or f"Retime warp: {method}", figsize_in[0], 12.0))
    return fig


def _draw_warp(ax: Axes, g: np.ndarray, p: np.ndarray, ta: np.ndarray, tb: np.ndarray, optimum: np.ndarray | None,
               span_a: tuple[float, float], span_b: tuple[float, float], method: str) -> None:
    """The top panel: B's time (s) against A's over the span (``(start, duration)`` of each), the uniform stretch,
    the energy's optimum where a smooth warp replaced it, and the matched landmarks."""
    (a0, dur_a), (b0, dur_b) = span_a, span_b
    xa = a0 + g * dur_a
    ax.plot([a0, a0 + dur_a], [b0, b0 + dur_b], color="0.55", lw=1.0, ls=":",
            label="identity (uniform stretch of the span)")
    if optimum is not None:  # the landmark energy's optimum, which the smooth warp replaced (issue #23)
        ax.plot(xa, b0 + optimum * dur_b, color=CYCLE[2], lw=0.9, alpha=0.8,
                label="the energy's optimum (unsmoothed)")
    ax.plot(xa, b0 + p * dur_b, color=CYCLE[0], lw=2.0, label=f"warp $\\varphi$ ({method})")
    if ta.size:
        ax.plot(a0 + ta * dur_a, b0 + tb * dur_b, "o", mfc="none", mec="k", ms=7, mew=1.2,
                label=f"matched landmarks ({ta.size})")
    ax.set_ylabel("B time (s)")
    ax.grid(True, color="0.9", lw=0.6)
    ax.set_title("B's time shown at each time of A", fontsize=10)


def _draw_speed(sp: Axes, t_mid: np.ndarray, ratio: np.ndarray, raw: np.ndarray | None,
                max_speed_ratio: float) -> None:
    """The bottom panel: B's speed ratio per A step on a log scale (the optimum's, thin, where given), the limits
    ``max_speed_ratio`` and its inverse, and the steps beyond them."""
    from matplotlib.ticker import NullLocator

    hi, lo = max_speed_ratio, 1.0 / max_speed_ratio
    # The log axis spans the limits with room either side; a frozen B (ratio 0) or a wild jump sits on its edge.
    bottom, top = lo / 4.0, hi * 4.0
    shown = np.clip(ratio, bottom, top)
    if raw is not None:
        sp.plot(t_mid, np.clip(raw, bottom, top), color=CYCLE[2], lw=0.7, alpha=0.7)
    sp.plot(t_mid, shown, color=CYCLE[0], lw=1.4, label="B's speed ratio $\\varphi'$")
    sp.axhline(1.0, color="0.55", lw=1.0, ls=":")
    for k, v in enumerate((hi, lo)):
        sp.axhline(v, color=CYCLE[1], lw=1.1, ls="--",
                   label=None if k else f"limits: max_speed_ratio {hi:g} and 1/{hi:g}")
    out = (ratio > hi) | (ratio < lo)
    if out.any():
        sp.plot(t_mid[out], shown[out], "o", color=CYCLE[1], ms=3, label=f"beyond the limits ({int(out.sum())} steps)")
    sp.set_yscale("log")
    sp.set_ylim(bottom / 1.1, top * 1.1)
    ticks = [v for v in (0.05, 0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 10.0, 20.0) if bottom / 1.1 <= v <= top * 1.1]
    sp.set_yticks(ticks, [f"{v:g}x" for v in ticks])
    sp.yaxis.set_minor_locator(NullLocator())
    sp.set_ylabel("B seconds per A second")
    sp.set_xlabel("A time (s)")
    sp.grid(True, color="0.92", lw=0.5)


def plot_retime_warp(path: str | Path, grid: np.ndarray, phi: np.ndarray, theta_a: Sequence[float] = (),
                     theta_b: Sequence[float] = (), *, dpi: float = 100, **kw) -> Path:
    """Write the retime figure (module docstring) as a PNG, atomically.

    Parameters
    ----------
    path : str or Path
    grid, phi : array, shape (n,)
        The warp over the matched span, in its normalised times (:class:`pipeline.match.pair.MatchResult`).
    theta_a, theta_b : sequence of float
        Matched landmarks in the same normalised times.
    n_frames_a, n_frames_b : int >= 2
        Frames of the matched spans.
    frame_time_a_s, frame_time_b_s : float > 0
    method : str
        Named in the title and the legend (e.g. ``"elastic-landmarks"``).
    max_speed_ratio : float > 1
        ``match.max_speed_ratio``: its value and inverse are drawn.
    a_start_s, b_start_s : float
        Where the spans start in the clips' own seconds (free ends cut the rest).
    title : str, optional
    figsize_in, dpi

    Returns
    -------
    Path
    """
    return save_png(retime_warp_figure(grid, phi, theta_a, theta_b, dpi=dpi, **kw), path, dpi)


def retime_method(match, uses_landmarks: bool = True) -> str:
    """The paper's name of a retime's warp: ``elastic-landmarks`` when landmarks were matched, else
    ``elastic-reparam`` (the elastic warp alone)."""
    return "elastic-landmarks" if uses_landmarks and np.size(match.theta_a) else "elastic-reparam"


def _quality_note(quality: dict | None, smoothing: dict | str | None) -> str | None:
    """The smoothness figures of a retime (issue #23) for the speed panel's title."""
    if not quality:
        return None
    bound = " (smoothed)" if isinstance(smoothing, dict) else " (unsmoothed)"
    return (f"changes up to {quality['speed_rate_max_per_s']:.2f}/s{bound}; joints' jerk "
            f"{quality['jerk_ratio']:.2f}x the input's")


def retime_result_png(result, *, uses_landmarks: bool = True, dpi: float = 100) -> bytes:
    """The PNG bytes of :func:`plot_retime_warp` for a retime job's result
    (:func:`pipeline.jobs.retime_blend.retime_job`): its
    match, matched span, speed limit and method (:func:`retime_method`, with the refinement's verdict in the
    title), for the job's all-or-nothing writes."""
    m, rec = result.match, result.record
    method = retime_method(m, uses_landmarks)
    a_name, b_name = Path(rec["reference"]).name, Path(rec["clip"]).name
    how = "refined" if m.winner == "refined" else "dynamic programme"
    select = (rec.get("landmarks") or {}).get("select")
    lm = f", landmarks {select}" if method == "elastic-landmarks" and select else ""
    fig = retime_warp_figure(
        m.grid, m.phi, m.theta_a, m.theta_b, n_frames_a=m.n_frames_a, n_frames_b=m.n_frames_b,
        frame_time_a_s=m.frame_time_a_s, frame_time_b_s=m.frame_time_b_s, method=method,
        max_speed_ratio=rec["speed"]["max_speed_ratio"], a_start_s=rec["span"]["a_s"][0],
        b_start_s=rec["span"]["b_s"][0],
        title=f"{b_name} retimed onto {a_name}: {method} warp ({how}{lm})", dpi=dpi,
        optimum_phi=m.alignment.phi if m.smoothing is not None and m.alignment is not None else None,
        note=_quality_note(rec.get("motion_quality"), rec.get("match", {}).get("smoothing")))
    return png_bytes(fig, dpi)


def beats_result_png(result, *, dpi: float = 100) -> bytes:
    """The PNG bytes of :func:`plot_retime_warp` for a retime onto beats or a tempo
    (:func:`pipeline.jobs.beats.retime_to_times_job`): the music's time against B's, the beats as landmarks."""
    m, rec = result.match, result.record
    bpm = f"{rec['bpm']:g} bpm" if rec.get("bpm") else f"{len(rec['beats_s'])} beats"
    fig = retime_warp_figure(
        m.grid, m.phi, m.theta_a, m.theta_b, n_frames_a=m.n_frames_a, n_frames_b=m.n_frames_b,
        frame_time_a_s=m.frame_time_a_s, frame_time_b_s=m.frame_time_b_s, method=f"steps on {bpm}",
        max_speed_ratio=rec["speed"]["max_speed_ratio"],
        a_start_s=rec["span_s"][0], b_start_s=rec["span"]["b_frames"][0] / rec["fps_out"],
        title=f"{Path(rec['clip']).name} retimed onto {bpm}", dpi=dpi,
        note=_quality_note(rec.get("motion_quality"), rec.get("smoothing")))
    return png_bytes(fig, dpi)

