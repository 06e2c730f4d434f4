"""One entry point for matching two open curves: DP, then refinement, keep the better (docs/design.md section 4).

``align(q0, q1, theta0, theta1, landmark_weight, options)`` runs the exact stencil DP (:func:`dp.dp_warp`,
eqs. 5.1-5.3) on the landmark energy (3.1) or the symmetric energy (2.6), refines its warp on the
psi = sqrt(phi') sphere (:func:`refine.refine_warp`, Lemmas 4 and 5), recomputes both warps' energies with
:mod:`energy` (the independent merged-piece evaluation) and returns the warp of lower energy, recording which
one won: by default the exact energy, with ``AlignOptions.judge = "smoothed"`` the refinement's smoothed model
(for curves that sample smooth motions; see :class:`AlignOptions`). The landmark weight is scale free:
``lambda = landmark_weight (||q0||^2 + ||q1||^2) / 2`` (:func:`energy.landmark_lambda`).

Exact landmarks (``AlignOptions.exact_landmarks``, lambda = infinity): the DP passes through the landmark
nodes snapped to the grids (``dp_warp(exact=True)``, residuals up to half a frame). The refinement cannot
impose hard constraints on the sphere, so it minimises the penalty form with the very large weight
``EXACT_REFINE_WEIGHT`` instead, which pulls the residuals from the snapping error down to ~1e-9 (sub-frame
landmarks are then hit, not just their nearest nodes); both warps are compared in that penalised energy, and
the reported ``lam`` is that weight's lambda.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.timing import Stopwatch

from .dp import dp_warp
from .energy import (
    DEFAULT_LANDMARK_WEIGHT,
    EnergyParts,
    Landmarks,
    check_landmarks,
    check_srv_pair,
    inverse_landmark_residuals,
    landmark_energy,
    landmark_lambda,
    landmark_residuals,
    symmetric_energy,
)
from .refine import DEFAULT_MIN_SLOPE, RefineResult, refine_warp
from .refine_model import discrete_energy

__all__ = ["AlignOptions", "Alignment", "align", "EXACT_REFINE_WEIGHT"]

#: Landmark weight of the refinement's penalty in exact-landmark mode (lambda = infinity in the DP).
EXACT_REFINE_WEIGHT = 1e10


@dataclass(frozen=True)
class AlignOptions:
    """Settings of :func:`align`.

    Attributes
    ----------
    M : int
        DP stencil order (coprime moves 1 <= a, b <= M; 6 gives 23 moves).
    band : "auto" | int | None
        DP banding: "auto" (banded above 4e6 cells), a half-width (force banded) or None (full grid).
    refine : bool
        Run the gradient refinement after the DP.
    symmetric : bool
        Minimise the symmetric energy E_sym (section 2.6) instead of (3.1).
    exact_landmarks : bool
        lambda = infinity: the DP passes through the (snapped) landmarks; see the module docstring.
    min_slope, max_slope : float
        Slope bounds of the refinement's iterates (max_slope None: 1 / min_slope).
    max_iter : int
        Refinement steps per stage.
    memory : int
        L-BFGS memory.
    rtol, window : float, int
        The refinement's windowed stop (:func:`refine.refine_warp`; window 0: off).
    refine_model : str
        "smoothed" (default), "exact" or "smoothed+exact": the energy the refinement descends on (see
        :mod:`refine`).
    judge : str
        "exact" (default) or "smoothed": the energy that picks the winner of {DP, refined} (and the refinement's
        result among its stages). "smoothed" is the smoothed model of :mod:`refine` (q1 replaced by its C^1
        model q1s), the better estimate of the continuous energy when both curves sample smooth motions: the
        exact energy of piecewise-constant SRVs rewards warps that line up q1's jumps with q0's, by margins
        larger than the residual of the true warp (measurements in :mod:`refine`, "Judging by the smoothed
        model"). The reported energies stay exact either way.
    """

    M: int = 6
    band: str | int | None = "auto"
    refine: bool = True
    symmetric: bool = False
    exact_landmarks: bool = False
    min_slope: float = DEFAULT_MIN_SLOPE
    max_slope: float | None = None
    max_iter: int = 300
    memory: int = 30
    rtol: float = 0.0
    window: int = 0
    refine_model: str = "smoothed"
    judge: str = "exact"


@dataclass(frozen=True)
class Alignment:
    """Result of :func:`align`.

    Attributes
    ----------
    phi : ndarray (n0,)
        The returned warp's node values at c0's nodes (c0's time -> c1's time).
    energy : EnergyParts
        Energy of ``phi`` (data, landmark, total), recomputed with :mod:`energy`.
    dp_energy : EnergyParts
        Energy of the DP warp, recomputed the same way.
    refined_energy : EnergyParts or None
        Energy of the refined warp (None when ``options.refine`` is False).
    winner : str
        "dp" or "refined": which warp has the lower total energy (ties go to the DP).
    residuals : ndarray (K,)
        phi(theta0_i) - theta1_i, c1's normalised time (times n1 - 1: frames of c1).
    residuals_inverse : ndarray (K,)
        phi^{-1}(theta1_i) - theta0_i, c0's normalised time.
    lam : float
        The lambda used (energy.landmark_lambda of the weight; EXACT_REFINE_WEIGHT's in exact mode).
    dp_phi : ndarray (n0,)
        The DP warp (also when the refined one won).
    iterations : int
        Refinement steps (0 without refinement).
    refine_converged : bool or None
        Whether the refinement met its tolerance (None without refinement).
    banded : bool
        Whether the DP ran in banded mode.
    dp_seconds, refine_seconds, seconds : float
        Wall times of the DP, the refinement and the whole call.
    judge : str
        The energy that picked the winner ("exact" or "smoothed", from the options).
    dp_judged_total, refined_judged_total : float
        Total energies of the DP and the refined warp in that energy (NaN for the refined one without
        refinement).
    """

    phi: np.ndarray
    energy: EnergyParts
    dp_energy: EnergyParts
    refined_energy: EnergyParts | None
    winner: str
    residuals: np.ndarray
    residuals_inverse: np.ndarray
    lam: float
    dp_phi: np.ndarray
    iterations: int
    refine_converged: bool | None
    banded: bool
    dp_seconds: float
    refine_seconds: float
    seconds: float
    judge: str = "exact"
    dp_judged_total: float = float("nan")
    refined_judged_total: float = float("nan")


def align(
    q0: np.ndarray,
    q1: np.ndarray,
    theta0: Landmarks = (),
    theta1: Landmarks = (),
    landmark_weight: float = DEFAULT_LANDMARK_WEIGHT,
    options: AlignOptions | None = None,
) -> Alignment:
    """Optimal warp phi of c1 onto c0 for the landmark energy (3.1) or E_sym (2.6): DP, refinement, best of both.

    Parameters
    ----------
    q0 : ndarray (n0-1, d)
        SRV of c0 on its uniform grid t_k = k / (n0 - 1).
    q1 : ndarray (n1-1, d)
        SRV of c1 on its uniform grid.
    theta0, theta1 : array_like (K,)
        Matching landmarks in c0's and c1's normalised time (subframe allowed); K may be 0.
    landmark_weight : float
        Scale-free weight w, lambda = w (||q0||^2 + ||q1||^2) / 2 (ignored by the DP in exact mode).
    options : AlignOptions
        DP and refinement settings.

    Returns
    -------
    Alignment

    Raises
    ------
    ValueError
        NaN/inf, shapes or dimensions that do not match, landmark counts that differ or lie outside [0, 1], a
        negative weight, or a slope range the DP stencil cannot express.
    """
    clock = Stopwatch()
    opt = options if options is not None else AlignOptions()
    if opt.judge not in ("exact", "smoothed"):
        raise ValueError(f"judge must be 'exact' or 'smoothed'; got {opt.judge!r}")
    a, b = check_srv_pair(q0, q1)
    th0, th1 = check_landmarks(theta0, theta1)
    lam = _lambda(a, b, th0.size, landmark_weight, opt.exact_landmarks)

    def energy_of(phi: np.ndarray) -> EnergyParts:
        fn = symmetric_energy if opt.symmetric else landmark_energy
        return fn(a, b, phi, th0, th1, lam)

    dp = dp_warp(a, b, th0, th1, lam=0.0 if opt.exact_landmarks else lam, M=opt.M, symmetric=opt.symmetric,
                 exact=opt.exact_landmarks and th0.size > 0, band=opt.band)
    dp_phi = np.array(dp.phi, dtype=np.float64)
    dp_e = energy_of(dp_phi)
    phi, winner, energy = dp_phi, "dp", dp_e
    dp_judged = float(dp_e.total)
    refined_judged = float("nan")
    if opt.judge == "smoothed" and not opt.refine:
        dp_judged = discrete_energy(a, b, dp_phi, th0, th1, lam, opt.symmetric, smoothed=True)[2]
    refined_e: EnergyParts | None = None
    iterations, converged, refine_seconds = 0, None, 0.0
    if opt.refine:
        res = _refine(a, b, dp_phi, th0, th1, lam, opt)
        refine_seconds = res.seconds
        iterations, converged = res.iterations, res.converged
        refined_e = energy_of(res.phi)
        if opt.judge == "smoothed":
            # The refinement judged its start (the DP warp) in the same smoothed energy.
            dp_judged, refined_judged = float(res.initial_model_total), float(res.model_total)
        else:
            refined_judged = float(refined_e.total)
        if refined_judged < dp_judged:
            phi, winner, energy = res.phi, "refined", refined_e
    return Alignment(
        phi=phi,
        energy=energy,
        dp_energy=dp_e,
        refined_energy=refined_e,
        winner=winner,
        residuals=landmark_residuals(phi, th0, th1),
        residuals_inverse=inverse_landmark_residuals(phi, th0, th1),
        lam=lam,
        dp_phi=dp_phi,
        iterations=iterations,
        refine_converged=converged,
        banded=bool(dp.banded),
        dp_seconds=float(dp.seconds),
        refine_seconds=refine_seconds,
        seconds=clock.seconds,
        judge=opt.judge,
        dp_judged_total=dp_judged,
        refined_judged_total=refined_judged,
    )


def _lambda(a: np.ndarray, b: np.ndarray, n_landmarks: int, landmark_weight: float, exact: bool) -> float:
    """The landmark weight lambda of (3.1): 0 without landmarks, the refinement's stiff weight with exact
    landmarks, else from the scale-free weight (``energy.landmark_lambda``)."""
    w = float(landmark_weight)
    if not np.isfinite(w) or w < 0.0:
        raise ValueError(f"landmark_weight must be finite and >= 0; got {landmark_weight!r}")
    if n_landmarks == 0:
        return 0.0
    return landmark_lambda(a, b, EXACT_REFINE_WEIGHT if exact else w)


def _refine(a: np.ndarray, b: np.ndarray, dp_phi: np.ndarray, th0: np.ndarray, th1: np.ndarray, lam: float,
            opt: AlignOptions) -> RefineResult:
    """The refinement of the DP warp with the options' settings."""
    return refine_warp(a, b, dp_phi, th0, th1, lam, symmetric=opt.symmetric, min_slope=opt.min_slope,
                       max_slope=opt.max_slope, max_iter=opt.max_iter, memory=opt.memory, rtol=opt.rtol,
                       window=opt.window, model=opt.refine_model, select=opt.judge)
