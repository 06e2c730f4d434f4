"""Mean, the averages of one Karcher step on the estimate's frames: SRVs, warps and root motion (plain arrays).

With the estimate's n frames at normalised times t_j = j/(n - 1) and each clip's warp gamma_i (the estimate's
normalised time -> clip i's), clip i is shown at the estimate's frames by sampling its piecewise-linear curve at
the fractional frames gamma_i(t_j) (n_i - 1) (:func:`warped_rows`). The SRV of that polyline is the discrete
(q_i o gamma_i) sqrt(gamma_i') (docs/design.md section 4, "Reparametrisation"), so

    q_mean = (1/n) sum_i (q_i o gamma_i) sqrt(gamma_i')                      (:func:`srv_mean`)

and the mean curve is its inverse SRV (eq. 2.2) from the mean starting point (1/n) sum_i c_i(0). The average is
taken of the weighted curves (``unroll.weights`` times the angles: what the matcher compares), so the step is the
exact minimiser, for fixed warps, of the sum of squared distances the matcher measures.

The mean warp (:func:`mean_warp`) is duration-weighted, gamma_bar = sum_i T_i gamma_i / sum_i T_i, so that
T_bar gamma_bar(t) (T_bar the mean duration) is the mean over the clips of the clip time in seconds shown at t:
re-centring the estimate on it (:func:`recentre_times`, the standard Karcher step mu <- mu o gamma_bar^{-1})
puts every event of the estimate at the family's mean time of that event, in seconds. With equal durations it is
the plain mean warp.

Root motion (:func:`mean_root_motion`) is averaged in the walkers' own frame, as a blend does it
(:func:`pipeline.blend.curves.blend_root_motion`): per frame step, the heading change and the horizontal step of
the locomotion joint rotated into the walker's heading frame are averaged over the warped clips (each clip's steps
scaled by the starting clip's leg length over its own), then integrated from the starting clip's first position
and heading; the height is averaged as it is. So the mean walks the family's mean path shape (stride, bob, turn
per step) from where the starting clip starts, whatever direction each take walked in the room.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from pipeline.elastic.srv import srv, srv_inverse


def warped_rows(x: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Rows of ``x`` (n_i, k) at fractional ``frames`` (n,), by the C^2 cubic spline through the rows (as the
    matcher resamples, ``match.resample: cubic``): a linear interpolation would cut the corners of the polyline
    at every step, so the estimate would be smoothed a little at each re-centring. Whole frames give the rows
    exactly."""
    x = np.asarray(x, dtype=np.float64)
    if x.shape[1] == 0:
        return np.zeros((frames.size, 0))
    f = np.clip(frames, 0.0, x.shape[0] - 1)
    if x.shape[0] < 4:
        return np.stack([np.interp(f, np.arange(x.shape[0]), x[:, c]) for c in range(x.shape[1])], axis=1)
    return CubicSpline(np.arange(x.shape[0], dtype=np.float64), x, axis=0, bc_type="natural")(f)


def clip_frames(grid: np.ndarray, phi: np.ndarray, n_estimate: int, n_clip: int) -> np.ndarray:
    """Clip frames shown at the estimate's ``n_estimate`` frames through the warp ``(grid, phi)``."""
    t = np.linspace(0.0, 1.0, n_estimate)
    return np.interp(t, grid, phi) * (n_clip - 1)


def srv_mean(curves: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The mean SRV ``(n - 1, d)`` of curves sampled at the same ``n`` uniform knots, and their mean start."""
    q = np.mean([srv(c) for c in curves], axis=0)
    start = np.mean([c[0] for c in curves], axis=0)
    return q, start


def srv_step(current: np.ndarray, target_q: np.ndarray, target_start: np.ndarray, alpha: float) -> np.ndarray:
    """The curve whose SRV is ``q_cur + alpha (q_target - q_cur)`` (start likewise): ``alpha = 1`` is the mean
    curve, smaller steps go part of the way (the step halving of :mod:`pipeline.mean.karcher`)."""
    if alpha == 1.0:
        return srv_inverse(target_q, target_start)
    q_cur = srv(current)
    return srv_inverse(q_cur + alpha * (target_q - q_cur), current[0] + alpha * (target_start - current[0]))


def mean_warp(warps: list[np.ndarray], durations_s: np.ndarray) -> np.ndarray:
    """The duration-weighted mean warp ``sum_i T_i gamma_i / sum_i T_i`` of warps sampled at the same times."""
    w = np.asarray(durations_s, dtype=np.float64)
    return np.tensordot(w / w.sum(), np.asarray(warps), axes=1)


def recentre_times(gamma_bar: np.ndarray, n_out: int) -> np.ndarray:
    """The estimate's normalised times ``gamma_bar^{-1}(s_m)`` at ``n_out`` uniform new times ``s_m``, for
    ``gamma_bar`` sampled at the estimate's uniform frames (increasing, 0 to 1)."""
    t = np.linspace(0.0, 1.0, gamma_bar.size)
    g = np.maximum.accumulate(np.clip(gamma_bar, 0.0, 1.0))
    g[0], g[-1] = 0.0, 1.0
    return np.interp(np.linspace(0.0, 1.0, n_out), g, t)


def relative_change(old: np.ndarray, new: np.ndarray) -> float:
    """Relative L2 change ``||c_new - c_old|| / ||c_old - mean(c_old)||`` of two curves (n, d), both brought to
    the larger of their frame counts in normalised time (L2 on [0, 1], so curves of other lengths compare). The
    curves, not their SRVs: an SRV (a derivative) would measure the alignments' sub-frame jitter as movement."""
    n = max(old.shape[0], new.shape[0])
    a, b = (warped_rows(c, np.linspace(0.0, c.shape[0] - 1, n)) for c in (old, new))
    spread = float(np.sqrt(np.mean(np.sum((a - a.mean(axis=0)) ** 2, axis=1))))
    return float(np.sqrt(np.mean(np.sum((b - a) ** 2, axis=1)))) / max(spread, 1e-300)


def _local_steps(heading: np.ndarray, horiz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per frame step: the heading change and the horizontal step rotated by minus the mid-step heading."""
    dh = np.diff(heading)
    mid = heading[:-1] + 0.5 * dh
    dp = np.diff(horiz, axis=0)
    c, s = np.cos(mid), np.sin(mid)
    return dh, np.stack([c * dp[:, 0] + s * dp[:, 1], -s * dp[:, 0] + c * dp[:, 1]], axis=1)


def mean_root_motion(headings: list[np.ndarray], horiz: list[np.ndarray], heights: list[np.ndarray],
                     scales: np.ndarray, start_heading: float, start_horiz: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mean root motion (module docstring) of warped clips: heading (n,), horizontal path (n, 2) and height
    (n,), from ``start_heading`` and ``start_horiz``; ``scales`` multiply each clip's horizontal steps."""
    steps = [_local_steps(h, p) for h, p in zip(headings, horiz, strict=True)]
    dh = np.mean([s[0] for s in steps], axis=0)
    loc = np.mean([k * s[1] for k, s in zip(scales, steps, strict=True)], axis=0)
    heading = np.concatenate([[start_heading], start_heading + np.cumsum(dh)])
    mid = heading[:-1] + 0.5 * dh
    c, s = np.cos(mid), np.sin(mid)
    world = np.stack([c * loc[:, 0] - s * loc[:, 1], s * loc[:, 0] + c * loc[:, 1]], axis=1)
    path = np.concatenate([np.asarray(start_horiz, dtype=np.float64)[None, :],
                           start_horiz + np.cumsum(world, axis=0)])
    return heading, path, np.mean(heights, axis=0)
