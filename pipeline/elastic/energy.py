"""Landmark energies of a warp (docs/design.md section 4: eq. 3.1 and the symmetric energy of section 2.6).

Conventions: ``q0`` (n0-1, d) and ``q1`` (n1-1, d) are SRVs on uniform grids (``k/(n0-1)``, ``k/(n1-1)``). A warp
``phi`` is given by its node values ``phi (n0,)`` at c0's nodes ``t_k = k/(n0-1)`` (so ``len(phi) = len(q0) + 1``),
strictly increasing from ``phi[0] = 0`` to ``phi[-1] = 1``, piecewise linear in between; it maps c0's time to
c1's time. Landmarks ``theta0_i`` (c0's time) and ``theta1_i`` (c1's time) are in ``[0, 1]``, subframe allowed.

    E(phi)     = ||q0 - q1 * phi||^2 + lambda sum_i (phi(theta0_i) - theta1_i)^2                      (3.1)
    E_sym(phi) = E(phi) + lambda sum_i (phi^{-1}(theta1_i) - theta0_i)^2                              (2.6)

The data term is computed exactly on the merged pieces of c0's grid and the preimages of c1's grid (via
:func:`pipeline.elastic.curves.act`), ``phi(theta0)`` by linear interpolation of the node values, and
``phi^{-1}(theta1)`` exactly (the inverse of the piecewise-linear phi, again linear interpolation).

Weight: ``lambda = landmark_weight * (||q0||^2 + ||q1||^2) / 2`` (scale free: ``||q||^2`` is the curve's length).

Public API
----------
DEFAULT_LANDMARK_WEIGHT = 1e5
EnergyParts(data, landmark, total)
landmark_lambda(q0, q1, landmark_weight=DEFAULT_LANDMARK_WEIGHT) -> float
data_energy(q0, q1, phi) -> float
landmark_residuals(phi, theta0, theta1) -> (K,)          ``phi(theta0_i) - theta1_i`` (c1's normalised time)
inverse_landmark_residuals(phi, theta0, theta1) -> (K,)  ``phi^{-1}(theta1_i) - theta0_i`` (c0's time)
landmark_energy(q0, q1, phi, theta0, theta1, lam) -> EnergyParts
symmetric_energy(q0, q1, phi, theta0, theta1, lam) -> EnergyParts   (``landmark`` holds both sums)

Every input is validated (NaN/inf, shapes, dimensions, phi's monotonicity and endpoints, landmark range and
counts) with a ValueError naming the problem, and never modified.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from .curves import act
from .grids import _as_values, pieces, uniform_knots

__all__ = [
    "DEFAULT_LANDMARK_WEIGHT",
    "EnergyParts",
    "data_energy",
    "inverse_landmark_residuals",
    "landmark_energy",
    "landmark_lambda",
    "landmark_residuals",
    "symmetric_energy",
]

#: Default ``landmark_weight`` w in ``lambda = w (||q0||^2 + ||q1||^2) / 2``.
#:
#: A landmark residual eps (normalised time) costs ``w * eps^2 * Lbar`` with Lbar the mean curve length
#: ``(||q0||^2 + ||q1||^2)/2``. With w = 1e5 a one-frame miss at n = 1000 (eps = 1e-3) costs 0.1 Lbar, and the
#: data term can never change by more than ``(||q0|| + ||q1||)^2 <= 4 Lbar`` (``||q1 * phi|| = ||q1||``), so at
#: the global minimum ``sum_i eps_i^2 <= 4 / w`` whenever an admissible warp through all landmarks exists (the
#: same bound holds for the symmetric energy with both residual sums): for w = 1e5 every residual is below
#: 2/sqrt(w) = 6.3e-3 (6.3 frames at n = 1000) even in the worst case. Typically the residual is much smaller:
#: it is the data term's local pull F (the derivative of the data term with respect to phi(theta0)) divided by
#: 2 lambda, eps ~ F / (2 w Lbar), i.e. below one frame at n = 1000 while F stays under 200 Lbar. (That F/Lbar
#: is modest on gait curves is an estimate, not measured here; the landmark-weight sweep in the benchmark is
#: the place to confirm it.) Larger weights (1e6) tighten the worst case to 2 frames but make the refinement's
#: problem stiffer (L-BFGS conditioning grows with lambda); smaller ones (1e4, worst case 20 frames) let strong
#: features pull landmarks visibly. The exact mode (lambda = infinity) is the DP's business, not this constant's.
DEFAULT_LANDMARK_WEIGHT: float = 1e5

_END_ATOL = 1e-12  # phi[0] and phi[-1] within this of 0 and 1 are accepted (and snapped on a copy)


class EnergyParts(NamedTuple):
    """Parts of a landmark energy: ``total = data + landmark``.

    For :func:`symmetric_energy`, ``landmark`` is the sum of the forward and the inverse landmark terms.
    """

    data: float
    landmark: float
    total: float


# ---------------------------------------------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------------------------------------------


def check_srv_pair(q0: np.ndarray, q1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Copies of two SRVs as finite float64 (segments, d) arrays of equal d, or a ValueError saying what is wrong."""
    a = _as_values(q0, name="q0")
    b = _as_values(q1, name="q1")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"q0 and q1 have different dimensions: {a.shape[1]} and {b.shape[1]}")
    return a, b


