"""Figures a person can look at: warps, stick-figure strips, foot trajectories, metric grids, signals.

Every function takes data (Motions, arrays), draws one figure and writes it as a PNG **atomically**
(:func:`pipeline.atomic.write_bytes_atomic`: a reader never sees half a file). Figures are built on
:class:`matplotlib.figure.Figure` with the Agg canvas directly, never through pyplot's global figure registry, so
nothing leaks between calls or threads, and importing this module does not change the caller's backend.

Output is deterministic: the PNG carries no ``Software`` tag or timestamp, so re-rendering the same data gives
byte-identical files (a batch re-run does not show every figure as changed). The pixel size of every image is
``figsize_in * dpi`` exactly (no ``bbox_inches="tight"``, which would crop to a data-dependent size).

Lengths are shown in metres when :func:`pipeline.metrics.guess_unit` recognises the clip's unit, else in file
units (the axis label says which). Times are in seconds. Warps and landmarks use the normalised time of
DESIGN.md section 4 (``t in [0, 1]`` over a clip, ``phi`` maps A's time to B's time) and are drawn in seconds.
"""

from __future__ import annotations

import io
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pipeline.atomic import write_bytes_atomic
from pipeline.kinematics import end_site_positions, forward_kinematics
from pipeline.motion import Motion

__all__ = [
    "FOOT_NAME_PATTERNS",
    "find_feet",
    "forward_axis_of",
    "limb_side",
    "plot_comparison_grid",
    "plot_foot_trajectories",
    "plot_signal",
    "plot_stick_strip",
    "plot_warp",
]

_UP = {"X": 0, "Y": 1, "Z": 2}

#: Colours: left limbs blue, right limbs vermilion, the rest dark grey (Okabe-Ito, readable with colour blindness).
SIDE_COLOURS = {"left": "#0072B2", "right": "#D55E00", "centre": "#404040"}
#: Colour cycle for methods / motions / series (Okabe-Ito, then greys).
_CYCLE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#999999")

#: Foot joint spellings per side, in order of preference (toe before ankle: the toe is what touches the ground
#: last, and DESIGN.md section 6 measures contact at "toe or ankle"). Matched on the name after any ``prefix:``,
#: case-insensitively, ignoring ``_``, spaces and ``-``.
FOOT_NAME_PATTERNS = {
    "left": ("LeftToeBase", "LeftToe", "Toes_L", "Toe_L", "L_Toe", "LeftFoot", "LeftAnkle", "Foot_L", "L_Foot",
             "Ankle_L", "L_Ankle"),
    "right": ("RightToeBase", "RightToe", "Toes_R", "Toe_R", "R_Toe", "RightFoot", "RightAnkle", "Foot_R",
              "R_Foot", "Ankle_R", "R_Ankle"),
}


# ---------------------------------------------------------------------------------------------------------------
# Plumbing


def _new_figure(figsize_in: tuple[float, float], dpi: float, **kw) -> Figure:
    w, h = (float(x) for x in figsize_in)
    if not (w > 0 and h > 0 and math.isfinite(w) and math.isfinite(h)):
        raise ValueError(f"figsize_in must be two positive numbers (inches), got {figsize_in!r}")
    if not (dpi > 0 and math.isfinite(dpi)):
        raise ValueError(f"dpi must be positive, got {dpi!r}")
    fig = Figure(figsize=(w, h), dpi=dpi, layout="constrained", **kw)
    FigureCanvasAgg(fig)  # attach the Agg canvas explicitly: no pyplot, no global backend switch
    return fig


def _save(fig: Figure, path: str | Path, dpi: float) -> Path:
    """Render ``fig`` to PNG bytes in memory and write them atomically."""
    buf = io.BytesIO()
    # No Software tag (it carries the matplotlib version) and no other metadata: identical data, identical bytes.
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return write_bytes_atomic(path, buf.getvalue())


def _scales(motions: Mapping[str, Motion]) -> tuple[str, dict[str, float]]:
    """Per-motion factor to the display unit and the unit's name (``"m"`` or ``"file units"``)."""
    from pipeline.metrics import guess_unit

    out = {}
    for name, m in motions.items():
        try:
            out[name] = float(guess_unit(m)[1])
        except ValueError:
            return "file units", {n: 1.0 for n in motions}
    return "m", out


