"""Run the stages in order for one job: parse -> unroll -> landmarks -> match -> retime/blend -> export.

Every job returns its outputs as bytes (:class:`JobOutput`) and leaves writing to the caller: the CLI writes them
next to each other, the batch runner's client writes what its workers return (a cluster needs no shared disk).
A job's files are written all-or-nothing (:func:`pipeline.io.atomic.write_files_atomic`) after the checks of
:mod:`pipeline.io.safe_paths` (no output is an input; every output can be written). Run metadata (method,
options, landmarks, energies; never timings, so that outputs are reproducible) goes to the ``OUT.bvh.json``
sidecar and to the USD's customLayerData.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from pipeline.blend.pair import BlendResult, blend_pair
from pipeline.blend.retime import crop_frames, retime, warp_table, warp_table_bytes
from pipeline.blend.span import matched_span_pair
from pipeline.body.kinematics import ClipKinematics, clip_kinematics
from pipeline.body.motion import Motion
from pipeline.body.semantics import LandmarkError
from pipeline.body.units import guess_unit
from pipeline.config import Config
from pipeline.contacts.apply import preserve_retime
from pipeline.errors import InputError
from pipeline.io.atomic import write_files_atomic
from pipeline.io.bvh import format_bvh, parse_bvh
from pipeline.io.load import load_clip
from pipeline.io.outputs import check_job_outputs, output_checks, sidecar_bytes, sidecar_meta, sidecar_path, usd_entry
from pipeline.io.safe_paths import check_outputs
from pipeline.jobs.options import unroll_options
from pipeline.jobs.validate import check_clip, check_same_skeleton, skeleton_difference
from pipeline.landmarks import LandmarkResult, LandmarkWarning
from pipeline.landmarks.correspondence import CorrespondenceOptions, match_events
from pipeline.landmarks.events import ClipEvents, detect_events
from pipeline.landmarks.knee_crossings import LandmarkOptions, detect_knee_crossings
from pipeline.landmarks.manual import landmarks_for, load_manual_landmarks
from pipeline.landmarks.selection import select_landmarks
from pipeline.landmarks.steps import NoStepsError, no_steps_message, step_count, uniform_match
from pipeline.match.free_ends import free_end_dp_span
from pipeline.match.pair import MatchResult, match_curves, moving_frames, speed_report
from pipeline.metrics.clip import contact_qualities
from pipeline.metrics.sliding import sliding_record
from pipeline.metrics.smoothness import blend_quality, retime_quality
from pipeline.timing import Stopwatch
from pipeline.unroll.cross_rig import landmark_pair
from pipeline.unroll.curve import IncompatibleClips, JointCurve
from pipeline.unroll.diagnostics import joint_energy_shares
from pipeline.unroll.pair_lift import unroll_pair
from pipeline.unroll.positions import with_position_space

Progress = Callable[[str], None]


@dataclass
class JobOutput:
    """What one job produced: file contents keyed by role, and a JSON-friendly record of what was done."""

    files: dict[str, bytes]
    record: dict
    motion: Motion | None = None
    match: MatchResult | None = None
    timings_s: dict = field(default_factory=dict)
    meters_per_unit: float = 1.0
    up_axis: str = "Y"
    #: A retime's A-frame -> B-frame table (:func:`pipeline.blend.retime.warp_table`); encoded only when written.
    warp_table: dict | None = None
    #: The files the job read (its clips): :func:`write_outputs` never writes over them.
    inputs: tuple[str, ...] = ()


def trimmed(motion: Motion, curve: JointCurve) -> Motion:
    """The motion as its curve sees it: without the frames unroll dropped (a leading T-pose)."""
    if curve.first_frame == 0:
        return motion
    return motion.with_values(motion.values[curve.first_frame:])


def detect_pair(a: Motion, b: Motion, cfg: Config, kinematics: tuple[ClipKinematics, ClipKinematics] | None = None
                ) -> tuple[LandmarkResult, LandmarkResult] | None:
    """The landmarks of both clips as ``landmarks.source`` says (knee crossings or the manual file), in the clips'
    own frames; None for ``source: none``. Detection runs on the whole clips (it handles a leading T-pose), with
    the clips' ``kinematics`` if given (:func:`~pipeline.body.kinematics.clip_kinematics`)."""
    lm = cfg.landmarks
    if lm.source == "none":
        return None
    if lm.source == "manual" and lm.manual_file is None:
        raise InputError("landmarks.source is 'manual' but landmarks.manual_file is not set")
    options = LandmarkOptions.from_config(lm, cfg.unroll)
    manual = load_manual_landmarks(lm.manual_file) if lm.source == "manual" else None
    kin_a, kin_b = kinematics if kinematics is not None else (None, None)
    return landmarks_for(a, options, manual, kin_a), landmarks_for(b, options, manual, kin_b)


