"""Run the stages in order for one job: parse -> unroll -> landmarks -> match -> retime/blend -> export.

Every job returns its outputs as bytes (:class:`JobOutput`) and leaves writing to the caller: the CLI writes them
next to each other, the batch runner's client writes what its workers return (a cluster needs no shared disk).
Writes are atomic (:mod:`pipeline.atomic`). Run metadata (method, options, landmarks, energies; never timings,
so that outputs are reproducible) goes to the ``OUT.bvh.json`` sidecar and to the USD's customLayerData.
"""

from __future__ import annotations

import json
import os
import time
import warnings
from collections.abc import Callable, Iterator, MutableMapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline import __version__
from pipeline.atomic import write_bytes_atomic
from pipeline.blend import BlendResult, blend_pair
from pipeline.body import LandmarkError
from pipeline.bvh import BVHWarning, format_bvh, read_bvh
from pipeline.config import Config
from pipeline.curve_diagnostics import joint_energy_shares
from pipeline.kinematics import ClipKinematics, clip_kinematics
from pipeline.knee_crossings import LandmarkOptions, detect_knee_crossings
from pipeline.landmark_selection import select_landmarks
from pipeline.landmarks import LandmarkResult
from pipeline.manual_landmarks import landmarks_for, load_manual_landmarks
from pipeline.match import MatchResult, match_curves
from pipeline.metrics import guess_unit
from pipeline.motion import Motion
from pipeline.pair_lift import unroll_pair
from pipeline.retime import crop_frames, retime, warp_table, warp_table_bytes
from pipeline.unroll import JointCurve, UnrollOptions
from pipeline.usd import USD_FORMATS, USDC_MAGIC

if TYPE_CHECKING:
    from pipeline.usd_helper import UsdHelper

Progress = Callable[[str], None]


class Files(MutableMapping[str, bytes]):
    """File contents keyed by role; a role given as a zero-argument function is made at its first read.

    Why: a retime always offers its warp table, but it is written only when asked for (``--warp-out``), and
    encoding the table of a 2000-frame clip as indented JSON took about 25 ms of every retime process.
    """

    def __init__(self, items: dict[str, bytes | Callable[[], bytes]]) -> None:
        self._items = dict(items)

    def __getitem__(self, role: str) -> bytes:
        data = self._items[role]
        if callable(data):
            data = self._items[role] = data()
        return data

    def __setitem__(self, role: str, data: bytes | Callable[[], bytes]) -> None:
        self._items[role] = data

    def __delitem__(self, role: str) -> None:
        del self._items[role]

    def __contains__(self, role: object) -> bool:  # without making the role (Mapping's would read it)
        return role in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)


@dataclass
class JobOutput:
    """What one job produced: file contents keyed by role, and a JSON-friendly record of what was done."""

    files: MutableMapping[str, bytes]
    record: dict
    motion: Motion | None = None
    match: MatchResult | None = None
    timings_s: dict = field(default_factory=dict)
    meters_per_unit: float = 1.0
    up_axis: str = "Y"


def unroll_options(cfg: Config) -> UnrollOptions:
    """The unroll stage's options from its config section (and the landmark section's axes and knees)."""
    u, lm = cfg.unroll, cfg.landmarks
    return UnrollOptions(
        rotation=u.rotation, channels=u.channels, weights=dict(u.weights), tpose=u.tpose, smooth_hz=u.smooth_hz,
        locomotion_joint=u.locomotion_joint, moving_tolerance_deg=u.moving_tolerance_deg, heading=lm.heading,
        up_axis=lm.up_axis, left_knee=lm.left_knee, right_knee=lm.right_knee,
    )


def load_clip(path: str | Path, cfg: Config) -> Motion:
    """Parse one clip (stage 1); with ``parse.strict_frames`` a frame-count mismatch is an error."""
    with warnings.catch_warnings():
        if cfg.parse.strict_frames:
            warnings.simplefilter("error", BVHWarning)
        try:
            return read_bvh(path)
        except BVHWarning as w:
            # The warning says "file:line: 'Frames: N' but the file holds M complete rows ...; using M".
            raise ValueError(f"{str(w).split(';')[0]} (parse.strict_frames is on)") from None


def trimmed(motion: Motion, curve: JointCurve) -> Motion:
    """The motion as its curve sees it: without the frames unroll dropped (a leading T-pose)."""
    if curve.first_frame == 0:
        return motion
    return motion.with_values(motion.values[curve.first_frame:])


