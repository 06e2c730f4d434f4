"""The paper's 2-D experiments as reproducible figures (issue 7; Bauer, Eslitzbichler, Grasmair 2017, ch. 6.1).

(a) Open plane curves (Figs. 6.1-6.3): the graphs of two functions on [0, 1], one with three maxima and one with
    two. Matched without landmarks (Fig. 6.2) the DP maps c0's first and last maxima to c1's and squeezes the
    middle one into c1's minimum; the three landmark choices of Fig. 6.3 force other correspondences:
    "merge_first" (c0's first two maxima merge into c1's first: landmark c0's first minimum -> c1's first
    maximum, c0's last maximum -> c1's last), the mirrored "merge_last", and "min_to_min" (first maximum to
    first, c0's first minimum to c1's middle minimum, c0's last two maxima merge into c1's last maximum).
(b) Closed hand outlines (Fig. 6.7): two parametric hands (palm, wrist, five fingers with different spreads,
    lengths and widths), interpolated along the closed geodesic (:mod:`pipeline.elastic.closed`) without
    landmarks, with landmarks at the index and ring fingertips, and with an unsuitable choice (index tip to
    middle tip, ring tip to little tip: the correspondence is off by one finger).

Open matching is :func:`pipeline.elastic.align.align` (the DP, then the gradient refinement,
the lower of the two) of energy (3.1), the geodesic the straight SRV line (Satz 1);
closed matching is :func:`pipeline.elastic.closed.match_closed` (energy 3.2) and the closed geodesic
Exp_{q0}(tau Log_{q0}(q1 o phi)). Landmark times are normalised times on each curve.

Entry points: :func:`run_experiments` (the data) and :func:`make_figures` (the PNGs, written atomically).
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from pipeline.elastic import closed as cl
from pipeline.elastic.align import AlignOptions, align
from pipeline.elastic.closed_geodesic import geodesic_path
from pipeline.elastic.closed_manifold import closed_curve
from pipeline.elastic.curves import open_geodesic
from pipeline.elastic.energy import DEFAULT_LANDMARK_WEIGHT
from pipeline.elastic.srv import srv
from pipeline.errors import InputError
from pipeline.io.atomic import write_bytes_atomic

__all__ = [
    "RESOLUTIONS",
    "ClosedExperiment",
    "Experiments",
    "HandSpec",
    "OpenExperiment",
    "hand_outline",
    "make_figures",
    "match_open",
    "open_curves",
    "run_experiments",
]

#: Sample counts per resolution: open curves (nodes), hand outlines (samples), geodesic times shown.
RESOLUTIONS: dict[str, dict[str, int]] = {
    "low": {"open_nodes": 101, "hand_samples": 128, "taus": 5},
    "full": {"open_nodes": 401, "hand_samples": 400, "taus": 7},
}


# ----------------------------------------------------------------------------------------------------------
# (a) open plane curves
# ----------------------------------------------------------------------------------------------------------

_OPEN0: dict[str, Any] = {"centres": (0.2, 0.5, 0.8), "heights": (1.0, 0.7, 1.0), "width": 0.06}
_OPEN1: dict[str, Any] = {"centres": (0.3, 0.7), "heights": (1.0, 1.0), "width": 0.08}


def _bumps(t: np.ndarray, centres: Sequence[float], heights: Sequence[float], width: float) -> np.ndarray:
    return np.asarray(sum(h * np.exp(-0.5 * ((t - c) / width) ** 2) for c, h in zip(centres, heights, strict=True)))


def _extrema(spec: dict) -> tuple[np.ndarray, np.ndarray]:
    """Interior maxima and minima (parameter values) of the bump function, from a dense grid refined by a
    parabola through the three samples around each discrete extremum."""
    t = np.linspace(0.0, 1.0, 200_001)
    f = _bumps(t, spec["centres"], spec["heights"], spec["width"])
    i = np.arange(1, t.size - 1)
    dt = t[1] - t[0]

    def refine(idx: np.ndarray) -> np.ndarray:
        a, b, c = f[idx - 1], f[idx], f[idx + 1]
        return t[idx] + 0.5 * dt * (a - c) / (a - 2 * b + c)

    maxima = i[(f[i] > f[i - 1]) & (f[i] >= f[i + 1])]
    minima = i[(f[i] < f[i - 1]) & (f[i] <= f[i + 1])]
    return refine(maxima), refine(minima)


def open_curves(n_nodes: int) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """The two open plane curves of Fig. 6.1 at n_nodes uniform nodes: graphs t -> (t, f(t)).

    Returns
    -------
    c0 (three maxima), c1 (two maxima), and their extrema {"max0", "min0", "max1", "min1"} (parameter values;
    c0 has two interior minima, c1 one).
    """
    t = np.linspace(0.0, 1.0, int(n_nodes))
    c0 = np.stack([t, _bumps(t, _OPEN0["centres"], _OPEN0["heights"], _OPEN0["width"])], axis=1)
    c1 = np.stack([t, _bumps(t, _OPEN1["centres"], _OPEN1["heights"], _OPEN1["width"])], axis=1)
    max0, min0 = _extrema(_OPEN0)
    max1, min1 = _extrema(_OPEN1)
    return c0, c1, {"max0": max0, "min0": min0, "max1": max1, "min1": min1}


def _open_landmark_choices(ext: dict[str, np.ndarray]) -> dict[str, tuple[str, np.ndarray, np.ndarray]]:
    """The landmark choices of Fig. 6.3: name -> (title, theta0, theta1)."""
    max0, min0, max1, min1 = ext["max0"], ext["min0"], ext["max1"], ext["min1"]
    return {
        "merge_first": (
            "first two maxima of c0 merge into c1's first",
            np.array([min0[0], max0[2]]),
            np.array([max1[0], max1[1]]),
        ),
        "merge_last": (
            "mirrored: last two maxima of c0 merge into c1's last",
            np.array([max0[0], min0[1]]),
            np.array([max1[0], max1[1]]),
        ),
        "min_to_min": (
            "max to max, first min to middle min, last two maxima merge",
            np.array([max0[0], min0[0], min0[1]]),
            np.array([max1[0], min1[0], max1[1]]),
        ),
    }


@dataclass(frozen=True)
class OpenExperiment:
    """One open-curve matching: the warp, its landmark residuals, energy (3.1) and the geodesic curves.

    phi holds node values at c0's nodes (c0's time -> c1's time); residuals = phi(theta0) - theta1;
    curves[i] is the geodesic curve at taus[i] from c0 (tau = 0) to c1 o phi (tau = 1).
    """

    name: str
    title: str
    c0: np.ndarray
    c1: np.ndarray
    theta0: np.ndarray
    theta1: np.ndarray
    phi: np.ndarray
    residuals: np.ndarray
    data: float
    landmark: float
    energy: float
    taus: np.ndarray
    curves: list[np.ndarray]
    extrema: dict[str, np.ndarray] = field(default_factory=dict)


def match_open(
    c0: np.ndarray,
    c1: np.ndarray,
    theta0: Sequence[float] | np.ndarray = (),
    theta1: Sequence[float] | np.ndarray = (),
    landmark_weight: float = DEFAULT_LANDMARK_WEIGHT,
    M: int = 6,
    refine: bool = True,
) -> tuple[np.ndarray, float, float]:
    """Warp of c1 onto c0 minimising energy (3.1): DP, then gradient refinement (kept if it lowers the energy).

    Returns
    -------
    phi (n0,) node values, data term, landmark term.
    """
    al = align(srv(c0), srv(c1), theta0, theta1, landmark_weight=landmark_weight if len(theta0) else 0.0,
               options=AlignOptions(M=M, refine=refine))
    phi, data, landmark = np.asarray(al.phi), float(al.energy.data), float(al.energy.landmark)
    return phi, data, landmark


def _open_experiment(name, title, c0, c1, theta0, theta1, taus, ext) -> OpenExperiment:
    phi, data, landmark = match_open(c0, c1, theta0, theta1)
    n1 = c1.shape[0]
    s1 = np.linspace(0.0, 1.0, n1)
    c1_phi = np.stack([np.interp(phi, s1, c1[:, j]) for j in range(c1.shape[1])], axis=1)
    curves = [open_geodesic(c0, c1_phi, float(tau)).curve for tau in taus]
    t0 = np.linspace(0.0, 1.0, c0.shape[0])
    residuals = np.interp(theta0, t0, phi) - theta1 if len(theta0) else np.zeros(0)
    return OpenExperiment(
        name=name,
        title=title,
        c0=c0,
        c1=c1,
        theta0=np.asarray(theta0, dtype=float),
        theta1=np.asarray(theta1, dtype=float),
        phi=phi,
        residuals=residuals,
        data=data,
        landmark=landmark,
        energy=data + landmark,
        taus=np.asarray(taus, dtype=float),
        curves=curves,
        extrema=ext,
    )


# ----------------------------------------------------------------------------------------------------------
# (b) closed hand outlines
# ----------------------------------------------------------------------------------------------------------

FINGERS = ("little", "ring", "middle", "index", "thumb")


@dataclass(frozen=True)
class HandSpec:
    """A parametric hand: a round palm of radius palm_radius, a wrist at the bottom and five fingers.

    Each finger f (in the order of :data:`FINGERS`, counter-clockwise) is a straight strip of width widths[f]
    leaving the palm at angle angles_deg[f] (0 = +x, counter-clockwise), reaching lengths[f] beyond the palm's
    rim, with a round tip.
    """

    angles_deg: tuple[float, float, float, float, float]
    lengths: tuple[float, float, float, float, float]
    widths: tuple[float, float, float, float, float]
    palm_radius: float = 1.0
    wrist_width: float = 1.4
    wrist_length: float = 1.0


#: Fingers spread wide (hand 0) and held together with the thumb closer in (hand 1).
HAND_SPREAD = HandSpec(
    angles_deg=(28.0, 58.0, 88.0, 118.0, 172.0),
    lengths=(0.95, 1.3, 1.45, 1.35, 0.95),
    widths=(0.26, 0.3, 0.32, 0.3, 0.38),
)
HAND_CLOSED = HandSpec(
    angles_deg=(50.0, 70.0, 90.0, 110.0, 145.0),
    lengths=(1.0, 1.35, 1.5, 1.4, 0.85),
    widths=(0.24, 0.28, 0.3, 0.28, 0.36),
)

#: Hand 1's outline starts this fraction of its perimeter further on than hand 0's (near the thumb).
HAND_CLOSED_START = 0.37


def _protrusion(radius: float, angle: float, width: float, length: float, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Dense points (counter-clockwise) of a strip with a round end leaving the circle at `angle`: up the right
    side, round the tip, down the left side; and the tip point."""
    alpha = np.arcsin(min(0.5 * width / radius, 0.99))
    u = np.array([np.cos(angle), np.sin(angle)])
    nrm = np.array([-np.sin(angle), np.cos(angle)])
    base = radius * np.cos(alpha)
    top = radius + length - 0.5 * width  # centre of the round tip, along the axis
    side = np.linspace(base, top, max(int((top - base) / step), 2))
    right = side[:, None] * u + (-0.5 * width) * nrm
    arc = np.linspace(-0.5 * np.pi, 0.5 * np.pi, max(int(0.5 * np.pi * width / step), 4))[1:-1]
    tip = top * u + 0.5 * width * (np.cos(arc)[:, None] * u + np.sin(arc)[:, None] * nrm)
    left = side[::-1, None] * u + (0.5 * width) * nrm
    return np.vstack([right, tip, left]), (top + 0.5 * width) * u


