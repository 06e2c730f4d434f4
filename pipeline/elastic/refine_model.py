"""The refinement's energy model on the psi = sqrt(phi') sphere (docs/design.md section 4, Lemmas 4 and 5): the exact
discrete energy (3.1) / (2.6) of a warp in the antiderivative form (R2), the smoothed model, and their gradients.
The optimiser is :mod:`pipeline.elastic.refine_lbfgs`, the stage :mod:`pipeline.elastic.refine`.

Discretisation
--------------
c0 has n0 uniform nodes t_k = k h, h = 1/(n0 - 1). The unknown is psi, piecewise constant on c0's segments
(psi_k on [t_k, t_k+1)), with ||psi||^2 = h sum_k psi_k^2 = 1 (the L2 unit sphere). The warp is

    phi_k = (sum_{j<k} psi_j^2) / (sum_j psi_j^2),                                  (R1)

piecewise linear with slope m_k = (phi_k+1 - phi_k) / h = psi_k^2 on the sphere. Dividing by the total makes
phi[-1] = 1 exactly at every psi, so the energy F(psi) = E(phi(psi)) is defined on all of R^(n0-1) minus 0 and
is homogeneous of degree 0: its Euclidean gradient is automatically tangent to the sphere. The slope enters
only as psi_k^2, so sqrt(phi') = |psi| (the guard docs/design.md asks for) holds by construction.

Data term. q1 is piecewise constant on its own uniform grid s_j = j h1; let Q1(s) = int_0^s q1 be its exact,
continuous, piecewise-linear antiderivative. On segment k the substitution s = phi(t), ds = m_k dt gives

    int_{t_k}^{t_k+1} <q0_k, sqrt(m_k) q1(phi(t))> dt = <q0_k, D_k> / sqrt(m_k),
    D_k = Q1(phi_k+1) - Q1(phi_k),

and int sqrt(phi')^2 |q1(phi)|^2 dt = ||q1||^2 whenever phi(0) = 0, phi(1) = 1. Hence, exactly,

    E_data = ||q0||^2 + ||q1||^2 - 2 sum_k <q0_k, D_k> / sqrt(m_k),   m_k = (phi_k+1 - phi_k) / h.   (R2)

This is the same number as the merged-piece sum of energy.py (q1 * phi is piecewise constant on the merged
pieces; R2 just integrates it analytically). It is a piecewise-smooth function of the node values: smooth
wherever no phi_k sits exactly on a knot s_j, with dQ1(s)/ds = q1(s); its gradient jumps where a node crosses
a knot of q1 (and a DP warp has its path nodes exactly on knots).

Choice: descend on a smoothed q1, judge on the exact energy. docs/design.md allows either exact differentiation
or a smoothed q1. Both are implemented (``model="exact"`` and ``model="smoothed"``); smoothed is the default
because measurements on c1 = c0 o gamma (bench/refine.py) show that

* the exact discrete energy's minimiser is biased by about 0.1 h from gamma^-1 (at n = 1000: 7e-5 to 1e-4 on
  the strong warp, 1.4e-5 on the smooth one; 2.5e-4 .. 1.3e-5 at n = 250 .. 2000) and has a *lower* exact
  energy than gamma^-1 itself: with a piecewise-constant q1 the energy rewards lining up the jumps of q1 * phi
  with those of q0 (aliasing), and its gradient jumps at every knot, so L-BFGS needs hundreds to thousands of
  steps;
* the smoothed model recovers gamma^-1 to 3e-7 .. 7e-6 at n = 1000 (1e-4 at n = 200) in 20-90 steps, and
  its error falls as h^2 (strong warp, d = 60: 2.5e-5, 9.5e-6, 2.4e-6, 5.9e-7 at n = 250, 500, 1000, 2000).

Smoothed model: Q1s is the cubic Hermite interpolant of the exact knot values Q1(s_j) with knot slopes v_j =
(q1_j-1 + q1_j)/2 (v_0 = q1_0, v_end = q1_last). So q1s = Q1s' is continuous, piecewise quadratic, with
exactly the segment means q1_j (Q1s(s_j) = Q1(s_j)); (R2) with Q1s in place of Q1 is C^1 in phi, and its
gradient is the same formula with q1s(phi_k) in place of q1(phi_k). The refinement returns the warp of lowest
**exact** energy among the start and its stages' results (so never worse than the DP warp in the energy
energy.py reports), and ``align`` compares that exact energy with the DP's.

Node gradient of (R2) (either model), with a_k = sqrt(m_k) and c_k = <q0_k, D_k>:

    dE/dphi_k = -2 [ <q0_k-1, q1(phi_k)> / a_k-1 - c_k-1 / (2 h a_k-1^3)
                     - <q0_k, q1(phi_k)> / a_k   + c_k   / (2 h a_k^3) ]

(the chain rule through D_k and through a_k = sqrt((phi_k+1 - phi_k)/h)).

Landmark term lam sum_i (phi(theta0_i) - theta1_i)^2 with phi(theta0) = (1 - f) phi_k + f phi_k+1, theta0 in
[t_k, t_k+1), f = (theta0 - t_k)/h: the partial segment is exact (weights 1 - f and f on the two nodes). This is
the discrete form of grad E_lm(s) = 4 lam sum_i (phi(theta0_i) - theta1_i) psi(s) 1[s < theta0_i].

Symmetric term lam sum_i (u_i - theta0_i)^2 with u_i = phi^{-1}(theta1_i) = t_k + h (theta1 - phi_k)/Delta_k
on the segment with phi_k <= theta1 < phi_k+1, Delta_k = phi_k+1 - phi_k:
du/dphi_k = -h (phi_k+1 - theta1)/Delta_k^2, du/dphi_k+1 = -h (theta1 - phi_k)/Delta_k^2 (the discrete form of
-4 lam (u - theta0) psi(s) 1[s < u] / psi(u)^2).

Chain rule through (R1), g_k = dE/dphi_k, S = sum psi^2:

    dF/dpsi_j = (2 psi_j / S) ( sum_{k>j} g_k - sum_k g_k phi_k ),

and the Riemannian gradient in the L2 metric <a, b> = h sum a_k b_k is dF/dpsi / h (already tangent: the
second sum is the projection g - <g, psi> psi of the first).

References
----------
M. Bauer, M. Eslitzbichler, M. Grasmair, Landmark-guided elastic shape analysis of human character motions,
Inverse Problems and Imaging 11(4), 2017 (Lemmas 4 and 5).
"""

