"""Dynamic time warping on joint-angle velocities: the classic baseline the elastic matcher is compared against.

A small NumPy implementation of our own (no GPL dependency), used by ``bench/quality.py`` (docs/design.md section 7,
"Real pairs": the held-out knee crossings must land closer with elastic landmarks than with DTW). It is not part of
the retiming path.

The recursion is the symmetric one with steps (1, 0), (0, 1) and (1, 1), all of weight 1:

    D(i, j) = c(i, j) + min(D(i-1, j-1), D(i-1, j), D(i, j-1)),   c(i, j) = |v_a(i) - v_b(j)|,

with ``v`` the frame-wise joint-angle velocities (central differences, ``numpy.gradient``). Each row is computed
at once: with ``e(j) = c(i, j) + min(D(i-1, j-1), D(i-1, j))`` (arrival from the row below) and the row's prefix
sums ``S(j) = sum_{k <= j} c(i, k)``, the horizontal moves give ``D(i, j) = S(j) + min_{k <= j} (e(k) - S(k))``,
a running minimum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DTWResult", "dtw_warp", "joint_angle_velocities"]


@dataclass(frozen=True)
class DTWResult:
    """An optimal DTW alignment of two clips.

    Attributes
    ----------
    path : ndarray (L, 2) of int64
        Matched frame pairs ``(i, j)`` from ``(0, 0)`` to ``(n_a - 1, n_b - 1)``; both columns non-decreasing,
        each step (1, 0), (0, 1) or (1, 1).
    warp_frames : ndarray (n_a,)
        B's (fractional) frame shown at each of A's frames: the mean ``j`` matched to ``i``; non-decreasing,
        between 0 and ``n_b - 1``.
    inverse_frames : ndarray (n_b,)
        A's (fractional) frame at each of B's frames: the mean ``i`` matched to ``j`` (the same path read the
        other way; used for ``phi^{-1}``).
    cost : float
        ``D(n_a - 1, n_b - 1)``: summed velocity distances along the path (units of the velocities).
    """

    path: np.ndarray
    warp_frames: np.ndarray
    inverse_frames: np.ndarray
    cost: float

    def inverse(self, frames_b: np.ndarray) -> np.ndarray:
        """A's (fractional) frame at B's (fractional) frames, linear between B's frames."""
        fb = np.asarray(frames_b, dtype=np.float64)
        return np.interp(fb, np.arange(self.inverse_frames.size, dtype=np.float64), self.inverse_frames)


def joint_angle_velocities(values: np.ndarray, frame_time_s: float) -> np.ndarray:
    """Per-frame velocities ``(frames, d)`` of a joint-space curve, central differences (one-sided at the ends).

    Units: those of ``values`` per second (radians per second for an Euler-angle curve).
    """
    x = np.asarray(values, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] < 2:
        raise ValueError(f"values must be (frames >= 2, d), got shape {x.shape}")
    if not (np.isfinite(frame_time_s) and frame_time_s > 0):
        raise ValueError(f"frame_time_s must be positive, got {frame_time_s}")
    return np.gradient(x, float(frame_time_s), axis=0)


def dtw_warp(values_a: np.ndarray, values_b: np.ndarray, frame_time_a_s: float = 1.0,
             frame_time_b_s: float = 1.0) -> DTWResult:
    """Align clip B to clip A by DTW on joint-angle velocities: a monotone map from A's frames to B's.

    Parameters
    ----------
    values_a, values_b : ndarray (n_a, d), (n_b, d)
        Joint-space curves (e.g. ``JointCurve.matching_values``), same columns; not modified.
    frame_time_a_s, frame_time_b_s : float
        Frame times, so that both velocities are per second (clips at different rates compare fairly).

    Returns
    -------
    DTWResult
        The optimal path under the symmetric step pattern (module docstring), the A -> B frame map
        ``warp_frames`` and its reading the other way ``inverse_frames``. Ties are broken towards the diagonal,
        then the vertical step (i - 1, j), then the horizontal one.
    """
    a = np.asarray(values_a, dtype=np.float64)
    b = np.asarray(values_b, dtype=np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise ValueError(f"curves must be (frames, d) with the same d, got {a.shape} and {b.shape}")
    va = joint_angle_velocities(a, frame_time_a_s)
    vb = joint_angle_velocities(b, frame_time_b_s)
    n_a, n_b = va.shape[0], vb.shape[0]
    # Distances row by row from the differences themselves (the Gram identity |x|^2 + |y|^2 - 2<x, y> loses
    # precision where the velocities nearly agree, which is where the path goes).
    D = np.empty((n_a, n_b))
    D[0] = np.cumsum(np.sqrt(np.sum((vb - va[0]) ** 2, axis=1)))
    for i in range(1, n_a):
        cost = np.sqrt(np.sum((vb - va[i]) ** 2, axis=1))
        prev = D[i - 1]
        arrive = np.empty(n_b)
        arrive[0] = prev[0]
        arrive[1:] = np.minimum(prev[:-1], prev[1:])
        e = cost + arrive
        s = np.cumsum(cost)
        D[i] = s + np.minimum.accumulate(e - s)

    path = _traceback(D)
    warp = _mean_partner(path[:, 0], path[:, 1], n_a)
    inverse = _mean_partner(path[:, 1], path[:, 0], n_b)
    return DTWResult(path=path, warp_frames=warp, inverse_frames=inverse, cost=float(D[-1, -1]))


def _traceback(D: np.ndarray) -> np.ndarray:
    """The optimal path ending at the last cell, following the cheapest predecessor back to (0, 0)."""
    i, j = D.shape[0] - 1, D.shape[1] - 1
    out = [(i, j)]
    while i > 0 or j > 0:
        if i == 0:
            j -= 1
        elif j == 0:
            i -= 1
        else:
            diag, up, left = D[i - 1, j - 1], D[i - 1, j], D[i, j - 1]
            if diag <= up and diag <= left:
                i, j = i - 1, j - 1
            elif up <= left:
                i -= 1
            else:
                j -= 1
        out.append((i, j))
    return np.array(out[::-1], dtype=np.int64)


def _mean_partner(own: np.ndarray, other: np.ndarray, n: int) -> np.ndarray:
    """For each index 0..n-1 of ``own``, the mean of the ``other`` indices the path pairs it with."""
    total = np.bincount(own, weights=other.astype(np.float64), minlength=n)
    count = np.bincount(own, minlength=n)
    return total / count
