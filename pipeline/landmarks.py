"""Stage 3: landmarks, the paper's knee crossings (DESIGN.md section 6), and manual landmark files.

A knee crossing is the moment the left knee passes the right knee going forward: with ``forward`` the facing
direction (``(p_lefthip - p_righthip) x up``, its heading smoothed; or the direction of travel) the signal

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
left leg's swing): a walk with N foot contacts has about N / 2 events.

Event frames are in the numbering of the motion given (frame 0 = its first row). A leading T-pose frame
(``tpose: auto``, as in :mod:`pipeline.unroll`) is excluded from detection; :meth:`LandmarkResult.curve_frames`
converts to a :class:`~pipeline.unroll.JointCurve`'s frames.
"""

from __future__ import annotations

import io
import json
import math
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from pipeline.kinematics import forward_kinematics
from pipeline.median import median
from pipeline.motion import Motion, Skeleton
from pipeline.unroll import detect_tpose, facing_directions, locomotion_joint, travel_directions

__all__ = [
    "KNEE_NAME_EXAMPLES",
    "ClipTooShort",
    "LandmarkCountMismatch",
    "LandmarkError",
    "LandmarkOptions",
    "LandmarkResult",
    "LandmarkWarning",
    "ManualLandmarks",
    "NoKneesError",
    "RejectedEvent",
    "Selection",
    "classify_crossings",
    "detect_knee_crossings",
    "find_knees",
    "landmarks_for",
    "leg_length",
    "load_manual_landmarks",
    "manual_result",
    "parse_selection",
    "plot_landmarks",
    "select_landmarks",
]


class LandmarkError(ValueError):
    """A landmark problem the user can fix (no knees, clip too short, bad landmark file, counts differ)."""


class NoKneesError(LandmarkError):
    """No (or only one) knee joint could be found, or a named knee does not exist."""


class ClipTooShort(LandmarkError):
    """A clip too short to contain one step."""


class LandmarkCountMismatch(LandmarkError):
    """``select: all`` with different numbers of events in the two clips."""


class LandmarkWarning(UserWarning):
    """Fewer landmarks than asked for, or other non-fatal landmark news."""


# ---------------------------------------------------------------------------------------------------------------
# Knees by name

#: Names the knee finder recognises (examples of its patterns; left side, the right side alike).
KNEE_NAME_EXAMPLES = (
    "LeftKnee", "LeftLeg", "mixamorig:LeftLeg", "LowerLeg_L", "L_Knee", "LeftLowerLeg", "LeftShin",
    "Bip01 L Calf", "shin.L", "knee_left",
)

_PARTS = ("knee", "lowerleg", "lowleg", "shin", "calf", "leg")
_LEFT = re.compile(r"^(?:left|l)(" + "|".join(_PARTS) + r")$|^(" + "|".join(_PARTS) + r")(?:left|l)$")
_RIGHT = re.compile(r"^(?:right|r)(" + "|".join(_PARTS) + r")$|^(" + "|".join(_PARTS) + r")(?:right|r)$")


def _norm(name: str) -> str:
    base = re.split(r"[:|]", name)[-1].lower()
    s = re.sub(r"[^a-z0-9]", "", base)
    # Drop a rig prefix such as 3ds Max's "Bip01" ("Bip01 L Calf" -> "lcalf").
    return re.sub(r"^[a-z]*\d+", "", s)


def _side_match(name: str, pattern: re.Pattern) -> int | None:
    """Rank of the matched part (lower is better: knee before lowerleg ... before leg), None if no match."""
    m = pattern.match(_norm(name))
    if not m:
        return None
    part = m.group(1) or m.group(2)
    return _PARTS.index(part)


