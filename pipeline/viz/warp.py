"""The warp figure: ``phi`` (A's time -> B's time) in seconds with its landmarks, and its deviation from a
uniform stretch in B's frames.

Warps and landmarks use the normalised time of docs/design.md section 4 (``t in [0, 1]`` over a clip, ``phi`` maps
A's time to B's time); the landmark residuals drawn are eq. 3.1's landmark term, ``phi(theta_A) - theta_B``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.viz.figure import CYCLE, fit_text, new_figure, save_png

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def _warp_arrays(grid, phi, what: str) -> tuple[np.ndarray, np.ndarray]:
    g = np.asarray(grid, dtype=np.float64)
    p = np.asarray(phi, dtype=np.float64)
    if g.ndim != 1 or p.ndim != 1 or g.shape != p.shape or g.size < 2:
        raise ValueError(f"{what}: grid and phi must be 1-D of the same length >= 2, got {g.shape} and {p.shape}")
    if not (np.all(np.isfinite(g)) and np.all(np.isfinite(p))):
        raise ValueError(f"{what}: grid and phi must be finite")
    if np.any(np.diff(g) <= 0):
        raise ValueError(f"{what}: grid must be strictly increasing")
    if np.any(np.diff(p) < 0):
        raise ValueError(f"{what}: phi must be non-decreasing (a warp)")
    return g, p


def _warp_inputs(grid, phi, theta_a, theta_b, n_frames_a, n_frames_b, frame_time_a_s, frame_time_b_s,
                 what: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The checked warp (:func:`_warp_arrays`) and landmark pairs of a warp figure; the clips' frame counts and
    frame times checked too."""
    g, p = _warp_arrays(grid, phi, what)
    ta = np.asarray(theta_a, dtype=np.float64).reshape(-1)
    tb = np.asarray(theta_b, dtype=np.float64).reshape(-1)
    if ta.shape != tb.shape:
        raise ValueError(f"{what}: theta_a has {ta.size} landmarks, theta_b {tb.size}")
    if not (np.all(np.isfinite(ta)) and np.all(np.isfinite(tb))):
        raise ValueError(f"{what}: landmarks must be finite")
    for n, ft, who in ((n_frames_a, frame_time_a_s, "a"), (n_frames_b, frame_time_b_s, "b")):
        if int(n) != n or n < 2:
            raise ValueError(f"{what}: n_frames_{who} must be an integer >= 2, got {n!r}")
        if not (ft > 0 and math.isfinite(ft)):
            raise ValueError(f"{what}: frame_time_{who}_s must be positive, got {ft!r}")
    return g, p, ta, tb


def plot_warp(path: str | Path, grid: np.ndarray, phi: np.ndarray, theta_a: Sequence[float] = (),
              theta_b: Sequence[float] = (), *, dpi: float = 100, **kw) -> Path:
    """Plot a warp ``phi`` (A's time -> B's time, docs/design.md section 4) in seconds, with its landmarks.

    Two panels sharing A's time axis. Top: ``B time = phi(A time)`` against the diagonal (the uniform stretch
    ``phi = id``, which maps A's start and end onto B's), landmark targets ``(theta_a_i, theta_b_i)`` as open
    circles and where the warp sends them, ``(theta_a_i, phi(theta_a_i))``, as filled dots. Bottom: the same
    curves as their deviation from the uniform stretch in B's frames, ``(phi(t) - t) (n_b - 1)``, where small
    warps become visible; the landmark residuals ``phi(theta_a_i) - theta_b_i`` (eq. 3.1's landmark term) are the
    vertical gaps between circles and dots, and the largest is quoted in the legend (frames and ms). The legend
    sits below the panels, off the data.

    Parameters
    ----------
    path : str or Path
        Output PNG (written atomically; parent folders created).
    grid, phi : array, shape (n,)
        Warp node positions in A's normalised time (strictly increasing, normally ``0 .. 1``) and their images in
        B's normalised time (non-decreasing), piecewise linear between nodes.
    theta_a, theta_b : sequence of float, same length
        Landmarks in normalised time of A and B (subframe allowed).
    n_frames_a, n_frames_b : int >= 2
    frame_time_a_s, frame_time_b_s : float > 0
        Turn normalised time into seconds: ``t_s = t (n - 1) frame_time_s``.
    method : str, optional
        The method whose warp this is (e.g. ``"elastic-landmarks"``): named in the legend and the default title.
    title : str, optional
    other_warps : dict name -> (grid, phi), optional
        Further warps (e.g. DTW, the DP before refinement) drawn dashed, same conventions.
    figsize_in, dpi
        Image size is ``figsize_in * dpi`` pixels.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ValueError
        Mismatched or non-monotone arrays, landmark lists of different lengths, bad frame counts or times.
    """
    return save_png(warp_figure(grid, phi, theta_a, theta_b, dpi=dpi, **kw), path, dpi)