from __future__ import annotations

import numpy as np

from . import refine_kernels
from .energy import Landmarks

__all__ = ["discrete_energy", "phi_from_psi", "psi_energy_gradient", "psi_from_phi"]


class _Problem:
    """Precomputed quantities of one refinement problem (q0 on n0 nodes, q1 on n1 nodes, landmarks)."""

    def __init__(
        self,
        q0: np.ndarray,
        q1: np.ndarray,
        theta0: np.ndarray,
        theta1: np.ndarray,
        lam: float,
        symmetric: bool,
    ) -> None:
        self.q0 = q0
        self.q1 = q1
        self.n0 = q0.shape[0] + 1
        self.n1 = q1.shape[0] + 1
        self.h0 = 1.0 / (self.n0 - 1)
        self.h1 = 1.0 / (self.n1 - 1)
        # Q1 at the knots s_j (exact prefix sums of h1 q1); P1 the same for |q1|^2 (used for the data energy
        # per segment, which avoids cancelling two O(1) norms against an O(1) cross term).
        self.cum_q1 = np.zeros((self.n1, q1.shape[1]))
        np.cumsum(self.h1 * q1, axis=0, out=self.cum_q1[1:])
        sq1 = np.einsum("ij,ij->i", q1, q1)
        self.cum_sq1 = np.zeros(self.n1)
        np.cumsum(self.h1 * sq1, out=self.cum_sq1[1:])
        self.sq1 = sq1
        self.sq0 = np.einsum("ij,ij->i", q0, q0)
        # Smoothed model: Q1s is the cubic Hermite interpolant of the exact knot values Q1(s_j) with knot
        # slopes v_j = mean of the neighbouring q1 values (one-sided at the ends), so q1s = Q1s' is continuous
        # and has exactly the segment means q1_j.
        v1 = np.empty((self.n1, q1.shape[1]))
        v1[0], v1[-1] = q1[0], q1[-1]
        v1[1:-1] = 0.5 * (q1[:-1] + q1[1:])
        self.v1 = v1
        self.theta0 = theta0
        self.theta1 = theta1
        self.lam = float(lam)
        self.symmetric = bool(symmetric)
        # Landmark weights on c0's nodes do not depend on phi: phi(theta0) = (1-f) phi_k + f phi_k+1.
        t = theta0 / self.h0
        k = np.clip(np.floor(t).astype(np.int64), 0, self.n0 - 2)
        self.lm_k = k
        self.lm_f = t - k

    # -- Q1 and q1 at arbitrary s ---------------------------------------------------------------------------
    def _segment1(self, s: np.ndarray) -> np.ndarray:
        result: np.ndarray = np.clip(np.floor(s / self.h1).astype(np.int64), 0, self.n1 - 2)
        return result

    def _hermite(self, j: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Smoothed model: (Q1s(s) - Q1(s_j)) / h1 and q1s(s) at s = s_j + u h1 (cubic Hermite, see module doc)."""
        qj, vj, vk = self.q1[j], self.v1[j], self.v1[j + 1]
        u = u[:, None]
        u2 = u * u
        u3 = u2 * u
        val = qj * (3.0 * u2 - 2.0 * u3) + vj * (u3 - 2.0 * u2 + u) + vk * (u3 - u2)
        der = qj * (6.0 * u - 6.0 * u2) + vj * (3.0 * u2 - 4.0 * u + 1.0) + vk * (3.0 * u2 - 2.0 * u)
        return val, der

    def _smoothed_sums(self, j: np.ndarray, off: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Smoothed model, per segment k: <q0_k, D_k>, <q0_k, q1s(phi_k+1)>, <q0_k, q1s(phi_k)> in one pass
        (:func:`_smoothed_sums`; D_k and q1s element by element as :meth:`_hermite` and its numpy expression)."""
        return refine_kernels._smoothed_sums(self.q0, self.q1, self.v1, self.cum_q1, j, off / self.h1, self.h1)

    def energy_parts(
        self, phi: np.ndarray, want_grad: bool, smooth: bool = False
    ) -> tuple[float, float, np.ndarray | None]:
        """Data and landmark energy of node values phi and, optionally, dE/dphi at every node.

        With ``smooth`` the data term uses the C^1 model q1s of q1 (an optimisation aid only; its ``data`` is
        ||q0||^2 + ||q1||^2 - 2 sum_k <q0_k, D_k>/a_k with the smoothed D_k, not the exact energy).
        """
        q0, q1, h0, h1 = self.q0, self.q1, self.h0, self.h1
        j = self._segment1(phi)
        off = phi - j * h1  # offset of phi_k inside its q1 segment
        j0, j1 = j[:-1], j[1:]
        delta = np.diff(phi)
        if np.any(delta <= 0.0):
            return np.inf, np.inf, None
        same = j0 == j1
        if smooth:
            # ck = <q0_k, D_k>, D_k = (cum_q1[j1] - cum_q1[j0]) + h1 (val[1:] - val[:-1]), and the gradient's
            # <q0_k, q1s(phi_k+1)>, <q0_k, q1s(phi_k)>, with (val, q1s) = self._hermite(j, off / h1): one pass
            ck, left, right = self._smoothed_sums(j, off)
        else:
            # D_k = Q1(phi_k+1) - Q1(phi_k); exact product when both ends lie in one q1 segment (no
            # cancellation).
            dk = (self.cum_q1[j1] - self.cum_q1[j0]) + off[1:, None] * q1[j1] - off[:-1, None] * q1[j0]
            dk[same] = delta[same, None] * q1[j0[same]]
            ck = np.einsum("ij,ij->i", q0, dk)
        a = np.sqrt(delta / h0)
        if smooth:
            data = float(np.sum(h0 * self.sq0) + np.sum(h1 * self.sq1) - 2.0 * np.sum(ck / a))
        else:
            # Int of |q1|^2 over [phi_k, phi_k+1], same treatment: the sum is exactly ||q1||^2, but summing
            # per segment keeps the O(h) terms together instead of cancelling O(1) totals.
            pk = (self.cum_sq1[j1] - self.cum_sq1[j0]) + off[1:] * self.sq1[j1] - off[:-1] * self.sq1[j0]
            pk[same] = delta[same] * self.sq1[j0[same]]
            data = float(np.sum(h0 * self.sq0 + pk - 2.0 * ck / a))
        lam = self.lam
        landmark = 0.0
        grad = None
        if want_grad:
            if not smooth:
                # <q0_k-1, q1(phi_k)> and <q0_k, q1(phi_k)>, q1(phi_k) the value on the segment containing phi_k
                left = np.einsum("ij,ij->i", q0, q1[j1])  # segment k, evaluated at its right node phi_k+1
                right = np.einsum("ij,ij->i", q0, q1[j0])  # segment k, evaluated at its left node phi_k
            curv = ck / (2.0 * h0 * a**3)
            grad = np.zeros(self.n0)
            grad[1:] += -2.0 * (left / a - curv)  # d T_k / d phi_k+1
            grad[:-1] += -2.0 * (-right / a + curv)  # d T_k / d phi_k
        if self.theta0.size and lam != 0.0:
            k, f = self.lm_k, self.lm_f
            res = (1.0 - f) * phi[k] + f * phi[k + 1] - self.theta1
            landmark += lam * float(np.sum(res**2))
            if grad is not None:
                np.add.at(grad, k, 2.0 * lam * res * (1.0 - f))
                np.add.at(grad, k + 1, 2.0 * lam * res * f)
            if self.symmetric:
                kk = np.clip(np.searchsorted(phi, self.theta1, side="right") - 1, 0, self.n0 - 2)
                dl = phi[kk + 1] - phi[kk]
                u = kk * h0 + h0 * (self.theta1 - phi[kk]) / dl
                r2 = u - self.theta0
                landmark += lam * float(np.sum(r2**2))
                if grad is not None:
                    np.add.at(grad, kk, 2.0 * lam * r2 * (-h0 * (phi[kk + 1] - self.theta1) / dl**2))
                    np.add.at(grad, kk + 1, 2.0 * lam * r2 * (-h0 * (self.theta1 - phi[kk]) / dl**2))
        return data, landmark, grad

    def psi_energy(
        self, psi: np.ndarray, want_grad: bool, smooth: bool = False
    ) -> tuple[float, float, np.ndarray | None]:
        """F(psi) = E(phi(psi)) with (R1); with want_grad, the Riemannian L2 gradient dF/dpsi / h."""
        phi = phi_from_psi(psi)
        data, landmark, g = self.energy_parts(phi, want_grad, smooth)
        if g is None:
            return data, landmark, None
        s_total = float(np.sum(psi**2))
        suffix = np.cumsum(g[::-1])[::-1]  # suffix[k] = sum_{i >= k} g_i
        inner = suffix[1:] - float(np.dot(g, phi))
        euclid = (2.0 / s_total) * psi * inner
        return data, landmark, euclid / self.h0

    def residual_jacobian(self, psi: np.ndarray) -> LandmarkJacobian:
        """Riemannian L2 gradients of the landmark residuals (forward, then inverse when symmetric), structured.

        Used by the L-BFGS preconditioner: the landmark terms' Gauss-Newton Hessian 2 lam sum_i J_i J_i^T is
        the stiff part of the problem (lam ~ 1e5 times the data scale), known in closed form. Each residual
        depends on two node values, with weights A_i on node k_i and B_i on node k_i + 1 (forward: 1 - f and
        f; inverse: du/dphi, see the module docstring), so the chain rule through (R1) gives the row

            J_i[j] = (2 / (S h)) psi_j ( (A_i + B_i) 1[j < k_i] + B_i 1[j = k_i] - (A_i phi_k_i + B_i phi_k_i+1) )

        (a step in j at the landmark's segment minus a constant), then projected onto the tangent space at psi
        (J_i - <J_i, psi> psi, which only moves the constant). :class:`LandmarkJacobian` keeps those four numbers
        per row instead of the dense (R, n0 - 1) array: at 20,000 frames and 279 landmarks the dense rows and
        their Gram matrix were half of the retime (docs/design.md section 4).
        """
        phi = phi_from_psi(psi)
        h0 = self.h0
        k, wa, wb = [self.lm_k], [1.0 - self.lm_f], [self.lm_f]
        if self.symmetric:
            kk = np.clip(np.searchsorted(phi, self.theta1, side="right") - 1, 0, self.n0 - 2)
            dl = phi[kk + 1] - phi[kk]
            k.append(kk)
            wa.append(-h0 * (phi[kk + 1] - self.theta1) / dl**2)
            wb.append(-h0 * (self.theta1 - phi[kk]) / dl**2)
        seg, a_w, b_w = np.concatenate(k), np.concatenate(wa), np.concatenate(wb)
        c = 2.0 / (float(np.sum(psi**2)) * h0)
        return LandmarkJacobian.from_steps(psi, h0, seg, c * (a_w + b_w), c * b_w,
                                           c * (a_w * phi[seg] + b_w * phi[seg + 1]))


class LandmarkJacobian:
    """R tangent vectors J_i = psi * u_i on the sphere, u_i[j] = a_i 1[j < k_i] + e_i 1[j = k_i] - b_i (the
    landmark residuals' gradients, :meth:`_Problem.residual_jacobian`), with the L2 products the L-BFGS
    preconditioner needs in O(n + R) (:meth:`inner`, :meth:`combine`) and O(n + R^2) (:meth:`gram`) from prefix
    sums, never the dense (R, n) array (:meth:`dense` builds it, for tests).

    Gram entries (any order of the rows), with W = psi^2 and C(k) = sum_{j<k} W_j:

        sum_j W_j u_i u_l = a_i a_l C(min(k_i, k_l)) + a_i e_l W_k_l 1[k_l < k_i] + e_i a_l W_k_i 1[k_i < k_l]
                            + e_i e_l W_k_i 1[k_i = k_l] - b_l m_i - b_i m_l + b_i b_l C(n),
        m_i = a_i C(k_i) + e_i W_k_i     (= sum_j W_j (a_i 1[j < k_i] + e_i 1[j = k_i])).
    """

    def __init__(self, psi: np.ndarray, h: float, k: np.ndarray, a: np.ndarray, e: np.ndarray, b: np.ndarray):
        self.psi, self.h, self.k, self.a, self.e, self.b = psi, float(h), k, a, e, b
        w = psi * psi
        self._w = w
        self._cw = np.concatenate([[0.0], np.cumsum(w)])  # C(k) = sum_{j<k} W_j

    @classmethod
    def from_steps(cls, psi: np.ndarray, h: float, k: np.ndarray, a: np.ndarray, e: np.ndarray,
                   b: np.ndarray) -> LandmarkJacobian:
        """The rows psi * (a 1[j < k] + e 1[j = k] - b) projected onto the tangent space at psi: J - <J, psi> psi
        = psi * (... - (b + <J, psi>)), <J_i, psi> = h (m_i - b_i C(n))."""
        jac = cls(psi, h, k, a, e, b)
        jac.b = b + h * (jac._m() - b * jac._cw[-1])
        return jac

    @property
    def size(self) -> int:
        """Number of rows R."""
        return int(self.k.size)

    def _m(self) -> np.ndarray:
        result: np.ndarray = self.a * self._cw[self.k] + self.e * self._w[self.k]
        return result

    def inner(self, v: np.ndarray) -> np.ndarray:
        """<J_i, v> = h sum_j J_i[j] v_j for every row (h J v), from the prefix sums of psi v."""
        pv = self.psi * v
        prefix = np.concatenate([[0.0], np.cumsum(pv)])
        result: np.ndarray = self.h * (self.a * prefix[self.k] + self.e * pv[self.k] - self.b * prefix[-1])
        return result

    def combine(self, coef: np.ndarray) -> np.ndarray:
        """sum_i coef_i J_i (J^T coef): the steps' weights summed over the rows with k_i > j by a suffix sum."""
        n = self.psi.size
        at = np.bincount(self.k, weights=coef * self.a, minlength=n)
        above = np.zeros(n)
        above[:-1] = np.cumsum(at[::-1])[::-1][1:]  # sum over rows with k_i > j
        point = np.bincount(self.k, weights=coef * self.e, minlength=n)
        result: np.ndarray = self.psi * (above + point - float(np.dot(coef, self.b)))
        return result

    def gram(self) -> np.ndarray:
        """h J J^T (R, R), the L2 inner products of the rows, in O(n + R^2) (formula in the class docstring)."""
        return refine_kernels._landmark_gram(self.k, self.a, self.e, self.b, self._m(), self._w, self._cw, self.h)

    def dense(self) -> np.ndarray:
        """The rows as a dense (R, n) array (for tests and small problems)."""
        j = np.arange(self.psi.size)[None, :]
        ki = self.k[:, None]
        u = self.a[:, None] * (j < ki) + self.e[:, None] * (j == ki) - self.b[:, None]
        result: np.ndarray = self.psi[None, :] * u
        return result


def phi_from_psi(psi: np.ndarray) -> np.ndarray:
    """Node values (R1): phi_k = sum_{j<k} psi_j^2 / sum_j psi_j^2, so phi[0] = 0 and phi[-1] = 1 exactly."""
    w = np.asarray(psi, dtype=np.float64) ** 2
    phi = np.empty(w.size + 1)
    phi[0] = 0.0
    np.cumsum(w, out=phi[1:])
    phi /= phi[-1]
    phi[-1] = 1.0
    return phi


def psi_from_phi(phi: np.ndarray) -> np.ndarray:
    """psi_k = sqrt(slope of phi on segment k), a unit vector in L2 when phi[0] = 0, phi[-1] = 1."""
    phi = np.asarray(phi, dtype=np.float64)
    slopes = np.diff(phi) * (phi.size - 1)
    result: np.ndarray = np.sqrt(np.maximum(slopes, 0.0))
    return result


def _as_problem(q0: np.ndarray, q1: np.ndarray, theta0: Landmarks, theta1: Landmarks, lam: float,
                symmetric: bool) -> _Problem:
    q0 = np.array(q0, dtype=np.float64)
    q1 = np.array(q1, dtype=np.float64)
    if q0.ndim != 2 or q1.ndim != 2:
        raise ValueError(f"q0 and q1 must be 2-D (segments, dims); got shapes {q0.shape} and {q1.shape}")
    if q0.shape[1] != q1.shape[1]:
        raise ValueError(f"q0 and q1 have different dimensions: {q0.shape[1]} vs {q1.shape[1]}")
    if q0.shape[0] < 1 or q1.shape[0] < 1:
        raise ValueError("q0 and q1 need at least one segment each")
    if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(q1))):
        raise ValueError("q0 and q1 must be finite (NaN or inf found)")
    t0 = np.array(theta0, dtype=np.float64).reshape(-1)
    t1 = np.array(theta1, dtype=np.float64).reshape(-1)
    if t0.shape != t1.shape:
        raise ValueError(f"theta0 and theta1 must have the same length; got {t0.size} and {t1.size}")
    if t0.size and not (np.all(np.isfinite(t0)) and np.all(np.isfinite(t1))):
        raise ValueError("landmarks must be finite")
    if t0.size and (t0.min() < 0 or t0.max() > 1 or t1.min() < 0 or t1.max() > 1):
        raise ValueError("landmarks must lie in [0, 1] (normalised time)")
    if not np.isfinite(lam) or lam < 0:
        raise ValueError(f"lam must be finite and >= 0; got {lam}")
    return _Problem(q0, q1, t0, t1, lam, symmetric)