def find_knees(skeleton: Skeleton, left: str | None = None, right: str | None = None,
               source: str | None = None) -> tuple[int, int]:
    """Indices of the left and right knee joints.

    Names are compared without namespace (``mixamorig:``), case and separators, and without a rig prefix such as
    ``Bip01``: ``left``/``l`` (or a trailing ``left``/``l``) with ``knee``, ``lowerleg``, ``lowleg``, ``shin``,
    ``calf`` or ``leg`` (``LeftLeg`` is the shin in Mixamo and HumanIK skeletons; ``LeftUpLeg`` is not matched).
    Where several joints match one side, the more specific part wins (``knee`` before ... ``leg``), then the first
    in skeleton order. ``left``/``right`` name the joints explicitly.

    Raises
    ------
    NoKneesError
        Naming the patterns it looked for and the clip's joints.
    """
    clip = source or "clip"
    out = []
    for side, given, pat in (("left", left, _LEFT), ("right", right, _RIGHT)):
        if given is not None:
            try:
                out.append(skeleton.index(given))
            except KeyError:
                raise NoKneesError(f"{clip}: no joint named {given!r} ({side} knee); joints: "
                                   f"{', '.join(skeleton.names)}") from None
            continue
        ranked = [(r, i) for i, j in enumerate(skeleton.joints) if (r := _side_match(j.name, pat)) is not None]
        if not ranked:
            examples = ", ".join(KNEE_NAME_EXAMPLES)
            raise NoKneesError(
                f"{clip}: no {side} knee joint found (looked for names like {examples}, and the right-side "
                f"equivalents); joints: {', '.join(skeleton.names)}; name the knees with left_knee/right_knee"
            )
        out.append(min(ranked)[1])
    if out[0] == out[1]:
        raise NoKneesError(f"{clip}: left and right knee are the same joint {skeleton.joints[out[0]].name!r}")
    return out[0], out[1]


def _ankle_offset(skeleton: Skeleton, knee: int) -> np.ndarray:
    """Rest offset from the knee to the next joint down the leg (its first child, else its first End Site)."""
    kids = skeleton.children(knee)
    if kids:
        return np.asarray(skeleton.joints[kids[0]].offset, dtype=np.float64)
    sites = skeleton.joints[knee].end_sites
    if sites:
        return np.asarray(sites[0].offset, dtype=np.float64)
    return np.zeros(3)


def leg_length(motion: Motion, knees: tuple[int, int] | None = None, positions: np.ndarray | None = None) -> float:
    """Mean over both legs of |hip - knee| + |knee - ankle| (file units), median over frames.

    The hip is the knee's parent; the ankle its first child joint (else its first End Site, at the rest offset).
    """
    sk = motion.skeleton
    lk, rk = knees if knees is not None else find_knees(sk, source=motion.source)
    if positions is None:
        positions = forward_kinematics(motion).positions
    total = []
    for k in (lk, rk):
        hip = sk.joints[k].parent
        thigh = np.linalg.norm(positions[:, k] - positions[:, hip], axis=1) if hip >= 0 else np.zeros(1)
        kids = sk.children(k)
        if kids:
            shank = np.linalg.norm(positions[:, kids[0]] - positions[:, k], axis=1)
        else:
            shank = np.full(1, np.linalg.norm(_ankle_offset(sk, k)))
        total.append(median(thigh) + median(shank))
    return float(np.mean(total))


# ---------------------------------------------------------------------------------------------------------------
# Detection


