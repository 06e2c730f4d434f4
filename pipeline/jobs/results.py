"""The typed values that pass between a job's stages and on to its consumers (issue #27).

::

    LoadedClip (io/load)  ->  PreparedPair  ->  MatchedSpan / SpanCut  ->  JobOutput  ->  sidecar, CLI, viewer
      motion, up axis,        both clips,       the matched part         files, motion,
      kinematics, unit        PairLandmarks     of each clip             match, span, the
                              (curves, events,                           job's landmarks and
                              landmarks)                                 the clips it read

A stage's result is a frozen dataclass: the next stage reads its fields instead of unpacking a tuple or a record
dict, and the consumers (the CLI's summary, the player page, compare) take the clips, events and landmarks the
job found instead of reading and detecting them again. The JSON-friendly ``record`` each job still builds is the
sidecar's content (docs/sidecar.md), written from these values.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.body.kinematics import ClipKinematics
from pipeline.body.motion import Motion
from pipeline.io.load import LoadedClip
from pipeline.landmarks.events import ClipEvents
from pipeline.match.pair import MatchResult
from pipeline.unroll.curve import JointCurve

__all__ = ["BeatLanding", "EventCounts", "JobOutput", "JobSummary", "MatchedSpan", "MotionQuality", "PairLandmarks",
           "PreparedPair", "SpanCut", "WarpSpeed", "number", "trimmed"]


def trimmed(motion: Motion, curve: JointCurve) -> Motion:
    """The motion as its curve sees it: without the frames unroll dropped (a leading T-pose)."""
    if curve.first_frame == 0:
        return motion
    return motion.with_values(motion.values[curve.first_frame:])


@dataclass(frozen=True, eq=False)
class PairLandmarks:
    """Stage 3 of a pair (:func:`pipeline.jobs.pair.landmark_stage`).

    Attributes
    ----------
    curve_a, curve_b : JointCurve
        The curves to match, with the extra matched channels (knee signal, turn rate, positions) appended.
    frames_a, frames_b : ndarray
        The matched landmarks in curve frames (empty without landmarks).
    record : dict
        What was found and chosen, as the sidecar's ``landmarks`` entry says it.
    events : (ClipEvents, ClipEvents) or None
        Each whole clip's events (``select: matched``), for the viewer's strips; None for the other selections.
    """

    curve_a: JointCurve
    curve_b: JointCurve
    frames_a: np.ndarray
    frames_b: np.ndarray
    record: dict
    events: tuple[ClipEvents, ClipEvents] | None = None

    @property
    def uniform(self) -> bool:
        """True where a clip has no steps and ``match.no_steps: uniform`` chose the uniform timing."""
        return self.record.get("no_steps") == "uniform"


@dataclass(frozen=True, eq=False)
class PreparedPair:
    """A pair parsed, checked, unrolled and with its landmarks (:func:`pipeline.jobs.pair.prepare_pair`): what
    every method and tau of ``compare`` shares."""

    clip_a: LoadedClip
    clip_b: LoadedClip
    landmarks: PairLandmarks

    @property
    def a(self) -> Motion:
        return self.clip_a.motion

    @property
    def b(self) -> Motion:
        return self.clip_b.motion

    @property
    def kinematics(self) -> tuple[ClipKinematics, ClipKinematics]:
        return self.clip_a.kinematics, self.clip_b.kinematics

    @property
    def ca(self) -> JointCurve:
        return self.landmarks.curve_a

    @property
    def cb(self) -> JointCurve:
        return self.landmarks.curve_b

    @property
    def la(self) -> np.ndarray:
        return self.landmarks.frames_a

    @property
    def lb(self) -> np.ndarray:
        return self.landmarks.frames_b

    @property
    def record(self) -> dict:
        return self.landmarks.record

    @property
    def a_trimmed(self) -> Motion:
        """A as its curve sees it (:func:`trimmed`)."""
        return trimmed(self.a, self.ca)

    @property
    def b_trimmed(self) -> Motion:
        return trimmed(self.b, self.cb)


@dataclass(frozen=True)
class MatchedSpan:
    """The matched part of each clip (inclusive, the clips' own frames; a free end cuts the rest).

    ``a_s``/``b_s`` are the same bounds in seconds of the files; :meth:`record` is the sidecar's ``span``.
    """

    a_frames: tuple[int, int]
    b_frames: tuple[int, int]
    frame_time_a_s: float
    frame_time_b_s: float

    @property
    def a_s(self) -> tuple[float, float]:
        return self.a_frames[0] * self.frame_time_a_s, self.a_frames[1] * self.frame_time_a_s

    @property
    def b_s(self) -> tuple[float, float]:
        return self.b_frames[0] * self.frame_time_b_s, self.b_frames[1] * self.frame_time_b_s

    def record(self) -> dict:
        return {"a_frames": list(self.a_frames), "b_frames": list(self.b_frames), "a_s": list(self.a_s),
                "b_s": list(self.b_s)}


@dataclass(frozen=True, eq=False)
class SpanCut:
    """A pair cut to its matched span for a blend with ``match.ends: free``
    (:func:`pipeline.blend.span.matched_span_pair`): computed once per pair and passed to every blend of it.
    ``record`` is the sidecar's ``matched_span`` (None for a pair a blend takes whole)."""

    a: Motion
    b: Motion
    curve_a: JointCurve
    curve_b: JointCurve
    frames_a: np.ndarray
    frames_b: np.ndarray
    record: dict | None


def number(v) -> float | None:
    """A figure of a stage's record as a float; None where the stage did not compute it (or skipped it)."""
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None


@dataclass(frozen=True)
class WarpSpeed:
    """The warp's speed, B's seconds per A's second (:func:`pipeline.match.pair.speed_report`; the sidecar's
    ``speed``): its range and the longest stretches above ``max_speed_ratio`` and below its inverse."""

    min: float
    max: float
    longest_fast_s: float
    longest_slow_s: float

    @classmethod
    def of(cls, report: dict) -> WarpSpeed:
        return cls(float(report["min"]), float(report["max"]), float(report["longest_fast_s"]),
                   float(report["longest_slow_s"]))


@dataclass(frozen=True)
class MotionQuality:
    """The output's smoothness against its input(s) (:mod:`pipeline.metrics.smoothness`; the sidecar's
    ``motion_quality``). A blend has no speed ratio: ``mean_speed_ratio`` and ``speed_rate_max_per_s`` are None."""

    jerk_ratio: float | None
    accel_ratio: float | None
    mean_speed_ratio: float | None = None
    speed_rate_max_per_s: float | None = None

    @classmethod
    def of(cls, record: dict) -> MotionQuality:
        return cls(*(number(record.get(k)) for k in ("jerk_ratio", "accel_ratio", "mean_speed_ratio",
                                                     "speed_rate_max_per_s")))


@dataclass(frozen=True)
class EventCounts:
    """The events of ``landmarks.select: matched`` (the sidecar's ``landmarks``): found in A and B, paired,
    and left without a partner in each."""

    found: tuple[int, int]
    matched: int
    unmatched: tuple[int, int]

    @classmethod
    def of(cls, landmarks: dict | None) -> EventCounts | None:
        """The counts of a landmark record, None for the other selections."""
        if not landmarks or landmarks.get("select") != "matched":
            return None
        f, u = landmarks["found"], landmarks.get("unmatched", [0, 0])
        return cls((f[0], f[1]), landmarks.get("matched", 0), (u[0], u[1]))


@dataclass(frozen=True)
class BeatLanding:
    """Where ``retime --beats/--bpm`` put B's steps: the beats' count, each step's distance from its beat (output
    frames) and the output's first time (seconds on the beats' timeline)."""

    n_beats: int
    landed_frames_off: tuple[float, ...]
    output_start_s: float

    @property
    def worst_frames_off(self) -> float:
        return max(abs(x) for x in self.landed_frames_off)


@dataclass(frozen=True)
class JobSummary:
    """What a retime or blend job found, typed: the figures the CLI prints and the batch table lists
    (issue #27), from the same stage results its sidecar holds.

    Attributes
    ----------
    frames_in, frames_out : int
        B's frames (a retime; A's for a blend) and the output's.
    residual_ms : tuple of float
        Each matched landmark's residual (ms); empty without landmarks or a warp.
    energy : dict
        The match's energies by term (empty without a warp).
    events : EventCounts or None
        ``select: matched``'s counts.
    speed : WarpSpeed or None
        A retime's warp speed.
    quality : MotionQuality or None
        The output's smoothness.
    sliding_ratio : float or None
        Planted-foot sliding against the (worse) input, None where it was skipped.
    across_landmarks : tuple of str
        A retime across rigs: the body landmarks both rigs have (empty on one rig).
    ends : str
        ``match.ends`` of the job.
    blend_span : MatchedSpan or None
        A blend's matched span (``match.ends: free`` with landmarks); a retime's is :attr:`JobOutput.span`.
    method, tau : str, float or None
        A blend's method and weight.
    beats : BeatLanding or None
        A retime onto beats: where the steps landed.
    """

    frames_in: int
    frames_out: int
    residual_ms: tuple[float, ...] = ()
    energy: dict = field(default_factory=dict)
    events: EventCounts | None = None
    speed: WarpSpeed | None = None
    quality: MotionQuality | None = None
    sliding_ratio: float | None = None
    across_landmarks: tuple[str, ...] = ()
    ends: str = "fixed"
    blend_span: MatchedSpan | None = None
    method: str | None = None
    tau: float | None = None
    beats: BeatLanding | None = None

    @property
    def worst_residual_ms(self) -> float | None:
        return max(abs(x) for x in self.residual_ms) if self.residual_ms else None


@dataclass(frozen=True, eq=False)
class JobOutput:
    """What one retime or blend job produced.

    Attributes
    ----------
    files : dict
        File contents keyed by role (``bvh``, ``sidecar``, ``usd``), written by
        :func:`pipeline.jobs.retime_blend.write_outputs`.
    record : dict
        The sidecar's job part (docs/sidecar.md), JSON-ready.
    motion : Motion
        The output motion.
    match : MatchResult or None
        The warp (None for the warp-free blends).
    timings_s : dict
        Seconds per stage (never written to a file).
    meters_per_unit, up_axis
        The output's unit and up axis.
    warp_table : dict or None
        A retime's A-frame -> B-frame table (:func:`pipeline.blend.retime.warp_table`); encoded only when written.
    inputs : tuple of str
        The files the job read (its clips): :func:`write_outputs` never writes over them.
    clips : (Motion, Motion) or None
        The two clips as the job read them: the player page shows these, it does not read the files again.
    landmarks : PairLandmarks or None
        The job's stage 3 (its events, for the page's strips: not detected again).
    span : MatchedSpan or None
        A retime's matched span.
    written : Motion or None
        The output as its BVH file holds it (the text parsed back, as the quality measures judge it): what
        ``compare``'s page shows, without reading the file again.
    summary : JobSummary or None
        The figures the CLI prints and the batch table lists (None for a job that has none, e.g. ``--beats``).
    """

    files: dict[str, bytes]
    record: dict
    motion: Motion
    match: MatchResult | None = None
    timings_s: dict = field(default_factory=dict)
    meters_per_unit: float = 1.0
    up_axis: str = "Y"
    warp_table: dict | None = None
    inputs: tuple[str, ...] = ()
    clips: tuple[Motion, Motion] | None = None
    landmarks: PairLandmarks | None = None
    span: MatchedSpan | None = None
    written: Motion | None = None
    summary: JobSummary | None = None
