"""Loop, stage 3: the cycle's root motion, in place or travelling (docs/design.md section 10, "Cycles").

The locomotion joint's world path over the span ``start .. end`` (``L + 1`` samples, ``p_L`` where the next
cycle begins) and the root heading ``h`` of the unroll stage (``R_root = R_up(h) R_local``):

* ``travel`` (the default) keeps the cycle's own path and heading. Cycle ``k + 1`` is cycle ``k`` moved by the
  rigid motion of the ground plane that takes the root's placement at ``start`` to its placement at ``end``:
  the turn ``dh = h_L - h_0`` about the up axis and the travel ``p_L - p_0``. Every cycle turns and travels by
  the same amounts, and the first frame of the next cycle is where the clip itself went on (a jump of one frame's
  step, :func:`repeat_transform`).
* ``in-place`` (a treadmill) expresses each frame's step in the walker's own heading frame, subtracts the mean
  step and the mean turn, and integrates again from the start: the sway and bob stay, the travel and the turn
  are gone, and the path returns to its start.

The root height (the locomotion joint's up coordinate) is closed like the joint angles
(:func:`pipeline.loop.closing.close_span`), so it continues across the seam.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pipeline.body.semantics import heading_plane_axes
from pipeline.errors import InputError
from pipeline.loop.closing import close_span

__all__ = ["ROOT_MODES", "CycleRoot", "cycle_root", "repeat_transform"]

ROOT_MODES = ("travel", "in-place")


def _rotate(xy: np.ndarray, angle: np.ndarray | float) -> np.ndarray:
    """Horizontal vectors (..., 2) turned by ``angle`` (radians) about the up axis."""
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * xy[..., 0] - s * xy[..., 1], s * xy[..., 0] + c * xy[..., 1]], axis=-1)


@dataclass(frozen=True)
class CycleRoot:
    """The cycle's root: heading (L,), world path of the locomotion joint (L, 3), and the per-cycle move.

    ``turn_rad`` and ``travel`` (world, file units, horizontal) take one cycle's start to the next one's (zero in
    place); ``travel_local`` is the travel in the walker's frame at the start (forward-ish first horizontal axis
    rotated by ``-h_0``)."""

    mode: str
    heading: np.ndarray
    positions: np.ndarray
    turn_rad: float
    travel: np.ndarray
    travel_local: np.ndarray
    height_gap: float


def cycle_root(heading: np.ndarray, positions: np.ndarray, up_axis: str, mode: str = "travel",
               origin: bool = True) -> CycleRoot:
    """Root motion of a cycle from the span's ``heading`` (L + 1,) and locomotion ``positions`` (L + 1, 3).

    ``origin`` (``in-place`` only): the path starts at the ground plane's origin (a treadmill cycle placed where a
    game engine or DCC expects it), else where the span starts in the clip."""
    if mode not in ROOT_MODES:
        raise InputError(f"loop root mode must be one of {', '.join(ROOT_MODES)}, got {mode!r}")
    h = np.asarray(heading, dtype=np.float64)
    p = np.asarray(positions, dtype=np.float64)
    L = p.shape[0] - 1
    up = "XYZ".index(up_axis)
    hz = heading_plane_axes(up_axis)
    xy = p[:, hz]
    out = np.empty((L, 3))
    height = close_span(p[:, up:up + 1])
    out[:, up] = height.values[:, 0]
    if mode == "travel":
        out_h = h[:L].copy()
        out[:, hz] = xy[:L]
        turn = float(h[L] - h[0])
        travel = xy[L] - xy[0]
    else:
        dh = np.diff(h)
        mid = h[:-1] + 0.5 * dh
        local = _rotate(np.diff(xy, axis=0), -mid)
        local -= local.mean(axis=0)
        dh = dh - dh.mean()
        out_h = h[0] + np.concatenate([[0.0], np.cumsum(dh)[:-1]])
        mid = out_h + 0.5 * dh
        steps = _rotate(local, mid)
        start = np.zeros(2) if origin else xy[0]
        out[:, hz] = start + np.concatenate([np.zeros((1, 2)), np.cumsum(steps, axis=0)[:-1]])
        turn, travel = 0.0, np.zeros(2)
    world = np.zeros(3)
    world[hz] = travel
    return CycleRoot(mode, out_h, out, turn, world, _rotate(travel, -h[0]), float(height.gap[0]))


def repeat_transform(root: CycleRoot, up_axis: str, k: int
                     ) -> tuple[float, Callable[[np.ndarray], np.ndarray]]:
    """The turn (radians) and the map of world positions (a function) that place cycle ``k`` (0 = the cycle
    itself): the rigid ground-plane motion of :func:`cycle_root`'s ``travel`` mode applied ``k`` times, about
    the cycle's first root position."""
    hz = heading_plane_axes(up_axis)
    origin = root.positions[0, hz]
    step = root.travel[hz]
    # The start of cycle k: p0 + sum_{i<k} R(i turn) step.
    offset = sum((_rotate(step, i * root.turn_rad) for i in range(k)), np.zeros(2))
    turn = k * root.turn_rad

    def place(p: np.ndarray) -> np.ndarray:
        q = np.array(p, dtype=np.float64, copy=True)
        q[..., hz] = origin + offset + _rotate(q[..., hz] - origin, turn)
        return q

    return turn, place