@dataclass(frozen=True)
class LandmarkOptions:
    """Options of :func:`detect_knee_crossings` (the ``landmarks`` config section, plus finer settings).

    Attributes
    ----------
    up_axis : "X", "Y" or "Z"
    heading : "facing" or "travel"
        Forward direction: the facing direction from the hips (default) or the locomotion joint's travel.
    left_knee, right_knee : str or None
        Knee joints; None finds them by name (:func:`find_knees`).
    min_speed_leg_per_s : float
        Speed gate: the locomotion joint's horizontal speed must exceed this (leg lengths per second); 0 disables.
    hysteresis_leg : float
        ``|f|`` must exceed this many leg lengths on both sides of an event.
    locomotion_joint : str or None
        Override of :func:`pipeline.unroll.locomotion_joint`.
    tpose : "auto", "keep" or "drop"
        Leading T-pose frame handling, as in :class:`pipeline.unroll.UnrollOptions`.
    facing_smooth_s : float
        Smoothing of the facing heading (:func:`pipeline.unroll.smooth_angle`), seconds.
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
            raise ValueError(f"landmarks up_axis must be X, Y or Z, got {self.up_axis!r}")
        if self.heading not in ("facing", "travel"):
            raise ValueError(f"landmarks heading must be 'facing' or 'travel', got {self.heading!r}")
        if self.tpose not in ("auto", "keep", "drop"):
            raise ValueError(f"landmarks tpose must be auto, keep or drop, got {self.tpose!r}")
        for name in ("min_speed_leg_per_s", "hysteresis_leg", "facing_smooth_s", "speed_smooth_s",
                     "min_period_s", "min_clip_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"landmarks {name} must be a finite number >= 0, got {v}")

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


@dataclass(frozen=True)
class RejectedEvent:
    """A - to + sign change of ``f`` that is not a landmark, and why."""

    frame: float
    time_s: float
    reason: str


@dataclass
class LandmarkResult:
    """Landmarks of one clip.

    Attributes
    ----------
    events_frame : ndarray (n,)
        Kept events, subframe, in the motion's frame numbering, strictly increasing.
    events_s : ndarray (n,)
        ``events_frame * frame_time_s``.
    rejected : list of RejectedEvent
    f : ndarray (frames,)
        The knee signal ``<p_lknee - p_rknee, forward>``, file units (NaN on excluded frames; empty for manual
        landmarks).
    speed : ndarray (frames,)
        Horizontal speed of the locomotion joint, file units per second (smoothed).
    gate : ndarray (frames,) of bool
        Where the speed gate is open.
    leg_length : float
        File units.
    frame_time_s : float
    n_frames : int
    first_frame : int
        Leading frames excluded from detection (1 after a T-pose frame).
    knees : tuple of str
    locomotion_joint : str or None
    source : str or None
    method : "knees" or "manual"
    options : dict
    """

    events_frame: np.ndarray
    events_s: np.ndarray
    rejected: list[RejectedEvent]
    f: np.ndarray
    speed: np.ndarray
    gate: np.ndarray
    leg_length: float
    frame_time_s: float
    n_frames: int
    first_frame: int = 0
    knees: tuple[str, ...] = ()
    locomotion_joint: str | None = None
    source: str | None = None
    method: str = "knees"
    options: dict = field(default_factory=dict)

    @property
    def n_events(self) -> int:
        return int(self.events_frame.size)

    def curve_frames(self, first_frame: int, n_frames: int | None = None) -> np.ndarray:
        """Events in the frames of a curve that dropped ``first_frame`` leading frames (e.g. ``curve.first_frame``);
        events before the curve's start (or after ``n_frames - 1``) are left out."""
        fr = self.events_frame - first_frame
        keep = fr >= 0
        if n_frames is not None:
            keep &= fr <= n_frames - 1
        return fr[keep]

    def knee_signal(self, first_frame: int, n_frames: int) -> np.ndarray:
        """The knee signal ``f / leg_length`` (dimensionless; its zeros are the knee crossings) on the frames of a
        curve that dropped ``first_frame`` leading frames, ``(n_frames,)``; frames detection excluded (a T-pose)
        take the nearest detected value."""
        if self.f.size == 0:
            raise LandmarkError(f"{self.source or 'clip'}: manual landmarks carry no knee signal")
        f = self.f / self.leg_length
        ok = np.flatnonzero(np.isfinite(f))
        if ok.size == 0:
            raise LandmarkError(f"{self.source or 'clip'}: the knee signal is undefined on every frame")
        idx = np.arange(first_frame, first_frame + n_frames)
        return np.interp(idx, ok, f[ok])  # constant beyond the ends: the nearest detected value

    def to_dict(self, signals: bool = False) -> dict[str, Any]:
        """JSON-ready summary (``signals=True`` adds ``f``, ``speed`` and ``gate`` per frame)."""
        out: dict[str, Any] = {
            "clip": self.source,
            "method": self.method,
            "n_frames": self.n_frames,
            "frame_time_s": self.frame_time_s,
            "first_frame": self.first_frame,
            "knees": list(self.knees),
            "locomotion_joint": self.locomotion_joint,
            "leg_length": _finite(self.leg_length),
            "events_frame": [float(x) for x in self.events_frame],
            "events_s": [float(x) for x in self.events_s],
            "rejected": [{"frame": r.frame, "time_s": r.time_s, "reason": r.reason} for r in self.rejected],
            "options": dict(self.options),
        }
        if signals:
            out["f"] = [_finite(x) for x in self.f]
            out["speed"] = [_finite(x) for x in self.speed]
            out["gate"] = [bool(x) for x in self.gate]
        return out


