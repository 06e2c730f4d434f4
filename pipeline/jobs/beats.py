"""Retime a clip onto given times: a beat list or a tempo (issue #28).

``retime CLIP --beats FILE`` and ``retime CLIP --bpm N [--offset S]``: B's steps (its gated knee crossings,
taken in order with alternating sides) land on the given times, one step per beat, and between them the warp is
as smooth as a retime's (:func:`pipeline.elastic.warp_smooth.smooth_warp` through the beats, fitted to the
piecewise-linear warp that joins them: the tempo eases from one interval's to the next). The output's timeline is
the music's: its frame k plays at k x B's frame time; with ``--beats`` it spans the first beat to the last, with
``--bpm`` B's whole length (its material before the first step and after the last at the neighbouring
interval's speed), the first step on ``--offset`` (default: where that puts the output's start at 0 s).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from pipeline.blend.retime import retime, warp_table
from pipeline.body.motion import Motion
from pipeline.config import Config
from pipeline.contacts.apply import preserve_retime
from pipeline.elastic.warp_smooth import NoSmoothWarp, smooth_warp
from pipeline.errors import MocapError
from pipeline.io.bvh import format_bvh, parse_bvh
from pipeline.io.load import LoadedClip, loaded
from pipeline.io.outputs import sidecar_bytes, sidecar_meta
from pipeline.jobs.options import StageOptions, clip_events, stage_options
from pipeline.jobs.results import BeatLanding, JobOutput, JobSummary, MotionQuality, WarpSpeed
from pipeline.jobs.retime_blend import job_usd
from pipeline.jobs.validate import check_clip
from pipeline.match.pair import MatchResult, moving_frames, speed_report
from pipeline.metrics.smoothness import retime_quality
from pipeline.timing import Stopwatch

__all__ = ["read_beats", "retime_to_times_job", "step_frames", "tempo_beats"]


class BeatsError(MocapError):
    """A beat file that cannot be read as times, or times that cannot be used."""


def read_beats(path: str | Path) -> np.ndarray:
    """Beat times (seconds) from ``path``: one number per line (blank lines and ``#`` comments skipped), or a CSV
    whose header has a ``time_s`` column. They must be finite, >= 0 and strictly increasing.

    Raises
    ------
    BeatsError
        Naming the file, the line and what was expected.
    """
    p = Path(path)
    try:
        lines = p.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise BeatsError(f"{p}: cannot read the beat file ({exc})") from None
    column = None
    times: list[float] = []
    for n, raw in enumerate(lines, start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        cells = [c.strip() for c in line.split(",")]
        if column is None and not times and "time_s" in cells:
            column = cells.index("time_s")
            continue
        cell = cells[column] if column is not None and column < len(cells) else cells[0]
        try:
            t = float(cell)
        except ValueError:
            raise BeatsError(f"{p}:{n}: expected a time in seconds, got {cell!r}") from None
        if not math.isfinite(t) or t < 0:
            raise BeatsError(f"{p}:{n}: a beat time must be a finite number >= 0, got {cell!r}")
        if times and t <= times[-1]:
            raise BeatsError(f"{p}:{n}: beat times must increase; {t:g} s follows {times[-1]:g} s")
        times.append(t)
    if len(times) < 2:
        raise BeatsError(f"{p}: needs at least 2 beat times, found {len(times)}")
    return np.asarray(times)


def tempo_beats(bpm: float, n: int, offset_s: float = 0.0) -> np.ndarray:
    """``n`` beats at ``bpm`` beats per minute from ``offset_s``."""
    if not (math.isfinite(bpm) and bpm > 0):
        raise BeatsError(f"--bpm must be a positive number, got {bpm!r}")
    return offset_s + np.arange(n) * 60.0 / bpm


def step_frames(motion: Motion, options: StageOptions) -> np.ndarray:
    """B's steps: its gated knee crossings (the events' ``knee`` kind, kept only in swing), in order, with
    alternating sides (a crossing of the same side as the one before is a false double and is dropped);
    ``options``: the job's (:func:`pipeline.jobs.options.stage_options`)."""
    knees = [e for e in clip_events(motion, options).events if e.kind == "knee"]
    kept: list[float] = []
    last_side = None
    for e in sorted(knees, key=lambda e: e.frame):
        if e.side is not None and e.side == last_side:
            continue
        kept.append(float(e.frame))
        last_side = e.side
    return np.asarray(kept)


def _warn_tempo(beats: np.ndarray, steps_s: np.ndarray, max_ratio: float, source: str) -> list[dict]:
    """Intervals between beats that need B faster or slower than ``max_ratio`` (warned, naming the beats)."""
    speed = np.diff(steps_s) / np.diff(beats)
    out = []
    for i in np.flatnonzero((speed > max_ratio) | (speed < 1.0 / max_ratio)):
        word = "faster" if speed[i] > max_ratio else "slower"
        out.append({"beats": [int(i) + 1, int(i) + 2], "speed": float(speed[i])})
        warnings.warn(f"the tempo needs {source} {word} than match.max_speed_ratio allows between beats {i + 1} "
                      f"and {i + 2} ({beats[i]:.3f}-{beats[i + 1]:.3f} s): {speed[i]:.2f}x", UserWarning,
                      stacklevel=3)
    return out


