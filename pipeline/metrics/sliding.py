"""Foot sliding as a viewer sees it (issue 25; docs/design.md section 6, "Sliding").

The contact quality of :func:`pipeline.metrics.clip.contact_quality` measures sliding on the contacts a clip's own
detector finds, and a detector with a speed gate does not find a foot that slides: a blend whose planted foot
drifts is not measured there at all. This module measures instead on the frames where a viewer **expects** a
planted foot, with its own definitions (it shares no code with :mod:`pipeline.contacts`, which it judges):

* **Foot height** ``h`` (per side, per frame): the lowest of the foot's joints (toe, ankle) above its own floor,
  each joint role's floor the 5th percentile of its height over the clip, both feet pooled
  (:func:`foot_signals`). A blend is measured against the floors of its inputs blended with the weights
  (``floors=``), so a foot that floats or sinks shows.
* **Foot speed** ``v``: the slowest of the foot's joints' horizontal speeds (a toe pivot or a heel strike keeps
  one joint still, and a viewer sees no slide), per frame step ``k -> k+1``.
* **Low and slow** (:func:`low_and_slow`): a frame whose foot height is under ``BAND_OF_CLEARANCE`` of the clip's
  swing clearance (the 95th percentile of ``h``, per clip) and whose speed (the larger of the steps either side) is
  under ``SLOW_OF_SWING`` of the clip's swing speed (the median speed over the frames above the band). Absolute
  floors only as guards (``MIN_BAND_OF_LEG`` of the leg).
* **Expected planted** (:func:`expected_mask`): for an input, its own low-and-slow frames (its stance); for an
  output, the inputs' stances carried through the warps (the input frame each output frame shows, nearest frame):
  each stance interval of the input with the larger weight (A at tau = 1/2), its edges moved towards those of the
  other input's interval of the same step (the one overlapping it most, if it overlaps the dominant's stances for
  half its length or more and holds no whole swing of the dominant input) by the blend weights (a stance that
  ends at frame 40 in A and 46 in B ends at 43 at tau = 1/2), plus every frame where the output's own foot is low
  and slow. A stance of the dominant input inside which
  another input takes a whole step (one stands while the other walks) is not carried: the inputs disagree on
  whether the foot steps there, and the output's own low and slow feet say what a viewer sees.
* **Sliding**: the mean ``v`` over the steps with both frames expected planted, m/s; its ratio to the worse input
  (the larger of the inputs' figures, each on its own stance) is what :func:`viewer_sliding` reports. **Planted
  height**: the median ``h`` over the expected-planted frames, against the blended floors (cm); **penetration**:
  the deepest ``h`` goes below zero on any frame (cm).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.body.kinematics import forward_kinematics, skeleton_height
from pipeline.body.motion import Motion
from pipeline.body.semantics import SIDES, find_leg_joints

__all__ = ["BAND_OF_CLEARANCE", "SLOW_OF_SWING", "FootSignals", "expected_mask", "foot_signals", "low_and_slow",
           "sliding_of", "viewer_sliding"]

#: Near the floor: under this fraction of the clip's swing clearance (95th percentile of the foot height).
BAND_OF_CLEARANCE = 0.25
#: Slow: under this fraction of the clip's swing speed (median foot speed above the band).
SLOW_OF_SWING = 0.2
#: Guard: the band is at least this fraction of the leg.
MIN_BAND_OF_LEG = 0.01
#: Floors: this percentile of each joint role's height over the clip.
FLOOR_PERCENTILE = 5.0
_AXIS = {"X": 0, "Y": 1, "Z": 2}


@dataclass
class FootSignals:
    """One clip's feet as :mod:`pipeline.metrics.sliding` sees them (file units)."""

    #: side -> (F,) the lowest foot joint's height above its floor
    height: dict[str, np.ndarray]
    #: side -> (F - 1,) the slowest foot joint's horizontal speed over each frame step, units per second
    speed: dict[str, np.ndarray]
    #: role ("toe", "ankle") -> world floor height
    floors: dict[str, float]
    leg: float
    figure_height: float
    frame_time_s: float


def _step_speeds(p: np.ndarray, dt: float) -> np.ndarray:
    """(F - 1,) the slowest joint's horizontal step speed, ``p`` (F, k, 2)."""
    if len(p) < 2:
        return np.zeros(0)
    return (np.linalg.norm(np.diff(p, axis=0), axis=-1) / dt).min(axis=1)