def _arc_resample(pts: np.ndarray, n: int) -> np.ndarray:
    """n points of the closed polygon pts, uniformly spaced in arc length, starting at pts[0]."""
    seg = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    closed = np.vstack([pts, pts[:1]])
    u = np.arange(n) * (s[-1] / n)
    return np.stack([np.interp(u, s, closed[:, j]) for j in range(2)], axis=1)


def hand_outline(
    spec: HandSpec, n: int, smoothing: float = 0.004, start_fraction: float = 0.0
) -> tuple[np.ndarray, dict[str, float]]:
    """The closed outline (n, 2) of a parametric hand, counter-clockwise, uniform in arc length, with the
    corners rounded by a Gaussian low-pass of relative width `smoothing` (a fraction of the perimeter). The
    outline starts at the right side of the palm (angle 0), moved on by start_fraction of the perimeter.

    Returns
    -------
    points (n, 2) and the fingertips' normalised times {finger name: k/n of the nearest sample}.
    """
    r = spec.palm_radius
    step = 0.004 * r
    parts = [(np.deg2rad(a), w, ln, name) for a, w, ln, name in zip(
        spec.angles_deg, spec.widths, spec.lengths, FINGERS, strict=True
    )]
    parts.append((1.5 * np.pi, spec.wrist_width, spec.wrist_length, "wrist"))
    parts.sort(key=lambda p: p[0])
    dense: list[np.ndarray] = []
    tips: dict[str, np.ndarray] = {}
    start = 0.0
    for angle, width, length, name in parts:
        alpha = np.arcsin(min(0.5 * width / r, 0.99))
        theta = np.linspace(start, angle - alpha, max(int(r * (angle - alpha - start) / step), 2))
        dense.append(r * np.stack([np.cos(theta), np.sin(theta)], axis=1)[:-1])
        pts, tip = _protrusion(r, angle, width, length, step)
        dense.append(pts)
        tips[name] = tip
        start = angle + alpha
    theta = np.linspace(start, 2 * np.pi, max(int(r * (2 * np.pi - start) / step), 2))[:-1]
    dense.append(r * np.stack([np.cos(theta), np.sin(theta)], axis=1))
    poly = np.vstack(dense)
    m = 4096
    fine = _arc_resample(poly, m)
    freq = np.fft.fftfreq(m, d=1.0 / m)
    gain = np.exp(-0.5 * (2 * np.pi * freq * smoothing) ** 2)[:, None]
    fine = np.real(np.fft.ifft(np.fft.fft(fine, axis=0) * gain, axis=0))
    out = _arc_resample(fine, int(n))
    # move the start point (a cyclic roll): the matching must find it again
    out = np.roll(out, -int(round(start_fraction * n)), axis=0)
    tip_times = {
        name: float(np.argmin(np.linalg.norm(out - tips[name], axis=1)) / n) for name in FINGERS
    }
    return out, tip_times


