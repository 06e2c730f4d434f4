"""``elastic-mocap loop``: a walk cycle that repeats without a seam, as one job (docs/design.md section 10;
issue #19). Stages: parse -> unroll -> events -> cycle choice (:mod:`.cycle`) -> closing (:mod:`.closing`) ->
root motion (:mod:`.root_motion`) -> roll (:mod:`.assemble`) -> seam and feet checks (:mod:`.seam`) -> export.

The result is a :class:`pipeline.loop.outputs.LoopOutput` (BVH, sidecar, USD), written by
:func:`pipeline.loop.outputs.write_loop_outputs` (outputs checked against the inputs first, all files written
together). The BVH has exactly the cycle's frames:
the frame after its last is its first, none is repeated.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from pipeline.body.kinematics import ClipKinematics, clip_kinematics, forward_kinematics, local_rotations
from pipeline.body.motion import Motion
from pipeline.body.units import guess_unit
from pipeline.config import Config
from pipeline.contacts.detect import detect_contacts
from pipeline.io.bvh import format_bvh
from pipeline.io.load import load_clip
from pipeline.io.outputs import sidecar_bytes, sidecar_meta
from pipeline.jobs.options import clip_events, stage_options
from pipeline.jobs.validate import check_clip
from pipeline.loop.assemble import cycle_curve, repeat_motion, to_motion
from pipeline.loop.closing import ClosedSpan, close_span
from pipeline.loop.cycle import CycleSpan, choose_cycles
from pipeline.loop.feet import pin_feet
from pipeline.loop.outputs import LoopOutput, LoopSummary
from pipeline.loop.root_motion import CycleRoot, cycle_root
from pipeline.loop.seam import pose_change, relative_positions, seam_foot_speeds
from pipeline.metrics.clip import contact_quality
from pipeline.metrics.sliding import sliding_record
from pipeline.timing import Stopwatch
from pipeline.unroll.curve import JointCurve, unroll

__all__ = ["LoopResult", "loop_clip", "loop_job"]

Progress = Callable[[str], None]

#: Copies of the cycle on which the feet are checked (the middle seams are the ones a repeat shows).
CHECK_REPEATS = 3


@dataclass
class LoopResult:
    """A loop and what went into it: the cycle (``motion``), the chosen span, the closing of the joint angles, the
    root, the record that the sidecar carries, and the cycle repeated ``CHECK_REPEATS`` times with its travel
    (``repeated``; for an in-place cycle, its poses with the travel restored), on which the feet are measured.
    ``pipeline.loop.assemble.repeat_motion(res.motion, res.curve, res.root, n)`` repeats the cycle as it is."""

    motion: Motion
    repeated: Motion
    span: CycleSpan
    closing: ClosedSpan
    root: CycleRoot
    record: dict
    curve: JointCurve
    clip: Motion | None = None  # the clip as the job read it


def _close_outside(curve: JointCurve, s: int, e: int) -> np.ndarray:
    """The input channels outside the curve that move over the span (fingers, toes' ends...), closed in degrees
    like the curve, so that they too come round; position channels are translation tracks (closed apart)."""
    src = curve.source_values[s:e + 1].copy()
    labels = curve.skeleton.channel_labels()
    inside = {curve.skeleton.channel_index(c.joint, c.channel) for c in curve.columns
              if not c.channel.startswith("expmap")}
    for j in curve.joints:
        if curve.columns[curve.joint_columns(j)[0]].channel.startswith("expmap"):
            inside |= {curve.skeleton.channel_index(j, ch) for ch in curve.skeleton.joints[j].channels
                       if ch.endswith("rotation")}
    cols = [i for i, lab in enumerate(labels) if lab.endswith("rotation") and i not in inside
            and np.ptp(src[:, i]) > 0]
    out = src[:-1]
    if cols:
        out[:, cols] = close_span(np.unwrap(src[:, cols], period=360.0, axis=0)).values
    return out


def _close_tracks(curve: JointCurve, s: int, e: int) -> np.ndarray:
    """The translation tracks over the cycle, closed, but for the locomotion joint's (its path is the root
    motion's, :mod:`pipeline.loop.root_motion`, which sets those channels)."""
    tracks = curve.translations[s:e].copy()
    cols = [i for i, c in enumerate(curve.translation_columns) if c.joint != curve.locomotion_joint]
    if cols:
        tracks[:, cols] = close_span(curve.translations[s:e + 1, cols]).values
    return tracks


def _seam_record(inp: Motion, inp_positions: np.ndarray, out: Motion, curve: JointCurve, span: CycleSpan,
                 root: CycleRoot) -> dict:
    """Pose change last -> first of the cycle and of the raw cut, against the input's median frame step
    (``inp_positions``: ``inp``'s world joint positions; forward kinematics works frame by frame)."""
    s, e = span.start, span.end
    loco, up = curve.locomotion_joint, curve.up_axis
    rel_in = relative_positions(inp.with_values(inp.values[s:e + 1]), loco, curve.heading_rad[s:e + 1], up,
                                positions=inp_positions[s:e + 1])
    rel_out = relative_positions(out, loco, root.heading, up)
    steps = pose_change(rel_in[:-1], rel_in[1:])
    median = float(np.median(steps))
    raw = float(pose_change(rel_in[-2], rel_in[0]))
    closed = float(pose_change(rel_out[-1], rel_out[0]))
    return {"median_step": median, "raw": raw, "closed": closed,
            "raw_ratio": raw / median if median > 0 else None,
            "closed_ratio": closed / median if median > 0 else None,
            "units": "file units, mean over joints, positions relative to the locomotion joint"}


def loop_clip(clip: str | Path | Motion, cfg: Config | None = None, *, cycles: int | None = None,
              root: str | None = None, progress: Progress | None = None) -> LoopResult:
    """Make a seamless cycle of ``clip`` (the Python API of ``elastic-mocap loop``).

    Parameters
    ----------
    clip : path or Motion
    cfg : Config
        The ``loop`` section gives the defaults of ``cycles`` and ``root``; ``unroll`` and ``landmarks`` as for
        the other jobs.
    cycles : int, optional
        Consecutive gait cycles in the loop.
    root : "travel" or "in-place", optional

    Raises
    ------
    pipeline.loop.cycle.NoCycleError
        (a ValueError) where the clip has no usable cycle, naming why.
    """
    cfg = cfg or Config()
    say = progress or (lambda _msg: None)
    n_cycles = cfg.loop.cycles if cycles is None else int(cycles)
    mode = cfg.loop.root if root is None else root
    m = clip if isinstance(clip, Motion) else load_clip(clip, cfg)
    options = stage_options(cfg)
    check_clip(m, options.up_axis)
    mpu = cfg.export.meters_per_unit or guess_unit(m, options.up_axis)[1]
    say("unroll")
    kin = clip_kinematics(m)
    curve = unroll(m, options.unroll, kinematics=kin)
    say("events")
    events = clip_events(m, options, kin)
    say("cycle")
    span = choose_cycles(curve.matching_values, curve.frame_time_s, events, curve.first_frame, n_cycles,
                         margin_s=cfg.loop.margin_s)
    s, e = span.start, span.end
    say(f"close frames {s + curve.first_frame}-{e - 1 + curve.first_frame}")
    closing = close_span(curve.values[s:e + 1])
    tracks = _close_tracks(curve, s, e)
    r = cycle_root(curve.heading_rad[s:e + 1], curve.locomotion_positions[s:e + 1], curve.up_axis, mode,
                   origin=cfg.loop.origin)
    cyc = cycle_curve(curve, s, closing.values, tracks, r)
    cyc.source_values = _close_outside(curve, s, e)
    inp = m.with_values(m.values[curve.first_frame:]) if curve.first_frame else m
    out = to_motion(cyc, inp)
    travel_root = r if mode == "travel" else cycle_root(curve.heading_rad[s:e + 1],
                                                        curve.locomotion_positions[s:e + 1], curve.up_axis)
    travel = out if mode == "travel" else to_motion(
        replace(cycle_curve(curve, s, closing.values, tracks, travel_root), source_values=cyc.source_values), inp)
    pin_record: dict = {}
    if cfg.loop.contacts == "preserve":
        say("pin the planted feet")
        (out, travel), pin_record = pin_feet([out, travel], travel, inp, s, curve, travel_root)
    say("check seams and feet")
    repeated = repeat_motion(travel, curve, travel_root, CHECK_REPEATS)
    record = _record(m, inp, kin, out, repeated, curve, span, closing, r, mode, mpu, cfg)
    record["contacts"] = {"mode": cfg.loop.contacts, **pin_record}
    # Sliding where a viewer expects a planted foot (issue 25; pipeline.metrics.sliding): the cycle repeated, each frame
    # showing the span's frame k mod L, against the input's span on the same definition (the whole clip's standing
    # ends would lower the input's figure).
    L = travel.n_frames
    shown = np.arange(repeated.n_frames, dtype=np.float64) % L
    record["sliding"] = sliding_record(repeated, [inp.with_values(inp.values[s:s + L])], [shown], [1.0], mpu,
                                       curve.up_axis)
    return LoopResult(out, repeated, span, closing, r, record, curve, m)


def _feet(inp: Motion, kin: ClipKinematics, first: int, repeated: Motion, span: CycleSpan, mpu: float, up: str
          ) -> dict:
    """Planted-foot sliding (m/s) of the input over the span and of the cycle repeated, and at the seams.

    ``kin``: the clip's rotations and forward kinematics, ``inp`` being the clip from frame ``first`` (both work
    frame by frame, so the span's rows are those of the span cut out). The cycle repeated has its contacts and
    kinematics computed once for both measures."""
    a, b = span.start, span.end
    rows = slice(first + a, first + b)
    try:
        q_in = contact_quality(inp.with_values(inp.values[a:b]), meters_per_unit=mpu, up_axis=up,
                               positions=kin.pose.positions[rows], rotations=kin.rotations[rows])
        rep_contacts = detect_contacts(repeated, up)
        rep_rotations = local_rotations(repeated)
        rep_positions = forward_kinematics(repeated, rep_rotations).positions
        q_out = contact_quality(repeated, meters_per_unit=mpu, up_axis=up, contacts=rep_contacts,
                                positions=rep_positions, rotations=rep_rotations)
        seam = seam_foot_speeds(repeated, span.n_frames, mpu, up, contacts=rep_contacts, positions=rep_positions)
    except ValueError as exc:  # no legs found by name
        return {"skipped": str(exc)}
    return {"input_sliding_m_s": q_in["foot_sliding_m_s"], "cycle_sliding_m_s": q_out["foot_sliding_m_s"],
            "seam_planted_speed_m_s": seam, "measured_on": f"the cycle repeated {CHECK_REPEATS}x with its travel"}


def _record(m: Motion, inp: Motion, kin: ClipKinematics, out: Motion, repeated: Motion, curve: JointCurve,
            span: CycleSpan, closing: ClosedSpan, r: CycleRoot, mode: str, mpu: float, cfg: Config) -> dict:
    """The sidecar's record: the span, the seam, the projection's change, the root and the feet
    (``kin``: ``m``'s kinematics)."""
    f0, dt = curve.first_frame, curve.frame_time_s
    s, e = span.start + f0, span.end + f0
    unit = "deg" if curve.rotation == "euler" else "rad"

    def conv(x: float) -> float:
        return float(np.degrees(x)) if unit == "deg" else float(x)

    return {
        "clip": str(m.source), "frames_in": m.n_frames, "frames_out": out.n_frames, "fps": 1.0 / dt,
        "span": {"frames": [s, e - 1], "end_frame": e, "s": [s * dt, (e - 1) * dt], "duration_s": (e - s) * dt,
                 "cycles": span.n_cycles, "side": span.side,
                 "crossings_frame": [x + f0 for x in span.crossings], "end_distance": span.distance,
                 "candidates": span.candidates},
        "seam": _seam_record(inp, kin.pose_from(f0).positions, out, curve, span, r),
        "projection": {"srv_change_l2": closing.srv_change, "srv_norm_l2": closing.srv_norm,
                       "relative_change": closing.srv_change / closing.srv_norm if closing.srv_norm else 0.0,
                       "curve_change_l2_rad": closing.curve_change,
                       f"max_channel_change_{unit}": conv(closing.max_change),
                       f"gap_max_{unit}": conv(float(np.max(np.abs(closing.gap)))) if closing.gap.size else 0.0},
        "root": {"mode": mode, "turn_per_cycle_deg": float(np.degrees(r.turn_rad)),
                 "travel_per_cycle": [float(x) for x in r.travel],
                 "travel_per_cycle_m": float(np.linalg.norm(r.travel) * mpu),
                 "travel_local": [float(x) for x in r.travel_local], "height_gap": r.height_gap,
                 "locomotion_joint": curve.skeleton.joints[curve.locomotion_joint].name
                 if curve.locomotion_joint >= 0 else None},
        "feet": _feet(inp, kin, f0, repeated, span, mpu, curve.up_axis),
        "meters_per_unit": mpu,
    }


def loop_job(clip: str | Path | Motion, cfg: Config | None = None, *, cycles: int | None = None,
             root: str | None = None, usd: bool | None = None, usd_format: str = "usda",
             progress: Progress | None = None) -> LoopOutput:
    """:func:`loop_clip` with its files: ``bvh``, ``sidecar`` and, with ``usd`` (default ``export.usd``), ``usd``."""
    cfg = cfg or Config()
    clock = Stopwatch()
    res = loop_clip(clip, cfg, cycles=cycles, root=root, progress=progress)
    (progress or (lambda _m: None))("export")
    meta = sidecar_meta("loop", cfg, res.record, sections=("loop",))
    files = {"bvh": format_bvh(res.motion, cfg.export.precision).encode(), "sidecar": sidecar_bytes(meta)}
    mpu = res.record["meters_per_unit"]
    out = LoopOutput(files, res.record, res.motion, mpu, res.curve.up_axis,
                     inputs=(str(res.curve.source),) if res.curve.source else (), repeated=res.repeated,
                     summary=LoopSummary.of(res.record), clip=res.clip)
    if cfg.export.usd if usd is None else usd:
        from pipeline.io.usd import usd_bytes

        files["usd"] = usd_bytes(res.motion, fmt=usd_format, meters_per_unit=mpu, metadata=res.record,
                                 up_axis=out.up_axis)
    out.timings_s["total"] = clock.seconds
    return out
