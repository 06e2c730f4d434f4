"""Matching of closed curves with landmarks (docs/design.md section 4, "Closed curves", energy 3.2): the best start
shift and circle warp by the DP per admissible shift, polished on a smooth surrogate, judged by the closed
distance of :mod:`pipeline.elastic.closed_geodesic` (the manifold: :mod:`pipeline.elastic.closed_manifold`).

References
----------
M. Bauer, M. Eslitzbichler, M. Grasmair, "Landmark-guided elastic shape analysis of human character motions",
Inverse Problems and Imaging 11(4) (2017), energy (3.2).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .closed_geodesic import DEFAULT_STEPS, log_closed
from .closed_manifold import _as_q, closed_srv, l2_norm, shift_start
from .energy import Landmarks

if TYPE_CHECKING:  # the DP is imported where it runs: it loads numba (see _dp_at_shift)
    from .dp import DPResult

__all__ = [
    "ClosedMatch",
    "circle_warp_eval",
    "closed_energy",
    "match_closed",
    "reparametrize_closed",
]

# ----------------------------------------------------------------------------------------------------------
# Matching of closed curves with landmarks (energy 3.2)
# ----------------------------------------------------------------------------------------------------------


def _periodic_moments(c: np.ndarray) -> np.ndarray:
    """Second derivatives M (n, d) of the periodic cubic spline through c_j at u_j = j/n.

    The moment equations M_{j-1} + 4 M_j + M_{j+1} = 6 n^2 (c_{j+1} - 2 c_j + c_{j-1}) are circulant, so one
    FFT solves them (eigenvalues 4 + 2 cos(2 pi k / n) >= 2: always well conditioned).
    """
    n = c.shape[0]
    rhs = 6.0 * n * n * (np.roll(c, -1, axis=0) - 2.0 * c + np.roll(c, 1, axis=0))
    eig = 4.0 + 2.0 * np.cos(2.0 * np.pi * np.arange(n) / n)
    return np.real(np.fft.ifft(np.fft.fft(rhs, axis=0) / eig[:, None], axis=0))


def _eval_closed(
    c: np.ndarray, moments: np.ndarray | None, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Points and u-derivatives (m, d) of the closed curve through c at u_j = j/n, at parameters u (any real,
    read mod 1): the polygon if ``moments`` is None, else the periodic cubic spline with those moments."""
    n = c.shape[0]
    h = 1.0 / n
    x = np.mod(u, 1.0) * n
    j = np.minimum(np.floor(x).astype(np.int64), n - 1)
    f = (x - j)[:, None]
    j1 = (j + 1) % n
    a = 1.0 - f
    pts = a * c[j] + f * c[j1]
    der = (c[j1] - c[j]) * n
    if moments is not None:
        m0, m1 = moments[j], moments[j1]
        pts = pts + ((a**3 - a) * m0 + (f**3 - f) * m1) * (h * h / 6.0)
        der = der + ((1.0 - 3.0 * a * a) * m0 + (3.0 * f * f - 1.0) * m1) * (h / 6.0)
    return pts, der


def _wrap(x: np.ndarray) -> np.ndarray:
    """Signed distance on the circle R/Z: x wrapped into [-1/2, 1/2)."""
    return np.mod(np.asarray(x, dtype=np.float64) + 0.5, 1.0) - 0.5


def circle_warp_eval(phi: np.ndarray, t: np.ndarray) -> np.ndarray:
    """phi(t) for a circle map given by unwrapped node values phi (n+1,) at t_k = k/n (phi[-1] = phi[0] + 1),
    linear between nodes; t is read mod 1 and the result is not wrapped."""
    p = np.asarray(phi, dtype=np.float64)
    n = p.shape[0] - 1
    tt = np.mod(np.asarray(t, dtype=np.float64), 1.0)
    return np.interp(tt, np.arange(n + 1) / n, p)


