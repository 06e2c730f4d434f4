"""Stage 3: the paper's knee-crossing landmarks of one clip (docs/design.md section 6, "Knee crossings").

A knee crossing is the moment the left knee passes the right knee going forward: with ``forward`` the facing
direction (``(p_lefthip - p_righthip) x up``, its heading smoothed; or the direction of travel; both from
:mod:`pipeline.body.semantics`) the knee signal

    f(t) = <p_leftknee(t) - p_rightknee(t), forward(t)>

changes sign from - to +. Events are located at subframe precision by linear interpolation of ``f`` between the
two frames around the sign change. A candidate is **kept** only if

* hysteresis: ``f`` went below ``-hysteresis_leg`` leg lengths since it was last above ``+hysteresis_leg``, it
  reaches ``+hysteresis_leg`` after the crossing before going below ``-hysteresis_leg`` again, and no other
  sign change comes between (a jitter through zero gives one event, at its last crossing);
* speed gate: the locomotion joint's horizontal speed exceeds ``min_speed_leg_per_s`` leg lengths per second
  somewhere in the swing around the crossing (0.5 s either side, not past the neighbouring dips of ``f`` below
  ``-hysteresis``), so no event while standing, but the first step out of a standing start counts although the
  hips are only starting to move when its knees cross;
* it is at least ``min_period_s`` after the previous kept event.

Every other candidate is reported in ``LandmarkResult.rejected`` with its reasons. One event per gait cycle (the
left leg's swing): a walk with N foot contacts has about N / 2 events. Results are
:class:`~pipeline.landmarks.LandmarkResult` (events in the motion's own frames; a leading T-pose frame is
excluded from detection).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Literal

import numpy as np

from pipeline.body.kinematics import ClipKinematics, clip_kinematics
from pipeline.body.motion import Motion, Skeleton
from pipeline.body.semantics import (
    LandmarkError,
    NoKneesError,
    detect_tpose,
    facing_directions,
    facing_hips,
    find_knees,
    knee_signal,
    leg_length,
    locomotion_joint,
    travel_directions,
)
from pipeline.errors import InputError
from pipeline.landmarks import ClipTooShort, LandmarkResult, LandmarkWarning, RejectedEvent

__all__ = ["LandmarkOptions", "classify_crossings", "detect_knee_crossings", "gaussian_smooth"]


@dataclass(frozen=True)
class LandmarkOptions:
    """Options of :func:`detect_knee_crossings` (the ``landmarks`` config section, plus finer settings).

    Attributes
    ----------
    up_axis : "X", "Y" or "Z"
    heading : "facing" or "travel"
        Forward direction: the facing direction from the hips (default) or the locomotion joint's travel.
    left_knee, right_knee : str or None
        Knee joints; None finds them by name (:func:`pipeline.body.semantics.find_knees`).
    min_speed_leg_per_s : float
        Speed gate: the locomotion joint's horizontal speed must exceed this (leg lengths per second); 0 disables.
    hysteresis_leg : float
        ``|f|`` must exceed this many leg lengths on both sides of an event.
    locomotion_joint : str or None
        Override of :func:`pipeline.body.semantics.locomotion_joint`.
    tpose : "auto", "keep" or "drop"
        Leading T-pose frame handling, as in :class:`pipeline.unroll.curve.UnrollOptions`.
    facing_smooth_s : float
        Smoothing of the facing heading (:func:`pipeline.body.semantics.smooth_angle`), seconds.
    speed_smooth_s : float
        Gaussian smoothing (standard deviation, seconds) of the speed before the gate.
    min_period_s : float
        Minimum time between two kept events (a gait cycle is about 1 s; running about 0.6 s).
    min_clip_s : float
        Clips shorter than this (about one step) raise :class:`ClipTooShort`.
    """

    up_axis: Literal["X", "Y", "Z"] = "Y"
    heading: Literal["facing", "travel"] = "facing"
    left_knee: str | None = None
    right_knee: str | None = None
    min_speed_leg_per_s: float = 0.1
    hysteresis_leg: float = 0.02
    locomotion_joint: str | None = None
    tpose: Literal["auto", "keep", "drop"] = "auto"
    facing_smooth_s: float = 0.5
    speed_smooth_s: float = 0.1
    min_period_s: float = 0.3
    min_clip_s: float = 0.4

    def __post_init__(self) -> None:
        if self.up_axis not in ("X", "Y", "Z"):
            raise InputError(f"landmarks up_axis must be X, Y or Z, got {self.up_axis!r}")
        if self.heading not in ("facing", "travel"):
            raise InputError(f"landmarks heading must be 'facing' or 'travel', got {self.heading!r}")
        if self.tpose not in ("auto", "keep", "drop"):
            raise InputError(f"landmarks tpose must be auto, keep or drop, got {self.tpose!r}")
        for name in ("min_speed_leg_per_s", "hysteresis_leg", "facing_smooth_s", "speed_smooth_s",
                     "min_period_s", "min_clip_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"landmarks {name} must be a finite number >= 0, got {v}")

    @classmethod
    def from_config(cls, cfg, unroll_cfg=None, **overrides) -> LandmarkOptions:
        """Options from a ``LandmarksConfig`` (and optionally the ``UnrollConfig``: locomotion joint, T-pose)."""
        kw = {n: getattr(cfg, n) for n in cls.__dataclass_fields__ if hasattr(cfg, n)}
        if unroll_cfg is not None:
            for n in ("locomotion_joint", "tpose"):
                if hasattr(unroll_cfg, n):
                    kw[n] = getattr(unroll_cfg, n)
        kw.update(overrides)
        return cls(**kw)


def gaussian_smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    """Zero-phase Gaussian smoothing of a 1-D signal (standard deviation ``sigma`` samples, edges held).

    The kernel is truncated at ``round(4 sigma)`` samples, as scipy.ndimage's ``gaussian_filter1d`` with
    ``mode="nearest"`` does; numpy alone, because importing scipy.ndimage costs a retime process a fifth of a second.
    """
    x = np.asarray(x, dtype=np.float64)
    radius = int(4.0 * sigma + 0.5)
    if sigma <= 0 or radius == 0 or x.size == 0:
        return x.copy()
    k = np.arange(-radius, radius + 1, dtype=np.float64)
    w = np.exp(-0.5 * (k / sigma) ** 2)
    w /= w.sum()
    padded = np.pad(x, radius, mode="edge")
    return np.convolve(padded, w, mode="valid")


def _crossings(f: np.ndarray) -> np.ndarray:
    """Subframe positions of the - to + sign changes of ``f`` (NaN frames never take part)."""
    a, b = f[:-1], f[1:]
    idx = np.flatnonzero((a < 0) & (b >= 0))
    return idx + a[idx] / (a[idx] - b[idx])


def classify_crossings(f: np.ndarray, speed: np.ndarray, leg: float, frame_time_s: float,
                       options: LandmarkOptions | None = None) -> tuple[np.ndarray, list[RejectedEvent]]:
    """The - to + sign changes of a knee signal, split into kept events and rejected candidates.

    Pure function behind :func:`detect_knee_crossings` (see the module docstring for the rules).

    Parameters
    ----------
    f : ndarray (frames,)
        Knee signal, file units.
    speed : ndarray (frames,)
        Horizontal speed of the locomotion joint, file units per second.
    leg : float
        Leg length, file units (scales the hysteresis and the speed gate).
    frame_time_s : float
    options : LandmarkOptions

    Returns
    -------
    kept : ndarray
        Subframe event positions (frames of ``f``), increasing.
    rejected : list of RejectedEvent
    """
    opts = options or LandmarkOptions()
    f_used = np.asarray(f, dtype=np.float64)
    speed = np.asarray(speed, dtype=np.float64)
    dt = frame_time_s
    n_used = f_used.size
    H = opts.hysteresis_leg * leg
    min_speed = opts.min_speed_leg_per_s * leg
    cand = _crossings(f_used)
    kept: list[float] = []
    rejected: list[RejectedEvent] = []
    low = np.flatnonzero(f_used < -H)
    high = np.flatnonzero(f_used > H)
    half_window = max(1, int(round(0.5 / dt)))
    for n, t in enumerate(cand):
        i = int(np.floor(t))
        reasons = []
        last_low = low[low <= i]
        last_high = high[high <= i]
        if last_low.size == 0 or (last_high.size and last_high[-1] > last_low[-1]):
            reasons.append(f"hysteresis: f did not go below -{opts.hysteresis_leg:g} leg lengths before")
        next_low = low[low > i]
        next_high = high[high > i]
        if next_high.size == 0 or (next_low.size and next_low[0] < next_high[0]):
            reasons.append(f"hysteresis: f does not reach +{opts.hysteresis_leg:g} leg lengths after")
        elif n + 1 < cand.size and cand[n + 1] < next_high[0]:
            reasons.append(f"jitter: f crosses zero again before reaching +{opts.hysteresis_leg:g} leg lengths")
        # The gate looks at the swing around the crossing (half a second either side, but not past the
        # neighbouring dips of f below -H): the first step out of a standing start crosses while the hips are
        # only starting to move and is still a step; a standing figure shuffling its knees never moves the hips.
        lo_i = max(int(last_low[-1]) if last_low.size else 0, i - half_window)
        hi_i = min(int(next_low[0]) if next_low.size else n_used - 1, i + 1 + half_window)
        s = float(np.max(speed[lo_i:hi_i + 1]))
        if not s > min_speed and opts.min_speed_leg_per_s > 0:
            reasons.append(f"speed gate: locomotion joint at most {s / leg:.3f} leg lengths/s during the swing "
                           f"(needs > {opts.min_speed_leg_per_s:g})")
        if not reasons and kept and (t - kept[-1]) * dt < opts.min_period_s:
            reasons.append(f"{(t - kept[-1]) * dt:.3f} s after the previous event (min_period_s "
                           f"{opts.min_period_s:g})")
        if reasons:
            rejected.append(RejectedEvent(float(t), float(t * dt), "; ".join(reasons)))
        else:
            kept.append(float(t))

    return np.asarray(kept, dtype=np.float64), rejected


def detect_knee_crossings(motion: Motion, options: LandmarkOptions | None = None,
                          kinematics: ClipKinematics | None = None) -> LandmarkResult:
    """Knee-crossing landmarks of a clip (docs/design.md section 6; see the module docstring).

    ``kinematics``: the motion's :func:`~pipeline.body.kinematics.clip_kinematics` if the caller has them (else they
    are computed here).

    Raises
    ------
    NoKneesError
        If the knees cannot be found (the message lists the names looked for and the clip's joints).
    ClipTooShort
        If the clip lasts less than ``min_clip_s`` (about one step) or has fewer than 3 frames.
    """
    opts = options or LandmarkOptions()
    sk = motion.skeleton
    src = motion.source or "clip"
    lk, rk = find_knees(sk, opts.left_knee, opts.right_knee, source=motion.source)
    if kinematics is None:
        kinematics = clip_kinematics(motion)
    else:
        kinematics.check(motion)
    F, dt = motion.n_frames, motion.frame_time_s
    first = _first_used_frame(motion, opts, kinematics)
    m = motion.with_values(motion.values[first:]) if first else motion
    pos = kinematics.pose_from(first).positions
    leg = leg_length(m, (lk, rk), pos)
    if not leg > 0:
        raise LandmarkError(f"{src}: the legs have zero length; cannot scale the thresholds")
    loc = locomotion_joint(m, opts.locomotion_joint, opts.up_axis)
    speed = _horizontal_speed(pos, loc, dt, opts, src)
    f_used = knee_signal(pos, (lk, rk), _forward(pos, sk, (lk, rk), loc, dt, opts, src))
    kept_f, rejected_f = classify_crossings(f_used, speed, leg, dt, opts)
    gate_used = speed > opts.min_speed_leg_per_s * leg
    rejected = [RejectedEvent(r.frame + first, (r.frame + first) * dt, r.reason) for r in rejected_f]
    ev = np.asarray([float(t) for t in kept_f], dtype=np.float64) + first
    return LandmarkResult(
        events_frame=ev,
        events_s=ev * dt,
        rejected=rejected,
        f=_padded(f_used, first, np.nan),
        speed=_padded(speed, first, np.nan),
        gate=_padded(gate_used, first, False),
        leg_length=leg,
        frame_time_s=dt,
        n_frames=F,
        first_frame=first,
        knees=(sk.joints[lk].name, sk.joints[rk].name),
        locomotion_joint=sk.joints[loc].name if loc >= 0 else None,
        source=motion.source,
        method="knees",
        options={k: getattr(opts, k) for k in opts.__dataclass_fields__},
    )


def _first_used_frame(motion: Motion, opts: LandmarkOptions, kinematics: ClipKinematics) -> int:
    """1 where a T-pose frame is dropped (``tpose: drop``, or ``auto`` and one is found), else 0; the frames left
    must last at least ``min_clip_s`` (:class:`ClipTooShort` otherwise)."""
    first = 0
    if opts.tpose == "drop":
        first = 1
    elif opts.tpose == "auto" and detect_tpose(motion, steps_deg=kinematics.steps_deg)[0]:
        first = 1
    n_used, dt = motion.n_frames - first, motion.frame_time_s
    if n_used < 3 or (n_used - 1) * dt < opts.min_clip_s:
        raise ClipTooShort(
            f"{motion.source or 'clip'}: {n_used} frames ({max(n_used - 1, 0) * dt:.3f} s) is shorter than one step "
            f"({opts.min_clip_s:g} s): no knee crossing can be detected"
        )
    return first


def _horizontal_speed(pos: np.ndarray, loc: int, dt: float, opts: LandmarkOptions, src: str) -> np.ndarray:
    """The locomotion joint's horizontal speed per frame (file units/s, smoothed over ``speed_smooth_s``); zeros,
    with a warning where the speed gate then rejects everything, without a locomotion joint."""
    if loc >= 0:
        p = pos[:, loc].copy()
        p[:, "XYZ".index(opts.up_axis)] = 0.0
        v = np.gradient(p, dt, axis=0)
        speed = np.linalg.norm(v, axis=1)
        if opts.speed_smooth_s > 0:
            speed = gaussian_smooth(speed, opts.speed_smooth_s / dt)
        return speed
    if opts.min_speed_leg_per_s > 0:
        warnings.warn(f"{src}: no joint moves horizontally (an in-place clip?): the speed gate rejects every "
                      "knee crossing; set landmarks.min_speed_leg_per_s: 0 in the config to detect them anyway",
                      LandmarkWarning, stacklevel=3)
    return np.zeros(pos.shape[0])


def _forward(pos: np.ndarray, sk: Skeleton, knees: tuple[int, int], loc: int, dt: float, opts: LandmarkOptions,
             src: str) -> np.ndarray:
    """The forward direction per frame (F, 3): the hips' facing (``heading: facing``) or the travel."""
    lk, rk = knees
    if opts.heading == "facing":
        hips = facing_hips(sk, (lk, rk))
        if hips is None:
            raise NoKneesError(f"{src}: the knees {sk.joints[lk].name!r}, {sk.joints[rk].name!r} have no separate "
                               "hip joints for the facing direction; use heading: travel")
        return facing_directions(pos, hips[0], hips[1], dt, opts.up_axis, opts.facing_smooth_s)
    if loc < 0:
        raise LandmarkError(f"{src}: heading: travel needs a locomotion joint, and no joint moves horizontally")
    return travel_directions(pos[:, loc], dt, opts.up_axis, opts.facing_smooth_s)


def _padded(x: np.ndarray, first: int, fill) -> np.ndarray:
    """``x`` over the clip's frames: ``first`` dropped frames filled with ``fill`` before it."""
    if not first:
        return x
    return np.concatenate([np.full((first,), fill, dtype=x.dtype), x])