def warp_figure(
    grid: np.ndarray,
    phi: np.ndarray,
    theta_a: Sequence[float] = (),
    theta_b: Sequence[float] = (),
    *,
    n_frames_a: int,
    n_frames_b: int,
    frame_time_a_s: float,
    frame_time_b_s: float,
    method: str | None = None,
    title: str | None = None,
    other_warps: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
    figsize_in: tuple[float, float] = (7.0, 8.0),
    dpi: float = 100,
) -> Figure:
    """The figure of :func:`plot_warp`, not yet written."""
    g, p, ta, tb = _warp_inputs(grid, phi, theta_a, theta_b, n_frames_a, n_frames_b, frame_time_a_s,
                                frame_time_b_s, "plot_warp")
    others = {name: _warp_arrays(og, op, f"plot_warp: other warp {name!r}")
              for name, (og, op) in (other_warps or {}).items()}

    dur_a = (n_frames_a - 1) * frame_time_a_s
    dur_b = (n_frames_b - 1) * frame_time_b_s
    fr_b = n_frames_b - 1  # normalised B time -> B frames

    fig = new_figure(figsize_in, dpi)
    ax, dev = fig.subplots(2, 1, sharex=True, height_ratios=(2.2, 1.0))

    ax.plot([0, dur_a], [0, dur_b], color="0.6", lw=1.0, ls=":", label="uniform stretch (diagonal)")
    dev.axhline(0.0, color="0.6", lw=1.0, ls=":")
    for k, (name, (og, op)) in enumerate(others.items()):
        c = CYCLE[(k + 1) % len(CYCLE)]
        ax.plot(og * dur_a, op * dur_b, color=c, lw=1.3, ls="--", label=name)
        dev.plot(og * dur_a, (op - og) * fr_b, color=c, lw=1.3, ls="--")
    ax.plot(g * dur_a, p * dur_b, color=CYCLE[0], lw=2.0, label=f"warp $\\varphi$ ({method})" if method else
            "warp $\\varphi$")
    dev.plot(g * dur_a, (p - g) * fr_b, color=CYCLE[0], lw=2.0)

    if ta.size:
        hit = np.interp(ta, g, p)
        res_frames = (hit - tb) * fr_b
        worst = float(np.max(np.abs(res_frames)))
        ax.vlines(ta * dur_a, np.minimum(hit, tb) * dur_b, np.maximum(hit, tb) * dur_b, color="k", lw=0.8)
        ax.plot(ta * dur_a, tb * dur_b, "o", mfc="none", mec="k", ms=8, mew=1.3,
                label=f"landmark targets ($\\theta_A \\to \\theta_B$, {ta.size})")
        ax.plot(ta * dur_a, hit * dur_b, "o", color=CYCLE[0], mec="k", ms=4.5,
                label=(f"$\\varphi(\\theta_A)$: max residual {worst:.3g} frames "
                       f"({worst * frame_time_b_s * 1e3:.3g} ms)"))
        dev.vlines(ta * dur_a, np.minimum(hit - ta, tb - ta) * fr_b, np.maximum(hit - ta, tb - ta) * fr_b,
                   color="k", lw=0.8)
        dev.plot(ta * dur_a, (tb - ta) * fr_b, "o", mfc="none", mec="k", ms=8, mew=1.3)
        dev.plot(ta * dur_a, (hit - ta) * fr_b, "o", color=CYCLE[0], mec="k", ms=4.5)

    ax.set_xlim(0, dur_a)
    ax.set_ylim(0, dur_b)
    ax.set_ylabel(f"B time (s)   [{n_frames_b} frames, {1 / frame_time_b_s:.4g} fps]")
    ax.grid(True, color="0.9", lw=0.6)
    ax.set_title(fit_text(title or (f"Time warp of {method}: B time against A time" if method else
                                    "Time warp: B time against A time"), figsize_in[0], 12.0))
    dev.set_xlabel(f"A time (s)   [{n_frames_a} frames, {1 / frame_time_a_s:.4g} fps]")
    dev.set_ylabel("warp - uniform stretch\n(B frames)")
    dev.grid(True, color="0.9", lw=0.6)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncols=2, fontsize="small",
               frameon=False)  # below the panels: never over the curves
    return fig