def retime_to_times_job(
    clip: str | Path | Motion | LoadedClip,
    cfg: Config | None = None,
    *,
    beats_s: np.ndarray | None = None,
    bpm: float | None = None,
    offset_s: float | None = None,
    usd: bool | None = None,
    usd_format: str = "usda",
    contacts: str = "off",
) -> JobOutput:
    """Retime ``clip`` so that its steps land on ``beats_s`` (seconds), or on a tempo of ``bpm`` (module doc).

    Returns the files of :func:`pipeline.jobs.retime_blend.retime_job` (``bvh``, ``sidecar``, ``usd``) and its warp
    table, whose ``a_time_s`` is the music's time.
    """
    cfg = cfg or Config()
    if (beats_s is None) == (bpm is None):
        raise BeatsError("give either beat times or a tempo (--beats FILE or --bpm N)")
    clock = Stopwatch()
    clip = loaded(clip, cfg)
    b, options = clip.motion, stage_options(cfg)
    name = str(b.source or "the clip")
    check_clip(b, clip.up_axis, name)
    mpu = cfg.export.meters_per_unit or clip.unit[1]
    beats, steps = _beats_and_steps(b, options, name, beats_s, bpm, offset_s)
    dt = b.frame_time_s
    steps_s = steps * dt
    tempo_warnings = _warn_tempo(beats, steps_s, cfg.match.max_speed_ratio, name)
    t_start, t_end, b_start, b_end = _music_span(beats, steps_s, beats_s is not None, (b.n_frames - 1) * dt)
    k0, k1 = math.ceil(t_start / dt - 1e-9), math.floor(t_end / dt + 1e-9)
    if k1 - k0 < 2:
        raise BeatsError(f"the beats span {t_end - t_start:.3f} s: too short for a clip")
    frames_a = np.arange(k0, k1 + 1)
    m, warp = _beats_warp(b, cfg, name, beats, steps_s, (t_start, t_end, b_start, b_end), frames_a)
    out = retime(b, warp, dt)
    record: dict = {"clip": name, "timing": "beats" if beats_s is not None else "tempo",
                    "bpm": None if bpm is None else float(bpm), "beats_s": [float(x) for x in beats],
                    "steps_b_frames": [float(x) for x in steps], "frames_in": b.n_frames, "frames_out": out.n_frames,
                    "fps_out": 1.0 / dt, "output_start_s": float(frames_a[0] * dt),
                    "span_s": [float(t_start), float(t_end)],
                    "span": {"a_frames": [int(frames_a[0]), int(frames_a[-1])],
                             "b_frames": [float(b_start / dt), float(b_end / dt)]},
                    "tempo_warnings": tempo_warnings,
                    "smoothing": m.smoothing.record() if m.smoothing is not None else "off"}
    if contacts == "preserve":
        out, record["contacts"] = preserve_retime(out, b, warp, options.up_axis, options.contacts)
    # where the steps landed, read off the written warp: each beat's step, in output frames
    landed = np.interp(steps, warp, frames_a * 1.0)
    record["landed_frames_off"] = [float(x) for x in landed - beats / dt]
    table = warp_table(warp, dt, dt, a_frames=frames_a)
    # the speed per output frame step: the same warp seen on the output's frames and B's
    on_frames = replace(m, n_frames_a=frames_a.size, n_frames_b=int(round((b_end - b_start) / dt)) + 1,
                        frame_time_a_s=dt, frame_time_b_s=dt)
    record["speed"] = speed_report(on_frames, cfg.match.max_speed_ratio, warn=False)
    bvh_text = format_bvh(out, cfg.export.precision)
    written = parse_bvh(bvh_text, "the output")
    record["motion_quality"] = retime_quality(
        written, b, (int(np.floor(warp.min())), int(np.ceil(warp.max()))),
        meters_per_unit=mpu, a_time_s=np.asarray(table["a_time_s"]), b_time_s=np.asarray(table["b_time_s"]),
        label=f"the retime of {name} onto the beats")
    files = {"bvh": bvh_text.encode(), "sidecar": sidecar_bytes(sidecar_meta("retime", cfg, record))}
    landing = BeatLanding(len(beats), tuple(record["landed_frames_off"]), record["output_start_s"])
    summary = JobSummary(b.n_frames, out.n_frames, speed=WarpSpeed.of(record["speed"]),
                         quality=MotionQuality.of(record["motion_quality"]), beats=landing)
    result = JobOutput(files, record, out, m, {}, mpu, options.up_axis, table,
                       tuple(str(x) for x in (b.source,) if x), written=written, summary=summary)
    if cfg.export.usd if usd is None else usd:
        files["usd"] = job_usd(result, usd_format)
    result.timings_s["total"] = clock.seconds
    return result


