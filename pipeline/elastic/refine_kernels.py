"""numba kernels of the refinement (:mod:`pipeline.elastic.refine_model`, :mod:`pipeline.elastic.refine_lbfgs`;
docs/design.md section 4, Lemmas 4 and 5): the smoothed model's sums (R2 with the cubic Hermite Q1s) in one pass, and
the L-BFGS two-loop recursion and vector transports on the pairs' ring buffer.

Plain ``numba.njit(cache=True, nogil=True)`` functions (through :func:`pipeline.elastic.jit.kernel`), kept in numba's
on-disk cache like the DP's.
"""

from __future__ import annotations

import numpy as np

from .dp_kernels import _dot4
from .jit import kernel


@kernel
def _smoothed_sums(
    q0: np.ndarray, q1: np.ndarray, v1: np.ndarray, cum_q1: np.ndarray, j: np.ndarray, u: np.ndarray, h1: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The smoothed-model sums of refine's ``_Problem.energy_parts`` at the nodes phi_k = s_j[k] + u[k] h1, in one
    pass.

    Returns (ck, left, right), each (n - 1,): ck[k] = <q0_k, D_k> with D_k = (Q1(s_j[k+1]) - Q1(s_j[k])) +
    h1 (val[k+1] - val[k]) (the cubic Hermite Q1s), left[k] = <q0_k, q1s(phi_k+1)>, right[k] = <q0_k, q1s(phi_k)>,
    where val, q1s are ``_Problem._hermite``'s. Every element of val, q1s and D_k is computed with the same
    float64 operations in the same order as that numpy code; the three dot products are summed over the
    dimensions left to right (numpy's einsum sums in another order: equal to rounding). Why one pass: the numpy
    form makes ~15 (nodes, d) temporaries and three row gathers per energy evaluation, about 100 of which a
    refinement at 2000 nodes makes.
    """
    n = j.shape[0]
    d = q1.shape[1]
    ck = np.empty(n - 1)
    left = np.empty(n - 1)
    right = np.empty(n - 1)
    val_prev = np.empty(d)
    der_prev = np.empty(d)
    val = np.empty(d)
    der = np.empty(d)
    for k in range(n):
        jj = j[k]
        uk = u[k]
        u2 = uk * uk
        u3 = u2 * uk
        wa = 3.0 * u2 - 2.0 * u3
        wb = u3 - 2.0 * u2 + uk
        wc = u3 - u2
        da = 6.0 * uk - 6.0 * u2
        db = 3.0 * u2 - 4.0 * uk + 1.0
        dc = 3.0 * u2 - 2.0 * uk
        qr = q1[jj]
        vr = v1[jj]
        vs = v1[jj + 1]
        for c in range(d):  # row views: a plain loop the compiler vectorises
            val[c] = qr[c] * wa + vr[c] * wb + vs[c] * wc
            der[c] = qr[c] * da + vr[c] * db + vs[c] * dc
        if k > 0:  # segment k - 1, between node k - 1 (prev) and node k
            c1 = cum_q1[jj]
            c0 = cum_q1[j[k - 1]]
            a = q0[k - 1]
            s_ck = 0.0
            s_left = 0.0
            s_right = 0.0
            for c in range(d):
                s_ck += a[c] * ((c1[c] - c0[c]) + h1 * (val[c] - val_prev[c]))
                s_left += a[c] * der[c]
                s_right += a[c] * der_prev[c]
            ck[k - 1] = s_ck
            left[k - 1] = s_left
            right[k - 1] = s_right
        val_prev, val = val, val_prev
        der_prev, der = der, der_prev
    return ck, left, right


# L-BFGS with <a, b> = h sum_k a_k b_k (sums by _dot4). Compiled because the recursion and the transports are
# ~270 vector operations per iteration at memory 30: about half of a 2000-node refinement's time as numpy calls.


@kernel
def _lbfgs_pull(
    S: np.ndarray, Y: np.ndarray, start: int, count: int, h: float, qv: np.ndarray, rho: np.ndarray,
    alpha: np.ndarray,
) -> None:
    """First loop of the two-loop recursion (Nocedal & Wright, Algorithm 7.4), newest pair first:
    rho_t = 1 / <y_t, s_t>, alpha_t = rho_t <s_t, q>, q <- q - alpha_t y_t (qv, rho, alpha in place)."""
    m, n = S.shape
    for t in range(count - 1, -1, -1):
        r = (start + t) % m
        rho[t] = 1.0 / (h * _dot4(S[r], Y[r]))
        a = rho[t] * (h * _dot4(S[r], qv))
        alpha[t] = a
        for k in range(n):
            qv[k] -= a * Y[r, k]


@kernel
def _lbfgs_push(
    S: np.ndarray, Y: np.ndarray, start: int, count: int, h: float, qv: np.ndarray, rho: np.ndarray,
    alpha: np.ndarray,
) -> None:
    """Second loop, oldest pair first: q <- q + (alpha_t - rho_t <y_t, q>) s_t (qv in place)."""
    m, n = S.shape
    for t in range(count):
        r = (start + t) % m
        c = alpha[t] - rho[t] * (h * _dot4(Y[r], qv))
        for k in range(n):
            qv[k] += c * S[r, k]


@kernel
def _lbfgs_transport(A: np.ndarray, start: int, count: int, p: np.ndarray, h: float) -> None:
    """Vector transport by projection onto the tangent space at p of the rows in use: a <- a - <a, p> p."""
    m, n = A.shape
    for t in range(count):
        r = (start + t) % m
        c = h * _dot4(A[r], p)
        for k in range(n):
            A[r, k] -= c * p[k]


@kernel
def _landmark_gram(
    k: np.ndarray, a: np.ndarray, e: np.ndarray, b: np.ndarray, m: np.ndarray, w: np.ndarray, cw: np.ndarray,
    h: float,
) -> np.ndarray:
    """h J J^T of :class:`pipeline.elastic.refine_model.LandmarkJacobian` (rows psi * (a 1[j < k] + e 1[j = k] - b)),
    entry by entry from the prefix sums cw of w = psi^2 (the formula in that class's docstring; m_i = a_i cw[k_i] +
    e_i w[k_i]). Compiled because the numpy form makes about ten (R, R) temporaries per preconditioner step."""
    r = k.shape[0]
    total = cw[cw.shape[0] - 1]
    g = np.empty((r, r))
    for i in range(r):
        ki = k[i]
        for l in range(i, r):
            kl = k[l]
            if ki < kl:
                s = a[i] * a[l] * cw[ki] + e[i] * a[l] * w[ki]
            elif kl < ki:
                s = a[i] * a[l] * cw[kl] + a[i] * e[l] * w[kl]
            else:
                s = a[i] * a[l] * cw[ki] + e[i] * e[l] * w[ki]
            s += b[i] * b[l] * total - b[l] * m[i] - b[i] * m[l]
            g[i, l] = h * s
            g[l, i] = h * s
    return g