def _finite(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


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


def detect_knee_crossings(motion: Motion, options: LandmarkOptions | None = None) -> LandmarkResult:
    """Knee-crossing landmarks of a clip (DESIGN.md section 6; see the module docstring).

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
    F, dt = motion.n_frames, motion.frame_time_s
    first = 0
    if opts.tpose == "drop":
        first = 1
    elif opts.tpose == "auto" and detect_tpose(motion)[0]:
        first = 1
    n_used = F - first
    if n_used < 3 or (n_used - 1) * dt < opts.min_clip_s:
        raise ClipTooShort(
            f"{src}: {n_used} frames ({max(n_used - 1, 0) * dt:.3f} s) is shorter than one step "
            f"({opts.min_clip_s:g} s): no knee crossing can be detected"
        )
    m = motion.with_values(motion.values[first:]) if first else motion
    pos = forward_kinematics(m).positions
    leg = leg_length(m, (lk, rk), pos)
    if not leg > 0:
        raise LandmarkError(f"{src}: the legs have zero length; cannot scale the thresholds")
    up = opts.up_axis
    loc = locomotion_joint(m, opts.locomotion_joint, up)
    u = "XYZ".index(up)
    if loc >= 0:
        p = pos[:, loc].copy()
        p[:, u] = 0.0
        v = np.gradient(p, dt, axis=0)
        speed = np.linalg.norm(v, axis=1)
        if opts.speed_smooth_s > 0:
            speed = gaussian_smooth(speed, opts.speed_smooth_s / dt)
    else:
        speed = np.zeros(n_used)
        if opts.min_speed_leg_per_s > 0:
            warnings.warn(f"{src}: no joint moves horizontally (an in-place clip?): the speed gate rejects every "
                          "knee crossing; set min_speed_leg_per_s: 0 to detect them anyway",
                          LandmarkWarning, stacklevel=2)
    if opts.heading == "facing":
        lh, rh = sk.joints[lk].parent, sk.joints[rk].parent
        if lh < 0 or rh < 0 or lh == rh:
            raise NoKneesError(f"{src}: the knees {sk.joints[lk].name!r}, {sk.joints[rk].name!r} have no separate "
                               "hip joints for the facing direction; use heading: travel")
        forward = facing_directions(pos, lh, rh, dt, up, opts.facing_smooth_s)
    else:
        if loc < 0:
            raise LandmarkError(f"{src}: heading: travel needs a locomotion joint, and no joint moves horizontally")
        forward = travel_directions(pos[:, loc], dt, up, opts.facing_smooth_s)
    f_used = np.einsum("fc,fc->f", pos[:, lk] - pos[:, rk], forward)

    kept_f, rejected_f = classify_crossings(f_used, speed, leg, dt, opts)
    gate_used = speed > opts.min_speed_leg_per_s * leg
    kept = [float(t) for t in kept_f]
    rejected = [RejectedEvent(r.frame + first, (r.frame + first) * dt, r.reason) for r in rejected_f]

    def full(x: np.ndarray, fill) -> np.ndarray:
        if not first:
            return x
        return np.concatenate([np.full((first,), fill, dtype=x.dtype), x])

    ev = np.asarray(kept, dtype=np.float64) + first
    return LandmarkResult(
        events_frame=ev,
        events_s=ev * dt,
        rejected=rejected,
        f=full(f_used, np.nan),
        speed=full(speed, np.nan),
        gate=full(gate_used, False),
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


# ---------------------------------------------------------------------------------------------------------------
# Selection


@dataclass(frozen=True)
class Selection:
    """Matched landmarks of a pair: equal-length frame arrays (subframe) in each clip's own numbering."""

    frames_a: np.ndarray
    frames_b: np.ndarray
    mode: str
    available: tuple[int, int]

    @property
    def n(self) -> int:
        return int(self.frames_a.size)


def parse_selection(select: str) -> tuple[str, int | None]:
    """``"first:K"`` -> ``("first", K)``; ``"all"`` / ``"common-prefix"`` -> ``(mode, None)``."""
    s = str(select).strip()
    if s in ("all", "common-prefix"):
        return s, None
    m = re.fullmatch(r"first:(\d+)", s)
    if m and int(m.group(1)) >= 1:
        return "first", int(m.group(1))
    raise LandmarkError(f"landmark selection {select!r}: expected 'first:K' (K >= 1), 'all' or 'common-prefix'")


def _events(x: LandmarkResult | Sequence[float] | np.ndarray) -> np.ndarray:
    if isinstance(x, LandmarkResult):
        return np.asarray(x.events_frame, dtype=np.float64)
    return np.asarray(x, dtype=np.float64).reshape(-1)


def select_landmarks(a: LandmarkResult | Sequence[float], b: LandmarkResult | Sequence[float],
                     select: str = "first:3") -> Selection:
    """Pair the landmarks of two clips (DESIGN.md section 6, "Selection").

    ``first:K`` takes the first ``min(K, nA, nB)`` of each (a :class:`LandmarkWarning` when that is fewer than
    K); ``all`` takes every event and raises :class:`LandmarkCountMismatch` if the counts differ;
    ``common-prefix`` takes the first ``min(nA, nB)`` (a warning when one clip has more).
    """
    mode, k = parse_selection(select)
    ea, eb = _events(a), _events(b)
    na, nb = ea.size, eb.size
    name_a = a.source if isinstance(a, LandmarkResult) and a.source else "clip A"
    name_b = b.source if isinstance(b, LandmarkResult) and b.source else "clip B"
    if mode == "all":
        if na != nb:
            raise LandmarkCountMismatch(
                f"select: all needs equal landmark counts, got {na} in {name_a} and {nb} in {name_b} "
                "(use first:K or common-prefix)"
            )
        n = na
    elif mode == "first":
        n = min(k, na, nb)
        if n < k:
            warnings.warn(f"select: first:{k} found only {n} landmark pair(s) ({na} in {name_a}, {nb} in {name_b})",
                          LandmarkWarning, stacklevel=2)
    else:
        n = min(na, nb)
        if na != nb:
            warnings.warn(f"select: common-prefix uses {n} landmark pair(s) ({na} in {name_a}, {nb} in {name_b})",
                          LandmarkWarning, stacklevel=2)
    return Selection(ea[:n].copy(), eb[:n].copy(), select, (na, nb))


# ---------------------------------------------------------------------------------------------------------------
# Manual landmarks


@dataclass(frozen=True)
class ManualLandmarks:
    """Landmarks read from a file: clip key -> (values, unit ``"frames"`` or ``"seconds"``)."""

    path: str
    clips: dict[str, tuple[tuple[float, ...], str]]

    def entry_for(self, motion_or_name: Motion | str) -> tuple[str, tuple[float, ...], str]:
        """The entry of a clip, looked up by its key, its path, file name or stem."""
        if isinstance(motion_or_name, Motion):
            name = motion_or_name.source or ""
        else:
            name = str(motion_or_name)
        p = Path(name)
        for key in (name, p.as_posix(), p.name, p.stem):
            if key in self.clips:
                vals, unit = self.clips[key]
                return key, vals, unit
        # Keys given as paths relative to the landmark file.
        for key, (vals, unit) in self.clips.items():
            kp = Path(key)
            if kp.name == p.name and (kp.stem == p.stem):
                return key, vals, unit
        raise LandmarkError(f"{self.path}: no landmarks for {name or 'this clip'}; the file has "
                            f"{', '.join(sorted(self.clips)) or 'no clips'}")


def load_manual_landmarks(path: str | Path) -> ManualLandmarks:
    """Read a manual landmark file (YAML or JSON; a safe loader).

    Format (``clips:`` may be left out, the clip keys then sit at the top level)::

        clips:
          walk_a.bvh: {frames: [12.5, 40, 71.25]}     # subframe allowed
          walk_b:     {seconds: [0.41, 1.30, 2.22]}   # or seconds (t = frame * frame_time_s)

    Each clip gives exactly one of ``frames`` / ``seconds``: a list of numbers >= 0, strictly increasing.

    Raises
    ------
    LandmarkError
        Naming the file and the offending key.
    OSError
        If the file cannot be read.
    """
    p = Path(path)
    text = p.read_text(encoding="utf-8")
    try:
        if p.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            import yaml

            data = yaml.safe_load(text)
    except (json.JSONDecodeError, ValueError) as exc:
        raise LandmarkError(f"{p}: not valid JSON: {exc}") from None
    except Exception as exc:  # yaml.YAMLError and its many subclasses
        raise LandmarkError(f"{p}: not valid YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise LandmarkError(f"{p}: expected a mapping of clip -> {{frames: [...]}} or {{seconds: [...]}}")
    if "clips" in data:
        extra = sorted(set(data) - {"clips"})
        if extra:
            raise LandmarkError(f"{p}: unknown top-level key(s) {extra}; expected only 'clips'")
        data = data["clips"]
        if not isinstance(data, dict):
            raise LandmarkError(f"{p}: 'clips' must be a mapping of clip -> {{frames: [...]}}")
    clips: dict[str, tuple[tuple[float, ...], str]] = {}
    for key, entry in data.items():
        where = f"{p}: clip {key!r}"
        if not isinstance(entry, dict):
            raise LandmarkError(f"{where}: expected {{frames: [...]}} or {{seconds: [...]}}, got {entry!r}")
        keys = set(entry)
        unknown = sorted(keys - {"frames", "seconds"})
        if unknown:
            raise LandmarkError(f"{where}: unknown key(s) {unknown}; expected 'frames' or 'seconds'")
        if len(keys) != 1:
            raise LandmarkError(f"{where}: give exactly one of 'frames' or 'seconds'")
        unit = keys.pop()
        vals = entry[unit]
        if not isinstance(vals, list) or not all(isinstance(v, int | float) and not isinstance(v, bool)
                                                 for v in vals):
            raise LandmarkError(f"{where}: {unit} must be a list of numbers, got {vals!r}")
        arr = np.asarray(vals, dtype=np.float64)
        if not np.all(np.isfinite(arr)) or np.any(arr < 0):
            raise LandmarkError(f"{where}: {unit} must be finite and >= 0")
        if np.any(np.diff(arr) <= 0):
            raise LandmarkError(f"{where}: {unit} must be strictly increasing, got {vals}")
        clips[str(key)] = (tuple(float(v) for v in arr), unit)
    return ManualLandmarks(str(p), clips)


def manual_result(manual: ManualLandmarks, motion: Motion, name: str | None = None) -> LandmarkResult:
    """A clip's manual landmarks as a :class:`LandmarkResult` (frames), for the same selection path.

    Raises
    ------
    LandmarkError
        If the file has no entry for the clip or a landmark lies outside it.
    """
    key, vals, unit = manual.entry_for(name if name is not None else motion)
    dt = motion.frame_time_s
    arr = np.asarray(vals, dtype=np.float64)
    frames = arr if unit == "frames" else arr / dt
    last = motion.n_frames - 1
    if frames.size and frames[-1] > last + 1e-9:
        raise LandmarkError(f"{manual.path}: clip {key!r}: landmark at frame {frames[-1]:g} is past the clip's "
                            f"last frame {last}")
    F = motion.n_frames
    return LandmarkResult(
        events_frame=frames,
        events_s=frames * dt,
        rejected=[],
        f=np.full(F, np.nan),
        speed=np.full(F, np.nan),
        gate=np.zeros(F, dtype=bool),
        leg_length=float("nan"),
        frame_time_s=dt,
        n_frames=F,
        source=motion.source,
        method="manual",
        options={"file": manual.path, "key": key, "unit": unit},
    )


def landmarks_for(motion: Motion, options: LandmarkOptions | None = None,
                  manual: ManualLandmarks | str | Path | None = None) -> LandmarkResult:
    """Knee crossings, or the manual landmarks of ``manual`` (a loaded file or its path) when given."""
    if manual is None:
        return detect_knee_crossings(motion, options)
    if not isinstance(manual, ManualLandmarks):
        manual = load_manual_landmarks(manual)
    return manual_result(manual, motion)


# ---------------------------------------------------------------------------------------------------------------
# Plot


def plot_landmarks(result: LandmarkResult, path: str | Path, title: str | None = None) -> Path:
    """PNG of a clip's knee signal, speed gate and events (kept and rejected); written atomically.

    Top: ``f`` in leg lengths with the +-hysteresis band, kept events (green lines) and rejected candidates (red
    crosses, numbered; the reasons are listed below the axes). Bottom: the locomotion joint's speed in leg
    lengths per second, the gate threshold, and the frames where the gate is closed (grey).
    """
    from matplotlib.figure import Figure

    from pipeline.atomic import write_bytes_atomic

    dt = result.frame_time_s
    t = np.arange(result.n_frames) * dt
    leg = result.leg_length if result.leg_length and math.isfinite(result.leg_length) else 1.0
    n_rej = len(result.rejected)
    fig = Figure(figsize=(10, 5.5 + 0.18 * min(n_rej, 12)), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=[2, 1])
    f = result.f / leg
    ax1.plot(t, f, color="0.2", lw=1.2, label="f = <knee L - knee R, forward> / leg")
    hyst = float(result.options.get("hysteresis_leg", 0.02))
    ax1.axhspan(-hyst, hyst, color="tab:orange", alpha=0.15, label=f"hysteresis +-{hyst:g}")
    ax1.axhline(0, color="0.5", lw=0.6)
    for k, e in enumerate(result.events_s):
        ax1.axvline(e, color="tab:green", lw=1.0, alpha=0.8, label="kept event" if k == 0 else None)
        ax2.axvline(e, color="tab:green", lw=1.0, alpha=0.5)
    for k, r in enumerate(result.rejected):
        ax1.plot([r.time_s], [0.0], "x", color="tab:red", ms=8, mew=2, label="rejected" if k == 0 else None)
        ax1.annotate(str(k + 1), (r.time_s, 0.0), textcoords="offset points", xytext=(3, 6), color="tab:red",
                     fontsize=8)
    ax1.set_ylabel("leg lengths")
    ax1.legend(loc="upper right", fontsize=8, ncols=2)
    name = Path(result.source).name if result.source else "clip"
    ax1.set_title(title or f"{name}: {result.n_events} knee crossing(s), {n_rej} rejected "
                           f"(knees {', '.join(result.knees)})", fontsize=10)
    sp = result.speed / leg
    ax2.plot(t, sp, color="tab:blue", lw=1.2, label=f"speed of {result.locomotion_joint or '-'}")
    thr = float(result.options.get("min_speed_leg_per_s", 0.1))
    ax2.axhline(thr, color="tab:blue", ls="--", lw=0.8, label=f"gate {thr:g} leg/s")
    closed = ~np.asarray(result.gate, dtype=bool)
    if closed.any() and t.size:
        top = float(np.nanmax(sp)) if np.any(np.isfinite(sp)) else 1.0
        ax2.fill_between(t, 0, max(top, thr) * 1.05, where=closed, color="0.6", alpha=0.3, step="mid",
                         label="gate closed")
    ax2.set_ylabel("leg lengths / s")
    ax2.set_xlabel("time (s)")
    ax2.legend(loc="upper right", fontsize=8)
    if n_rej:
        lines = [f"{k + 1}: {r.time_s:.3f} s (frame {r.frame:.2f}) {r.reason}" for k, r in
                 enumerate(result.rejected[:12])]
        if n_rej > 12:
            lines.append(f"... and {n_rej - 12} more")
        fig.text(0.01, 0.0, "\n".join(lines), fontsize=7, va="bottom", ha="left", color="tab:red")
        fig.get_layout_engine().set(rect=(0, 0.02 + 0.025 * min(n_rej + 1, 13), 1, 1 - 0.02 - 0.025 *
                                          min(n_rej + 1, 13)))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return write_bytes_atomic(path, buf.getvalue())