def _beats_and_steps(b: Motion, options: StageOptions, name: str, beats_s, bpm, offset_s
                     ) -> tuple[np.ndarray, np.ndarray]:
    """B's steps (:func:`step_frames`) and the times they go to, as many of each: the beats given (the first of
    both where the counts differ, with a warning), or ``bpm``'s tempo from ``offset_s`` (by default where B's
    lead-in, at its first interval's speed, starts at 0)."""
    steps = step_frames(b, options)
    if steps.size < 2:
        raise BeatsError(f"{name}: found {steps.size} step(s) (gated knee crossings); a retime onto beats needs "
                         "at least 2 (see `elastic-mocap landmarks`)")
    if beats_s is not None:
        beats = np.asarray(beats_s, dtype=np.float64)
        n = min(beats.size, steps.size)
        if beats.size != steps.size:
            warnings.warn(f"{beats.size} beats and {steps.size} steps in {name}: the first {n} of each are used",
                          UserWarning, stacklevel=3)
        return beats[:n], steps[:n]
    dt = b.frame_time_s
    period = 60.0 / float(bpm)
    lead = steps[0] * dt / ((steps[1] - steps[0]) * dt / period)
    return tempo_beats(float(bpm), steps.size, lead if offset_s is None else float(offset_s)), steps


def _music_span(beats: np.ndarray, steps_s: np.ndarray, given: bool, duration_s: float
                ) -> tuple[float, float, float, float]:
    """``(t_start, t_end, b_start, b_end)``: the output's span on the music's timeline and B's span (seconds).

    Given beats: from the first beat to the last. A tempo: B's whole length, its lead-in and tail at the
    neighbouring intervals' speeds; where the music would start before 0, B's earliest frames are cut."""
    if given:
        return beats[0], beats[-1], steps_s[0], steps_s[-1]
    s_first = (steps_s[1] - steps_s[0]) / (beats[1] - beats[0])
    s_last = (steps_s[-1] - steps_s[-2]) / (beats[-1] - beats[-2])
    b_start, b_end = 0.0, duration_s
    t_start = beats[0] - steps_s[0] / s_first
    t_end = beats[-1] + (b_end - steps_s[-1]) / s_last
    if t_start < 0:
        b_start = steps_s[0] - beats[0] * s_first
        t_start = 0.0
    return t_start, t_end, b_start, b_end


def _beats_warp(b: Motion, cfg: Config, name: str, beats: np.ndarray, steps_s: np.ndarray,
                span: tuple[float, float, float, float], frames_a: np.ndarray) -> tuple[MatchResult, np.ndarray]:
    """The warp through the beats (a :class:`MatchResult` on a grid of the span) and B's frame shown at each
    output frame: the piecewise-linear warp through the beats, smoothed (``match.smoothing: rate``) unless B
    cannot follow the beats smoothly (a warning, the straight pieces kept)."""
    t_start, t_end, b_start, b_end = span
    dt = b.frame_time_s
    T_a, T_b = t_end - t_start, b_end - b_start
    n_grid = max(frames_a.size, int(round(T_b / dt)) + 1)
    grid = np.linspace(0.0, 1.0, n_grid)
    theta_a, theta_b = (beats - t_start) / T_a, (steps_s - b_start) / T_b
    inner = (theta_a > 0) & (theta_a < 1)  # the span's ends are the warp's ends already
    # the piecewise-linear warp through the beats: what the smooth warp stays near
    phi_lin = np.interp(grid, np.concatenate([[0.0], theta_a[inner], [1.0]]),
                        np.concatenate([[0.0], theta_b[inner], [1.0]]))
    smooth = None
    phi = phi_lin
    if cfg.match.smoothing == "rate":
        b_mov = moving_frames(b.values, dt)[int(round(b_start / dt)):int(round(b_end / dt)) + 1]
        try:
            smooth = smooth_warp(grid, phi_lin, theta_a[inner], theta_b[inner], T_a, T_b,
                                 max_rate_per_s=cfg.match.max_speed_rate, max_speed_ratio=cfg.match.max_speed_ratio,
                                 b_moving=b_mov)
            phi = smooth.phi
        except NoSmoothWarp as exc:  # beats B cannot follow smoothly: the straight pieces between them
            warnings.warn(f"the beats leave {name} almost no time around {exc.start_s + t_start:.2f}-"
                          f"{exc.end_s + t_start:.2f} s: the warp joins the beats by straight pieces, unsmoothed",
                          UserWarning, stacklevel=3)
    m = MatchResult(grid=grid, phi=phi, theta_a=theta_a[inner], theta_b=theta_b[inner],
                    residual_frames=np.zeros(int(inner.sum())), residual_ms=np.zeros(int(inner.sum())),
                    energy={}, joint_shares={}, winner="beats", n_frames_a=n_grid, n_frames_b=n_grid,
                    frame_time_a_s=T_a / (n_grid - 1), frame_time_b_s=T_b / (n_grid - 1), smoothing=smooth)
    t_norm = (frames_a * dt - t_start) / T_a
    warp = ((smooth.at(t_norm) if smooth is not None else np.interp(t_norm, grid, phi)) * T_b + b_start) / dt
    return m, warp
