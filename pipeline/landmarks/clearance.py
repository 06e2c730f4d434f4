"""Stage 3: clearance events, the obstacle steps and jumps of one clip (docs/design.md section 6, "Events";
issue #24).

Every signal is relative to the clip, from its contacts (:func:`pipeline.contacts.detect.detect_contacts`, whose
joint heights stand above the floor it estimates from the contacts):

* a foot's **clearance** on a frame is its lowest joint's height (ankle or toe) above that floor, in leg lengths;
* a **swing** of a foot is a run of frames where it is not planted, inside the clip (a lift-off and a landing),
  whose peak clearance leaves the contact band (above ``height_on_leg`` of the contacts); its clearance is that
  peak. The clip's **median swing clearance** ``m`` is the median over the swings of both feet;
* a **flight** is a run of frames inside the clip where neither foot is planted, at least ``flight_min_s`` long;
  its clearance on a frame is the lower foot's.

A swing or flight is a clearance event where its peak exceeds both ``min_height_leg`` (the absolute guard) and
``ratio`` times ``m``: real obstacle clearances stand 3.4-9.9 times above their clip's median swing, ordinary walks
of any style at most 2.1 times (issue #24; measured here in docs/design.md). A one-foot clearance must also carry
the foot somewhere: the horizontal distance from lift-off to landing is at least ``min_straightness`` of the
path the foot travelled (a step over an obstacle goes over it; the stylised kicks of CMU 131, thrown forward
and brought back, travel 3-9 times their displacement). A swing whose peak lies inside a flight that is a
clearance is that flight; inside a flight that is not (a hop whose trailing foot stays low), it is the leading
foot's clearance, its ``flight`` feature 1 all the same.
Where the clip has fewer than ``min_swings`` swings, ``m`` is unknown and the guard alone is used, raised to
``fallback_height_leg``.

Each event: kind ``clearance``, timed at the height peak's **plateau centre**: the middle of the run of frames
around the peak where the clearance stays at or above ``peak_fraction`` (0.95) of the peak, its ends interpolated
(subframe; a flat top's argmax wanders with the noise, its centre does not); side the foot (None for a flight);
features ``height`` (the peak clearance, leg lengths), ``duration`` (lift-off to landing, seconds), ``flight`` (1
where both feet are airborne at the peak, else 0), ``ratio`` (height / ``m``; 0 where ``m`` is unknown).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.contacts.detect import FootContacts, mask_intervals

__all__ = ["ClearanceOptions", "clearance_events", "median_swing_clearance", "swing_peaks"]

_SIDES = ("left", "right")


@dataclass(frozen=True)
class ClearanceOptions:
    """Thresholds of :func:`clearance_events` (heights in leg lengths)."""

    ratio: float = 3.0
    min_height_leg: float = 0.2
    fallback_height_leg: float = 0.35
    min_straightness: float = 0.5
    flight_min_s: float = 0.1
    min_swings: int = 3
    peak_fraction: float = 0.95


def _interior_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Runs of True that neither start on the first frame nor end on the last (a lift-off and a landing)."""
    n = mask.size
    return [(a, b) for a, b in mask_intervals(mask) if a > 0 and b < n - 1]


def _clearance(contacts: FootContacts) -> np.ndarray:
    """(F, 2): each foot's lowest joint above its floor, leg lengths."""
    return np.column_stack([contacts.heights[s].min(axis=1) for s in _SIDES]) / contacts.leg_length


def swing_peaks(contacts: FootContacts) -> list[tuple[str, int, int, int, float]]:
    """Every swing of both feet: ``(side, first, last, peak frame, peak clearance)`` (see the module docstring)."""
    low = _clearance(contacts)
    band = contacts.options.height_on_leg
    out = []
    for c, s in enumerate(_SIDES):
        for a, b in _interior_runs(~contacts.planted[s]):
            i = a + int(np.argmax(low[a:b + 1, c]))
            if low[i, c] > band:
                out.append((s, a, b, i, float(low[i, c])))
    return out


def median_swing_clearance(contacts: FootContacts, min_swings: int = 3) -> float | None:
    """The clip's median swing clearance (leg lengths), or None with fewer than ``min_swings`` swings."""
    peaks = [p[4] for p in swing_peaks(contacts)]
    return float(np.median(peaks)) if len(peaks) >= max(1, min_swings) else None