def detect_pair(a: Motion, b: Motion, cfg: Config, kinematics: tuple[ClipKinematics, ClipKinematics] | None = None
                ) -> tuple[LandmarkResult, LandmarkResult] | None:
    """The landmarks of both clips as ``landmarks.source`` says (knee crossings or the manual file), in the clips'
    own frames; None for ``source: none``. Detection runs on the whole clips (it handles a leading T-pose), with
    the clips' ``kinematics`` if given (:func:`~pipeline.kinematics.clip_kinematics`)."""
    lm = cfg.landmarks
    if lm.source == "none":
        return None
    if lm.source == "manual" and lm.manual_file is None:
        raise ValueError("landmarks.source is 'manual' but landmarks.manual_file is not set")
    options = LandmarkOptions.from_config(lm, cfg.unroll)
    manual = load_manual_landmarks(lm.manual_file) if lm.source == "manual" else None
    kin_a, kin_b = kinematics if kinematics is not None else (None, None)
    return landmarks_for(a, options, manual, kin_a), landmarks_for(b, options, manual, kin_b)


def pair_landmarks(
    a: Motion, b: Motion, ca: JointCurve, cb: JointCurve, cfg: Config,
    detected: tuple[LandmarkResult, LandmarkResult] | None = None,
) -> tuple[np.ndarray, np.ndarray, dict]:
    """Matched landmarks of a pair in curve frames (stage 3), and a record of what was found and chosen.

    ``detected`` is :func:`detect_pair`'s result if the caller has it (else it is computed); the events are
    expressed in the frames of the curves, which may have dropped a leading T-pose frame.
    """
    lm = cfg.landmarks
    if lm.source == "none":
        return np.empty(0), np.empty(0), {"source": "none"}
    found = []
    for res, curve in zip(detected or detect_pair(a, b, cfg), (ca, cb), strict=True):
        frames = res.curve_frames(curve.first_frame, curve.n_frames)
        found.append(replace(res, events_frame=frames, events_s=(frames + curve.first_frame) * res.frame_time_s))
    sel = select_landmarks(found[0], found[1], lm.select)
    record = {
        "source": lm.source, "select": lm.select,
        "found": [int(found[0].n_events), int(found[1].n_events)],
        "a_frames": [float(x) for x in sel.frames_a], "b_frames": [float(x) for x in sel.frames_b],
        "rejected": [len(found[0].rejected), len(found[1].rejected)],
    }
    return sel.frames_a, sel.frames_b, record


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
    kinematics: tuple[ClipKinematics, ClipKinematics] | None = None,
) -> tuple[JointCurve, JointCurve, np.ndarray, np.ndarray, dict]:
    """Stage 3 for a pair: one detection (:func:`detect_pair`, with the clips' ``kinematics`` if given) for the
    matched landmarks (:func:`pair_landmarks`) and the knee-signal channel (:func:`with_knee_signal`); returns
    ``(ca, cb, la, lb, record)``."""
    detected = detect_pair(a, b, cfg, kinematics)
    la, lb, record = pair_landmarks(a, b, ca, cb, cfg, detected)
    ca, cb = with_knee_signal(a, b, ca, cb, cfg, detected)
    return ca, cb, la, lb, record


def _check_units(a: Motion, b: Motion, cfg: Config) -> float:
    """Metres per file unit of the pair: ``export.meters_per_unit`` if given, else the (agreeing) unit guesses."""
    if cfg.export.meters_per_unit is not None:
        return cfg.export.meters_per_unit
    unit_a, mpu_a = guess_unit(a, cfg.landmarks.up_axis)
    unit_b, mpu_b = guess_unit(b, cfg.landmarks.up_axis)
    if unit_a != unit_b:
        raise ValueError(
            f"unit guesses differ: {a.source or 'A'} looks like {unit_a}, {b.source or 'B'} like {unit_b}; "
            "give export.meters_per_unit to say which unit both are in"
        )
    return mpu_a


def _sidecar(kind: str, cfg: Config, record: dict) -> bytes:
    meta = {"elastic_mocap": __version__, "kind": kind, "config": cfg.model_dump(mode="json"), **record}
    return (json.dumps(meta, indent=1, sort_keys=True, allow_nan=False) + "\n").encode()


def _usd(output: JobOutput, fmt: str = "usda") -> bytes:
    """The USD bytes of a job's motion, made in this process."""
    from pipeline.usd import usd_bytes

    return usd_bytes(output.motion, **_usd_kwargs(output, fmt))


def _usd_kwargs(output: JobOutput, fmt: str) -> dict:
    return {"fmt": fmt, "meters_per_unit": output.meters_per_unit, "metadata": output.record,
            "up_axis": output.up_axis}