@dataclass(frozen=True)
class ClosedExperiment:
    """One closed matching of the hands: the landmarks, the match (energy 3.2) and the geodesic curves."""

    name: str
    title: str
    c0: np.ndarray
    c1: np.ndarray
    theta0: np.ndarray
    theta1: np.ndarray
    match: cl.ClosedMatch
    taus: np.ndarray
    curves: list[np.ndarray]


def _closed_experiment(name, title, c0, c1, theta0, theta1, taus) -> ClosedExperiment:
    m = cl.match_closed(c0, c1, theta0, theta1)
    qs = geodesic_path(m.q0, m.q1_matched, taus, v=m.log)
    cen0, cen1 = c0.mean(axis=0), c1.mean(axis=0)
    curves = [
        closed_curve(q, centroid=(1 - tau) * cen0 + tau * cen1) for q, tau in zip(qs, taus, strict=True)
    ]
    return ClosedExperiment(
        name=name,
        title=title,
        c0=c0,
        c1=c1,
        theta0=np.asarray(theta0, dtype=float),
        theta1=np.asarray(theta1, dtype=float),
        match=m,
        taus=np.asarray(taus, dtype=float),
        curves=curves,
    )


# ----------------------------------------------------------------------------------------------------------
# All experiments, and the figures
# ----------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Experiments:
    """The data behind the figures: open experiments by name ("free", "merge_first", "merge_last",
    "min_to_min"), closed ones ("hands_free", "hands_landmarks", "hands_unsuitable")."""

    resolution: str
    open: dict[str, OpenExperiment]
    closed: dict[str, ClosedExperiment]


