"""Mean, one work unit: align one clip to the current estimate, as a retime aligns B to A (stages 3 and 4).

:func:`align_to_estimate` is what the executors run (:mod:`pipeline.batch.executors`: in this process, a process
pool or Dask); it takes plain, picklable data and returns a dict, and a problem of the clip is its result, not an
exception. It is :func:`pipeline.run.retime_job`'s matching path with ``match.ends: fixed`` (the mean averages
whole clips): :func:`pipeline.run.landmark_stage` (the events of the estimate and of the clip, paired by
``landmarks.select``, ``matched`` by default; the knee-signal and turn channels when configured), then
:func:`pipeline.match.match_curves` (DP and refinement of the landmark energy (3.1)).

The result is the warp gamma (the estimate's normalised time -> the clip's) on the match's working grid and the
clip's squared elastic distance to the estimate through it, measured where the Karcher step averages (on the
estimate's frames, the clip sampled through the warp: :mod:`pipeline.mean.average`):
``data`` = ||q_mu - (q_i o gamma) sqrt(gamma')||^2 of the weighted curves, ``landmark`` the match's landmark term,
``total`` their sum. The match's own energy on its working grid (cubic resampling, piecewise-constant SRVs of
both clips, so it includes the mismatch of the two samplings) is kept as ``match_energy``; for fixed warps the
SRV average minimises ``data`` exactly, so that is the energy the iteration follows.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from pipeline.config import Config
from pipeline.elastic.srv import srv
from pipeline.mean.average import clip_frames, warped_rows
from pipeline.mean.estimate import averaging_weights
from pipeline.motion import Motion
from pipeline.unroll.curve import JointCurve


def align_to_estimate(estimate: Motion, estimate_curve: JointCurve, clip: Motion, clip_curve: JointCurve,
                      config: dict[str, Any]) -> dict[str, Any]:
    """Align ``clip`` to the estimate (module docstring); ``config`` is the job's config as JSON data.

    Returns
    -------
    dict
        ``grid`` and ``phi`` (arrays: the warp's nodes in the estimate's normalised time and the clip's normalised
        time there), ``energy`` (``data``, ``landmark``, ``total``), ``landmarks`` (pairs used), ``residual_ms``
        (worst landmark residual), ``winner``; or ``error`` (a one-line message) if the clip could not be aligned.
    """
    from pipeline.match import match_curves
    from pipeline.run import landmark_stage
    from pipeline.unroll.diagnostics import joint_energy_shares

    cfg = Config.model_validate(config)
    cfg.match.ends = "fixed"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the client reports per clip; workers' warnings would be lost
            ca, cb, la, lb, _record = landmark_stage(estimate, clip, estimate_curve, clip_curve, cfg)
            m = match_curves(ca.matching_values, cb.matching_values, la, lb, cfg.match,
                             frame_time_a_s=ca.frame_time_s, frame_time_b_s=cb.frame_time_s,
                             joint_shares=joint_energy_shares(ca), use_landmarks=cfg.landmarks.source != "none")
    except (ValueError, ArithmeticError) as exc:
        return {"error": str(exc).splitlines()[0] if str(exc) else type(exc).__name__}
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
