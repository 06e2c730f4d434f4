"""Mean, the Karcher iteration: the elastic mean with landmarks of a family of clips (docs/design.md section 10).

The energy of an estimate mu is the sum over the clips of their squared elastic distances to it, each with its
best warp and its landmarks (the match energy (3.1) of :mod:`pipeline.mean.align_unit`):

    E(mu) = sum_i min_gamma ||q_mu - (q_i o gamma) sqrt(gamma')||^2 + lambda sum_k (gamma(theta_mu,k) - theta_i,k)^2.

One step from mu_k (:func:`karcher_step`, the arrays of :mod:`pipeline.mean.average`):

1. align every clip to mu_k (the executors run :func:`~pipeline.mean.align_unit.align_to_estimate`), giving gamma_i;
2. average in SRV space: q_mean = (1/n) sum_i (q_i o gamma_i) sqrt(gamma_i'), start the mean start, and map back
   (inverse SRV); with fixed warps this is the exact minimiser of the data term;
3. re-centre: compose with the inverse of the duration-weighted mean warp, mu <- mu o gamma_bar^{-1}, so that the
   estimate's timing is the family's mean timing (and its duration the mean duration); the elastic distance is
   invariant under composing both curves with one warp, so this moves no energy but the warps' own spread;
4. the root motion, the heading and the other position channels are averaged through the same warps.

Non-increasing energy: a step is accepted only if the energy of the new estimate (its clips aligned again) is not
above the old one. If it is, the step is halved (mu + alpha (mean - mu) in SRV space, and the re-centring warp
(1 - alpha) id + alpha gamma_bar), up to ``max_halvings`` times; if no step lowers the energy the iteration stops
(``stop = "no descent"``) and keeps the last accepted estimate. So the recorded energies never increase. The
iteration stops when a full step moves the estimate less than ``tol`` (relative L2 change of its curve,
:func:`pipeline.mean.average.relative_change`; ``stop = "tolerance"``): the step is taken if it does not raise
the energy, else the estimate stays (near the optimum the energies of estimates that close differ by the
alignments' own noise, a DP on frames); or after ``max_iter`` steps (``stop = "max_iter"``).

Determinism: the clips are in name order, every alignment is a pure function of its inputs, and the results are
combined in clip order, so a process pool and a Dask cluster give the same mean (bit for bit, pinned BLAS).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pipeline.body.motion import Motion
from pipeline.mean.average import (
    clip_frames,
    mean_root_motion,
    mean_warp,
    recentre_times,
    relative_change,
    srv_mean,
    srv_step,
    warped_rows,
)
from pipeline.mean.estimate import Estimate, build_estimate, clip_tracks
from pipeline.unroll.curve import JointCurve

#: Aligns every clip to an estimate: the results of :func:`~pipeline.mean.align_unit.align_to_estimate` in clip
#: order (the caller runs them on an executor). The second argument names the round in progress lines.
AlignAll = Callable[[Estimate, str], list[dict]]


@dataclass
class Family:
    """The clips being averaged (name order) and what the step needs of them: curves on one channel set, their
    arrays (:func:`~pipeline.mean.estimate.clip_tracks`), durations, stride scales, and the starting clip."""

    names: list[str]
    motions: list[Motion]
    curves: list[JointCurve]
    reference: int
    template: Motion
    scales: np.ndarray
    tracks: list[tuple] = field(init=False)
    durations_s: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.tracks = [clip_tracks(c) for c in self.curves]
        self.durations_s = np.array([(c.n_frames - 1) * c.frame_time_s for c in self.curves])


@dataclass
class KarcherResult:
    """The mean and how it was reached. ``alignments``: each clip's alignment to the final estimate (clip
    order); ``energies[k]`` the energy of the k-th accepted estimate (0: the starting clip); ``changes[k]`` the
    relative change of accepted step k + 1; ``steps`` its step size alpha; ``stop``: ``tolerance``, ``max_iter``
    or ``no descent``; ``rejected``: the trial steps whose energy was higher (iteration, alpha, energy, change);
    ``last_change``: the relative change of the last full step tried (accepted or not)."""

    estimate: Estimate
    alignments: list[dict]
    energies: list[float]
    changes: list[float]
    steps: list[float]
    stop: str
    rejected: list[dict]
    last_change: float = float("nan")

    @property
    def iterations(self) -> int:
        return len(self.changes)


def initial_estimate(family: Family) -> Estimate:
    """The starting clip as the first estimate (its own frames, rolled through the estimate's path so that every
    estimate is made the same way)."""
    w, h, p, y, tr = family.tracks[family.reference]
    return build_estimate(family.template, family.curves[family.reference], w, h, p, y, tr)


def energy(alignments: list[dict]) -> float:
    """Sum of the clips' squared elastic distances (match energies) to the estimate."""
    return float(sum(a["energy"]["total"] for a in alignments))