def _check_motions(motions: Mapping[str, Motion], what: str) -> None:
    if not isinstance(motions, Mapping) or not motions:
        raise ValueError(f"{what}: need a non-empty dict of name -> Motion")
    for name, m in motions.items():
        if not isinstance(m, Motion):
            raise ValueError(f"{what}: {name!r} is a {type(m).__name__}, not a Motion")
        if m.n_frames < 1:
            raise ValueError(f"{what}: motion {name!r} has no frames")


def _up_index(up_axis: str) -> int:
    try:
        return _UP[up_axis.upper()]
    except (KeyError, AttributeError):
        raise ValueError(f"up_axis must be 'X', 'Y' or 'Z', got {up_axis!r}") from None


def _norm_name(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.rsplit(":", 1)[-1].lower())


def limb_side(name: str) -> str:
    """``"left"``, ``"right"`` or ``"centre"`` from a joint name.

    Left: the name (after any ``prefix:``) contains ``Left``, starts with ``L_``/``L `` or ends with ``_L``/`` L``,
    or has a `` L `` word (``Bip01 L Thigh``); right likewise with ``Right``/``R``.
    """
    n = name.rsplit(":", 1)[-1]
    low = n.lower()
    for side, word, letter in (("left", "left", "L"), ("right", "right", "R")):
        if word in low:
            return side
        if re.search(rf"(^|[ _.\-]){letter}([ _.\-]|$)", n):
            return side
    return "centre"


def forward_axis_of(motion: Motion, up_axis: str = "Y") -> np.ndarray:
    """Principal horizontal travel direction of a clip, a unit 3-vector with zero up component.

    Takes the first joint (depth first) whose world position moves horizontally (the root, or e.g. Bandai's
    ``Hips`` below a static ``joint_Root``), and returns the first principal axis of its horizontal positions
    (largest-variance direction), signed so that the clip's net displacement along it is positive. A clip that
    does not move horizontally gets the fallback below.

    Parameters
    ----------
    motion : Motion
    up_axis : "X", "Y" or "Z"

    Returns
    -------
    ndarray, shape (3,)
        For ``up_axis="Y"`` the fallback is ``(0, 0, 1)`` (+Z, BVH's usual facing); for Z-up it is ``(0, 1, 0)``;
        for X-up ``(0, 0, 1)``.
    """
    pos = forward_kinematics(motion).positions if motion.n_frames >= 2 else None
    return _forward_and_mover(pos, _up_index(up_axis))[0]


def _forward_and_mover(pos: np.ndarray | None, ax: int) -> tuple[np.ndarray, int]:
    """(forward axis, locomotion joint) from world positions ``(F, J, 3)``; see :func:`forward_axis_of`.

    The locomotion joint is the first joint that moves horizontally, else joint 0.
    """
    fallback = np.zeros(3)
    fallback[2 if ax != 2 else 1] = 1.0
    if pos is None or pos.shape[0] < 2 or pos.shape[1] == 0:
        return fallback, 0
    horiz = [c for c in range(3) if c != ax]
    extent = float(np.ptp(pos[:, :, horiz].reshape(-1, 2), axis=0).max())
    # Relative tolerance: rounding in the FK of a static joint must not count as travel.
    tol = 1e-9 * max(extent, float(np.abs(pos).max()), 1e-12)
    for j in range(pos.shape[1]):
        h = pos[:, j, horiz]
        if float(np.ptp(h, axis=0).max()) <= tol:
            continue
        _, _, vt = np.linalg.svd(h - h.mean(axis=0), full_matrices=False)
        d2 = vt[0]
        if float((h[-1] - h[0]) @ d2) < 0:
            d2 = -d2
        out = np.zeros(3)
        out[horiz] = d2
        return out / np.linalg.norm(out), j
    return fallback, 0