def foot_signals(motion: Motion, up_axis: str = "Y", floors: dict[str, float] | None = None) -> FootSignals:
    """Foot heights and speeds of ``motion`` (module docstring); ``floors`` (role -> world height) replaces the
    clip's own (a blend measured against its inputs' floors)."""
    legs = find_leg_joints(motion)
    pos = forward_kinematics(motion).positions
    up = _AXIS[up_axis.upper()]
    horiz = [a for a in range(3) if a != up]
    roles = {s: [("toe" if j == legs.toe[s] else "ankle", j) for j in legs.foot(s)] for s in SIDES}
    own: dict[str, float] = {}
    for role in ("toe", "ankle"):
        hs = [pos[:, j, up] for s in SIDES for r, j in roles[s] if r == role]
        if hs:
            own[role] = float(np.percentile(np.concatenate(hs), FLOOR_PERCENTILE))
    fl = own if floors is None else {r: floors.get(r, own[r]) for r in own}
    height, speed = {}, {}
    for s in SIDES:
        js = [j for _, j in roles[s]]
        h = pos[:, js, up] - np.array([fl[r] for r, _ in roles[s]])
        height[s] = h.min(axis=1)
        speed[s] = _step_speeds(pos[:, js][:, :, horiz], motion.frame_time_s)
    # The leg: hip-knee-ankle, median over frames (the figure's own scale, for the guard).
    leg = float(np.mean([np.median(np.linalg.norm(pos[:, legs.knee[s]] - pos[:, legs.hip[s]], axis=-1)
                                   + np.linalg.norm(pos[:, legs.foot(s)[-1]] - pos[:, legs.knee[s]], axis=-1))
                         for s in SIDES]))
    return FootSignals(height, speed, fl, leg, skeleton_height(motion, up_axis), motion.frame_time_s)


def _frame_speed(step: np.ndarray, n: int) -> np.ndarray:
    """Per frame (n,), the larger of the step speeds either side of it."""
    if n < 2:
        return np.zeros(n)
    before = np.concatenate([step[:1], step])
    after = np.concatenate([step, step[-1:]])
    return np.maximum(before, after)


def low_and_slow(sig: FootSignals, side: str) -> np.ndarray:
    """(F,) bool: the foot within the height band of the floor and slow relative to the clip's swing speed."""
    h = sig.height[side]
    # Clearance and swing speed pooled over both feet: one statistic per clip.
    clearance = float(np.percentile(np.concatenate([sig.height[s] for s in SIDES]), 95.0))
    band = max(BAND_OF_CLEARANCE * clearance, MIN_BAND_OF_LEG * sig.leg)
    v = _frame_speed(sig.speed[side], len(h))
    airborne = [_frame_speed(sig.speed[s], len(sig.height[s]))[sig.height[s] > band] for s in SIDES]
    air = np.concatenate(airborne)
    swing = float(np.median(air)) if air.size else float(np.max(v, initial=0.0))
    return (h < band) & (v < SLOW_OF_SWING * swing)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [(int(a), int(b) - 1) for a, b in zip(d[::2], d[1::2], strict=True)]


def _at(mask: np.ndarray, frames: np.ndarray) -> np.ndarray:
    idx = np.clip(np.round(np.asarray(frames, dtype=np.float64)).astype(np.int64), 0, len(mask) - 1)
    return np.asarray(mask, dtype=bool)[idx]


def expected_mask(own: np.ndarray, stances: Sequence[np.ndarray], frames: Sequence[np.ndarray],
                  weights: Sequence[float]) -> np.ndarray:
    """(F,) bool: the output's frames a viewer expects planted (module docstring): ``own`` low-and-slow frames,
    the dominant input's ``stances`` shown at ``frames`` (the first input where the weights tie) and the other
    inputs' stance intervals that overlap those."""
    carried = [_at(st, f) for st, f in zip(stances, frames, strict=True)]
    w = np.asarray(weights, dtype=np.float64)
    lead = int(np.argmax(w - 1e-9 * np.arange(len(w))))
    others = [c for i, c in enumerate(carried) if i != lead and w[i] > 0.0]
    out = np.zeros_like(carried[lead])
    for a, b in _runs(carried[lead]):
        # A stance inside which another input takes a whole step: the inputs disagree on whether the foot steps,
        # and the output's own feet say what a viewer sees there.
        if any(s > 0 and e < b - a for c in others for s, e in _runs(~c[a:b + 1])):
            continue
        edges, ws = [(a, b)], [w[lead]]
        for i, c in enumerate(carried):
            if i == lead or w[i] <= 0.0:
                continue
            near = [(x, y) for x, y in _runs(c) if min(y, b) >= max(x, a)  # overlapping this stance ...
                    and not any(s > 0 and e < y - x for s, e in _runs(~carried[lead][x:y + 1]))  # ... one step
                    and 2 * int(carried[lead][x:y + 1].sum()) >= y - x + 1]
            if near:
                edges.append(max(near, key=lambda xy: min(xy[1], b) - max(xy[0], a)))
                ws.append(w[i])
        # The same step's edges, weighted as the blend weights its inputs.
        k = np.asarray(ws) / np.sum(ws)
        lo = int(np.round(k @ np.array([e[0] for e in edges], dtype=np.float64)))
        hi = int(np.round(k @ np.array([e[1] for e in edges], dtype=np.float64)))
        out[lo:hi + 1] = True
    return out | np.asarray(own, dtype=bool)