def pair_landmarks(
    a: Motion, b: Motion, ca: JointCurve, cb: JointCurve, cfg: Config,
    detected: tuple[LandmarkResult, LandmarkResult] | None = None,
    events: tuple[ClipEvents, ClipEvents] | None = None,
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
    select = lm.select
    if select == "matched" and lm.source == "manual":
        select = "common-prefix"  # hand-given landmarks are paired by the user: all of them, in order
    elif select == "matched":
        if events is None:
            options = LandmarkOptions.from_config(lm, cfg.unroll)
            events = detect_events(a, options), detect_events(b, options)
        return matched_landmarks(ca, cb, cfg, events)
    found = []
    for res, curve in zip(detected or detect_pair(a, b, cfg), (ca, cb), strict=True):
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


def matched_landmarks(ca: JointCurve, cb: JointCurve, cfg: Config, events: tuple[ClipEvents, ClipEvents]
                      ) -> tuple[np.ndarray, np.ndarray, dict]:
    """``select: matched``: the pairs of a monotone alignment of A's and B's events (costs from kind, features and
    the landmark-free warp's timing; :mod:`pipeline.landmarks.correspondence`), in curve frames, and the record
    (every pair, every unmatched event and why). No event in a clip: landmark-free matching, with a warning."""
    ev = []
    for clip_events, curve in zip(events, (ca, cb), strict=True):
        inside = [e.shifted(curve.first_frame, curve.frame_time_s) for e in clip_events.events]
        ev.append([e for e in inside if 0 <= e.frame <= curve.n_frames - 1])
    record: dict = {"source": "knees", "select": "matched",
                    "events": [events[0].counts(), events[1].counts()],
                    "rejected": [len(events[0].rejected), len(events[1].rejected)]}
    opts = CorrespondenceOptions()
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
    options = LandmarkOptions.from_config(cfg.landmarks, cfg.unroll)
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
) -> tuple[JointCurve, JointCurve, np.ndarray, np.ndarray, dict]:
    """Stage 3 for a pair: one detection (:func:`detect_pair`, or every event with ``select: matched``; with the
    clips' ``kinematics`` if given) for the knee-signal and turn channels (:func:`with_knee_signal`,
    :func:`with_turn_rate`) and the matched landmarks (:func:`pair_landmarks`); returns
    ``(ca, cb, la, lb, record)``. ``kinematics`` and ``events`` (:func:`detect_events`, used with ``select:
    matched``) may each hold either clip's, precomputed (a caller that aligns one clip many times: the mean);
    a None is computed here."""
    lm = cfg.landmarks
    if lm.select == "matched" and lm.source == "knees":
        options = LandmarkOptions.from_config(lm, cfg.unroll)
        kin_a, kin_b = kinematics if kinematics is not None else (None, None)
        ev_a, ev_b = events if events is not None else (None, None)
        events = (ev_a if ev_a is not None else detect_events(a, options, kinematics=kin_a),
                  ev_b if ev_b is not None else detect_events(b, options, kinematics=kin_b))
        detected = events[0].knees, events[1].knees
        steps = step_count(events[0].counts()), step_count(events[1].counts())
    else:
        events, detected = None, detect_pair(a, b, cfg, kinematics)
        steps = (detected[0].n_events, detected[1].n_events) if lm.source == "knees" else None
    if steps is not None and 0 in steps:  # issue #24: no steps, no retime (unless asked for a uniform one)
        names = [str(m.source or n) for m, n, k in zip((a, b), ("clip A", "clip B"), steps, strict=True) if k == 0]
        if cfg.match.no_steps != "uniform":
            raise NoStepsError(no_steps_message(names))
        warnings.warn(f"{' and '.join(names)}: no steps: uniform timing (match.no_steps: uniform)", UserWarning,
                      stacklevel=2)
        return ca, cb, np.empty(0), np.empty(0), {"source": lm.source, "no_steps": "uniform",
                                                  "steps": [int(k) for k in steps], "without_steps": names}
    ca, cb = with_position_space(a, b, ca, cb, cfg.match.space, kinematics, lm.left_knee, lm.right_knee)
    ca, cb = with_knee_signal(a, b, ca, cb, cfg, detected)
    ca, cb = with_turn_rate(ca, cb, cfg, events)
    la, lb, record = pair_landmarks(a, b, ca, cb, cfg, detected, events)
    return ca, cb, la, lb, record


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


