"""The stages a retime and a blend share, for one pair of clips: checks, units, unroll and stage 3 (issue #27).

:func:`prepare_pair` runs them once and returns a :class:`~pipeline.jobs.results.PreparedPair`; its stage 3 is
:func:`landmark_stage` (a :class:`~pipeline.jobs.results.PairLandmarks`): one detection of each clip's events or
knee crossings, the extra matched channels they give (knee signal, turn rate, positions) and the matched
landmarks. :mod:`pipeline.jobs.retime_blend` (retime, blend), :mod:`pipeline.jobs.compare` and the mean's
alignments (:mod:`pipeline.mean.align_unit`) build on these. Every function takes the options the job built once
(:func:`pipeline.jobs.options.stage_options`); a caller without them has them built from ``cfg``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from pipeline.blend.span import matched_span_pair
from pipeline.body.kinematics import ClipKinematics
from pipeline.body.motion import Motion
from pipeline.body.semantics import LandmarkError
from pipeline.config import Config, MatchConfig
from pipeline.errors import InputError
from pipeline.io.load import LoadedClip, loaded
from pipeline.jobs.options import StageOptions, clip_events, stage_options
from pipeline.jobs.results import PairLandmarks, PreparedPair, SpanCut
from pipeline.jobs.validate import check_clip, check_same_skeleton
from pipeline.landmarks import LandmarkResult, LandmarkWarning
from pipeline.landmarks.correspondence import CorrespondenceOptions, match_events
from pipeline.landmarks.events import ClipEvents
from pipeline.landmarks.knee_crossings import LandmarkOptions, detect_knee_crossings
from pipeline.landmarks.manual import landmarks_for, load_manual_landmarks
from pipeline.landmarks.selection import select_landmarks
from pipeline.landmarks.steps import NoStepsError, no_steps_message, step_count
from pipeline.match.pair import MatchResult, match_curves
from pipeline.unroll.curve import IncompatibleClips, JointCurve
from pipeline.unroll.pair_lift import unroll_pair
from pipeline.unroll.positions import with_position_space

__all__ = [
    "PREDICT_NODES", "check_pair", "detect_pair", "landmark_free_warp", "landmark_stage", "matched_landmarks",
    "pair_landmarks", "pair_units", "prepare_pair", "sources", "span_cut", "with_knee_signal",
    "with_turn_rate",
]

Progress = Callable[[str], None]


def detect_pair(a: Motion, b: Motion, cfg: Config,
                kinematics: tuple[ClipKinematics | None, ClipKinematics | None] | None = None,
                options: StageOptions | None = None) -> tuple[LandmarkResult, LandmarkResult] | None:
    """The landmarks of both clips as ``landmarks.source`` says (knee crossings or the manual file), in the clips'
    own frames; None for ``source: none``. Detection runs on the whole clips (it handles a leading T-pose), with
    the clips' ``kinematics`` if given (:func:`~pipeline.body.kinematics.clip_kinematics`) and the job's
    ``options`` (:func:`~pipeline.jobs.options.stage_options`, built here if not given)."""
    lm = cfg.landmarks
    if lm.source == "none":
        return None
    manual = None
    if lm.source == "manual":
        if lm.manual_file is None:
            raise InputError("landmarks.source is 'manual' but landmarks.manual_file is not set")
        manual = load_manual_landmarks(lm.manual_file)
    options = options or stage_options(cfg)
    kin_a, kin_b = kinematics if kinematics is not None else (None, None)
    return (landmarks_for(a, options.landmarks, manual, kin_a, options.events, contact_options=options.contacts),
            landmarks_for(b, options.landmarks, manual, kin_b, options.events, contact_options=options.contacts))


def pair_landmarks(
    a: Motion, b: Motion, ca: JointCurve, cb: JointCurve, cfg: Config,
    detected: tuple[LandmarkResult, LandmarkResult] | None = None,
    events: tuple[ClipEvents, ClipEvents] | None = None,
    options: StageOptions | None = None,
) -> tuple[np.ndarray, np.ndarray, dict]:
    """Matched landmarks of a pair in curve frames (stage 3), and a record of what was found and chosen.

    ``detected`` is :func:`detect_pair`'s result if the caller has it (else it is computed); the events are
    expressed in the frames of the curves, which may have dropped a leading T-pose frame. ``select: matched``
    pairs the clips' ``events`` (:func:`pipeline.landmarks.events.detect_events`) by :func:`matched_landmarks`;
    with manual landmarks (paired by the user) it takes them all in order (``common-prefix``).
    """
    lm = cfg.landmarks
    if lm.source == "none":
        return np.empty(0), np.empty(0), {"source": "none"}
    options = options or stage_options(cfg)
    select = lm.select
    if select == "matched" and lm.source == "manual":
        select = "common-prefix"  # hand-given landmarks are paired by the user: all of them, in order
    elif select == "matched":
        if events is None:
            events = clip_events(a, options), clip_events(b, options)
        return matched_landmarks(ca, cb, cfg, events, options.correspondence)
    found = []
    pair = detected or detect_pair(a, b, cfg, options=options)
    assert pair is not None  # landmarks.source is not "none" here
    for res, curve in zip(pair, (ca, cb), strict=True):
        frames = res.curve_frames(curve.first_frame, curve.n_frames)
        found.append(replace(res, events_frame=frames, events_s=(frames + curve.first_frame) * res.frame_time_s))
    sel = select_landmarks(found[0], found[1], select)
    record = {
        "source": lm.source, "select": lm.select if select == lm.select else f"{lm.select} (manual: {select})",
        "found": [int(found[0].n_events), int(found[1].n_events)],
        "a_frames": [float(x) for x in sel.frames_a], "b_frames": [float(x) for x in sel.frames_b],
        "rejected": [len(found[0].rejected), len(found[1].rejected)],
    }
    return sel.frames_a, sel.frames_b, record


#: Node cap of the landmark-free warp that predicts the events' times: the pair costs scale time by 0.15 s, and 80
#: nodes over a 10 s take are 0.13 s apart, so a coarse grid predicts well enough, at a few per cent of a retime's
#: cost (bench/quality.py, "whole clips").
PREDICT_NODES = 80


def landmark_free_warp(ca: JointCurve, cb: JointCurve, cfg: Config) -> MatchResult:
    """The elastic-reparam warp (no landmarks) on a coarse grid without refinement: the correspondence's clock
    (the optimum itself: it only predicts times, and nobody plays it)."""
    mc = cfg.match.model_copy(update={
        "max_nodes": min(cfg.match.max_nodes, PREDICT_NODES), "ends": "fixed", "smoothing": "off",
        "refine": cfg.match.refine.model_copy(update={"enabled": False})})
    return match_curves(ca.matching_values, cb.matching_values, [], [], mc, frame_time_a_s=ca.frame_time_s,
                        frame_time_b_s=cb.frame_time_s, use_landmarks=False)


def matched_landmarks(ca: JointCurve, cb: JointCurve, cfg: Config, events: tuple[ClipEvents, ClipEvents],
                      options: CorrespondenceOptions | None = None) -> tuple[np.ndarray, np.ndarray, dict]:
    """``select: matched``: the pairs of a monotone alignment of A's and B's events (costs from kind, features and
    the landmark-free warp's timing; :mod:`pipeline.landmarks.correspondence`), in curve frames, and the record
    (every pair, every unmatched event and why). No event in a clip: landmark-free matching, with a warning.
    ``options``: the job's correspondence costs (default: ``cfg``'s ``correspondence`` section)."""
    ev = []
    for found, curve in zip(events, (ca, cb), strict=True):
        inside = [e.shifted(curve.first_frame, curve.frame_time_s) for e in found.events]
        ev.append([e for e in inside if 0 <= e.frame <= curve.n_frames - 1])
    record: dict = {"source": "knees", "select": "matched",
                    "events": [events[0].counts(), events[1].counts()],
                    "rejected": [len(events[0].rejected), len(events[1].rejected)]}
    opts = options or stage_options(cfg).correspondence
    lk = opts.landmark_kinds
    if not any(e.kind in lk for e in ev[0]) or not any(e.kind in lk for e in ev[1]):
        names = [c.source or n for c, n in ((ca, "clip A"), (cb, "clip B"))]
        empty = [n for n, e in zip(names, ev, strict=True) if not any(x.kind in lk for x in e)]
        warnings.warn(f"select: matched: no event in {' and '.join(empty)}: landmark-free matching "
                      "(elastic-reparam)", LandmarkWarning, stacklevel=3)
        record.update({"found": [len(ev[0]), len(ev[1])], "matched": 0, "a_frames": [], "b_frames": [],
                       "fallback": "no events: landmark-free matching"})
        return np.empty(0), np.empty(0), record
    clock = landmark_free_warp(ca, cb, cfg)
    dta, dtb = ca.frame_time_s, cb.frame_time_s

    def predict_b_s(t_a):  # vectorised: the correspondence calls it on arrays of A's times
        fa = np.asarray(t_a, dtype=np.float64) / dta - ca.first_frame
        return (clock.warp_frames(fa) + cb.first_frame) * dtb

    em = match_events(ev[0], ev[1], predict_b_s, opts, free_ends=cfg.match.ends == "free",
                      max_rate=cfg.match.max_speed_ratio)
    fa, fb = em.frames(opts.landmark_kinds)
    record.update({
        "found": [len(em.events_a), len(em.events_b)], "matched": len(em.pairs), "landmarks": int(fa.size),
        "unmatched": [len(em.unmatched_a), len(em.unmatched_b)],
        "a_frames": [float(x) for x in fa], "b_frames": [float(x) for x in fb],
        "correspondence": em.record(),
    })
    return fa, fb, record


def with_knee_signal(
    a: Motion, b: Motion, ca: JointCurve, cb: JointCurve, cfg: Config,
    detected: tuple[LandmarkResult, LandmarkResult] | None = None,
    options: LandmarkOptions | None = None,
) -> tuple[JointCurve, JointCurve]:
    """The curves with ``match.knee_signal_weight`` times the knee signal appended to their matching values.

    The knee signal ``<p_lknee - p_rknee, forward> / leg length`` (:meth:`LandmarkResult.knee_signal`) is what
    defines the knee-crossing landmarks (its zeros); as one more matched channel it makes the elastic data term
    line up the crossings themselves, not only the joint angles around them (a shuffling step crosses the knees
    frames away from where its pose says). Only matching sees the channel: blends and retimed output use the
    joint angles as before. Weight 0 (the default) returns the curves unchanged. Knee-crossing results in
    ``detected`` (:func:`detect_pair`) are reused; manual landmarks carry no signal, so it is detected then.
    """
    w = cfg.match.knee_signal_weight
    if w == 0:
        return ca, cb
    options = options or stage_options(cfg).landmarks
    reuse = detected if detected is not None and all(r.method == "knees" for r in detected) else (None, None)
    out = []
    for motion, curve, res in zip((a, b), (ca, cb), reuse, strict=True):
        try:
            if res is None:
                res = detect_knee_crossings(motion, options)
            f = res.knee_signal(curve.first_frame, curve.n_frames)
        except LandmarkError as exc:  # e.g. no knees: say which setting needs them
            raise LandmarkError(f"match.knee_signal_weight {w:g} needs the knee signal: {exc}") from None
        out.append(replace(curve, matching_values=np.column_stack([curve.matching_values, w * f])))
    return out[0], out[1]


def landmark_stage(
    a: Motion, b: Motion, ca: JointCurve, cb: JointCurve, cfg: Config,
    kinematics: tuple[ClipKinematics | None, ClipKinematics | None] | None = None,
    events: tuple[ClipEvents | None, ClipEvents | None] | None = None,
    options: StageOptions | None = None,
) -> PairLandmarks:
    """Stage 3 for a pair: one detection (:func:`detect_pair`, or every event with ``select: matched``; with the
    clips' ``kinematics`` if given) for the knee-signal and turn channels (:func:`with_knee_signal`,
    :func:`with_turn_rate`) and the matched landmarks (:func:`pair_landmarks`).

    ``kinematics`` and ``events`` (:func:`detect_events`, used with ``select: matched``) may each hold either
    clip's, precomputed (a caller that aligns one clip many times: the mean); a None is computed here.
    ``options`` are the job's (:func:`~pipeline.jobs.options.stage_options`; built here if not given).
    """
    lm = cfg.landmarks
    options = options or stage_options(cfg)
    ev_pair = _pair_events(a, b, lm, options, kinematics, events)
    detected: tuple[LandmarkResult, LandmarkResult] | None
    steps: tuple[int, int] | None
    if ev_pair is not None:
        detected = ev_pair[0].knees, ev_pair[1].knees
        steps = step_count(ev_pair[0].counts()), step_count(ev_pair[1].counts())
    else:
        detected = detect_pair(a, b, cfg, kinematics, options)
        steps = (detected[0].n_events, detected[1].n_events) if detected is not None and lm.source == "knees" \
            else None
    if steps is not None and 0 in steps:  # issue #24: no steps, no retime (unless asked for a uniform one)
        return _no_steps(a, b, ca, cb, lm.source, steps, cfg.match.no_steps, ev_pair)
    ca, cb = with_position_space(a, b, ca, cb, cfg.match.space, kinematics, lm.left_knee, lm.right_knee)
    ca, cb = with_knee_signal(a, b, ca, cb, cfg, detected, options.landmarks)
    ca, cb = with_turn_rate(ca, cb, cfg, ev_pair)
    la, lb, record = pair_landmarks(a, b, ca, cb, cfg, detected, ev_pair, options)
    return PairLandmarks(ca, cb, la, lb, record, ev_pair)


def _pair_events(a: Motion, b: Motion, lm, options: StageOptions,
                 kinematics: tuple[ClipKinematics | None, ClipKinematics | None] | None,
                 events: tuple[ClipEvents | None, ClipEvents | None] | None) -> tuple[ClipEvents, ClipEvents] | None:
    """Both clips' events for ``select: matched`` with detected landmarks (the given ones kept), else None."""
    if not (lm.select == "matched" and lm.source == "knees"):
        return None
    kin_a, kin_b = kinematics if kinematics is not None else (None, None)
    ev_a, ev_b = events if events is not None else (None, None)
    return (ev_a if ev_a is not None else clip_events(a, options, kin_a),
            ev_b if ev_b is not None else clip_events(b, options, kin_b))


