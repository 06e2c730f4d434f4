"""Tests of the smoothed-model judge: refine_warp(select="smoothed") and AlignOptions(judge="smoothed").

Pairs c1 = c0∘gamma of gait-like curves (a few harmonics of a 6-cycle fundamental, 20 samples per cycle, c0
spline-upsampled 4x to c1's grid, as match.py does with a 30 fps clip against a 120 fps one); the true warp
gamma^{-1} comes from warp_cases.inverse_warp (bisection, independent of the matcher).
"""

from __future__ import annotations

import numpy as np
import pytest
from gait_curves import gait_like, gamma

from pipeline.elastic.align import AlignOptions, align
from pipeline.elastic.curves import resample
from pipeline.elastic.refine import refine_warp
from pipeline.elastic.refine_model import discrete_energy
from pipeline.elastic.srv import srv
from pipeline.elastic.warp_cases import inverse_warp

N0 = 120  # c0's samples (20 per cycle)
N1 = 4 * (N0 - 1) + 1  # c1's, and the working grid


@pytest.fixture(scope="module")
def problem():
    t1 = np.linspace(0.0, 1.0, N1)
    c0 = resample(gait_like(np.linspace(0.0, 1.0, N0), 20, 1), N1, method="cubic")
    c1 = gait_like(gamma(t1), 20, 1)
    return srv(c0), srv(c1), inverse_warp(gamma, t1)


def test_smoothed_judge_recovers_the_warp_where_the_exact_one_keeps_the_dp_path(problem):
    q0, q1, truth = problem
    errs = {}
    for judge in ("exact", "smoothed"):
        al = align(q0, q1, options=AlignOptions(judge=judge))
        errs[judge] = float(np.abs(al.phi - truth).max() * (N0 - 1))
        assert al.judge == judge
        print(f"\njudge {judge}: winner {al.winner}, max |phi - gamma^-1| = {errs[judge]:.4f} c0 frames; exact "
              f"energy {al.energy.total:.4g} (DP {al.dp_energy.total:.4g})")
        if judge == "smoothed":
            assert al.winner == "refined"
            assert al.refined_judged_total < al.dp_judged_total
            # The reported energies stay exact (energy.py's), whatever picked the winner.
            assert al.energy.total == pytest.approx(discrete_energy(q0, q1, al.phi)[2], rel=1e-9)
    assert errs["smoothed"] < 0.03
    assert errs["smoothed"] < 0.5 * errs["exact"]


def test_refine_select_smoothed_returns_the_lowest_smoothed_energy(problem):
    q0, q1, truth = problem
    start = align(q0, q1, options=AlignOptions(refine=False)).phi
    res = refine_warp(q0, q1, start, select="smoothed")
    smoothed = discrete_energy(q0, q1, res.phi, smoothed=True)[2]
    assert res.model_total == pytest.approx(smoothed, rel=1e-12)
    assert res.initial_model_total == pytest.approx(discrete_energy(q0, q1, start, smoothed=True)[2], rel=1e-12)
    assert res.model_total < res.initial_model_total
    # total stays the exact energy of the returned warp (it may exceed the start's: that is the point).
    assert res.total == pytest.approx(discrete_energy(q0, q1, res.phi)[2], rel=1e-12)
    assert np.abs(res.phi - truth).max() < np.abs(start - truth).max()
    exact = refine_warp(q0, q1, start)
    assert exact.total <= exact.initial_total and exact.model_total == exact.total


def test_judge_defaults_and_bad_values():
    assert AlignOptions().judge == "exact"
    q = np.ones((4, 2))
    with pytest.raises(ValueError, match="judge"):
        align(q, q, options=AlignOptions(judge="best"))
    with pytest.raises(ValueError, match="select"):
        refine_warp(q, q, np.linspace(0.0, 1.0, 5), select="best")