def _check_units(a: Motion, b: Motion, cfg: Config) -> float:
    """Metres per file unit of the pair: ``export.meters_per_unit`` if given, else the (agreeing) unit guesses."""
    if cfg.export.meters_per_unit is not None:
        return cfg.export.meters_per_unit
    unit_a, mpu_a = guess_unit(a, cfg.landmarks.up_axis)
    unit_b, mpu_b = guess_unit(b, cfg.landmarks.up_axis)
    if unit_a != unit_b:
        raise InputError(
            f"unit guesses differ: {a.source or 'A'} looks like {unit_a}, {b.source or 'B'} like {unit_b}; "
            "give export.meters_per_unit to say which unit both are in"
        )
    return mpu_a


def check_pair(a: Motion, b: Motion, cfg: Config) -> None:
    """The semantic checks of a pair before any stage (:mod:`pipeline.jobs.validate`): one skeleton (named first
    difference, before any unit guess, and why a blend needs one), physical values, a skeleton with height and a
    joint that moves."""
    try:
        check_same_skeleton(a, b)
    except IncompatibleClips as exc:
        raise IncompatibleClips(f"{exc}: blending joint angles needs one rig; to give B A's timing on its own "
                                "rig, retime it (elastic-mocap retime -r A B)") from None
    for m in (a, b):
        check_clip(m, cfg.landmarks.up_axis)


def _sources(*motions: Motion) -> tuple[str, ...]:
    return tuple(str(m.source) for m in motions if m.source)


def job_usd(output: JobOutput, fmt: str = "usda") -> bytes:
    """The USD bytes (``fmt``: ``usda`` or ``usdc``) of a job's motion, with the job's record as metadata."""
    from pipeline.io.usd import usd_bytes

    return usd_bytes(output.motion, fmt=fmt, meters_per_unit=output.meters_per_unit, metadata=output.record,
                     up_axis=output.up_axis)


