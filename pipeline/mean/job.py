"""Mean, the job: a folder's clips to their elastic Karcher mean, the alignments on the batch executors.

:func:`mean_clips` loads the clip set (:mod:`pipeline.mean.clipset`), opens an executor
(:func:`pipeline.batch.executors.open_executor`: ``serial``, a process ``pool`` or ``dask``, a LocalCluster or a
scheduler's address), runs the Karcher iteration (:mod:`pipeline.mean.karcher`) with every round of alignments
mapped over it in clip order, and returns a :class:`MeanResult` whose files (:mod:`pipeline.mean.outputs`) the
caller writes. A clip that cannot be aligned to the starting clip is left out with the reason; one that fails
later stops the job with its name.

Work done once: each clip's kinematics (for its curve and its events) and events
(:func:`pipeline.mean.align_unit.landmark_data`) when the set is loaded, the estimate's once per round on the
client; every work unit gets them with its clip's motion and curve (the executors have no broadcast common to a
process pool and Dask, so each round ships every unit its own clip's data, but nothing is recomputed).

Progress goes to ``progress(i, n, row)`` (as :func:`pipeline.batch.run_batch` reports clips): one call per aligned
clip (``row["stage"] == "align"``: the round, the clip, its energy or its error) and one per accepted or rejected
step (``"step"``: the iteration, the energy, the change).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.body.kinematics import clip_kinematics
from pipeline.body.motion import Motion
from pipeline.body.semantics import LandmarkError, leg_length
from pipeline.config import Config
from pipeline.jobs.options import stage_options
from pipeline.jobs.results import trimmed
from pipeline.mean.align_unit import LandmarkData, align_to_estimate, landmark_data
from pipeline.mean.average import clip_frames
from pipeline.mean.clipset import ClipEntry, ClipSet, MeanError, family_curves, load_clip_set
from pipeline.mean.contacts import preserve_mean
from pipeline.mean.estimate import Estimate
from pipeline.mean.karcher import Family, KarcherResult, energy, initial_estimate, karcher_mean

Progress = Callable[[int, int, dict[str, Any]], None]


@dataclass
class MeanResult:
    """A mean: the estimate (its motion is the mean), the iteration's record, the clips used and left out."""

    folder: Path
    estimate: Estimate
    karcher: KarcherResult
    names: list[str]
    paths: list[Path]
    left_out: list[ClipEntry]
    reference: str
    reference_reason: str
    config: Config
    durations_s: np.ndarray
    frame_times_s: np.ndarray
    n_frames: np.ndarray
    #: The mean as written: the estimate's motion, with the clips' planted feet kept (``contacts: preserve``).
    motion: Motion
    settings: dict = field(default_factory=dict)
    contacts: dict | None = None
    #: The clips' up axis (``landmarks.up_axis``, read once by the job).
    up_axis: str = "Y"

    @property
    def inputs(self) -> tuple[Path, ...]:
        """Every clip file of the folder, used or left out: no output may be one of them."""
        return (*self.paths, *(e.path for e in self.left_out))


def _stride_scales(motions: list, k: int) -> np.ndarray:
    """Each clip's horizontal steps times the starting clip's leg length over its own (1 without knees)."""
    def leg(m) -> float:
        try:
            return float(leg_length(m))
        except LandmarkError:
            return float("nan")

    legs = np.array([leg(m) for m in motions])
    ok = np.isfinite(legs) & (legs > 0) & np.isfinite(legs[k])
    return np.where(ok, legs[k] / np.where(ok, legs, 1.0), 1.0)