def discrete_energy(
    q0: np.ndarray,
    q1: np.ndarray,
    phi: np.ndarray,
    theta0: Landmarks = (),
    theta1: Landmarks = (),
    lam: float = 0.0,
    symmetric: bool = False,
    smoothed: bool = False,
) -> tuple[float, float, float]:
    """Exact discrete energy (3.1) / (2.6) of a piecewise-linear warp via the antiderivative form (R2).

    With ``smoothed`` the data term is the smoothed model's instead (q1 replaced by q1s, see the module
    docstring): the energy ``select="smoothed"`` judges warps by.

    Parameters
    ----------
    q0 : ndarray (n0-1, d)
        SRV of c0 on its uniform grid.
    q1 : ndarray (n1-1, d)
        SRV of c1 on its uniform grid.
    phi : ndarray (n0,)
        Warp node values at c0's nodes, strictly increasing from 0 to 1.
    theta0, theta1 : array_like
        Landmark times in normalised time.
    lam : float
        Landmark weight lambda (already scaled, see ``energy.landmark_lambda``).
    symmetric : bool
        Add the inverse term lam sum (phi^{-1}(theta1_i) - theta0_i)^2 (docs/design.md section 4, E_sym).

    Returns
    -------
    (data, landmark, total) : tuple of float
        ``inf`` when phi is not strictly increasing.
    """
    prob = _as_problem(q0, q1, theta0, theta1, lam, symmetric)
    phi = np.asarray(phi, dtype=np.float64)
    if phi.shape != (prob.n0,):
        raise ValueError(f"phi must have {prob.n0} node values; got shape {phi.shape}")
    data, landmark, _ = prob.energy_parts(phi, want_grad=False, smooth=smoothed)
    return data, landmark, data + landmark