def retime_job(
    reference: str | Path | Motion,
    clip: str | Path | Motion,
    cfg: Config | None = None,
    *,
    usd: bool | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    progress: Progress | None = None,
    usd_format: str = "usda",
    contacts: str = "off",
) -> JobOutput:
    """Retime ``clip`` (B) onto ``reference`` (A): B's steps land where A's do, at A's frame rate.

    Returns the files ``bvh``, ``sidecar`` and, with ``usd`` (default ``export.usd``), ``usd`` in
    ``usd_format`` (``usda`` or ``usdc``), and the warp table (``warp_table``, written by :func:`write_outputs`
    when asked for). ``start_s``/``end_s`` crop the output to that part of A's timeline. ``contacts``
    ``"preserve"`` pins B's planted feet in the output (:func:`pipeline.contacts.apply.preserve_retime`); the
    default ``"off"`` only resamples B.
    """
    cfg = cfg or Config()
    say = progress or (lambda _msg: None)
    times: dict[str, float] = {}
    clock = Stopwatch()
    a = reference if isinstance(reference, Motion) else load_clip(reference, cfg)
    b = clip if isinstance(clip, Motion) else load_clip(clip, cfg)
    times["parse"] = clock.seconds
    # B keeps its rig and only the timing comes from A, so a reference on another skeleton is matched on the
    # body landmarks both rigs have (issue #28); same rigs keep the angle-space match unless configured otherwise.
    cross = skeleton_difference(a, b) is not None or cfg.match.space == "landmarks"
    if cross:
        for m in (a, b):
            check_clip(m, cfg.landmarks.up_axis)
        mpu = cfg.export.meters_per_unit or guess_unit(b, cfg.landmarks.up_axis)[1]
        cfg = cfg.model_copy(update={"match": cfg.match.model_copy(update={"space": "landmarks"})})
    else:
        check_pair(a, b, cfg)
        mpu = _check_units(a, b, cfg)
    say("unroll")
    t = Stopwatch()
    kinematics = clip_kinematics(a), clip_kinematics(b)  # unroll and landmarks both use them: computed once
    cross_record = None
    if cross:
        ca, cb, cross_record = landmark_pair(a, b, unroll_options(cfg), kinematics, cfg.landmarks.up_axis)
    else:
        ca, cb = unroll_pair(a, b, unroll_options(cfg), kinematics)
    times["unroll"] = t.seconds
    say("landmarks")
    t = Stopwatch()
    ca, cb, la, lb, lm_record = landmark_stage(a, b, ca, cb, cfg, kinematics)
    times["landmarks"] = t.seconds
    say("match")
    t = Stopwatch()
    span = (0, ca.n_frames - 1, 0, cb.n_frames - 1)
    free_record = None
    if cfg.match.ends == "free" and la.size:
        span, free_record = free_end_dp_span(ca.matching_values, cb.matching_values, la, lb, cfg.match,
                                             ca.frame_time_s, cb.frame_time_s)
    a0, a1, b0, b1 = span
    if lm_record.get("no_steps") == "uniform":
        m = uniform_match(ca.n_frames, cb.n_frames, ca.frame_time_s, cb.frame_time_s)
    else:
        m = match_curves(
            ca.matching_values[a0:a1 + 1], cb.matching_values[b0:b1 + 1], la - a0, lb - b0, cfg.match,
            frame_time_a_s=ca.frame_time_s, frame_time_b_s=cb.frame_time_s,
            joint_shares=None if cross else joint_energy_shares(ca),
            use_landmarks=cfg.landmarks.source != "none", time_offset_a_s=(a0 + ca.first_frame) * ca.frame_time_s,
        )
    times["match"] = t.seconds
    say("retime")
    t = Stopwatch()
    speed = speed_report(m, cfg.match.max_speed_ratio,
                         b_moving=moving_frames(cb.values[b0:b1 + 1], cb.frame_time_s), a_offset=a0 + ca.first_frame)
    frames = np.arange(a0, a1 + 1)
    if (start_s, end_s) != (None, None):
        frames = np.intersect1d(frames, crop_frames(ca.n_frames, ca.frame_time_s, start_s, end_s, ca.first_frame,
                                                     ca.source or "the reference"))
        if frames.size < 2:
            raise InputError(f"--start/--end keep {frames.size} frame(s) of the matched span (A frames "
                             f"{a0 + ca.first_frame}-{a1 + ca.first_frame}); need at least 2")
    warp = m.warp_frames((frames - a0).astype(np.float64)) + b0
    out = retime(trimmed(b, cb), warp, ca.frame_time_s)
    contact_record = None
    if contacts == "preserve":
        out, contact_record = preserve_retime(out, trimmed(b, cb), warp, cfg.landmarks.up_axis)
    a_frames = frames + ca.first_frame
    times["retime"] = t.seconds
    summary = m.summary()
    summary["landmarks_a_frames"] = [x + a0 for x in summary["landmarks_a_frames"]]
    summary["landmarks_b_frames"] = [x + b0 for x in summary["landmarks_b_frames"]]
    record = {
        "reference": str(a.source), "clip": str(b.source),
        "frames_in": b.n_frames, "frames_out": out.n_frames, "fps_out": 1.0 / ca.frame_time_s,
        "landmarks": lm_record, "match": summary,
        "joint_shares_top": dict(sorted(m.joint_shares.items(), key=lambda kv: -kv[1])[:5]),
        "crop_s": [start_s, end_s],
        # Frames unroll dropped at the start (a T-pose): the output starts at this frame of A.
        "first_frame": {"a": ca.first_frame, "b": cb.first_frame},
        "ends": cfg.match.ends,
        # The matched spans (inclusive, the clips' own frames): a free end cut the rest.
        "span": {"a_frames": [a0 + ca.first_frame, a1 + ca.first_frame],
                 "b_frames": [b0 + cb.first_frame, b1 + cb.first_frame],
                 "a_s": [(a0 + ca.first_frame) * ca.frame_time_s, (a1 + ca.first_frame) * ca.frame_time_s],
                 "b_s": [(b0 + cb.first_frame) * cb.frame_time_s, (b1 + cb.first_frame) * cb.frame_time_s]},
        "speed": speed,
    }
    if free_record is not None:
        record["free_ends"] = free_record
    if cross_record is not None:
        record["across_skeletons"] = cross_record
    if contact_record is not None:
        record["contacts"] = contact_record
    # Sliding where a viewer expects a planted foot, against B (issue 25; pipeline.metrics.sliding).
    record["sliding"] = sliding_record(out, [trimmed(b, cb)], [warp], [1.0], mpu, cfg.landmarks.up_axis)
    say("export")
    t = Stopwatch()
    b_frames = warp + cb.first_frame
    bvh_text = format_bvh(out, cfg.export.precision)
    table = warp_table(b_frames, ca.frame_time_s, cb.frame_time_s, a_frames=a_frames)
    # Judged on the file as written (parsed back), from its joints' positions: not from the warp (issue #23).
    record["motion_quality"] = retime_quality(
        parse_bvh(bvh_text, "the output"), trimmed(b, cb), (int(np.floor(warp.min())), int(np.ceil(warp.max()))),
        meters_per_unit=mpu, a_time_s=np.asarray(table["a_time_s"]), b_time_s=np.asarray(table["b_time_s"]),
        label=f"the retime of {b.source or 'B'}")
    files = {"bvh": bvh_text.encode(), "sidecar": sidecar_bytes(sidecar_meta("retime", cfg, record))}
    result = JobOutput(files, record, out, m, times, mpu, cfg.landmarks.up_axis, table, _sources(a, b))
    if cfg.export.usd if usd is None else usd:
        files["usd"] = job_usd(result, usd_format)
    times["export"] = t.seconds
    times["total"] = clock.seconds
    return result