def _check_phi(phi: np.ndarray, n_nodes: int | None = None) -> np.ndarray:
    p = np.array(phi, dtype=np.float64, copy=True)
    if p.ndim != 1 or p.shape[0] < 2:
        raise ValueError(f"phi must be a 1-D array of at least 2 node values; got shape {p.shape}")
    if n_nodes is not None and p.shape[0] != n_nodes:
        raise ValueError(
            f"phi must have len(q0) + 1 = {n_nodes} node values (one per node of c0); got {p.shape[0]}"
        )
    if not np.all(np.isfinite(p)):
        raise ValueError("phi contains NaN or inf")
    if abs(p[0]) > _END_ATOL or abs(p[-1] - 1.0) > _END_ATOL:
        raise ValueError(f"phi must run from 0 to 1; got phi[0]={p[0]!r}, phi[-1]={p[-1]!r}")
    p[0], p[-1] = 0.0, 1.0
    steps = np.diff(p)
    if np.any(steps <= 0.0):
        k = int(np.flatnonzero(steps <= 0.0)[0])
        raise ValueError(f"phi must be strictly increasing; phi[{k + 1}]={p[k + 1]!r} <= phi[{k}]={p[k]!r}")
    return p


#: Landmark times as the public functions take them: any 1-D sequence of floats (converted, never modified).
Landmarks = Sequence[float] | np.ndarray


def check_landmarks(theta0: Landmarks, theta1: Landmarks) -> tuple[np.ndarray, np.ndarray]:
    """Copies of two landmark lists as 1-D float64 arrays in [0, 1] of equal length, or a ValueError."""
    out = []
    for name, th in (("theta0", theta0), ("theta1", theta1)):
        a = np.array(th, dtype=np.float64, copy=True)
        if a.ndim == 0:
            a = a.reshape(1)
        if a.ndim != 1:
            raise ValueError(f"{name} must be 1-D; got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} contains NaN or inf")
        if np.any(a < 0.0) or np.any(a > 1.0):
            raise ValueError(f"{name} must lie in [0, 1] (normalised time); got min {a.min()!r}, max {a.max()!r}")
        out.append(a)
    if out[0].shape[0] != out[1].shape[0]:
        raise ValueError(f"theta0 and theta1 must have equal counts; got {out[0].shape[0]} and {out[1].shape[0]}")
    return out[0], out[1]


def _check_lam(lam: float) -> float:
    x = float(lam)
    if not np.isfinite(x) or x < 0.0:
        raise ValueError(f"lam must be finite and >= 0; got {lam!r}")
    return x


# ---------------------------------------------------------------------------------------------------------------
# energies
# ---------------------------------------------------------------------------------------------------------------


def landmark_lambda(
    q0: np.ndarray, q1: np.ndarray, landmark_weight: float = DEFAULT_LANDMARK_WEIGHT
) -> float:
    """``lambda = landmark_weight * (||q0||^2 + ||q1||^2) / 2`` with both SRVs on uniform grids (section 4)."""
    a, b = check_srv_pair(q0, q1)
    w = float(landmark_weight)
    if not np.isfinite(w) or w < 0.0:
        raise ValueError(f"landmark_weight must be finite and >= 0; got {landmark_weight!r}")
    na = float(np.sum(a * a)) / a.shape[0]  # uniform grid: h = 1/m for every segment
    nb = float(np.sum(b * b)) / b.shape[0]
    result: float = w * 0.5 * (na + nb)
    return result


