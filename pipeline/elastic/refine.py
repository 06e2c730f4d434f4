"""Gradient refinement of a warp on the psi = sqrt(phi') sphere (docs/design.md section 4, Lemmas 4 and 5).

The dynamic programme returns a warp whose slopes are restricted to the stencil's ratios b/a. This module
polishes it by a Riemannian L-BFGS descent on the unit sphere of square-root slopes, minimising the **exact
discrete** landmark energy (3.1), or the symmetric energy (2.6), that :mod:`pipeline.elastic.energy` evaluates.
The energy model (R1, R2, the smoothed model and the gradients) is :mod:`pipeline.elastic.refine_model`, the
optimiser :mod:`pipeline.elastic.refine_lbfgs`; this module runs the stages and picks the result.

Judging by the smoothed model
-----------------------------
``select="smoothed"`` picks the result among the start and the stages' results by the smoothed model's energy
instead of the exact one. Why: when c0 and c1 are samples of smooth motions, the exact discrete energy of their
piecewise-constant SRVs is the continuous energy plus an aliasing term that depends on where the warp's nodes
fall between q1's knots, and that term is the larger one near the optimum. Measured on retime(A o gamma, onto=A)
(tests/test_end_to_end.py, working grid of about 900 nodes, A spline-resampled): the exact energy of gamma^-1 is
0.32 (synthetic) / 0.40 (Bandai), of the DP warp 0.22 / 0.37 (warp 0.3 / 0.24 A frames off gamma^-1), of the
smoothed refinement's warp 0.31 / 0.39 (0.025 / 0.016 frames off); the smoothed energies are 0.020 / 0.012 at
gamma^-1, 0.17 / 0.29 at the DP warp and 0.017 / 0.011 at the refined warp. The exact energy thus prefers the DP's
knot-aligned path by a margin 15x the true residual, the smoothed one ranks the warps as their distance to
gamma^-1 does. The reported energies stay exact.

The exact model started from a DP warp usually stops at once ("line search"): the DP's path nodes lie exactly
on q1's knots, where the exact energy has kinks, so neither one-sided gradient gives descent. Use
``"smoothed+exact"`` to minimise the exact energy.

References
----------
M. Bauer, M. Eslitzbichler, M. Grasmair, Landmark-guided elastic shape analysis of human character motions,
Inverse Problems and Imaging 11(4), 2017 (Lemmas 4 and 5). W. Huang, K. A. Gallivan, P.-A. Absil, A Broyden
class of quasi-Newton methods for Riemannian optimization, SIAM J. Optim. 25(3), 2015 (Riemannian L-BFGS).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.timing import Stopwatch

from .energy import Landmarks
from .refine_lbfgs import _lbfgs
from .refine_model import _as_problem, _Problem, phi_from_psi, psi_from_phi

__all__ = ["DEFAULT_MIN_SLOPE", "RefineResult", "refine_warp"]

#: Default lower bound on the slope phi' = psi^2 kept by every step.
DEFAULT_MIN_SLOPE = 1e-3


@dataclass(frozen=True)
class RefineResult:
    """Outcome of :func:`refine_warp`.

    Attributes
    ----------
    phi : ndarray (n0,)
        Node values of the refined warp at c0's nodes (phi[0] = 0, phi[-1] = 1, strictly increasing).
    data, landmark, total : float
        Energy parts of the refined warp (``landmark`` includes the symmetric inverse term when symmetric).
    initial_data, initial_landmark, initial_total : float
        The same parts at the starting warp. ``total <= initial_total`` holds with ``select="exact"``.
    iterations : int
        Number of accepted L-BFGS steps.
    converged : bool
        True when the gradient-norm or energy-change tolerance was met (False: ``max_iter`` reached or the
        line search could not make progress above rounding level).
    reason : str
        Why the iteration stopped.
    grad_norm : float
        L2 norm of the Riemannian gradient at the result.
    seconds : float
        Wall time of the refinement.
    model_total, initial_model_total : float
        Total energy of the result and of the start in the energy that selected the result (equal to ``total``
        and ``initial_total`` with ``select="exact"``; the smoothed model's with ``select="smoothed"``).
    """

    phi: np.ndarray
    data: float
    landmark: float
    total: float
    initial_data: float
    initial_landmark: float
    initial_total: float
    iterations: int
    converged: bool
    reason: str
    grad_norm: float
    seconds: float
    model_total: float = float("nan")
    initial_model_total: float = float("nan")


def refine_warp(
    q0: np.ndarray,
    q1: np.ndarray,
    phi_init: np.ndarray,
    theta0: Landmarks = (),
    theta1: Landmarks = (),
    lam: float = 0.0,
    symmetric: bool = False,
    min_slope: float = DEFAULT_MIN_SLOPE,
    max_slope: float | None = None,
    max_iter: int = 300,
    memory: int = 30,
    gtol: float = 1e-9,
    ftol: float = 1e-15,
    rtol: float = 0.0,
    window: int = 0,
    model: str = "smoothed",
    select: str = "exact",
) -> RefineResult:
    """Refine a warp by Riemannian L-BFGS on the psi = sqrt(phi') sphere (docs/design.md section 4).

    Minimises the exact discrete energy E(phi) = ||q0 - q1 * phi||^2 + lam sum_i (phi(theta0_i) - theta1_i)^2
    (eq. 3.1), plus lam sum_i (phi^{-1}(theta1_i) - theta0_i)^2 when ``symmetric`` (section 2.6), over warps
    that are piecewise linear on c0's grid, starting from ``phi_init`` (normally the DP warp). The descent runs
    on the smoothed model (``model="smoothed"``, default), on the exact discrete energy (``"exact"``), or on
    the first and then the second (``"smoothed+exact"``); see the module docstring for why smoothed is the
    default. With ``select="exact"`` (default) the result is the warp of lowest **exact** energy among the start
    and the stages' results, so it never exceeds the start's; with ``select="smoothed"`` it is the one of lowest
    smoothed-model energy (see "Judging by the smoothed model" in the module docstring).

    Parameters
    ----------
    q0 : ndarray (n0-1, d)
        SRV of c0, piecewise constant on n0 uniform nodes.
    q1 : ndarray (n1-1, d)
        SRV of c1, piecewise constant on n1 uniform nodes.
    phi_init : ndarray (n0,)
        Starting warp node values, strictly increasing, phi[0] = 0, phi[-1] = 1.
    theta0, theta1 : array_like
        Landmarks in normalised time (same length).
    lam : float
        Landmark weight (from ``energy.landmark_lambda``).
    symmetric : bool
        Minimise the symmetric energy.
    min_slope, max_slope : float
        Every iterate keeps min_slope <= phi' <= max_slope (max_slope defaults to 1/min_slope). If phi_init
        itself lies outside, the bounds are widened to its slope range so that the start is feasible.
    max_iter : int
        Maximum number of L-BFGS steps per stage.
    memory : int
        Number of stored (s, y) pairs.
    gtol : float
        Stop a stage when ||grad||_L2 <= gtol (||q0||^2 + ||q1||^2).
    ftol : float
        Stop a stage when the energy decrease of a step is below ftol (||q0||^2 + ||q1||^2) three times in a row.
    rtol, window : float, int
        With ``window`` K > 0, stop a stage when its last K accepted steps together lowered the energy by at most
        rtol max(|E|, 1e-3 (||q0||^2 + ||q1||^2)) (reason ``"window"``); K = 0: off.
    model : {"smoothed", "exact", "smoothed+exact"}
        Energy the descent minimises (the reported energies are always exact).
    select : {"exact", "smoothed"}
        Energy that picks the result among the start and the stages' results. ``"smoothed"``: the result's
        ``total`` may then exceed ``initial_total`` (both stay exact); ``model_total`` and
        ``initial_model_total`` are the smoothed energies it was chosen by.

    Returns
    -------
    RefineResult
        Refined node values and exact energies; its total never exceeds the initial one.
    """
    clock = Stopwatch()
    if model not in ("smoothed", "exact", "smoothed+exact"):
        raise ValueError(f"model must be 'smoothed', 'exact' or 'smoothed+exact'; got {model!r}")
    if select not in ("exact", "smoothed"):
        raise ValueError(f"select must be 'exact' or 'smoothed'; got {select!r}")
    prob = _as_problem(q0, q1, theta0, theta1, lam, symmetric)
    phi0, psi, lo, hi = _start(prob, phi_init, min_slope, max_slope)
    h = prob.h0
    judge = _Judge(prob, select == "smoothed")
    d0, l0, j0 = judge(phi0)
    iterations = 0
    runs = []
    for stage in model.split("+"):
        run = _lbfgs(prob, psi, stage == "smoothed", lo, hi, max_iter, memory, gtol, ftol, rtol, window)
        iterations += run.iterations
        runs.append(run)
        psi = run.psi
    best_phi, best, best_j = phi0, (d0, l0), j0
    for r in runs:
        phi = phi_from_psi(r.psi)
        d, lm, jv = judge(phi)
        if jv <= best_j:
            best_phi, best, best_j = phi, (d, lm), jv
    by_model = judge.by_model
    last = runs[-1]
    return RefineResult(
        phi=best_phi,
        data=float(best[0]),
        landmark=float(best[1]),
        total=float(best[0] + best[1]),
        initial_data=float(d0),
        initial_landmark=float(l0),
        initial_total=float(d0 + l0),
        iterations=iterations,
        converged=last.converged,
        reason=last.reason,
        grad_norm=float(np.sqrt(h * np.dot(last.grad, last.grad))),
        seconds=clock.seconds,
        model_total=float(best_j) if by_model else float(best[0] + best[1]),
        initial_model_total=float(j0) if by_model else float(d0 + l0),
    )


def _start(prob: _Problem, phi_init: np.ndarray, min_slope: float,
           max_slope: float | None) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The checked start: its node values (ends exactly 0 and 1), its psi on the unit sphere, and the slope bounds
    (``max_slope`` None: 1 / min_slope), widened to the start's own slope range so that the start is feasible."""
    phi0 = np.array(phi_init, dtype=np.float64)
    if phi0.shape != (prob.n0,):
        raise ValueError(f"phi_init must have {prob.n0} node values; got shape {phi0.shape}")
    if not np.all(np.isfinite(phi0)):
        raise ValueError("phi_init must be finite")
    if np.any(np.diff(phi0) <= 0.0):
        raise ValueError("phi_init must be strictly increasing")
    if abs(phi0[0]) > 1e-9 or abs(phi0[-1] - 1.0) > 1e-9:
        raise ValueError(f"phi_init must run from 0 to 1; got {phi0[0]} .. {phi0[-1]}")
    if not (min_slope > 0):
        raise ValueError(f"min_slope must be > 0; got {min_slope}")
    if max_slope is None:
        max_slope = 1.0 / min_slope
    phi0[0], phi0[-1] = 0.0, 1.0
    psi = psi_from_phi(phi0)
    psi /= np.sqrt(prob.h0 * float(np.dot(psi, psi)))
    lo = min(float(min_slope), float(np.min(psi**2)))
    hi = max(float(max_slope), float(np.max(psi**2)))
    return phi0, psi, lo, hi


class _Judge:
    """Exact data and landmark energy of a warp, and the total of the energy that selects the result (the exact
    one, or the smoothed model's with ``by_model``)."""

    def __init__(self, prob: _Problem, by_model: bool) -> None:
        self.prob, self.by_model = prob, by_model

    def __call__(self, phi: np.ndarray) -> tuple[float, float, float]:
        d, lm, _ = self.prob.energy_parts(phi, want_grad=False)
        if self.by_model:
            ds, ls, _ = self.prob.energy_parts(phi, want_grad=False, smooth=True)
            return d, lm, ds + ls
        return d, lm, d + lm