#: :func:`blend_job`'s matched span of the last pair it cut (the pair object itself, its match config, the cut pair).
_SPAN_CACHE: dict = {}


def blend_job(
    clip_a: str | Path | Motion,
    clip_b: str | Path | Motion,
    cfg: Config | None = None,
    *,
    tau: float | None = None,
    method: str | None = None,
    usd: bool | None = None,
    progress: Progress | None = None,
    usd_format: str = "usda",
    _pair: tuple[Motion, Motion, JointCurve, JointCurve, np.ndarray, np.ndarray, dict] | None = None,
    _matches: dict[str, MatchResult] | None = None,
) -> JobOutput:
    """Blend A and B at ``tau`` (default ``blend.tau``) with ``method`` (default ``blend.method``).

    The files and the USD options are :func:`retime_job`'s, without the warp table."""
    cfg = cfg or Config()
    say = progress or (lambda _msg: None)
    tau = cfg.blend.tau if tau is None else float(tau)
    method = method or cfg.blend.method
    clock = Stopwatch()
    if _pair is None:
        a = clip_a if isinstance(clip_a, Motion) else load_clip(clip_a, cfg)
        b = clip_b if isinstance(clip_b, Motion) else load_clip(clip_b, cfg)
        check_pair(a, b, cfg)
        _pair = prepare_pair(a, b, cfg, say)
    a, b, ca, cb, la, lb, lm_record = _pair
    mpu = _check_units(a, b, cfg)
    if lm_record.get("no_steps") == "uniform" and method in ("elastic-reparam", "elastic-landmarks"):
        warnings.warn(f"match.no_steps: uniform: {method} becomes elastic (the identity warp)", UserWarning,
                      stacklevel=2)
        method = "elastic"
    span_record = None
    if cfg.match.ends == "free" and la.size:
        # Issue #24: like retime, blend the matched span only; what has no partner is left out, with a warning.
        # One span per pair (compare blends one pair at several methods and taus): kept beside the pair.
        if _SPAN_CACHE.get("pair") is not _pair or _SPAN_CACHE.get("match") != cfg.match:
            _SPAN_CACHE.update(pair=_pair, match=cfg.match, span=matched_span_pair(
                trimmed(a, ca), trimmed(b, cb), ca, cb, la, lb, cfg.match))
        a, b, ca, cb, la, lb, span_record = _SPAN_CACHE["span"]
        ca, cb = replace(ca, first_frame=0), replace(cb, first_frame=0)  # a and b are trimmed to the curves
    if method == "elastic-landmarks" and la.size == 0:
        warnings.warn("elastic-landmarks without landmarks (landmarks.source none, or none found) is "
                      "elastic-reparam", stacklevel=2)
    say(f"blend {method} tau={tau:g}")
    cached = (_matches or {}).get(method)
    res: BlendResult = blend_pair(
        trimmed(a, ca), trimmed(b, cb), tau, method, la, lb, match_config=cfg.match, blend_config=cfg.blend,
        curves=(ca, cb), match=cached,
    )
    if _matches is not None and res.match is not None:
        _matches[method] = res.match
    record = {
        "clip_a": str(a.source), "clip_b": str(b.source), "landmarks": lm_record, **res.summary(),
        **({"matched_span": span_record} if span_record is not None else {}),
        "contact_quality": contact_qualities(res.motion, trimmed(a, ca), trimmed(b, cb), meters_per_unit=mpu,
                                             up_axis=cfg.landmarks.up_axis),
        # Sliding where a viewer expects a planted foot, against the worse input (issue 25; pipeline.metrics.sliding).
        "sliding": sliding_record(res.motion, [trimmed(a, ca), trimmed(b, cb)],
                                  [res.output_times_a * (ca.n_frames - 1), res.frames_b], [1.0 - tau, tau], mpu,
                                  cfg.landmarks.up_axis),
    }
    bvh_text = format_bvh(res.motion, cfg.export.precision)
    record["motion_quality"] = blend_quality(parse_bvh(bvh_text, "the output"), trimmed(a, ca), trimmed(b, cb),
                                             meters_per_unit=mpu)
    files = {"bvh": bvh_text.encode(), "sidecar": sidecar_bytes(sidecar_meta("blend", cfg, record))}
    result = JobOutput(files, record, res.motion, res.match, {}, mpu, cfg.landmarks.up_axis, inputs=_sources(a, b))
    if cfg.export.usd if usd is None else usd:
        files["usd"] = job_usd(result, usd_format)
    result.timings_s["total"] = clock.seconds
    return result


