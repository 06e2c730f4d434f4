"""The refinement's numba kernels (pipeline.elastic.refine_kernels) against numpy.

The fused smoothed-model sums (``_smoothed_sums``): the reference is the numpy form of the smoothed model,
:meth:`_Problem._hermite` for the cubic Hermite values and derivatives, then D_k and the three dot products with
einsum, on generic (random) curves and warps. The L-BFGS kernels (``lbfgs_pull``, ``lbfgs_push``,
``lbfgs_transport``): the two-loop recursion and the projections written out in numpy over the pairs in their
logical order, on a ring buffer that wraps around.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.elastic import refine_kernels, refine_model


@pytest.mark.parametrize(("n", "d", "seed"), [(50, 3, 0), (301, 54, 1), (120, 1, 2)])
def test_fused_sums_equal_the_numpy_smoothed_model(n, d, seed):
    rng = np.random.default_rng(seed)
    q0 = rng.standard_normal((n - 1, d))
    q1 = rng.standard_normal((n + 17, d))
    prob = refine_model._Problem(q0, q1, np.array([0.4]), np.array([0.45]), 1.0, False)
    steps = rng.uniform(0.2, 3.0, size=n - 1)
    phi = np.concatenate([[0.0], np.cumsum(steps) / steps.sum()])
    phi[-1] = 1.0
    j = prob._segment1(phi)
    off = phi - j * prob.h1
    q0_before = q0.copy()

    ck, left, right = prob._smoothed_sums(j, off)

    val, der = prob._hermite(j, off / prob.h1)
    dk = (prob.cum_q1[j[1:]] - prob.cum_q1[j[:-1]]) + prob.h1 * (val[1:] - val[:-1])
    scale = np.abs(q0).sum(axis=1) * (np.abs(dk).max() + np.abs(der).max())  # bounds each dot's size
    np.testing.assert_allclose(ck, np.einsum("ij,ij->i", q0, dk), rtol=0, atol=1e-13 * scale.max())
    np.testing.assert_allclose(left, np.einsum("ij,ij->i", q0, der[1:]), rtol=0, atol=1e-13 * scale.max())
    np.testing.assert_allclose(right, np.einsum("ij,ij->i", q0, der[:-1]), rtol=0, atol=1e-13 * scale.max())
    np.testing.assert_array_equal(prob.q0, q0_before)


def _ring(rng: np.random.Generator, m: int, n: int, start: int, count: int):
    """Random pairs in ring rows (start + t) % m, t < count, with <s, y> > 0; the logical lists; stale rows NaN."""
    S = np.full((m, n), np.nan)
    Y = np.full((m, n), np.nan)
    s_list, y_list = [], []
    for t in range(count):
        s = rng.standard_normal(n)
        y = s + 0.3 * rng.standard_normal(n)
        S[(start + t) % m], Y[(start + t) % m] = s, y
        s_list.append(s)
        y_list.append(y)
    return S, Y, s_list, y_list


@pytest.mark.parametrize(("m", "n", "start", "count"), [(8, 203, 6, 5), (30, 1999, 0, 30), (4, 9, 3, 0)])
def test_lbfgs_kernels_equal_the_numpy_two_loop_recursion(m, n, start, count):
    rng = np.random.default_rng(m + n + start)
    h = 1.0 / n
    S, Y, s_list, y_list = _ring(rng, m, n, start, count)
    g = rng.standard_normal(n)
    gamma = 0.7

    # numpy: Nocedal & Wright, Algorithm 7.4, in the metric <a, b> = h a . b
    q = g.copy()
    rhos = [1.0 / (h * (y @ s)) for s, y in zip(s_list, y_list, strict=True)]
    alphas = []
    for s, y, rho in zip(reversed(s_list), reversed(y_list), reversed(rhos), strict=True):
        alphas.append(rho * h * (s @ q))
        q = q - alphas[-1] * y
    q = gamma * q
    for s, y, rho, a in zip(s_list, y_list, rhos, reversed(alphas), strict=True):
        q = q + (a - rho * h * (y @ q)) * s

    qv, rho, alpha = g.copy(), np.empty(m), np.empty(m)
    refine_kernels._lbfgs_pull(S, Y, start, count, h, qv, rho, alpha)
    qv *= gamma
    refine_kernels._lbfgs_push(S, Y, start, count, h, qv, rho, alpha)
    np.testing.assert_allclose(qv, q, rtol=1e-12, atol=1e-12 * np.abs(q).max())
    np.testing.assert_allclose(rho[:count], rhos, rtol=1e-12)

    p = rng.standard_normal(n)
    p /= np.sqrt(h * (p @ p))
    before = S.copy()
    refine_kernels._lbfgs_transport(S, start, count, p, h)
    for t, s in enumerate(s_list):
        row = (start + t) % m
        np.testing.assert_allclose(S[row], s - h * (s @ p) * p, rtol=0, atol=1e-12 * np.abs(s).max())
        assert abs(h * (S[row] @ p)) <= 1e-12 * np.abs(s).max()  # now tangent at p
    unused = [r for r in range(m) if (r - start) % m >= count]
    np.testing.assert_array_equal(S[unused], before[unused])  # rows not in use are left alone
