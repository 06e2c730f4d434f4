"""Stage 3's data: the landmarks of one clip (:class:`LandmarkResult`), and the stage's errors (docs/design.md
section 6, "Knee crossings").

The landmarks of a clip are the paper's knee crossings (:mod:`pipeline.landmarks.knee_crossings`: the moments the
left knee passes the right knee going forward) or the frames of a manual landmark file
(:mod:`pipeline.landmarks.manual`, whose :func:`~pipeline.landmarks.manual.landmarks_for` chooses between the
two); either way a :class:`LandmarkResult`, whose events :mod:`pipeline.landmarks.selection` pairs between two clips
(``first:K``, ``all``, ``common-prefix``). :mod:`pipeline.viz.knee_crossings` draws one.

Beyond the paper (issues #16, #24): :mod:`pipeline.landmarks.events` finds every timed event of a clip (gated knee
crossings of both sides while the leading leg swings, clearances (:mod:`pipeline.landmarks.clearance`: obstacle
steps and jumps), turns, starts and stops; drawn by
:mod:`pipeline.viz.events`), and :mod:`pipeline.landmarks.correspondence` pairs two clips' events by a
monotone alignment (``landmarks.select: matched``, the default), whose pairs are the landmarks of eq. 3.1.

Which joints are the knees, and the leg length that scales the
thresholds, are the body's (:mod:`pipeline.body.semantics`, which also defines
:class:`~pipeline.body.semantics.LandmarkError` and
:class:`~pipeline.body.semantics.NoKneesError`).

Event frames are in the numbering of the motion given (frame 0 = its first row). A leading T-pose frame
(``tpose: auto``, as in :mod:`pipeline.unroll.curve`) is excluded from detection; :meth:`LandmarkResult.curve_frames`
converts to a :class:`~pipeline.unroll.curve.JointCurve`'s frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.body.semantics import LandmarkError

__all__ = [
    "ClipTooShort",
    "LandmarkCountMismatch",
    "LandmarkResult",
    "LandmarkWarning",
    "RejectedEvent",
]


class ClipTooShort(LandmarkError):
    """A clip too short to contain one step."""


class LandmarkCountMismatch(LandmarkError):
    """``select: all`` with different numbers of events in the two clips."""


class LandmarkWarning(UserWarning):
    """Fewer landmarks than asked for, or other non-fatal landmark news."""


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