def prepare_pair(clip_a, clip_b, cfg: Config, say: Progress | None = None):
    """Parse, unroll and find landmarks of a pair once (shared by every method and tau of ``compare``)."""
    say = say or (lambda _msg: None)
    a = clip_a if isinstance(clip_a, Motion) else load_clip(clip_a, cfg)
    b = clip_b if isinstance(clip_b, Motion) else load_clip(clip_b, cfg)
    say("unroll")
    kinematics = clip_kinematics(a), clip_kinematics(b)  # unroll and landmarks both use them: computed once
    ca, cb = unroll_pair(a, b, unroll_options(cfg), kinematics)
    say("landmarks")
    ca, cb, la, lb, lm_record = landmark_stage(a, b, ca, cb, cfg, kinematics)
    return a, b, ca, cb, la, lb, lm_record


def output_plan(output: JobOutput, bvh_path: str | Path, *, usd_path: str | Path | None = None,
                warp_path: str | Path | None = None) -> list[tuple[Path, bytes]]:
    """The ``(path, bytes)`` of every file :func:`write_outputs` writes for these paths."""
    bvh_path = Path(bvh_path)
    plan: list[tuple[Path, bytes]] = [
        (bvh_path, output.files["bvh"]), (sidecar_path(bvh_path), output.files["sidecar"]),
    ]
    if usd_path is not None:
        if "usd" not in output.files:
            raise ValueError("no USD was produced for this job")
        plan.append(usd_entry(usd_path, output.files["usd"], lambda fmt: job_usd(output, fmt)))
    if warp_path is not None and output.warp_table is not None:
        plan.append((Path(warp_path), warp_table_bytes(output.warp_table, Path(warp_path))))
    return plan


def write_outputs(output: JobOutput, bvh_path: str | Path, *, usd_path: str | Path | None = None,
                  warp_path: str | Path | None = None, inputs=(),
                  extra: Sequence[tuple[Path, bytes]] = ()) -> list[Path]:
    """Write a job's files: the BVH, its ``.json`` sidecar, the USD / warp table if asked for, and ``extra``
    ``(path, bytes)`` files made from the result (``retime --plot``'s PNG, a ``--view`` page).

    A USD path whose format (``.usda`` text; ``.usdc``, ``.usd`` binary) differs from the job's has the stage
    rebuilt in that format.

    First every path is checked (:func:`check_job_outputs`: none is one of the job's clips or of ``inputs``,
    every one can be written and has its format's extension). Then the files are written all-or-nothing
    (:func:`pipeline.io.atomic.write_files_atomic`): if one write fails, every target keeps its earlier content.
    """
    outs = output_checks(bvh_path, usd_path=usd_path, warp_path=warp_path if output.warp_table is not None else None)
    check_outputs(outs + [(Path(p), None, "an output") for p, _ in extra], [*output.inputs, *inputs])
    plan = output_plan(output, bvh_path, usd_path=usd_path, warp_path=warp_path)
    return write_files_atomic(plan + [(Path(p), data) for p, data in extra])


__all__ = [
    "JobOutput", "blend_job", "check_job_outputs", "check_pair", "detect_pair",
    "landmark_stage", "output_plan", "pair_landmarks", "prepare_pair", "retime_job",
    "with_knee_signal", "write_outputs",
]