def sliding_of(sig: FootSignals, expected: dict[str, np.ndarray], mpu: float) -> dict[str, Any]:
    """Sliding (m/s) on the ``expected`` frames, planted height (cm, median) and penetration (cm)."""
    dist, n, lows = 0.0, 0, []
    for s in SIDES:
        e = expected[s]
        both = e[1:] & e[:-1]
        dist += float(sig.speed[s][both].sum())
        n += int(both.sum())
        lows.append(sig.height[s][e])
    low = np.concatenate(lows)
    depth = max(0.0, -min(float(sig.height[s].min()) for s in SIDES))
    return {
        "m_s": dist / n * mpu if n else None,
        "planted_height_cm": float(np.median(low)) * mpu * 100.0 if low.size else None,
        "penetration_cm": depth * mpu * 100.0,
        "expected_frames": {s: int(expected[s].sum()) for s in SIDES},
    }


def viewer_sliding(out: Motion, inputs: Sequence[Motion], frames: Sequence[np.ndarray], weights: Sequence[float],
                   meters_per_unit: float, up_axis: str = "Y") -> dict:
    """The sliding of ``out`` on the frames a viewer expects planted, against the worse of ``inputs`` on the same
    definition (module docstring). ``frames[i]``: input ``i``'s (fractional) frame shown at each output frame;
    ``weights``: the blend weights (one input with weight 1 for a retime). Returns ``output_m_s``,
    ``worse_input_m_s``, ``ratio`` (the record key ``sliding``, issue 25) and the inputs' and output's figures
    (``inputs``, ``output``: planted height and penetration in cm, against the blended floors for the output)."""
    sigs = [foot_signals(m, up_axis) for m in inputs]
    stances = [{s: low_and_slow(g, s) for s in SIDES} for g in sigs]
    per_in = [sliding_of(g, st, meters_per_unit) for g, st in zip(sigs, stances, strict=True)]
    floors = {r: float(sum(w * g.floors[r] for g, w in zip(sigs, weights, strict=True)))
              for r in sigs[0].floors if all(r in g.floors for g in sigs)}
    so = foot_signals(out, up_axis, floors)
    expected = {s: expected_mask(low_and_slow(so, s), [st[s] for st in stances], frames, weights) for s in SIDES}
    fo = sliding_of(so, expected, meters_per_unit)
    worse = max((p["m_s"] for p in per_in if p["m_s"] is not None), default=None)
    ratio = fo["m_s"] / worse if fo["m_s"] is not None and worse else None
    planted_in = [p["planted_height_cm"] for p in per_in]
    blended = (float(sum(w * p for p, w in zip(planted_in, weights, strict=True)))
               if all(p is not None for p in planted_in) else None)
    # The sidecar's words are kept as they were before the folders (issue #27: a move changes no output byte);
    # the module named is now pipeline.metrics.sliding.
    return {
        "output_m_s": fo["m_s"], "worse_input_m_s": worse, "ratio": ratio,
        "basis": "frames a viewer expects planted: the inputs' stances through the warps and the output's "
                 "low and slow feet (pipeline.sliding)",
        "output": fo, "inputs": per_in, "inputs_planted_height_cm": blended,
        "figure_height_cm": so.figure_height * meters_per_unit * 100.0,
    }


def sliding_record(out: Motion, inputs: Sequence[Motion], frames: Sequence[np.ndarray], weights: Sequence[float],
                   meters_per_unit: float, up_axis: str = "Y") -> dict:
    """:func:`viewer_sliding` for a sidecar (``record["sliding"]``): the same keys with ``None`` figures and the
    reason (``skipped``) where a clip's legs are not found by name."""
    try:
        return viewer_sliding(out, inputs, frames, weights, meters_per_unit, up_axis)
    except ValueError as e:  # no hips, knees or feet found by name
        return {"output_m_s": None, "worse_input_m_s": None, "ratio": None, "skipped": str(e)}