def run_experiments(resolution: str = "low") -> Experiments:
    """Run the seven matchings of issue 7 at the given resolution ("low" for tests, "full" for the figures)."""
    if resolution not in RESOLUTIONS:
        raise InputError(f"resolution must be one of {sorted(RESOLUTIONS)}, got {resolution!r}")
    cfg = RESOLUTIONS[resolution]
    taus = np.linspace(0.0, 1.0, cfg["taus"])
    c0, c1, ext = open_curves(cfg["open_nodes"])
    empty = np.zeros(0)
    opens = {"free": _open_experiment("free", "without landmarks", c0, c1, empty, empty, taus, ext)}
    for key, (title, th0, th1) in _open_landmark_choices(ext).items():
        opens[key] = _open_experiment(key, title, c0, c1, th0, th1, taus, ext)

    h0, tips0 = hand_outline(HAND_SPREAD, cfg["hand_samples"])
    h1, tips1 = hand_outline(HAND_CLOSED, cfg["hand_samples"], start_fraction=HAND_CLOSED_START)
    closed = {
        "hands_free": _closed_experiment("hands_free", "without landmarks", h0, h1, empty, empty, taus),
        "hands_landmarks": _closed_experiment(
            "hands_landmarks",
            "landmarks: index and ring fingertips",
            h0,
            h1,
            np.array([tips0["ring"], tips0["index"]]),
            np.array([tips1["ring"], tips1["index"]]),
            taus,
        ),
        "hands_unsuitable": _closed_experiment(
            "hands_unsuitable",
            "unsuitable: index -> middle tip, ring -> little tip",
            h0,
            h1,
            np.array([tips0["ring"], tips0["index"]]),
            np.array([tips1["little"], tips1["middle"]]),
            taus,
        ),
    }
    return Experiments(resolution=resolution, open=opens, closed=closed)