def reparametrize_closed(c1: np.ndarray, phi: np.ndarray, interpolation: str = "cubic") -> np.ndarray:
    """Samples (n, d) of c1 o phi at t_k = k/n, k < n, for a circle map phi given by n+1 unwrapped node values.

    ``interpolation`` says what curve the samples c1 stand for: "cubic" the periodic cubic spline through them
    (the samples of a smooth curve; c1 o phi is then exact to O(h^4)), "linear" the polygon. On the polygon,
    re-sampling at warped times cuts its corners by O(h^2) amounts that vary from sample to sample, which leaves
    an O(h) floor on the SRV distance between a curve and a reparametrised copy (measured: 1.8e-3 ||q0|| at
    n = 256 for a moderately curved shape and warp slopes 0.6 .. 1.4, against 4e-7 with "cubic").
    """
    pts1 = _as_q(c1)
    p = np.asarray(phi, dtype=np.float64)
    moments = _moments_for(pts1, interpolation)
    out, _ = _eval_closed(pts1, moments, p[:-1])
    return out


def _moments_for(c: np.ndarray, interpolation: str) -> np.ndarray | None:
    if interpolation == "cubic":
        if c.shape[0] < 3:
            raise ValueError("cubic interpolation needs at least 3 samples")
        return _periodic_moments(c)
    if interpolation == "linear":
        return None
    raise ValueError(f"interpolation must be 'cubic' or 'linear', got {interpolation!r}")


def _resample_closed(c: np.ndarray, n: int, interpolation: str) -> np.ndarray:
    """n samples at u_k = k/n of the closed curve through c (the curve's own normalised time, not arc length)."""
    pts, _ = _eval_closed(c, _moments_for(c, interpolation), np.arange(n) / n)
    return pts


class _Surrogate:
    """The point-based surrogate on c0's grid, E(sigma, x) = ||q0 - Q(phi)||^2 + lam sum_i wrap(phi(theta0_i) -
    theta1_i)^2, with phi_k = sigma + S_k / S, S_k = sum_{j<k} x_j^2 (so phi is increasing for every x) and
    Q(phi) the closed SRV of the samples c1(phi_k). Value and exact gradient (chain rule through the SRV)."""

    def __init__(self, q0: np.ndarray, c1: np.ndarray, moments: np.ndarray | None, theta0: np.ndarray,
                 theta1: np.ndarray, lam: float) -> None:
        self.q0 = q0
        self.n = q0.shape[0]
        self.c1 = c1
        self.moments = moments
        self.theta0 = np.asarray(theta0, dtype=np.float64)
        self.theta1 = np.asarray(theta1, dtype=np.float64)
        self.lam = float(lam)
        kk = np.floor(self.theta0 * self.n).astype(np.int64)
        self.lm_k = np.minimum(kk, self.n - 1)
        self.lm_f = self.theta0 * self.n - self.lm_k

    def phi(self, params: np.ndarray) -> np.ndarray:
        x2 = params[1:] ** 2
        s = np.concatenate([[0.0], np.cumsum(x2)])
        result: np.ndarray = params[0] + s / s[-1]
        return result

    def __call__(self, params: np.ndarray) -> tuple[float, np.ndarray]:
        n = self.n
        sigma, x = params[0], params[1:]
        x2 = x * x
        s_k = np.concatenate([[0.0], np.cumsum(x2)])
        total = s_k[-1]
        phi = sigma + s_k / total
        pts, der = _eval_closed(self.c1, self.moments, phi[:-1])
        w = (np.roll(pts, -1, axis=0) - pts) * n
        speed = np.maximum(np.linalg.norm(w, axis=1), 1e-300)
        root = np.sqrt(speed)
        qq = w / root[:, None]
        diff = self.q0 - qq
        data = float(np.sum(diff * diff)) / n
        g_q = -2.0 * diff / n
        unit = w / speed[:, None]
        g_w = (g_q - 0.5 * unit * np.sum(unit * g_q, axis=1)[:, None]) / root[:, None]
        g_pts = n * (np.roll(g_w, 1, axis=0) - g_w)
        g_phi = np.zeros(n + 1)
        g_phi[:-1] = np.sum(g_pts * der, axis=1)
        landmark = 0.0
        if self.theta0.size:
            k, f = self.lm_k, self.lm_f
            r = _wrap(phi[k] + f * (phi[k + 1] - phi[k]) - self.theta1)
            landmark = self.lam * float(np.sum(r * r))
            np.add.at(g_phi, k, 2.0 * self.lam * r * (1.0 - f))
            np.add.at(g_phi, k + 1, 2.0 * self.lam * r * f)
        grad = np.empty_like(params)
        grad[0] = np.sum(g_phi)
        tail = np.cumsum(g_phi[::-1])[::-1]  # tail[j] = sum_{k >= j} g_phi_k
        mean = np.sum(g_phi * s_k) / total
        grad[1:] = 2.0 * x / total * (tail[1:] - mean)
        return data + landmark, grad