def _add_files(output: JobOutput, made: Callable[[], dict[str, bytes | Callable[[], bytes]]], usd: bool, fmt: str,
               helper: UsdHelper | None) -> None:
    """Put a job's files into ``output.files``: the roles ``made()`` returns and, with ``usd``, the USD in ``fmt``.

    With a ``helper`` the USD request goes out first, so that the helper builds the layer while ``made`` formats
    the BVH; the role then waits for the helper's bytes when it is first read (and raises any export error there).
    Without one it is made last, in this process, as before.
    """
    pending = helper.submit(output.motion, **_usd_kwargs(output, fmt)) if usd and helper is not None else None
    for role, data in made().items():
        output.files[role] = data
    if usd:
        output.files["usd"] = pending if pending is not None else _usd(output, fmt)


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
    usd_helper: UsdHelper | None = None,
) -> JobOutput:
    """Retime ``clip`` (B) onto ``reference`` (A): B's steps land where A's do, at A's frame rate.

    Returns the files ``bvh``, ``sidecar``, ``warp`` (JSON) and, with ``usd`` (default ``export.usd``), ``usd``
    in ``usd_format`` (``usda`` or ``usdc``). With a ``usd_helper`` (:mod:`pipeline.usd_helper`) the USD is built
    there; the role then waits for it when first read, and an export error is raised at that read.
    ``start_s``/``end_s`` crop the output to that part of A's timeline.
    """
    return _retime_job(reference, clip, cfg, usd=usd, start_s=start_s, end_s=end_s, progress=progress,
                       usd_format=usd_format, usd_helper=usd_helper)


def _retime_job(
    reference: str | Path | Motion,
    clip: str | Path | Motion,
    cfg: Config | None,
    *,
    usd: bool | None,
    start_s: float | None,
    end_s: float | None,
    progress: Progress | None,
    usd_format: str,
    usd_helper: UsdHelper | None,
) -> JobOutput:
    cfg = cfg or Config()
    say = progress or (lambda _msg: None)
    times: dict[str, float] = {}
    t0 = time.perf_counter()
    a = reference if isinstance(reference, Motion) else load_clip(reference, cfg)
    b = clip if isinstance(clip, Motion) else load_clip(clip, cfg)
    times["parse"] = time.perf_counter() - t0
    mpu = _check_units(a, b, cfg)
    say("unroll")
    t = time.perf_counter()
    kinematics = clip_kinematics(a), clip_kinematics(b)  # unroll and landmarks both use them: computed once
    ca, cb = unroll_pair(a, b, unroll_options(cfg), kinematics)
    times["unroll"] = time.perf_counter() - t
    say("landmarks")
    t = time.perf_counter()
    ca, cb, la, lb, lm_record = landmark_stage(a, b, ca, cb, cfg, kinematics)
    times["landmarks"] = time.perf_counter() - t
    say("match")
    t = time.perf_counter()
    m = match_curves(
        ca.matching_values, cb.matching_values, la, lb, cfg.match,
        frame_time_a_s=ca.frame_time_s, frame_time_b_s=cb.frame_time_s, joint_shares=joint_energy_shares(ca),
        use_landmarks=cfg.landmarks.source != "none",
    )
    times["match"] = time.perf_counter() - t
    say("retime")
    t = time.perf_counter()
    warp = m.warp_frames(np.arange(ca.n_frames, dtype=np.float64))
    keep = crop_frames(ca.n_frames, ca.frame_time_s, start_s, end_s) if (start_s, end_s) != (None, None) else None
    if keep is not None:
        warp = warp[keep]
    out = retime(trimmed(b, cb), warp, ca.frame_time_s)
    a_frames = (keep if keep is not None else np.arange(ca.n_frames)) + ca.first_frame
    times["retime"] = time.perf_counter() - t
    record = {
        "reference": str(a.source), "clip": str(b.source),
        "frames_in": b.n_frames, "frames_out": out.n_frames, "fps_out": 1.0 / ca.frame_time_s,
        "landmarks": lm_record, "match": m.summary(),
        "joint_shares_top": dict(sorted(m.joint_shares.items(), key=lambda kv: -kv[1])[:5]),
        "crop_s": [start_s, end_s],
        # Frames unroll dropped at the start (a T-pose): the output starts at this frame of A.
        "first_frame": {"a": ca.first_frame, "b": cb.first_frame},
    }
    say("export")
    t = time.perf_counter()
    b_frames = warp + cb.first_frame
    result = JobOutput(Files({}), record, out, m, times, mpu, cfg.landmarks.up_axis)
    _add_files(result, lambda: {
        "bvh": format_bvh(out, cfg.export.precision).encode(),
        "sidecar": _sidecar("retime", cfg, record),
        "warp": lambda: warp_table_bytes(warp_table(b_frames, ca.frame_time_s, cb.frame_time_s, a_frames=a_frames),
                                         Path("w.json")),
    }, cfg.export.usd if usd is None else usd, usd_format, usd_helper)  # fmt: skip
    times["export"] = time.perf_counter() - t
    times["total"] = time.perf_counter() - t0
    return result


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
    usd_helper: UsdHelper | None = None,
    _pair: tuple[Motion, Motion, JointCurve, JointCurve, np.ndarray, np.ndarray, dict] | None = None,
    _matches: dict[str, MatchResult] | None = None,
) -> JobOutput:
    """Blend A and B at ``tau`` (default ``blend.tau``) with ``method`` (default ``blend.method``).

    The files and the USD options are :func:`retime_job`'s, without the warp table."""
    cfg = cfg or Config()
    say = progress or (lambda _msg: None)
    tau = cfg.blend.tau if tau is None else float(tau)
    method = method or cfg.blend.method
    t0 = time.perf_counter()
    if _pair is None:
        _pair = prepare_pair(clip_a, clip_b, cfg, say)
    a, b, ca, cb, la, lb, lm_record = _pair
    mpu = _check_units(a, b, cfg)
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
    }
    result = JobOutput(Files({}), record, res.motion, res.match, {}, mpu, cfg.landmarks.up_axis)
    _add_files(result, lambda: {
        "bvh": format_bvh(res.motion, cfg.export.precision).encode(),
        "sidecar": _sidecar("blend", cfg, record),
    }, cfg.export.usd if usd is None else usd, usd_format, usd_helper)  # fmt: skip
    result.timings_s["total"] = time.perf_counter() - t0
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