#: The files :func:`make_figures` writes into its folder: Figs. 6.1, 6.2, 6.3 and 6.7.
FIGURE_NAMES = (
    "curves2d_fig6_1_open_curves.png", "curves2d_fig6_2_open_matching.png", "curves2d_fig6_3_open_landmarks.png",
    "curves2d_fig6_7_hands.png",
)


def check_figure_outputs(out_dir: str | Path) -> None:
    """Refuse, before any work, a folder the figures cannot be written into (a file, an unwritable folder)."""
    from pipeline.io.safe_paths import check_outputs

    check_outputs([(Path(out_dir) / n, (".png",), "the figure") for n in FIGURE_NAMES], [])


def _save(fig: Figure, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return write_bytes_atomic(path, buf.getvalue())


def _plot_warp(ax, phi: np.ndarray, theta0: np.ndarray, theta1: np.ndarray, closed: bool = False) -> None:
    t = np.linspace(0.0, 1.0, phi.shape[0])
    if closed:  # a circle map: c1's time mod 1 (the jump is where the start point of c1 is passed)
        ax.plot(t, np.mod(phi, 1.0), ".", ms=1.5, color="C0")
    else:
        ax.plot(t, phi, "C0")
    ax.plot([0, 1], [0, 1], color="0.8", lw=0.8, zorder=0)
    if len(theta0):
        ax.plot(theta0, theta1, "o", mfc="none", color="C3", label="landmarks")
        ax.legend(loc="upper left", fontsize=7)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_aspect("equal")
    ax.set_xlabel("t (c0)", fontsize=8)
    ax.set_ylabel("phi(t) (c1)", fontsize=8)
    ax.tick_params(labelsize=7)


def _fig_open_curves(ex: Experiments, out: Path) -> Path:
    e = ex.open["free"]
    fig = Figure(figsize=(7, 2.8))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(*e.c0.T, "C0", label="c0 (three maxima)")
    ax.plot(*e.c1.T, "C1", label="c1 (two maxima)")
    ax.legend(fontsize=8)
    ax.set_title("Fig. 6.1: two open plane curves", fontsize=10)
    fig.tight_layout()
    return _save(fig, out / FIGURE_NAMES[0])


def _geodesic_panel(ax, e: OpenExperiment, spacing: float = 1.3) -> None:
    """Curves along the geodesic stacked downwards (tau = 0 on top), with matched points joined."""
    n = len(e.curves)
    colours = [(1 - tau, 0.3, tau) for tau in e.taus]
    for i, (curve, tau) in enumerate(zip(e.curves, e.taus, strict=True)):
        ax.plot(curve[:, 0], curve[:, 1] - spacing * i, color=colours[i], lw=1.2)
        ax.text(-0.04, -spacing * i + 0.2, f"tau={tau:.2f}", fontsize=7, ha="right")
    # correspondence between c0 (top) and the last curve c1 o phi (bottom) at a few nodes
    first, last = e.curves[0], e.curves[-1]
    idx = np.linspace(0, first.shape[0] - 1, 24).astype(int)
    for k in idx:
        ax.plot(
            [first[k, 0], last[k, 0]], [first[k, 1], last[k, 1] - spacing * (n - 1)], color="0.85", lw=0.5, zorder=0
        )
    ax.set_xlim(-0.2, 1.05)
    ax.set_yticks([])
    ax.tick_params(labelsize=7)


def _fig_open_free(ex: Experiments, out: Path) -> Path:
    e = ex.open["free"]
    fig = Figure(figsize=(9, 5))
    ax = fig.add_subplot(1, 2, 1)
    _geodesic_panel(ax, e)
    ax.set_title("geodesic from c0 (top) to c1 (bottom)", fontsize=9)
    ax2 = fig.add_subplot(1, 2, 2)
    _plot_warp(ax2, e.phi, e.theta0, e.theta1)
    ext = e.extrema
    ax2.plot(ext["max0"][[0, -1]], ext["max1"][[0, -1]], "x", color="C2", label="first/last maxima")
    ax2.legend(loc="upper left", fontsize=7)
    ax2.set_title(f"warp phi, energy (3.1) = {e.energy:.4f}", fontsize=9)
    fig.suptitle("Fig. 6.2: matching without landmarks", fontsize=10)
    fig.tight_layout()
    return _save(fig, out / FIGURE_NAMES[1])


def _fig_open_landmarks(ex: Experiments, out: Path) -> Path:
    keys = ["merge_first", "merge_last", "min_to_min"]
    fig = Figure(figsize=(12, 9))
    for col, key in enumerate(keys):
        e = ex.open[key]
        ax = fig.add_subplot(2, 3, col + 1)
        _geodesic_panel(ax, e)
        for th in e.theta0:
            y0 = np.interp(th, np.linspace(0, 1, e.c0.shape[0]), e.c0[:, 1])
            ax.plot(th, y0, "o", color="C3", ms=4)
        ax.set_title(e.title, fontsize=8)
        ax2 = fig.add_subplot(2, 3, col + 4)
        _plot_warp(ax2, e.phi, e.theta0, e.theta1)
        ax2.set_title(f"max |residual| = {np.max(np.abs(e.residuals)):.1e}, E = {e.energy:.3f}", fontsize=8)
    fig.suptitle("Fig. 6.3: three landmark choices (red: landmarks on c0)", fontsize=10)
    fig.tight_layout()
    return _save(fig, out / FIGURE_NAMES[2])


def _fig_hands(ex: Experiments, out: Path) -> Path:
    keys = ["hands_free", "hands_landmarks", "hands_unsuitable"]
    ntau = len(ex.closed[keys[0]].taus)
    fig = Figure(figsize=(2.0 * ntau + 2.6, 7.5))
    grid = fig.add_gridspec(3, ntau + 1, width_ratios=[1.0] * ntau + [1.2])
    for row, key in enumerate(keys):
        e = ex.closed[key]
        m = e.match
        for i, (curve, tau) in enumerate(zip(e.curves, e.taus, strict=True)):
            ax = fig.add_subplot(grid[row, i])
            closed_curve = np.vstack([curve, curve[:1]])
            ax.fill(closed_curve[:, 0], closed_curve[:, 1], color=(1 - tau, 0.35, tau), alpha=0.25)
            ax.plot(closed_curve[:, 0], closed_curve[:, 1], color=(1 - tau, 0.35, tau), lw=1.0)
            if len(e.theta0):
                # the landmarks travel with c0's parameter: their positions along the geodesic
                k = np.round(e.theta0 * curve.shape[0]).astype(int) % curve.shape[0]
                ax.plot(curve[k, 0], curve[k, 1], "o", color="k", ms=3)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"tau={tau:.2f}", fontsize=7)
            if i == 0:
                ax.set_ylabel(e.title, fontsize=7)
        ax = fig.add_subplot(grid[row, ntau])
        _plot_warp(ax, m.phi, e.theta0, e.theta1, closed=True)
        ax.set_title(f"d = {m.distance:.3f}, E(3.2) = {m.energy:.3f}", fontsize=7)
    fig.suptitle("Fig. 6.7: closed geodesics between two hands (black dots: landmarks)", fontsize=10)
    fig.tight_layout()
    return _save(fig, out / FIGURE_NAMES[3])


def make_figures(
    out_dir: str | Path, resolution: str = "low", experiments: Experiments | None = None
) -> list[Path]:
    """Write the figures of issue 7 as PNGs into out_dir (atomically) and return their paths.

    Parameters
    ----------
    out_dir : folder (created if needed).
    resolution : "low" (fast, for tests) or "full" (the figures), see :data:`RESOLUTIONS`.
    experiments : the data from :func:`run_experiments` (computed here if not given).

    Returns
    -------
    Paths of Fig. 6.1 (the open curves), 6.2 (matching without landmarks), 6.3 (three landmark choices) and
    6.7 (the hands).
    """
    check_figure_outputs(out_dir)
    ex = run_experiments(resolution) if experiments is None else experiments
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [_fig_open_curves(ex, out), _fig_open_free(ex, out), _fig_open_landmarks(ex, out), _fig_hands(ex, out)]