def _lbfgs(fun: Callable[[np.ndarray], tuple[float, np.ndarray]], x0: np.ndarray, max_iter: int, memory: int = 20,
           rel_ftol: float = 1e-14) -> tuple[np.ndarray, float]:
    """Minimise fun (value, gradient) by L-BFGS with Armijo backtracking (a small numpy implementation)."""
    x = x0.copy()
    f, g = fun(x)
    s_hist: list[np.ndarray] = []
    y_hist: list[np.ndarray] = []
    for _ in range(max_iter):
        d = -g
        if y_hist:
            q = g.copy()
            coeffs = []
            for s, y in zip(reversed(s_hist), reversed(y_hist), strict=True):
                rho = 1.0 / float(y @ s)
                a = rho * float(s @ q)
                q -= a * y
                coeffs.append((rho, a))
            q *= float(s_hist[-1] @ y_hist[-1]) / float(y_hist[-1] @ y_hist[-1])
            for (s, y), (rho, a) in zip(zip(s_hist, y_hist, strict=True), reversed(coeffs), strict=True):
                q += s * (a - rho * float(y @ q))
            d = -q
        slope = float(g @ d)
        if slope >= 0.0:  # not a descent direction: restart from the gradient
            s_hist.clear()
            y_hist.clear()
            d = -g
            slope = float(g @ d)
        step = 1.0 if y_hist else 1e-3 * max(float(np.linalg.norm(x)), 1e-3) / max(float(np.linalg.norm(g)), 1e-300)
        accepted = False
        while step > 1e-16:
            xn = x + step * d
            fn, gn = fun(xn)
            if np.isfinite(fn) and fn <= f + 1e-4 * step * slope:
                accepted = True
                break
            step *= 0.5
        if not accepted:
            break
        s_vec, y_vec = xn - x, gn - g
        if float(s_vec @ y_vec) > 1e-12 * float(np.linalg.norm(s_vec)) * float(np.linalg.norm(y_vec)):
            s_hist.append(s_vec)
            y_hist.append(y_vec)
            if len(s_hist) > memory:
                s_hist.pop(0)
                y_hist.pop(0)
        decrease = f - fn
        x, f, g = xn, fn, gn
        if decrease <= rel_ftol * max(abs(f), 1e-300):
            break
    return x, f