def find_feet(motion: Motion, foot_names: Mapping[str, str] | Sequence[str] | None = None) -> dict[str, int]:
    """Joint index of the left and right foot (toe preferred, else ankle) by :data:`FOOT_NAME_PATTERNS`.

    Parameters
    ----------
    motion : Motion
    foot_names : {"left": name, "right": name} or (left, right), optional
        Explicit joint names; they override the patterns.

    Raises
    ------
    ValueError
        If a foot cannot be found (the message lists the joints and suggests ``foot_names``).
    """
    sk = motion.skeleton
    if foot_names is not None:
        if isinstance(foot_names, Mapping):
            given = {"left": foot_names["left"], "right": foot_names["right"]}
        else:
            left, right = foot_names
            given = {"left": left, "right": right}
        try:
            return {s: sk.index(n) for s, n in given.items()}
        except KeyError as e:
            raise ValueError(f"{motion.source or 'clip'}: {e.args[0]}") from None
    names = [_norm_name(n) for n in sk.names]
    out = {}
    for side, patterns in FOOT_NAME_PATTERNS.items():
        for p in patterns:
            want = _norm_name(p)
            if want in names:
                out[side] = names.index(want)
                break
        else:
            raise ValueError(
                f"{motion.source or 'clip'}: no {side} foot joint found (tried {', '.join(patterns)}); "
                f"joints are {sk.names}; pass foot_names={{'left': ..., 'right': ...}}"
            )
    return out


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


# ---------------------------------------------------------------------------------------------------------------
# Warp