def _no_steps(a: Motion, b: Motion, ca: JointCurve, cb: JointCurve, source: str, steps: tuple[int, int],
              no_steps: str, events: tuple[ClipEvents, ClipEvents] | None) -> PairLandmarks:
    """A clip without steps (issue #24): :class:`NoStepsError`, or with ``match.no_steps: uniform`` a warning and
    no landmarks (the uniform timing)."""
    names = [str(m.source or n) for m, n, k in zip((a, b), ("clip A", "clip B"), steps, strict=True) if k == 0]
    if no_steps != "uniform":
        raise NoStepsError(no_steps_message(names))
    warnings.warn(f"{' and '.join(names)}: no steps: uniform timing (match.no_steps: uniform)", UserWarning,
                  stacklevel=3)
    record = {"source": source, "no_steps": "uniform", "steps": [int(k) for k in steps], "without_steps": names}
    return PairLandmarks(ca, cb, np.empty(0), np.empty(0), record, events)


def with_turn_rate(ca: JointCurve, cb: JointCurve, cfg: Config,
                   events: tuple[ClipEvents, ClipEvents] | None) -> tuple[JointCurve, JointCurve]:
    """The curves with ``match.turn_weight`` times the facing heading rate (radians per second) appended to their
    matching values, so that the data term lines turns up; weight 0 (the default) returns them unchanged."""
    w = cfg.match.turn_weight
    if w == 0:
        return ca, cb
    if events is None:
        raise LandmarkError("match.turn_weight needs the events (landmarks.select: matched, source: knees)")
    out = []
    for curve, ev in zip((ca, cb), events, strict=True):
        rate = np.radians(np.nan_to_num(ev.heading_rate_deg_s))
        r = rate[curve.first_frame:curve.first_frame + curve.n_frames]
        out.append(replace(curve, matching_values=np.column_stack([curve.matching_values, w * r])))
    return out[0], out[1]