def write_outputs(output: JobOutput, bvh_path: str | Path, *, usd_path: str | Path | None = None,
                  warp_path: str | Path | None = None) -> list[Path]:
    """Write a job's files: the BVH, its ``.json`` sidecar, and the USD / warp table if asked for.

    A USD path whose format (``.usda`` text; ``.usdc``, ``.usd`` binary) differs from the job's has the stage
    rebuilt in that format.

    Every file's bytes are made before anything is written, each write is atomic, and if one write fails the
    files this call already wrote are removed again: a failure leaves no partial set of outputs.
    """
    bvh_path = Path(bvh_path)
    plan: list[tuple[Path, bytes]] = [
        (bvh_path, output.files["bvh"]),
        (bvh_path.with_name(bvh_path.name + ".json"), output.files["sidecar"]),
    ]
    if usd_path is not None:
        if "usd" not in output.files:
            raise ValueError("no USD was produced for this job")
        fmt = USD_FORMATS.get(Path(usd_path).suffix.lower(), "usda")
        data = output.files["usd"]
        if (fmt == "usdc") != data.startswith(USDC_MAGIC):
            data = _usd(output, fmt)
        plan.append((Path(usd_path), data))
    if warp_path is not None and "warp" in output.files:
        data = output.files["warp"]
        if Path(warp_path).suffix.lower() == ".csv":
            data = warp_table_bytes(json.loads(data), Path(warp_path))
        plan.append((Path(warp_path), data))
    for path, _ in plan:
        for parent in path.parents:
            if parent.exists() and not parent.is_dir():
                raise ValueError(f"cannot write {path}: {parent} is not a folder")
    written: list[Path] = []
    try:
        for path, data in plan:
            written.append(write_bytes_atomic(path, data))
    except BaseException:
        for path in written:
            path.unlink(missing_ok=True)
        raise
    return written


def run_config(path: str | Path, progress: Progress | None = None) -> list[Path]:
    """``elastic-mocap run CONFIG``: the job its ``job`` section describes, with that config."""
    from pipeline.config import load_config

    cfg = load_config(path)
    job = cfg.job
    base = Path(path).resolve().parent
    missing = [k for k in ("reference", "clip", "output") if getattr(job, k) is None]
    if missing:
        raise ValueError(f"{path}: job.{missing[0]} is required for `run`")

    def resolve(p: Path) -> Path:
        return p if p.is_absolute() else Path(os.path.normpath(base / p))

    ref, clip, out = resolve(job.reference), resolve(job.clip), resolve(job.output)
    if job.kind == "retime":
        res = retime_job(ref, clip, cfg, progress=progress)
        usd_path = out.with_suffix(".usda") if "usd" in res.files else None
        return write_outputs(res, out, usd_path=usd_path, warp_path=out.with_suffix(".warp.json"))
    if job.kind == "blend":
        res = blend_job(ref, clip, cfg, progress=progress)
        usd_path = out.with_suffix(".usda") if "usd" in res.files else None
        return write_outputs(res, out, usd_path=usd_path)
    from pipeline.compare import compare_job

    return compare_job(ref, clip, out, cfg, progress=progress)


__all__ = [
    "JobOutput", "blend_job", "detect_pair", "landmark_stage", "pair_landmarks", "prepare_pair", "retime_job",
    "run_config", "unroll_options", "with_knee_signal", "write_outputs",
]