def plot_warp(
    path: str | Path,
    grid: np.ndarray,
    phi: np.ndarray,
    theta_a: Sequence[float] = (),
    theta_b: Sequence[float] = (),
    *,
    n_frames_a: int,
    n_frames_b: int,
    frame_time_a_s: float,
    frame_time_b_s: float,
    title: str | None = None,
    other_warps: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
    figsize_in: tuple[float, float] = (7.0, 7.5),
    dpi: float = 100,
) -> Path:
    """Plot a warp ``phi`` (A's time -> B's time, DESIGN.md section 4) in seconds, with its landmarks.

    Two panels sharing A's time axis. Top: ``B time = phi(A time)`` against the diagonal (the uniform stretch
    ``phi = id``, which maps A's start and end onto B's), landmark targets ``(theta_a_i, theta_b_i)`` as open
    circles and where the warp sends them, ``(theta_a_i, phi(theta_a_i))``, as filled dots. Bottom: the same
    curves as their deviation from the uniform stretch in B's frames, ``(phi(t) - t) (n_b - 1)``, where small
    warps become visible; the landmark residuals ``phi(theta_a_i) - theta_b_i`` (eq. 3.1's landmark term) are the
    vertical gaps between circles and dots, and the largest is quoted in the legend (frames and ms).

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
    g, p = _warp_arrays(grid, phi, "plot_warp")
    ta = np.asarray(theta_a, dtype=np.float64).reshape(-1)
    tb = np.asarray(theta_b, dtype=np.float64).reshape(-1)
    if ta.shape != tb.shape:
        raise ValueError(f"plot_warp: theta_a has {ta.size} landmarks, theta_b {tb.size}")
    if not (np.all(np.isfinite(ta)) and np.all(np.isfinite(tb))):
        raise ValueError("plot_warp: landmarks must be finite")
    for n, ft, who in ((n_frames_a, frame_time_a_s, "a"), (n_frames_b, frame_time_b_s, "b")):
        if int(n) != n or n < 2:
            raise ValueError(f"plot_warp: n_frames_{who} must be an integer >= 2, got {n!r}")
        if not (ft > 0 and math.isfinite(ft)):
            raise ValueError(f"plot_warp: frame_time_{who}_s must be positive, got {ft!r}")
    others = {name: _warp_arrays(og, op, f"plot_warp: other warp {name!r}")
              for name, (og, op) in (other_warps or {}).items()}

    dur_a = (n_frames_a - 1) * frame_time_a_s
    dur_b = (n_frames_b - 1) * frame_time_b_s
    fr_b = n_frames_b - 1  # normalised B time -> B frames

    fig = _new_figure(figsize_in, dpi)
    ax, dev = fig.subplots(2, 1, sharex=True, height_ratios=(2.2, 1.0))

    ax.plot([0, dur_a], [0, dur_b], color="0.6", lw=1.0, ls=":", label="uniform stretch (diagonal)")
    dev.axhline(0.0, color="0.6", lw=1.0, ls=":")
    for k, (name, (og, op)) in enumerate(others.items()):
        c = _CYCLE[(k + 1) % len(_CYCLE)]
        ax.plot(og * dur_a, op * dur_b, color=c, lw=1.3, ls="--", label=name)
        dev.plot(og * dur_a, (op - og) * fr_b, color=c, lw=1.3, ls="--")
    ax.plot(g * dur_a, p * dur_b, color=_CYCLE[0], lw=2.0, label="warp $\\varphi$")
    dev.plot(g * dur_a, (p - g) * fr_b, color=_CYCLE[0], lw=2.0)

    if ta.size:
        hit = np.interp(ta, g, p)
        res_frames = (hit - tb) * fr_b
        worst = float(np.max(np.abs(res_frames)))
        ax.vlines(ta * dur_a, np.minimum(hit, tb) * dur_b, np.maximum(hit, tb) * dur_b, color="k", lw=0.8)
        ax.plot(ta * dur_a, tb * dur_b, "o", mfc="none", mec="k", ms=8, mew=1.3,
                label=f"landmark targets ($\\theta_A \\to \\theta_B$, {ta.size})")
        ax.plot(ta * dur_a, hit * dur_b, "o", color=_CYCLE[0], mec="k", ms=4.5,
                label=(f"$\\varphi(\\theta_A)$: max residual {worst:.3g} frames "
                       f"({worst * frame_time_b_s * 1e3:.3g} ms)"))
        dev.vlines(ta * dur_a, np.minimum(hit - ta, tb - ta) * fr_b, np.maximum(hit - ta, tb - ta) * fr_b,
                   color="k", lw=0.8)
        dev.plot(ta * dur_a, (tb - ta) * fr_b, "o", mfc="none", mec="k", ms=8, mew=1.3)
        dev.plot(ta * dur_a, (hit - ta) * fr_b, "o", color=_CYCLE[0], mec="k", ms=4.5)

    ax.set_xlim(0, dur_a)
    ax.set_ylim(0, dur_b)
    ax.set_ylabel(f"B time (s)   [{n_frames_b} frames, {1 / frame_time_b_s:.4g} fps]")
    ax.grid(True, color="0.9", lw=0.6)
    ax.legend(loc="upper left", fontsize="small", framealpha=0.9)
    ax.set_title(title or "Time warp: B time against A time")
    dev.set_xlabel(f"A time (s)   [{n_frames_a} frames, {1 / frame_time_a_s:.4g} fps]")
    dev.set_ylabel("warp - uniform stretch\n(B frames)")
    dev.grid(True, color="0.9", lw=0.6)
    return _save(fig, path, dpi)


# ---------------------------------------------------------------------------------------------------------------
# Stick figures


def _bones(motion: Motion, pts: np.ndarray) -> list[tuple[int, int, str]]:
    """Line segments to draw as (from point, to point, side), over the columns of ``pts`` (F, J + E, 3).

    Parent -> child joint links, then joint -> End Site links (End Site columns follow the joints, in
    :func:`~pipeline.kinematics.end_site_positions` order). A link whose length changes over the clip by more than
    5% of the figure's height is left out: it is an animated translation, not a bone (Bandai's static
    ``joint_Root`` on the floor and its 6-channel ``Hips`` would otherwise be joined by a line sweeping across the
    strip).
    """
    sk = motion.skeleton
    nj = len(sk)
    links = []
    for j, joint in enumerate(sk.joints):
        if joint.parent >= 0:
            side = limb_side(joint.name)
            if side == "centre":
                side = limb_side(sk.joints[joint.parent].name)
            links.append((joint.parent, j, side))
    col = nj
    for j, joint in enumerate(sk.joints):
        for _ in joint.end_sites:
            links.append((j, col, limb_side(joint.name)))
            col += 1
    if not links:
        return []
    height = float(np.ptp(pts[..., :].reshape(-1, 3), axis=0).max()) if pts.size else 0.0
    a = np.array([lk[0] for lk in links])
    b = np.array([lk[1] for lk in links])
    length = np.linalg.norm(pts[:, b] - pts[:, a], axis=-1)  # (F, links)
    rigid = np.ptp(length, axis=0) <= 0.05 * max(height, 1e-12)
    return [lk for lk, ok in zip(links, rigid, strict=True) if ok]


def plot_stick_strip(
    path: str | Path,
    motions: Mapping[str, Motion],
    *,
    n_poses: int = 8,
    up_axis: str = "Y",
    title: str | None = None,
    min_gap: float | None = None,
    figsize_in: tuple[float, float] | None = None,
    dpi: float = 100,
) -> Path:
    """One row of side-view stick figures per motion, laid out along the travel (the paper's Figs 6.8-6.11).

    Each row shows ``n_poses`` frames evenly spaced over the clip (first and last included), drawn from
    :func:`~pipeline.kinematics.forward_kinematics` (parent -> child bones, End Sites included) in the plane of
    the clip's forward axis (:func:`forward_axis_of`) and the up axis. Each pose sits at its actual position along
    the travel, measured from the clip's start, so a row shows the motion moving forward; heights are measured
    from the clip's lowest drawn point. Where consecutive poses would overlap (a clip in place, or many poses),
    each pose is pushed forward by an extra constant step and the row's label says by how much. All rows share
    one scale (equal aspect, same box, same data range). Left limbs are blue, right limbs vermilion (:func:`limb_side`).

    Parameters
    ----------
    path : str or Path
    motions : dict name -> Motion
        Row label -> clip (e.g. ``{"A": a, "B": b, "elastic-landmarks tau=0.5": out}``).
    n_poses : int >= 1
    up_axis : "X", "Y" or "Z"
    title : str, optional
    min_gap : float, optional
        Smallest forward distance between consecutive poses, in the display unit; default 0.35 of the tallest
        clip's height.
    figsize_in : (width, height), optional
        Default: 12 inches wide, rows as tall as equal aspect needs (1 to 4 inches each).
    dpi : float

    Returns
    -------
    Path
    """
    _check_motions(motions, "plot_stick_strip")
    if int(n_poses) != n_poses or n_poses < 1:
        raise ValueError(f"plot_stick_strip: n_poses must be a positive integer, got {n_poses!r}")
    n_poses = int(n_poses)
    ax_up = _up_index(up_axis)
    unit, scale = _scales(motions)

    rows = []
    for name, m in motions.items():
        pose = forward_kinematics(m)
        pts = np.concatenate([pose.positions, end_site_positions(m, pose)], axis=1) * scale[name]  # (F, J+E, 3)
        fwd, mover = _forward_and_mover(pose.positions, ax_up)
        frames = np.unique(np.round(np.linspace(0, m.n_frames - 1, n_poses)).astype(int))
        # Forward coordinate from the locomotion joint's start; height from the clip's lowest point, so that
        # clips placed differently in their files line up in the strip.
        x0 = float(pts[0, mover] @ fwd)
        x = pts[frames] @ fwd - x0
        y = pts[frames][:, :, ax_up] - float(pts[:, :, ax_up].min())
        travel = pts[frames, mover] @ fwd - x0
        rows.append((name, m, frames, x, y, travel, _bones(m, pts)))
    body = max(max(float(np.ptp(r[4])) for r in rows), 1e-9)
    gap = 0.35 * body if min_gap is None else float(min_gap)

    placed = []
    for name, m, frames, x, y, travel, segs in rows:
        step = np.diff(travel)
        extra = max(0.0, gap - float(step.min())) if step.size else 0.0
        placed.append((name, m, frames, x + extra * np.arange(len(frames))[:, None], y, extra, segs))
    xmin = min(float(p[3].min()) for p in placed)
    xmax = max(float(p[3].max()) for p in placed)
    ymax = max(float(p[4].max()) for p in placed)
    pad = 0.06 * body

    n_rows = len(placed)
    if figsize_in is None:
        # Equal aspect: a row is as tall as its data's height/length ratio makes it at ~11 inches of plot width.
        row_in = 11.0 * (ymax + pad + 0.14 * body) / (xmax - xmin + 2 * pad)
        figsize_in = (12.0, 1.0 + n_rows * (0.3 + min(max(row_in, 1.0), 4.0)))
    fig = _new_figure(figsize_in, dpi)
    # Not shared axes but equal limits and equal aspect with adjustable="datalim": every row has the same box
    # and the same data range, so the same scale, and a row fills the width it is given instead of shrinking.
    axes = fig.subplots(n_rows, 1, squeeze=False)[:, 0]
    for ax, (name, m, frames, x, y, extra, segs) in zip(axes, placed, strict=True):
        nj = len(m.skeleton)
        # Dots only on joints that belong to a drawn bone (a static floor-level root would float alone).
        used = sorted({i for a, b, _ in segs for i in (a, b) if i < nj}) or list(range(nj))
        for k in range(len(frames)):
            for a, b, s in segs:
                ax.plot([x[k, a], x[k, b]], [y[k, a], y[k, b]], color=SIDE_COLOURS[s],
                        lw=1.6 if s != "centre" else 1.3, solid_capstyle="round")
            ax.plot(x[k, used], y[k, used], "o", color="0.25", ms=1.6, zorder=3)
            ax.text(float(np.median(x[k, used])), -0.04 * body, f"{frames[k] * m.frame_time_s:.2f} s",
                    ha="center", va="top", fontsize=7, color="0.3")
        ax.axhline(0.0, color="0.75", lw=0.8, zorder=0)
        note = "" if extra == 0 else f"   (poses spread apart by an extra {extra:.2f} {unit} each, to avoid overlap)"
        ax.set_title(f"{name}: {m.n_frames} frames, {m.duration_s:.2f} s{note}", loc="left", fontsize=9)
        ax.set_ylabel(f"height ({unit})", fontsize=8)
        # The common range as data limits (not fixed limits, which "datalim" would override with a warning).
        ax.update_datalim([(xmin - pad, -0.14 * body), (xmax + pad, ymax + pad)])
        ax.margins(0.0)
        ax.autoscale_view()
        ax.set_aspect("equal", adjustable="datalim")
        ax.tick_params(labelsize=8)
        if ax is not axes[-1]:
            ax.tick_params(labelbottom=False)
    axes[-1].set_xlabel(f"distance along each clip's travel direction from its start ({unit})")
    axes[0].plot([], [], color=SIDE_COLOURS["left"], label="left limbs")
    axes[0].plot([], [], color=SIDE_COLOURS["right"], label="right limbs")
    fig.legend(loc="outside upper right", fontsize=8, ncols=2, frameon=False)
    fig.suptitle(title or f"Stick figures, side view, {n_poses} poses per clip")
    return _save(fig, path, dpi)


# ---------------------------------------------------------------------------------------------------------------
# Feet


def plot_foot_trajectories(
    path: str | Path,
    motions: Mapping[str, Motion],
    *,
    up_axis: str = "Y",
    foot_names: Mapping[str, str] | Sequence[str] | None = None,
    contact_threshold: float | None = None,
    title: str | None = None,
    figsize_in: tuple[float, float] | None = None,
    dpi: float = 100,
) -> Path:
    """Left and right foot: height over time and horizontal path seen from above, one row per motion.

    The foot is the toe joint, else the ankle (:func:`find_feet`). Height is measured above the clip's ground
    level, the 5th percentile of the lower foot's height (as in DESIGN.md section 6's contact metric). The top
    view is in the clip's own travel frame: forward (:func:`forward_axis_of`) against lateral (``up x forward``,
    positive to the figure's left), both from the root's start. Rows share their axes so clips compare at a
    glance. With ``contact_threshold`` a dashed line marks the contact height, and samples below it are drawn as
    dots in the top view (a foot that slides shows as a smear of dots instead of a single spot).

    Parameters
    ----------
    path : str or Path
    motions : dict name -> Motion
    up_axis : "X", "Y" or "Z"
    foot_names : {"left": name, "right": name} or (left, right), optional
        Joint names, the same in every clip; default by name patterns (:data:`FOOT_NAME_PATTERNS`).
    contact_threshold : float, optional
        Contact height in the display unit (metres when the unit is recognised).
    title : str, optional
    figsize_in, dpi
        Default size: 11 inches wide, 2.6 inches per row.

    Returns
    -------
    Path
    """
    _check_motions(motions, "plot_foot_trajectories")
    ax_up = _up_index(up_axis)
    if contact_threshold is not None and not math.isfinite(contact_threshold):
        raise ValueError(f"contact_threshold must be finite, got {contact_threshold!r}")
    unit, scale = _scales(motions)
    up_vec = np.zeros(3)
    up_vec[ax_up] = 1.0

    rows = []
    for name, m in motions.items():
        feet = find_feet(m, foot_names)
        pos = forward_kinematics(m).positions * scale[name]
        fwd, mover = _forward_and_mover(pos, ax_up)
        lat = np.cross(up_vec, fwd)
        start = pos[0, mover]
        h = {s: pos[:, j, ax_up] for s, j in feet.items()}
        ground = float(np.percentile(np.minimum(h["left"], h["right"]), 5.0))
        t = np.arange(m.n_frames) * m.frame_time_s
        data = {s: (h[s] - ground, (pos[:, j] - start) @ fwd, (pos[:, j] - start) @ lat) for s, j in feet.items()}
        rows.append((name, m, t, data, {s: m.skeleton.names[j] for s, j in feet.items()}))

    n_rows = len(rows)
    if figsize_in is None:
        figsize_in = (11.0, 0.8 + 2.6 * n_rows)
    fig = _new_figure(figsize_in, dpi)
    axes = fig.subplots(n_rows, 2, squeeze=False, width_ratios=(1.0, 1.25))
    for r in range(1, n_rows):
        axes[r, 0].sharex(axes[0, 0])
        axes[r, 0].sharey(axes[0, 0])
        axes[r, 1].sharex(axes[0, 1])
        axes[r, 1].sharey(axes[0, 1])
    for r, (name, _m, t, data, jnames) in enumerate(rows):
        ah, at = axes[r]
        for s in ("left", "right"):
            hh, f, l_ = data[s]
            ah.plot(t, hh, color=SIDE_COLOURS[s], lw=1.3, label=f"{s} foot")
            at.plot(f, l_, color=SIDE_COLOURS[s], lw=1.0)
            if contact_threshold is not None:
                c = hh < contact_threshold
                at.plot(f[c], l_[c], "o", color=SIDE_COLOURS[s], ms=2.5, alpha=0.6,
                        label=f"{s} foot in contact" if r == 0 else None)
        if contact_threshold is not None:
            ah.axhline(contact_threshold, color="0.3", ls="--", lw=0.9,
                       label=f"contact threshold {contact_threshold:.3g} {unit}" if r == 0 else None)
        ah.axhline(0.0, color="0.75", lw=0.8, zorder=0)
        feet = f"{jnames['left']} / {jnames['right']}"
        ah.set_title(f"{name}: foot height above ground ({feet})", loc="left", fontsize=9)
        at.set_title(f"{name}: foot path seen from above", loc="left", fontsize=9)
        ah.set_ylabel(f"height ({unit})", fontsize=9)
        at.set_ylabel(f"lateral ({unit}), + = left", fontsize=9)
        ah.grid(True, color="0.92", lw=0.6)
        at.grid(True, color="0.92", lw=0.6)
        if r == n_rows - 1:
            ah.set_xlabel("time (s)")
            at.set_xlabel(f"forward, along the travel ({unit})")
    # One legend for the figure, below the panels: the colours mean the same in every row.
    h0, l0 = axes[0, 0].get_legend_handles_labels()
    h1, l1 = axes[0, 1].get_legend_handles_labels()
    fig.legend(h0 + h1, l0 + l1, loc="outside lower center", ncols=min(len(l0 + l1), 5), fontsize=8,
               frameon=False)
    fig.suptitle(title or "Foot trajectories")
    return _save(fig, path, dpi)


# ---------------------------------------------------------------------------------------------------------------
# Metrics grid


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

    For the ``compare`` command (DESIGN.md section 6: the four methods at tau in {0.25, 0.5, 0.75}, plus 0 and 1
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
    fig = _new_figure(figsize_in, dpi)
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
            ax.bar(pos[ok], v[ok], width * 0.92, color=_CYCLE[i % len(_CYCLE)], label=m)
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
    return _save(fig, path, dpi)


# ---------------------------------------------------------------------------------------------------------------
# Generic signal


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
    evs = {}
    for name, e in (events or {}).items():
        a = np.asarray(e, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"plot_signal: events {name!r} must be finite times in seconds")
        evs[name] = a

    fig = _new_figure(figsize_in, dpi)
    ax = fig.subplots()
    for k, (name, y) in enumerate(ys.items()):
        ax.plot(t, y, color=_CYCLE[k % len(_CYCLE)], lw=1.4, label=name)
    styles = ("-", "--", ":", "-.")
    for k, (name, e) in enumerate(evs.items()):
        c = _CYCLE[(len(ys) + k) % len(_CYCLE)]
        ls = styles[k % len(styles)]
        for i, x in enumerate(e):
            ax.axvline(x, color=c, ls=ls, lw=1.0, alpha=0.85, label=f"{name} ({e.size})" if i == 0 else None)
        if e.size == 0:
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
    return _save(fig, path, dpi)