def karcher_step(family: Family, est: Estimate, alignments: list[dict], alpha: float = 1.0) -> Estimate:
    """The next estimate from ``est`` and its clips' alignments, with step ``alpha`` (module docstring)."""
    n = est.n_frames
    frames = [clip_frames(a["grid"], a["phi"], n, c.n_frames) for a, c in zip(alignments, family.curves, strict=True)]
    shown = [[warped_rows(x if x.ndim == 2 else x[:, None], f) for x in tr]
             for tr, f in zip(family.tracks, frames, strict=True)]
    q, start = srv_mean([s[0] for s in shown])
    weighted = srv_step(est.weighted, q, start, alpha)
    k = family.reference
    heading, horiz, height = mean_root_motion([s[1][:, 0] for s in shown], [s[2] for s in shown],
                                              [s[3][:, 0] for s in shown], family.scales,
                                              float(family.tracks[k][1][0]), family.tracks[k][2][0])
    translations = np.mean([s[4] for s in shown], axis=0)
    # Re-centre on the duration-weighted mean warp (a partial step goes part of the way).
    t = np.linspace(0.0, 1.0, n)
    g = mean_warp([f / (c.n_frames - 1) for f, c in zip(frames, family.curves, strict=True)], family.durations_s)
    g = (1.0 - alpha) * t + alpha * g
    dt = family.curves[k].frame_time_s
    duration = (1.0 - alpha) * (n - 1) * dt + alpha * float(np.mean(family.durations_s))
    n_new = max(int(round(duration / dt)) + 1, 3)
    u = recentre_times(g, n_new) * (n - 1)
    return build_estimate(
        family.template, family.curves[k], warped_rows(weighted, u), warped_rows(heading[:, None], u)[:, 0],
        warped_rows(horiz, u), warped_rows(height[:, None], u)[:, 0], warped_rows(translations, u))


def karcher_mean(family: Family, align_all: AlignAll, *, max_iter: int = 10, tol: float = 5e-3,
                 max_halvings: int = 3, first: tuple[Estimate, list[dict]] | None = None) -> KarcherResult:
    """Iterate :func:`karcher_step` from the starting clip (or ``first``: an estimate and its alignments) until
    the estimate moves less than ``tol``, no step lowers the energy, or ``max_iter`` steps (module docstring)."""
    est, als = first if first is not None else (initial_estimate(family), None)
    if als is None:
        als = align_all(est, "start")
    energies, changes, steps, rejected = [energy(als)], [], [], []
    stop, last_change = "max_iter", float("nan")
    for it in range(1, max_iter + 1):
        alpha, accepted = 1.0, False
        for _ in range(max_halvings + 1):
            cand = karcher_step(family, est, als, alpha)
            change = relative_change(est.weighted, cand.weighted)
            if alpha == 1.0:
                last_change = change
            cand_als = align_all(cand, f"iteration {it}" + (f" (step {alpha:g})" if alpha < 1 else ""))
            e = energy(cand_als)
            if e <= energies[-1]:
                accepted = True
                break
            rejected.append({"iteration": it, "step": alpha, "energy": e, "change": change})
            if alpha == 1.0 and change < tol:
                break  # the full step moves less than tol: converged, within the alignments' own noise
            alpha *= 0.5
        if not accepted:
            stop = "tolerance" if last_change < tol else "no descent"
            break
        changes.append(change)
        steps.append(alpha)
        energies.append(e)
        est, als = cand, cand_als
        if alpha == 1.0 and change < tol:
            stop = "tolerance"
            break
    return KarcherResult(est, als, energies, changes, steps, stop, rejected, last_change)