@dataclass(frozen=True)
class ClosedMatch:
    """Result of :func:`match_closed`.

    Attributes
    ----------
    phi : (n0 + 1,) the circle map at c0's nodes t_k = k/n0, unwrapped: phi[0] = start in [0, 1) is c1's time
        matched to c0's start point, phi increasing, phi[-1] = phi[0] + 1. Read c1's time as phi mod 1.
    start : phi[0].
    q0 : (n0, d) closed SRV of c0.
    q1_matched : (n0, d) closed SRV of c1 o phi (samples c1(phi(t_k)), see :func:`reparametrize_closed`).
    log : (n0, d) Log_{q0}(q1 o phi).
    distance : ||Log_{q0}(q1 o phi)||, the closed (geodesic) distance after matching.
    data, landmark, energy : the parts of energy (3.2): distance^2, lam sum dist_{S^1}(phi(theta0_i), theta1_i)^2,
        and their sum.
    surrogate : the L2 surrogate ||q0 - q1 o phi||^2 plus the landmark term, the functional that was minimised.
    residuals : (K,) signed circular landmark residuals phi(theta0_i) - theta1_i in [-1/2, 1/2) (c1's time).
    lam : the landmark weight lambda used.
    shift : the integer start-point shift (sample of c1) the DP ran from.
    dp_energy : the DP energy (L2 surrogate with the exact piecewise-constant action) at that shift.
    refined : whether the continuous refinement (start point and warp) was run.
    """

    phi: np.ndarray
    start: float
    q0: np.ndarray
    q1_matched: np.ndarray
    log: np.ndarray
    distance: float
    data: float
    landmark: float
    energy: float
    surrogate: float
    residuals: np.ndarray
    lam: float
    shift: int
    dp_energy: float
    refined: bool


def _admissible_shifts(n1: int, theta0: np.ndarray, theta1: np.ndarray) -> np.ndarray:
    """Integer start shifts s (sigma = s/n1) for which the landmarks, unrolled into the shifted frame
    theta1' = (theta1 - sigma) mod 1, increase in the order of theta0: only then can an increasing warp with
    phi(0) = 0 in that frame (an orientation-preserving circle map) meet them all."""
    shifts = np.arange(n1)
    if theta0.size == 0:
        return shifts
    order = np.argsort(theta0, kind="stable")
    t1 = np.mod(theta1[order][None, :] - shifts[:, None] / n1, 1.0)
    ok = np.all(np.diff(t1, axis=1) > 0.0, axis=1) if theta0.size > 1 else np.ones(n1, dtype=bool)
    # a landmark at theta0 = 0 must sit at the start of the shifted frame, not at its end
    return shifts[ok]


def _dp_at_shift(q0: np.ndarray, q1: np.ndarray, s: int, theta0: np.ndarray, theta1: np.ndarray, lam: float,
                 M: int) -> DPResult:
    from pipeline.elastic.dp import dp_warp  # numba kernel: import lazily so closed.py loads without compiling

    n1 = q1.shape[0]
    t1 = np.mod(theta1 - s / n1, 1.0)
    return dp_warp(q0, shift_start(q1, s), theta0, t1, lam=lam, M=M)


def _check_landmarks(theta0: Landmarks, theta1: Landmarks) -> tuple[np.ndarray, np.ndarray]:
    t0 = np.array(theta0, dtype=np.float64, copy=True).reshape(-1)
    t1 = np.array(theta1, dtype=np.float64, copy=True).reshape(-1)
    if t0.shape != t1.shape:
        raise ValueError(f"theta0 and theta1 must have the same length, got {t0.size} and {t1.size}")
    if not (np.all(np.isfinite(t0)) and np.all(np.isfinite(t1))):
        raise ValueError("landmarks contain NaN or inf")
    return np.mod(t0, 1.0), np.mod(t1, 1.0)


def closed_energy(
    c0: np.ndarray,
    c1: np.ndarray,
    phi: np.ndarray,
    theta0: Landmarks = (),
    theta1: Landmarks = (),
    lam: float = 0.0,
    interpolation: str = "cubic",
    n_steps: int = DEFAULT_STEPS,
    rel_tol: float = 1e-8,
) -> tuple[float, float, np.ndarray, np.ndarray]:
    """Energy (3.2) of a circle map: ||Log_{q0}(q1 o phi)||^2 + lam sum_i dist_{S^1}(phi(theta0_i), theta1_i)^2.

    Returns
    -------
    (data, landmark, log, q1_matched): the two parts, the Log vector and the SRV of c1 o phi on c0's grid.
    """
    pts0 = _as_q(c0)
    t0, t1 = _check_landmarks(theta0, theta1)
    q0 = closed_srv(pts0)
    q1m = closed_srv(reparametrize_closed(c1, phi, interpolation))
    v = log_closed(q0, q1m, n_steps=n_steps, rel_tol=rel_tol)
    data = l2_norm(v) ** 2
    r = _wrap(circle_warp_eval(phi, t0) - t1) if t0.size else np.zeros(0)
    return data, float(lam) * float(np.sum(r * r)), v, q1m