def psi_energy_gradient(
    q0: np.ndarray,
    q1: np.ndarray,
    psi: np.ndarray,
    theta0: Landmarks = (),
    theta1: Landmarks = (),
    lam: float = 0.0,
    symmetric: bool = False,
    smoothed: bool = False,
) -> tuple[float, np.ndarray]:
    """F(psi) = E(phi(psi)) (R1, R2) and its Riemannian gradient in the L2 metric on piecewise-constant psi.

    With ``smoothed`` the data term is the smoothed model's (q1 replaced by q1s, see the module docstring).

    The returned gradient G satisfies dF(psi)[v] = h sum_k G_k v_k for every direction v in R^(n0-1) (F is
    homogeneous of degree 0, so G is orthogonal to psi); on the unit sphere it is the Riemannian gradient.
    """
    prob = _as_problem(q0, q1, theta0, theta1, lam, symmetric)
    psi = np.asarray(psi, dtype=np.float64)
    if psi.shape != (prob.n0 - 1,):
        raise ValueError(f"psi must have {prob.n0 - 1} values; got shape {psi.shape}")
    data, landmark, grad = prob.psi_energy(psi, True, smoothed)
    if grad is None:
        raise ValueError("psi has a zero entry: the warp is not strictly increasing")
    return data + landmark, grad