def _plateau_centre(y: np.ndarray, i: int, fraction: float) -> float:
    """The centre of the run of frames around the peak ``i`` where ``y`` stands at or above ``fraction`` of
    ``y[i]``, its ends interpolated linearly between frames (subframe).

    Why not the argmax (issue #24): a foot held over a wide obstacle, or a jump's top, is flat within the capture's
    noise, and its argmax wanders over the plateau from one take to the next (and through a retime's warp); the
    plateau's centre does not. On a peak that is not flat (the generator's ``sin^2`` lifts) it is the peak to a
    fraction of a frame."""
    top = float(y[i])
    level = fraction * top
    n = y.size
    a = i
    while a > 0 and y[a - 1] >= level:
        a -= 1
    b = i
    while b < n - 1 and y[b + 1] >= level:
        b += 1
    lo = a - (y[a] - level) / (y[a] - y[a - 1]) if a > 0 and y[a] > y[a - 1] else float(a)
    hi = b + (y[b] - level) / (y[b] - y[b + 1]) if b < n - 1 and y[b] > y[b + 1] else float(b)
    return 0.5 * (lo + hi)


def _straightness(contacts: FootContacts, side: str, a: int, b: int, horiz: tuple[int, int],
                  positions: np.ndarray) -> float:
    """Horizontal displacement over path length of the foot's first joint over frames ``a - 1 .. b + 1``."""
    j = contacts.joints[side][0]
    p = positions[max(a - 1, 0):b + 2, j][:, list(horiz)]
    path = float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))
    return float(np.linalg.norm(p[-1] - p[0])) / path if path > 0 else 0.0


def clearance_events(contacts: FootContacts, positions: np.ndarray, horiz: tuple[int, int],
                     options: ClearanceOptions | None = None) -> tuple[list[tuple[float, str | None, dict]], dict]:
    """The clearance events of a clip from its contacts (see the module docstring).

    Parameters
    ----------
    contacts : FootContacts
    positions : ndarray (F, J, 3)
        The world joint positions the contacts were detected on (for the feet's horizontal paths).
    horiz : (int, int)
        The horizontal axes.

    Returns
    -------
    events : list of (frame, side or None, features)
        Frames of ``contacts`` (subframe).
    stats : dict
        ``median_swing_leg`` (None if unknown), ``threshold_leg``, ``n_swings``.
    """
    opts = options or ClearanceOptions()
    dt = contacts.frame_time_s
    low = _clearance(contacts)
    swings = swing_peaks(contacts)
    med = float(np.median([p[4] for p in swings])) if len(swings) >= max(1, opts.min_swings) else None
    thr = max(opts.min_height_leg, opts.ratio * med) if med is not None else opts.fallback_height_leg
    out: list[tuple[float, str | None, dict]] = []
    both_up = ~(contacts.planted["left"] | contacts.planted["right"])
    lower = low.min(axis=1)
    flights = [(a, b) for a, b in _interior_runs(both_up) if (b - a + 1) * dt >= opts.flight_min_s]
    cleared = []  # the flights that are clearances
    for a, b in flights:
        i = a + int(np.argmax(lower[a:b + 1]))
        if lower[i] > thr:
            cleared.append((a, b))
            out.append((_plateau_centre(lower, i, opts.peak_fraction), None, {
                "height": float(lower[i]), "duration": float((b - a + 1) * dt), "flight": 1.0,
                "ratio": float(lower[i] / med) if med else 0.0}))
    for s, a, b, i, h in swings:
        if h <= thr or any(fa <= i <= fb for fa, fb in cleared):
            continue
        if _straightness(contacts, s, a, b, horiz, positions) < opts.min_straightness:
            continue
        c = _SIDES.index(s)
        # A hop whose trailing foot stays low: the leading foot's clearance, in a flight all the same.
        airborne = float(bool(both_up[i]))
        out.append((_plateau_centre(low[:, c], i, opts.peak_fraction), s, {
            "height": h, "duration": float((b - a + 1) * dt), "flight": airborne,
            "ratio": float(h / med) if med else 0.0}))
    out.sort(key=lambda e: e[0])
    return out, {"median_swing_leg": med, "threshold_leg": float(thr), "n_swings": len(swings)}