def match_closed(
    c0: np.ndarray,
    c1: np.ndarray,
    theta0: Landmarks = (),
    theta1: Landmarks = (),
    landmark_weight: float | None = None,
    M: int = 6,
    coarse_n: int = 64,
    refine: bool = True,
    interpolation: str = "cubic",
    max_refine_iter: int = 500,
    n_steps: int = DEFAULT_STEPS,
    rel_tol: float = 1e-8,
) -> ClosedMatch:
    """Match two closed curves with landmarks: start point, warp, and the energy (3.2) (docs/design.md section 4).

    Steps (all on c0's grid of n0 samples; c1 may have another count n1):

    1. Start point. For every admissible cyclic shift of c1 (see below) the open DP (:func:`dp_warp`) on the
       unrolled circle minimises the L2 surrogate ||q0 - q1 * phi||^2 plus lam sum (phi(theta0_i) - theta1_i')^2,
       with the landmarks of c1 unrolled into the shifted frame, theta1' = (theta1 - shift/n1) mod 1. Only
       shifts that keep theta1' increasing in the order of theta0 are admissible (no orientation-preserving
       circle map meets the landmarks otherwise); for them the linear residual in the frame is the circular
       one. The search runs at ``coarse_n`` samples over all shifts, then at full resolution over the shifts
       within one coarse cell of the best.
    2. Refinement (``refine``): start point sigma and warp are optimised continuously (L-BFGS, exact gradient)
       on the point-based surrogate ||q0 - Q(c1 o phi)||^2 + lam sum wrap(phi(theta0_i) - theta1_i)^2, where
       Q(c1 o phi) is the SRV of the samples c1(phi(t_k)) (the curve through c1's samples given by
       ``interpolation``; see :func:`reparametrize_closed`). The DP warp is the starting point; the refined map
       is kept only if its surrogate is lower.
    3. Reported energy (3.2): ||Log_{q0}(q1 o phi)||^2 + lam sum dist_{S^1}(phi(theta0_i), theta1_i)^2, with
       the shooting Log.

    Parameters
    ----------
    c0, c1 : (n0, d), (n1, d) samples of closed curves at their own normalised times k/n (not repeated at the end).
    theta0, theta1 : (K,) landmark times on the circles (read mod 1), theta0 on c0 and theta1 on c1.
    landmark_weight : w in lam = w (||q0||^2 + ||q1||^2)/2; default ``energy.DEFAULT_LANDMARK_WEIGHT``.
    M : DP stencil size.
    coarse_n : samples of the coarse start-point search (skipped when n0 <= coarse_n).
    refine : run step 2.
    interpolation : "cubic" or "linear", how c1 is evaluated between its samples in steps 2 and 3.
    max_refine_iter : L-BFGS iterations.
    n_steps, rel_tol : RATTLE steps and tolerance of the Log in step 3.

    Raises
    ------
    ValueError if the landmarks' cyclic orders on the two curves differ, or bad shapes.
    """
    from pipeline.elastic.energy import DEFAULT_LANDMARK_WEIGHT, landmark_lambda

    pts0, pts1 = _as_q(c0), _as_q(c1)
    if pts0.shape[1] != pts1.shape[1]:
        raise ValueError(f"c0 and c1 have different dimensions: {pts0.shape[1]} and {pts1.shape[1]}")
    t0, t1 = _check_landmarks(theta0, theta1)
    weight = DEFAULT_LANDMARK_WEIGHT if landmark_weight is None else float(landmark_weight)
    n0, n1 = pts0.shape[0], pts1.shape[0]
    q0, q1 = closed_srv(pts0), closed_srv(pts1)
    lam = landmark_lambda(q0, q1, weight) if t0.size else 0.0

    fine_shifts = _admissible_shifts(n1, t0, t1)
    if fine_shifts.size == 0:
        raise ValueError("the landmarks are in different cyclic orders on the two curves: no circle map meets them")
    if n0 > coarse_n or n1 > coarse_n:
        fine_shifts = _near_the_coarse_best(pts0, pts1, fine_shifts, t0, t1, weight, M, int(coarse_n), interpolation)
    results = [(_dp_at_shift(q0, q1, int(s), t0, t1, lam, M), int(s)) for s in fine_shifts]
    dp_best, shift = min(results, key=lambda r: r[0].energy)
    phi = shift / n1 + np.asarray(dp_best.phi, dtype=np.float64)
    phi[0], phi[-1] = shift / n1, shift / n1 + 1.0
    phi, surrogate, refined = _refine_circle_map(q0, pts1, phi, t0, t1, lam, interpolation,
                                                 max_refine_iter if refine else None)
    # canonical form: start in [0, 1)
    phi = phi - np.floor(phi[0])
    data, landmark, v, q1m = closed_energy(
        pts0, pts1, phi, t0, t1, lam, interpolation=interpolation, n_steps=n_steps, rel_tol=rel_tol
    )
    resid = _wrap(circle_warp_eval(phi, t0) - t1) if t0.size else np.zeros(0)
    return ClosedMatch(
        phi=phi,
        start=float(phi[0]),
        q0=q0,
        q1_matched=q1m,
        log=v,
        distance=float(np.sqrt(data)),
        data=data,
        landmark=landmark,
        energy=data + landmark,
        surrogate=float(surrogate),
        residuals=resid,
        lam=float(lam),
        shift=shift,
        dp_energy=float(dp_best.energy),
        refined=refined,
    )