def mean_clips(
    folder: str | Path,
    cfg: Config | None = None,
    *,
    reference: str | Path | None = None,
    max_iter: int | None = None,
    tol: float | None = None,
    executor: str = "pool",
    workers: int | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
    progress: Progress | None = None,
    exclude: tuple[Path, ...] = (),
    common_steps: bool | None = None,
    contacts: str | None = None,
) -> MeanResult:
    """The elastic Karcher mean with landmarks of the clips of ``folder`` (module docstring).

    Parameters
    ----------
    folder : path
        Every ``*.bvh`` under it is a clip (those in ``exclude``, the job's own outputs, are not).
    cfg : Config
        Stage settings; ``mean`` gives the defaults of ``reference``, ``max_iter``, ``tol`` and ``workers``.
    reference : path or name, optional
        The starting clip; default: the clip of median duration (:func:`pipeline.mean.clipset.choose_reference`).
    executor : "serial", "pool" or "dask"
        Where the alignments run (:func:`pipeline.batch.executors.open_executor`); ``dask`` with exactly one of
        ``scheduler`` and ``dask_local``.
    common_steps : bool, optional
        Cut every clip to the same number of gait cycles first (default ``mean.common_steps``;
        :func:`pipeline.mean.clipset.crop_to_common_steps`).
    contacts : "preserve" or "off", optional
        Default ``mean.contacts`` (``off``): ``preserve`` pins the clips' planted feet on the final mean
        (:func:`pipeline.mean.contacts.preserve_mean`); the iteration itself works on the averaged motion.

    Raises
    ------
    MeanError
        No clips, fewer than two usable clips, an unknown reference, or a clip that fails to align mid-way.
    """
    from pipeline.batch.executors import open_executor

    cfg = cfg or Config()
    mc = cfg.mean
    reference = mc.reference if reference is None else reference
    max_iter = mc.max_iter if max_iter is None else int(max_iter)
    tol = mc.tol if tol is None else float(tol)
    workers = mc.workers if workers is None else workers
    common_steps = mc.common_steps if common_steps is None else bool(common_steps)
    contacts = mc.contacts if contacts is None else contacts
    up_axis = stage_options(cfg).up_axis
    report = progress or (lambda _i, _n, _row: None)
    clip_set = load_clip_set(folder, cfg, reference, exclude, common_steps)
    # Each clip's kinematics and events once (the unroll and every round's alignments use them), not per round.
    kinematics = [clip_kinematics(m) for m in clip_set.motions]
    curves = family_curves(clip_set, cfg, kinematics)
    clip_data = [landmark_data(m, cfg, k) for m, k in zip(clip_set.motions, kinematics, strict=True)]
    del kinematics
    with open_executor(executor, workers=workers, scheduler=scheduler, dask_local=dask_local) as (pool, _n):
        clip_set, curves, family, result = _iterate(pool, clip_set, curves, clip_data, cfg, report, max_iter, tol)
    motion, contact_record = result.estimate.motion, None
    if contacts == "preserve":
        motion, contact_record = _pinned(result, family, up_axis)
    return MeanResult(
        Path(folder), result.estimate, result, family.names, [c.path for c in clip_set.clips], clip_set.left_out,
        family.names[family.reference], clip_set.reference_reason, cfg, family.durations_s,
        np.array([c.frame_time_s for c in curves]), np.array([c.n_frames for c in curves]), motion,
        {"max_iter": max_iter, "tol": tol, "executor": executor, "common_steps": common_steps,
         "crops": {c.name: list(c.crop) for c in clip_set.clips if c.crop is not None}, "contacts": contacts},
        contact_record, up_axis,
    )


