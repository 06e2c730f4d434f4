"""The refinement's fused smoothed-model sums (pipeline.elastic.refine._smoothed_sums) against numpy.

The reference is the numpy form of the smoothed model: :meth:`_Problem._hermite` for the cubic Hermite values
and derivatives, then D_k and the three dot products with einsum, on generic (random) curves and warps.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.elastic import refine


@pytest.mark.parametrize(("n", "d", "seed"), [(50, 3, 0), (301, 54, 1), (120, 1, 2)])
def test_fused_sums_equal_the_numpy_smoothed_model(n, d, seed):
    rng = np.random.default_rng(seed)
    q0 = rng.standard_normal((n - 1, d))
    q1 = rng.standard_normal((n + 17, d))
    prob = refine._Problem(q0, q1, np.array([0.4]), np.array([0.45]), 1.0, False)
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