def pair_units(a: LoadedClip, b: LoadedClip, meters_per_unit: float | None) -> float:
    """Metres per file unit of the pair: ``meters_per_unit`` (``export.meters_per_unit``) if given, else the
    clips' (agreeing) unit guesses (:attr:`LoadedClip.unit`)."""
    if meters_per_unit is not None:
        return meters_per_unit
    (unit_a, mpu_a), (unit_b, _mpu_b) = a.unit, b.unit
    if unit_a != unit_b:
        raise InputError(
            f"unit guesses differ: {a.source or 'A'} looks like {unit_a}, {b.source or 'B'} like {unit_b}; "
            "give export.meters_per_unit to say which unit both are in"
        )
    return mpu_a


def check_pair(a: Motion, b: Motion, up_axis: str) -> None:
    """The semantic checks of a pair before any stage (:mod:`pipeline.jobs.validate`): one skeleton (named first
    difference, before any unit guess, and why a blend needs one), physical values, a skeleton with height and a
    joint that moves."""
    try:
        check_same_skeleton(a, b)
    except IncompatibleClips as exc:
        raise IncompatibleClips(f"{exc}: blending joint angles needs one rig; to give B A's timing on its own "
                                "rig, retime it (elastic-mocap retime -r A B)") from None
    for m in (a, b):
        check_clip(m, up_axis)