def _near_the_coarse_best(pts0: np.ndarray, pts1: np.ndarray, fine_shifts: np.ndarray, t0: np.ndarray,
                          t1: np.ndarray, weight: float, M: int, nc: int, interpolation: str) -> np.ndarray:
    """Step 1's coarse search (:func:`match_closed`): the admissible full-resolution shifts within one coarse cell
    of the best shift at ``nc`` samples (all of them when no coarse shift is admissible or none is near)."""
    from pipeline.elastic.energy import landmark_lambda

    n1 = pts1.shape[0]
    qc0 = closed_srv(_resample_closed(pts0, nc, interpolation))
    qc1 = closed_srv(_resample_closed(pts1, nc, interpolation))
    lam_c = landmark_lambda(qc0, qc1, weight) if t0.size else 0.0
    coarse = [(_dp_at_shift(qc0, qc1, s, t0, t1, lam_c, M).energy, s) for s in _admissible_shifts(nc, t0, t1)]
    if not coarse:
        return fine_shifts
    best_c = min(coarse)[1]
    centre = best_c * n1 / nc
    radius = n1 / nc + 1.0
    dist = np.abs(_wrap((fine_shifts - centre) / n1)) * n1
    near = fine_shifts[dist <= radius]
    return near if near.size else fine_shifts


def _refine_circle_map(q0: np.ndarray, pts1: np.ndarray, phi: np.ndarray, t0: np.ndarray, t1: np.ndarray,
                       lam: float, interpolation: str, max_iter: int | None) -> tuple[np.ndarray, float, bool]:
    """Step 2 of :func:`match_closed` (``max_iter`` None: skipped): (phi, its surrogate energy, refined?), the
    refined map kept only where its surrogate is below the DP map's."""
    sur = _Surrogate(q0, pts1, _moments_for(pts1, interpolation), t0, t1, lam)
    x0 = np.concatenate([[phi[0]], np.sqrt(np.maximum(np.diff(phi), 0.0))])
    f_dp, _ = sur(x0)
    if max_iter is not None:
        x_opt, f_opt = _lbfgs(sur, x0, max_iter=max_iter)
        if f_opt < f_dp:
            return sur.phi(x_opt), f_opt, True
    return phi, f_dp, False