def data_energy(q0: np.ndarray, q1: np.ndarray, phi: np.ndarray) -> float:
    """``||q0 - q1 * phi||^2``, exact on the merged pieces (q0, q1 uniform; phi node values at c0's nodes)."""
    a, b = check_srv_pair(q0, q1)
    p = _check_phi(phi, a.shape[0] + 1)
    return _data(a, b, p)


def _data(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> float:
    t0 = uniform_knots(a.shape[0])
    kw, vw = act(b, uniform_knots(b.shape[0]), t0, p)
    _, lengths, (i0, iw) = pieces(t0, kw)
    diff = a[i0] - vw[iw]
    return float(np.sum(lengths * np.einsum("ij,ij->i", diff, diff)))


def _forward_res(p: np.ndarray, th0: np.ndarray, th1: np.ndarray) -> np.ndarray:
    result: np.ndarray = np.interp(th0, uniform_knots(p.shape[0] - 1), p) - th1
    return result


def _inverse_res(p: np.ndarray, th0: np.ndarray, th1: np.ndarray) -> np.ndarray:
    result: np.ndarray = np.interp(th1, p, uniform_knots(p.shape[0] - 1)) - th0
    return result


def landmark_residuals(phi: np.ndarray, theta0: np.ndarray, theta1: np.ndarray) -> np.ndarray:
    """``phi(theta0_i) - theta1_i`` in c1's normalised time (multiply by ``n1 - 1`` for frames of c1).

    ``phi(theta0_i)`` is the linear interpolation of the node values ``phi`` at ``t_k = k/(len(phi)-1)``.
    """
    p = _check_phi(phi)
    th0, th1 = check_landmarks(theta0, theta1)
    return _forward_res(p, th0, th1)


def inverse_landmark_residuals(phi: np.ndarray, theta0: np.ndarray, theta1: np.ndarray) -> np.ndarray:
    """``phi^{-1}(theta1_i) - theta0_i`` in c0's normalised time (exact inverse of the piecewise-linear phi)."""
    p = _check_phi(phi)
    th0, th1 = check_landmarks(theta0, theta1)
    return _inverse_res(p, th0, th1)


def landmark_energy(
    q0: np.ndarray,
    q1: np.ndarray,
    phi: np.ndarray,
    theta0: np.ndarray,
    theta1: np.ndarray,
    lam: float,
) -> EnergyParts:
    """Landmark energy (eq. 3.1): ``||q0 - q1 * phi||^2 + lam sum_i (phi(theta0_i) - theta1_i)^2``.

    Parameters
    ----------
    q0 : (n0-1, d) SRV of c0 on its uniform grid.
    q1 : (n1-1, d) SRV of c1 on its uniform grid.
    phi : (n0,) node values of the warp at c0's nodes ``k/(n0-1)``; strictly increasing, 0 to 1.
    theta0, theta1 : (K,) landmarks in [0, 1] (c0's and c1's normalised time), K may be 0.
    lam : float >= 0, e.g. from :func:`landmark_lambda`.
    """
    a, b = check_srv_pair(q0, q1)
    p = _check_phi(phi, a.shape[0] + 1)
    th0, th1 = check_landmarks(theta0, theta1)
    lam_f = _check_lam(lam)
    data = _data(a, b, p)
    res = _forward_res(p, th0, th1)
    lm = lam_f * float(np.sum(res * res))
    return EnergyParts(data, lm, data + lm)


def symmetric_energy(
    q0: np.ndarray,
    q1: np.ndarray,
    phi: np.ndarray,
    theta0: np.ndarray,
    theta1: np.ndarray,
    lam: float,
) -> EnergyParts:
    """Symmetric landmark energy (section 2.6): eq. 3.1 plus ``lam sum_i (phi^{-1}(theta1_i) - theta0_i)^2``.

    Same parameters as :func:`landmark_energy`; ``landmark`` is the sum of both landmark terms.
    """
    a, b = check_srv_pair(q0, q1)
    p = _check_phi(phi, a.shape[0] + 1)
    th0, th1 = check_landmarks(theta0, theta1)
    lam_f = _check_lam(lam)
    data = _data(a, b, p)
    fwd = _forward_res(p, th0, th1)
    inv = _inverse_res(p, th0, th1)
    lm = lam_f * (float(np.sum(fwd * fwd)) + float(np.sum(inv * inv)))
    return EnergyParts(data, lm, data + lm)
