"""Run the stages in order for one job: parse -> unroll -> landmarks -> match -> retime/blend -> export.

Every job returns its outputs as bytes (:class:`~pipeline.jobs.results.JobOutput`) and leaves writing to the
caller: the CLI writes them next to each other, the batch runner's client writes what its workers return (a
cluster needs no shared disk). A job's files are written all-or-nothing
(:func:`pipeline.io.atomic.write_files_atomic`) after the checks of :mod:`pipeline.io.safe_paths` (no output is
an input; every output can be written). Run metadata (method, options, landmarks, energies; never timings, so
that outputs are reproducible) goes to the ``OUT.bvh.json`` sidecar (docs/sidecar.md) and to the USD's
customLayerData. The stages a retime and a blend share (checks, unroll, landmarks) are in
:mod:`pipeline.jobs.pair`; the typed values passed between them in :mod:`pipeline.jobs.results`.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from pipeline.blend.pair import BlendResult, blend_pair
from pipeline.blend.retime import crop_frames, retime, warp_table, warp_table_bytes
from pipeline.body.motion import Motion
from pipeline.config import Config
from pipeline.contacts.apply import preserve_retime
from pipeline.errors import InputError
from pipeline.io.atomic import write_files_atomic
from pipeline.io.bvh import format_bvh, parse_bvh
from pipeline.io.load import LoadedClip, loaded
from pipeline.io.outputs import check_job_outputs, output_checks, sidecar_bytes, sidecar_meta, sidecar_path, usd_entry
from pipeline.io.safe_paths import check_outputs
from pipeline.jobs.options import StageOptions, stage_options
from pipeline.jobs.pair import Progress, check_pair, landmark_stage, pair_units, prepare_pair, sources, span_cut
from pipeline.jobs.results import (
    EventCounts,
    JobOutput,
    JobSummary,
    MatchedSpan,
    MotionQuality,
    PairLandmarks,
    PreparedPair,
    SpanCut,
    WarpSpeed,
    number,
    trimmed,
)
from pipeline.jobs.validate import check_clip, skeleton_difference
from pipeline.landmarks.events import ClipEvents
from pipeline.landmarks.steps import uniform_match
from pipeline.match.free_ends import free_end_dp_span
from pipeline.match.pair import MatchResult, match_curves, moving_frames, speed_report
from pipeline.metrics.clip import contact_qualities
from pipeline.metrics.sliding import sliding_record
from pipeline.metrics.smoothness import blend_quality, retime_quality
from pipeline.timing import Stopwatch
from pipeline.unroll.cross_rig import landmark_pair
from pipeline.unroll.diagnostics import joint_energy_shares
from pipeline.unroll.pair_lift import unroll_pair


def job_usd(output: JobOutput, fmt: str = "usda") -> bytes:
    """The USD bytes (``fmt``: ``usda`` or ``usdc``) of a job's motion, with the job's record as metadata."""
    from pipeline.io.usd import usd_bytes

    return usd_bytes(output.motion, fmt=fmt, meters_per_unit=output.meters_per_unit, metadata=output.record,
                     up_axis=output.up_axis)


def retime_job(
    reference: str | Path | Motion | LoadedClip,
    clip: str | Path | Motion | LoadedClip,
    cfg: Config | None = None,
    *,
    usd: bool | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    progress: Progress | None = None,
    usd_format: str = "usda",
    contacts: str = "off",
    events: tuple[ClipEvents | None, ClipEvents | None] | None = None,
) -> JobOutput:
    """Retime ``clip`` (B) onto ``reference`` (A): B's steps land where A's do, at A's frame rate.

    Returns the files ``bvh``, ``sidecar`` and, with ``usd`` (default ``export.usd``), ``usd`` in
    ``usd_format`` (``usda`` or ``usdc``), and the warp table (``warp_table``, written by :func:`write_outputs`
    when asked for). ``start_s``/``end_s`` crop the output to that part of A's timeline. ``contacts``
    ``"preserve"`` pins B's planted feet in the output (:func:`pipeline.contacts.apply.preserve_retime`); the
    default ``"off"`` only resamples B. ``events``: either clip's :func:`~pipeline.landmarks.events.detect_events`
    of these motions with the job's options, if the caller has them (batch: it counts the steps first).
    """
    cfg = cfg or Config()
    say = progress or (lambda _msg: None)
    clock, stage = Stopwatch(), Stopwatch()
    a, b = loaded(reference, cfg), loaded(clip, cfg)
    times = {"parse": stage.split()}
    cfg, cross, mpu = _retime_checks(a, b, cfg)
    options = stage_options(cfg)
    say("unroll")
    ca, cb, cross_record = _retime_curves(a, b, options, cross)
    times["unroll"] = stage.split()
    say("landmarks")
    lms = landmark_stage(a.motion, b.motion, ca, cb, cfg, (a.kinematics, b.kinematics), events, options)
    times["landmarks"] = stage.split()
    say("match")
    m, (a0, a1, b0, b1), free_record, b_moving = _retime_match(lms, cfg, cross)
    ca, cb = lms.curve_a, lms.curve_b
    span = MatchedSpan((a0 + ca.first_frame, a1 + ca.first_frame), (b0 + cb.first_frame, b1 + cb.first_frame),
                       ca.frame_time_s, cb.frame_time_s)
    times["match"] = stage.split()
    say("retime")
    speed = speed_report(m, cfg.match.max_speed_ratio, b_moving=b_moving, a_offset=a0 + ca.first_frame)
    frames = _retime_frames(ca, a0, a1, start_s, end_s)
    warp = m.warp_frames((frames - a0).astype(np.float64)) + b0
    b_t = trimmed(b.motion, cb)
    out = retime(b_t, warp, ca.frame_time_s)
    contact_record = None
    if contacts == "preserve":
        out, contact_record = preserve_retime(out, b_t, warp, options.up_axis, options.contacts)
    times["retime"] = stage.split()
    record = _retime_record(a.motion, b.motion, lms, m, span, (a0, b0), out, cfg, start_s, end_s, speed)
    record.update({k: v for k, v in (("free_ends", free_record), ("across_skeletons", cross_record),
                                     ("contacts", contact_record)) if v is not None})
    # Sliding where a viewer expects a planted foot, against B (issue 25; pipeline.metrics.sliding).
    record["sliding"] = sliding_record(out, [b_t], [warp], [1.0], mpu, options.up_axis)
    say("export")
    bvh_text, table, written = _retime_written(out, b_t, warp, frames, lms, cfg, mpu, record)
    files = {"bvh": bvh_text.encode(), "sidecar": sidecar_bytes(sidecar_meta("retime", cfg, record))}
    result = JobOutput(files, record, out, m, times, mpu, options.up_axis, table, sources(a.motion, b.motion),
                       clips=(a.motion, b.motion), landmarks=lms, span=span, written=written,
                       summary=_job_summary(record, m, cfg.match.ends))
    if cfg.export.usd if usd is None else usd:
        files["usd"] = job_usd(result, usd_format)
    times["export"] = stage.split()
    times["total"] = clock.seconds
    return result


def _retime_written(out: Motion, b_t: Motion, warp: np.ndarray, frames: np.ndarray, lms: PairLandmarks, cfg: Config,
                    mpu: float, record: dict) -> tuple[str, dict, Motion]:
    """A retime's export: its BVH text, its warp table (A's frames and times -> B's) and the output as the file
    holds it (parsed back), on which its motion quality is judged and added to ``record`` (from its joints'
    positions, not from the warp: issue #23)."""
    ca, cb = lms.curve_a, lms.curve_b
    bvh_text = format_bvh(out, cfg.export.precision)
    table = warp_table(warp + cb.first_frame, ca.frame_time_s, cb.frame_time_s, a_frames=frames + ca.first_frame)
    written = parse_bvh(bvh_text, "the output")
    record["motion_quality"] = retime_quality(
        written, b_t, (int(np.floor(warp.min())), int(np.ceil(warp.max()))),
        meters_per_unit=mpu, a_time_s=np.asarray(table["a_time_s"]), b_time_s=np.asarray(table["b_time_s"]),
        label=f"the retime of {b_t.source or 'B'}")
    return bvh_text, table, written


def _job_summary(record: dict, m: MatchResult | None, ends: str, blend_span: MatchedSpan | None = None,
                 method: str | None = None, tau: float | None = None) -> JobSummary:
    """A retime's or blend's :class:`JobSummary` from its stages' results: the warp ``m``, and the record's
    sections as the metric stages returned them (landmarks, speed, motion quality, sliding, across rigs)."""
    across = record.get("across_skeletons") or {}
    speed = record.get("speed")
    return JobSummary(
        frames_in=record["frames_in"], frames_out=record["frames_out"],
        residual_ms=tuple(float(x) for x in m.residual_ms) if m is not None else (),
        energy={k: float(v) for k, v in m.energy.items()} if m is not None else {},
        events=EventCounts.of(record.get("landmarks")), speed=WarpSpeed.of(speed) if speed is not None else None,
        quality=MotionQuality.of(record["motion_quality"]) if "motion_quality" in record else None,
        sliding_ratio=number((record.get("sliding") or {}).get("ratio")),
        across_landmarks=tuple(across.get("landmarks_used", ())), ends=ends, blend_span=blend_span,
        method=method, tau=tau)


def _retime_checks(a: LoadedClip, b: LoadedClip, cfg: Config) -> tuple[Config, bool, float]:
    """A retime's checks before any stage: ``(cfg, cross, metres per unit)``.

    B keeps its rig and only the timing comes from A, so a reference on another skeleton is matched on the body
    landmarks both rigs have (issue #28: ``cross``, with ``match.space`` set to ``landmarks``; B's unit); same
    rigs keep the angle-space match unless configured otherwise, and the pair's checks and agreeing units."""
    cross = skeleton_difference(a.motion, b.motion) is not None or cfg.match.space == "landmarks"
    if not cross:
        check_pair(a.motion, b.motion, a.up_axis)
        return cfg, False, pair_units(a, b, cfg.export.meters_per_unit)
    for c in (a, b):
        check_clip(c.motion, c.up_axis)
    mpu = cfg.export.meters_per_unit or b.unit[1]
    return cfg.model_copy(update={"match": cfg.match.model_copy(update={"space": "landmarks"})}), True, mpu


def _retime_curves(a: LoadedClip, b: LoadedClip, options: StageOptions, cross: bool):
    """Stage 2 of a retime: ``(ca, cb, cross record or None)``; across rigs, the curves of the body landmarks
    both rigs have (:func:`pipeline.unroll.cross_rig.landmark_pair`)."""
    kinematics = a.kinematics, b.kinematics  # unroll and landmarks both use them: computed once
    if cross:
        return landmark_pair(a.motion, b.motion, options.unroll, kinematics, options.up_axis)
    ca, cb = unroll_pair(a.motion, b.motion, options.unroll, kinematics)
    return ca, cb, None


def _retime_match(lms: PairLandmarks, cfg: Config, cross: bool
                  ) -> tuple[MatchResult, tuple[int, int, int, int], dict | None, np.ndarray]:
    """Stage 4 of a retime: the warp, the matched span ``(a0, a1, b0, b1)`` (curve frames; a free end cuts it,
    :func:`pipeline.match.free_ends.free_end_dp_span`), the free ends' record (None with fixed ends) and B's
    frames of the span that move (:func:`pipeline.match.pair.moving_frames`)."""
    ca, cb, la, lb = lms.curve_a, lms.curve_b, lms.frames_a, lms.frames_b
    span = (0, ca.n_frames - 1, 0, cb.n_frames - 1)
    free_record = None
    if cfg.match.ends == "free" and la.size:
        span, free_record = free_end_dp_span(ca.matching_values, cb.matching_values, la, lb, cfg.match,
                                             ca.frame_time_s, cb.frame_time_s)
    a0, a1, b0, b1 = span
    # B's frames that move, its body's flight included (a jump holds the pose while the body flies; issue #24).
    b_moving = moving_frames(cb.matching_values[b0:b1 + 1], cb.frame_time_s, body=cb.locomotion_positions[b0:b1 + 1])
    if lms.uniform:
        return uniform_match(ca.n_frames, cb.n_frames, ca.frame_time_s, cb.frame_time_s), span, free_record, b_moving
    m = match_curves(
        ca.matching_values[a0:a1 + 1], cb.matching_values[b0:b1 + 1], la - a0, lb - b0, cfg.match,
        frame_time_a_s=ca.frame_time_s, frame_time_b_s=cb.frame_time_s,
        joint_shares=None if cross else joint_energy_shares(ca),
        use_landmarks=cfg.landmarks.source != "none", time_offset_a_s=(a0 + ca.first_frame) * ca.frame_time_s,
        b_moving=b_moving,
    )
    return m, span, free_record, b_moving


def _retime_frames(ca, a0: int, a1: int, start_s: float | None, end_s: float | None) -> np.ndarray:
    """A's curve frames the retime writes: the matched span, cropped to ``--start``/``--end``."""
    frames = np.arange(a0, a1 + 1)
    if (start_s, end_s) == (None, None):
        return frames
    frames = np.intersect1d(frames, crop_frames(ca.n_frames, ca.frame_time_s, start_s, end_s, ca.first_frame,
                                                 ca.source or "the reference"))
    if frames.size < 2:
        raise InputError(f"--start/--end keep {frames.size} frame(s) of the matched span (A frames "
                         f"{a0 + ca.first_frame}-{a1 + ca.first_frame}); need at least 2")
    return frames


def _retime_record(a: Motion, b: Motion, lms: PairLandmarks, m: MatchResult, span: MatchedSpan,
                   offsets: tuple[int, int], out: Motion, cfg: Config, start_s, end_s, speed: dict) -> dict:
    """The retime's sidecar record (docs/sidecar.md) from its stages' results; ``offsets``: the span's first
    curve frames ``(a0, b0)``, which shift the match's landmark frames to the whole curves'."""
    ca, cb = lms.curve_a, lms.curve_b
    a0, b0 = offsets
    summary = m.summary()
    summary["landmarks_a_frames"] = [x + a0 for x in summary["landmarks_a_frames"]]
    summary["landmarks_b_frames"] = [x + b0 for x in summary["landmarks_b_frames"]]
    return {
        "reference": str(a.source), "clip": str(b.source),
        "frames_in": b.n_frames, "frames_out": out.n_frames, "fps_out": 1.0 / ca.frame_time_s,
        "landmarks": lms.record, "match": summary,
        "joint_shares_top": dict(sorted(m.joint_shares.items(), key=lambda kv: -kv[1])[:5]),
        "crop_s": [start_s, end_s],
        # Frames unroll dropped at the start (a T-pose): the output starts at this frame of A.
        "first_frame": {"a": ca.first_frame, "b": cb.first_frame},
        "ends": cfg.match.ends,
        # The matched spans (inclusive, the clips' own frames): a free end cut the rest.
        "span": span.record(),
        "speed": speed,
    }


def blend_job(
    clip_a: str | Path | Motion | LoadedClip,
    clip_b: str | Path | Motion | LoadedClip,
    cfg: Config | None = None,
    *,
    tau: float | None = None,
    method: str | None = None,
    usd: bool | None = None,
    progress: Progress | None = None,
    usd_format: str = "usda",
    pair: PreparedPair | None = None,
    matches: dict[str, MatchResult] | None = None,
    span: SpanCut | None = None,
) -> JobOutput:
    """Blend A and B at ``tau`` (default ``blend.tau``) with ``method`` (default ``blend.method``).

    The files and the USD options are :func:`retime_job`'s, without the warp table. A caller that blends one pair
    several times (``compare``) passes what every blend of it shares: the ``pair``
    (:func:`~pipeline.jobs.pair.prepare_pair`), the warps found so far by method (``matches``, filled here) and,
    with ``match.ends: free``, the pair cut to its matched span (``span``, :func:`~pipeline.jobs.pair.span_cut`).
    """
    cfg = cfg or Config()
    say = progress or (lambda _msg: None)
    tau = cfg.blend.tau if tau is None else float(tau)
    method = method or cfg.blend.method
    clock = Stopwatch()
    if pair is None:
        a, b = loaded(clip_a, cfg), loaded(clip_b, cfg)
        check_pair(a.motion, b.motion, a.up_axis)
        pair = prepare_pair(a, b, cfg, say)
    mpu = pair_units(pair.clip_a, pair.clip_b, cfg.export.meters_per_unit)
    if pair.landmarks.uniform and method in ("elastic-reparam", "elastic-landmarks"):
        warnings.warn(f"match.no_steps: uniform: {method} becomes elastic (the identity warp)", UserWarning,
                      stacklevel=2)
        method = "elastic"
    cut = _blend_inputs(pair, cfg, span)
    a_t, b_t, ca, cb, la, lb = cut.a, cut.b, cut.curve_a, cut.curve_b, cut.frames_a, cut.frames_b
    if method == "elastic-landmarks" and la.size == 0:
        warnings.warn("elastic-landmarks without landmarks (landmarks.source none, or none found) is "
                      "elastic-reparam", stacklevel=2)
    say(f"blend {method} tau={tau:g}")
    res: BlendResult = blend_pair(a_t, b_t, tau, method, la, lb, match_config=cfg.match, blend_config=cfg.blend,
                                  curves=(ca, cb), match=(matches or {}).get(method),
                                  contact_options=stage_options(cfg).contacts)
    if matches is not None and res.match is not None:
        matches[method] = res.match
    record = {
        "clip_a": str(a_t.source), "clip_b": str(b_t.source), "landmarks": pair.record, **res.summary(),
        **({"matched_span": cut.record} if cut.record is not None else {}),
        "contact_quality": contact_qualities(res.motion, a_t, b_t, meters_per_unit=mpu, up_axis=pair.clip_a.up_axis),
        # Sliding where a viewer expects a planted foot, against the worse input (issue 25; pipeline.metrics.sliding).
        "sliding": sliding_record(res.motion, [a_t, b_t], [res.output_times_a * (ca.n_frames - 1), res.frames_b],
                                  [1.0 - tau, tau], mpu, pair.clip_a.up_axis),
    }
    bvh_text = format_bvh(res.motion, cfg.export.precision)
    written = parse_bvh(bvh_text, "the output")  # the file as written: what the measures and compare's page see
    record["motion_quality"] = blend_quality(written, a_t, b_t, meters_per_unit=mpu)
    files = {"bvh": bvh_text.encode(), "sidecar": sidecar_bytes(sidecar_meta("blend", cfg, record))}
    cut_span = (cut.record or {}).get("span")
    blend_span = None if cut_span is None else MatchedSpan(
        (cut_span["a_frames"][0], cut_span["a_frames"][1]), (cut_span["b_frames"][0], cut_span["b_frames"][1]),
        pair.ca.frame_time_s, pair.cb.frame_time_s)
    summary = _job_summary({**record, "frames_in": a_t.n_frames, "frames_out": res.motion.n_frames}, res.match,
                           cfg.match.ends, blend_span, res.method, res.tau)
    result = JobOutput(files, record, res.motion, res.match, {}, mpu, pair.clip_a.up_axis,
                       inputs=sources(a_t, b_t), clips=(pair.a, pair.b), landmarks=pair.landmarks, written=written,
                       summary=summary)
    if cfg.export.usd if usd is None else usd:
        files["usd"] = job_usd(result, usd_format)
    result.timings_s["total"] = clock.seconds
    return result


def _blend_inputs(pair: PreparedPair, cfg: Config, span: SpanCut | None) -> SpanCut:
    """What a blend blends, as a :class:`SpanCut`: the motions as their curves see them, the curves and
    landmarks, and the span's record (None where nothing is cut).

    With ``match.ends: free`` and landmarks, like retime, the matched span only (issue #24): what has no partner
    is left out, with a warning; ``span`` is the pair's cut if the caller has it (:func:`span_cut`)."""
    if not (cfg.match.ends == "free" and pair.la.size):
        return SpanCut(pair.a_trimmed, pair.b_trimmed, pair.ca, pair.cb, pair.la, pair.lb, None)
    cut = span if span is not None else span_cut(pair, cfg.match)
    # The cut motions are trimmed to the cut curves: their frame 0 is the curves' frame 0.
    return replace(cut, curve_a=replace(cut.curve_a, first_frame=0), curve_b=replace(cut.curve_b, first_frame=0))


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


__all__ = ["JobOutput", "blend_job", "check_job_outputs", "job_usd", "output_plan", "retime_job", "write_outputs"]

