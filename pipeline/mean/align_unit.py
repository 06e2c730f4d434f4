"""Mean, one work unit: align one clip to the current estimate, as a retime aligns B to A (stages 3 and 4).

:func:`align_to_estimate` is what the executors run (:mod:`pipeline.batch.executors`: in this process, a process
pool or Dask); it takes plain, picklable data and returns a dict, and a problem of the clip is its result, not an
exception. It is :func:`pipeline.jobs.retime_blend.retime_job`'s matching path with ``match.ends: fixed`` (the mean
averages
whole clips): :func:`pipeline.jobs.retime_blend.landmark_stage` (the events of the estimate and of the clip, paired by
``landmarks.select``, ``matched`` by default; the knee-signal and turn channels when configured), then
:func:`pipeline.match.pair.match_curves` (DP and refinement of the landmark energy (3.1)).

The result is the warp gamma (the estimate's normalised time -> the clip's) on the match's working grid and the
clip's squared elastic distance to the estimate through it, measured where the Karcher step averages (on the
estimate's frames, the clip sampled through the warp: :mod:`pipeline.mean.average`):
``data`` = ||q_mu - (q_i o gamma) sqrt(gamma')||^2 of the weighted curves, ``landmark`` the match's landmark term,
``total`` their sum. The match's own energy on its working grid (cubic resampling, piecewise-constant SRVs of
both clips, so it includes the mismatch of the two samplings) is kept as ``match_energy``; for fixed warps the
SRV average minimises ``data`` exactly, so that is the energy the iteration follows.

What stage 3 needs of each clip besides its motion and curve (:class:`LandmarkData`, :func:`landmark_data`: its
events and, where a setting needs them, its kinematics) is computed once per clip by the caller, a clip when the
set is loaded and the estimate once per round, and passed in: a clip never changes between rounds, and the round's
estimate is the same for every clip.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.body.kinematics import ClipKinematics, clip_kinematics
from pipeline.body.motion import Motion
from pipeline.config import Config
from pipeline.elastic.srv import srv
from pipeline.jobs.options import clip_events, stage_options
from pipeline.landmarks.events import ClipEvents
from pipeline.mean.average import clip_frames, warped_rows
from pipeline.mean.estimate import averaging_weights
from pipeline.unroll.curve import JointCurve


@dataclass
class LandmarkData:
    """One clip's precomputed stage-3 inputs (:func:`landmark_data`): its events (``select: matched`` with knee
    landmarks), its kinematics (only where a setting needs them: ``match.space: positions``, or knee crossings
    detected per pair), or the one-line ``error`` their detection raised."""

    events: ClipEvents | None = None
    kinematics: ClipKinematics | None = None
    error: str | None = None


def _message(exc: Exception) -> str:
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


def landmark_data(motion: Motion, cfg: Config, kinematics: ClipKinematics | None = None) -> LandmarkData:
    """What :func:`align_to_estimate` needs of ``motion`` for stage 3 (:class:`LandmarkData`), computed as
    :func:`pipeline.jobs.pair.landmark_stage` would compute it; ``kinematics``: the motion's
    :func:`~pipeline.body.kinematics.clip_kinematics` if the caller has them. A detection that fails is the
    result's ``error`` (the clip's alignments report it), not an exception."""
    lm = cfg.landmarks
    matched = lm.select == "matched" and lm.source == "knees"
    keep_kinematics = cfg.match.space == "positions" or (not matched and lm.source == "knees")
    if not matched and not keep_kinematics:
        return LandmarkData()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # as in the work unit: the client reports per clip
            kin = kinematics if kinematics is not None else clip_kinematics(motion)
            events = None
            if matched:
                opts = stage_options(cfg)
                events = clip_events(motion, opts, kin)
    except (ValueError, ArithmeticError) as exc:
        return LandmarkData(error=_message(exc))
    return LandmarkData(events, kin if keep_kinematics else None)


def align_to_estimate(estimate: Motion, estimate_curve: JointCurve, estimate_data: LandmarkData, clip: Motion,
                      clip_curve: JointCurve, clip_data: LandmarkData, config: dict[str, Any]) -> dict[str, Any]:
    """Align ``clip`` to the estimate (module docstring); ``estimate_data`` and ``clip_data`` are their
    :func:`landmark_data`, ``config`` is the job's config as JSON data.

    Returns
    -------
    dict
        ``grid`` and ``phi`` (arrays: the warp's nodes in the estimate's normalised time and the clip's normalised
        time there), ``energy`` (``data``, ``landmark``, ``total``), ``landmarks`` (pairs used), ``residual_ms``
        (worst landmark residual), ``winner``; or ``error`` (a one-line message) if the clip could not be aligned.
    """
    from pipeline.jobs.pair import landmark_stage
    from pipeline.match.pair import match_curves, moving_frames
    from pipeline.unroll.diagnostics import joint_energy_shares

    for given in (estimate_data, clip_data):
        if given.error is not None:
            return {"error": given.error}
    cfg = Config.model_validate(config)
    cfg.match.ends = "fixed"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the client reports per clip; workers' warnings would be lost
            lms = landmark_stage(estimate, clip, estimate_curve, clip_curve, cfg,
                                 (estimate_data.kinematics, clip_data.kinematics),
                                 (estimate_data.events, clip_data.events))
            ca, cb, la, lb = lms.curve_a, lms.curve_b, lms.frames_a, lms.frames_b
            m = match_curves(ca.matching_values, cb.matching_values, la, lb, cfg.match,
                             frame_time_a_s=ca.frame_time_s, frame_time_b_s=cb.frame_time_s,
                             joint_shares=joint_energy_shares(ca), use_landmarks=cfg.landmarks.source != "none",
                             b_moving=moving_frames(cb.matching_values, cb.frame_time_s, body=cb.locomotion_positions))
    except (ValueError, ArithmeticError) as exc:
        return {"error": _message(exc)}
    grid, phi = np.asarray(m.grid, dtype=np.float64), np.asarray(m.phi, dtype=np.float64)
    w = averaging_weights(estimate_curve)[None, :]
    n = estimate_curve.n_frames
    shown = warped_rows(clip_curve.values * w, clip_frames(grid, phi, n, clip_curve.n_frames))
    data = float(np.sum((srv(estimate_curve.values * w) - srv(shown)) ** 2) / (n - 1))
    return {
        "grid": grid, "phi": phi,
        "energy": {"data": data, "landmark": float(m.energy["landmark"]), "total": data + float(m.energy["landmark"])},
        "match_energy": {k: float(m.energy[k]) for k in ("data", "landmark", "total")},
        "landmarks": int(la.size),
        "residual_ms": float(np.max(np.abs(m.residual_ms))) if m.residual_ms.size else 0.0,
        "winner": m.winner,
    }
