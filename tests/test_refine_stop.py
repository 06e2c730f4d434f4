"""The refinement's windowed stop (match.refine.rtol / window; pipeline.elastic.refine_lbfgs): a descent that
crawls stops before max_iter at about the same energy, and window 0 is the old rule exactly."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.config import load_config
from pipeline.elastic.energy import landmark_lambda
from pipeline.elastic.refine import refine_warp
from pipeline.elastic.warp_cases import smooth_gamma, warped_pair


@pytest.fixture(scope="module")
def crawling():
    """c1 = c0 o gamma plus noise, two landmarks, from the identity: the old rule crawls for about max_iter (300)
    steps (it may end on max_iter or, one step earlier or later depending on the CPU's rounding, on its energy
    test: the test asserts neither)."""
    n = 300
    q0, q1, truth = warped_pair(n, n, 3, smooth_gamma, 3)
    q1 = q1 + 0.3 * np.random.default_rng(3).normal(size=q1.shape)
    th0 = np.array([0.3, 0.6])
    th1 = np.interp(th0, np.linspace(0.0, 1.0, n), truth)
    lam = landmark_lambda(q0, q1, 1e3)
    return q0, q1, np.linspace(0.0, 1.0, n), th0, th1, lam


def test_the_windowed_stop_ends_a_crawl_early_at_about_the_same_energy(crawling):
    q0, q1, start, th0, th1, lam = crawling
    old = refine_warp(q0, q1, start, th0, th1, lam, max_iter=300)
    # Machine-independent (issue 26): the old rule does not stop on the window, and it needs many more steps.
    assert old.reason != "window"
    new = refine_warp(q0, q1, start, th0, th1, lam, max_iter=300, rtol=2e-4, window=30)
    print(f"\nold: {old.iterations} steps, E {old.total:.8g}; windowed: {new.iterations} steps ({new.reason}), "
          f"E {new.total:.8g} ({(new.total - old.total) / old.total:+.2e} relative)")
    assert new.reason == "window" and new.iterations <= 0.75 * old.iterations
    assert abs(new.total - old.total) <= 1e-3 * abs(old.total)
    assert new.total < 0.5 * new.initial_total  # it did descend


def test_window_zero_is_the_old_rule(crawling):
    q0, q1, start, th0, th1, lam = crawling
    old = refine_warp(q0, q1, start, th0, th1, lam, max_iter=120)
    off = refine_warp(q0, q1, start, th0, th1, lam, max_iter=120, rtol=0.5, window=0)
    # the same descent on the same machine, step for step (no count is assumed: another CPU may stop elsewhere)
    assert off.reason == old.reason and np.array_equal(off.phi, old.phi) and off.total == old.total


def test_the_config_keys_reach_the_refinement():
    """match.refine.rtol / window go through match_curves to the descent; the defaults are (2e-4, 30)."""
    from pipeline.match.pair import match_curves

    n = 300
    t = np.linspace(0.0, 1.0, n)
    a = np.stack([np.sin(6 * t), np.cos(4 * t), t**2], axis=1)
    b = np.interp(smooth_gamma(t), t, a[:, 0]), np.interp(smooth_gamma(t), t, a[:, 1]), smooth_gamma(t) ** 2
    b = np.stack(b, axis=1) + 0.01 * np.random.default_rng(0).normal(size=(n, 3))
    steps = {}
    for window in (0, 3):
        cfg = load_config(None, {"match": {"refine": {"rtol": 0.5, "window": window}}})
        m = match_curves(a, b, [90.0], [100.0], cfg.match, frame_time_a_s=1 / 30, frame_time_b_s=1 / 30)
        steps[window] = m.alignment.iterations
    print(f"\nrefinement steps: window 0 {steps[0]}, window 3 (rtol 0.5) {steps[3]}")
    # Both runs are the same descent until the window fires: fewer steps with it, and never before its 3 steps.
    assert 3 <= steps[3] < steps[0]
    default = load_config(None).match.refine
    assert (default.rtol, default.window) == (2e-4, 30)