def sources(*motions: Motion) -> tuple[str, ...]:
    return tuple(str(m.source) for m in motions if m.source)


def prepare_pair(clip_a: str | Path | Motion | LoadedClip, clip_b: str | Path | Motion | LoadedClip, cfg: Config,
                 say: Progress | None = None, options: StageOptions | None = None) -> PreparedPair:
    """Parse, unroll and find landmarks of a pair once (shared by every method and tau of ``compare``).

    Each clip's kinematics are computed once (:attr:`LoadedClip.kinematics`) for unroll and the landmarks."""
    say = say or (lambda _msg: None)
    options = options or stage_options(cfg)
    a, b = loaded(clip_a, cfg), loaded(clip_b, cfg)
    say("unroll")
    kinematics = a.kinematics, b.kinematics
    ca, cb = unroll_pair(a.motion, b.motion, options.unroll, kinematics)
    say("landmarks")
    return PreparedPair(a, b, landmark_stage(a.motion, b.motion, ca, cb, cfg, kinematics, options=options))


def span_cut(pair: PreparedPair, match: MatchConfig) -> SpanCut:
    """The pair cut to its matched span for a blend with ``match.ends: free``
    (:func:`pipeline.blend.span.matched_span_pair`): once per pair, passed to each of its blends."""
    return SpanCut(*matched_span_pair(pair.a_trimmed, pair.b_trimmed, pair.ca, pair.cb, pair.la, pair.lb, match))