def _iterate(pool, clip_set: ClipSet, curves: list, clip_data: list[LandmarkData], cfg: Config, report: Progress,
             max_iter: int, tol: float) -> tuple[ClipSet, list, Family, KarcherResult]:
    """The Karcher iteration on ``pool`` (:func:`pipeline.mean.karcher.karcher_mean`): a first round against the
    starting clip leaves out the clips that cannot be aligned to it (:func:`_without_failed`); a clip failing
    later is an error. Returns the clip set and curves used, their family and the result."""
    config_json = cfg.model_dump(mode="json")

    def run_round(family: Family, data: list[LandmarkData], est: Estimate, label: str) -> list[dict]:
        n = len(family.names)
        est_data = landmark_data(est.motion, cfg)  # the round's estimate: once, not once per clip
        results = pool.map(align_to_estimate, [est.motion] * n, [est.curve] * n, [est_data] * n,
                           family.motions, family.curves, data, [config_json] * n)
        out = []
        for i, (name, res) in enumerate(zip(family.names, results, strict=True), start=1):
            report(i, n, {"stage": "align", "round": label, "clip": name, "energy": res.get("energy", {}).get(
                "total"), "error": res.get("error")})
            out.append(res)
        return out

    family = _family(clip_set, curves)
    est = initial_estimate(family)
    first = run_round(family, clip_data, est, "start")
    failed = [i for i, r in enumerate(first) if "error" in r]
    if failed:
        clip_set, curves, clip_data, first = _without_failed(clip_set, family, curves, clip_data, first, failed)
        family = _family(clip_set, curves)
        est = initial_estimate(family)

    def align_all(e: Estimate, label: str) -> list[dict]:
        res = run_round(family, clip_data, e, label)
        bad = next((i for i, r in enumerate(res) if "error" in r), None)
        if bad is not None:
            raise MeanError(f"{family.names[bad]} cannot be aligned to the mean ({label}): {res[bad]['error']}")
        report(0, 0, {"stage": "step", "round": label, "energy": energy(res)})
        return res

    report(0, 0, {"stage": "step", "round": "start", "energy": energy(first)})
    return clip_set, curves, family, karcher_mean(family, align_all, max_iter=max_iter, tol=tol, first=(est, first))


def _without_failed(clip_set: ClipSet, family: Family, curves: list, clip_data: list, first: list[dict],
                    failed: list[int]) -> tuple[ClipSet, list, list, list[dict]]:
    """The clips that aligned to the starting clip (each other one left out with its reason): the clip set,
    curves, landmark data and first alignments without ``failed``. The starting clip itself failing is an
    error (:class:`MeanError`)."""
    if family.reference in failed:
        raise MeanError(f"the starting clip {family.names[family.reference]} cannot be aligned to itself: "
                        f"{first[family.reference]['error']}")
    for i in failed:
        clip_set.clips[i].reason = f"cannot be aligned to the starting clip: {first[i]['error']}"
    keep = [i for i in range(len(first)) if i not in failed]
    return (_without(clip_set, failed), [curves[i] for i in keep], [clip_data[i] for i in keep],
            [first[i] for i in keep])


def _pinned(result: KarcherResult, family: Family, up_axis: str) -> tuple[Motion, dict]:
    """``mean.contacts: preserve``: the mean with the clips' planted feet pinned by leg IK, each clip's frames
    shown at the mean's frames from its last alignment (:func:`pipeline.mean.contacts.preserve_mean`)."""
    motion = result.estimate.motion
    frames = [clip_frames(a["grid"], a["phi"], motion.n_frames, c.n_frames)
              for a, c in zip(result.alignments, family.curves, strict=True)]
    clips = [trimmed(m, c) for m, c in zip(family.motions, family.curves, strict=True)]
    return preserve_mean(motion, clips, frames, up_axis)


def _family(clip_set: ClipSet, curves: list) -> Family:
    motions = clip_set.motions
    k = clip_set.reference
    return Family([c.name for c in clip_set.clips], motions, curves, k, trimmed(motions[k], curves[k]),
                  _stride_scales(motions, k))


def _without(clip_set: ClipSet, drop: list[int]) -> ClipSet:
    ref_name = clip_set.clips[clip_set.reference].name
    keep = [c for i, c in enumerate(clip_set.clips) if i not in drop]
    if len(keep) < 2:
        raise MeanError(f"{clip_set.folder}: fewer than 2 clips can be aligned "
                        f"({'; '.join(c.name + ': ' + c.reason for c in clip_set.clips if c.reason)})")
    k = next(i for i, c in enumerate(keep) if c.name == ref_name)
    return ClipSet(clip_set.folder, keep, clip_set.left_out + [clip_set.clips[i] for i in drop], k,
                   clip_set.reference_reason)
