"""Tests of pipeline.match.dtw: the row-scan DTW against a plain cell-by-cell recursion, and warp recovery."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.match.dtw import dtw_warp, joint_angle_velocities


def _naive_dtw_cost(va: np.ndarray, vb: np.ndarray) -> tuple[float, np.ndarray]:
    """Textbook DTW, one cell at a time (independent of the vectorised row scan)."""
    n, m = va.shape[0], vb.shape[0]
    D = np.full((n + 1, m + 1), np.inf)
    D[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            c = float(np.sqrt(np.sum((va[i - 1] - vb[j - 1]) ** 2)))
            D[i, j] = c + min(D[i - 1, j - 1], D[i - 1, j], D[i, j - 1])
    return float(D[n, m]), D[1:, 1:]


def _path_cost(path: np.ndarray, va: np.ndarray, vb: np.ndarray) -> float:
    return float(sum(np.linalg.norm(va[i] - vb[j]) for i, j in path))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cost_and_path_match_naive_recursion(seed):
    rng = np.random.default_rng(seed)
    a = np.cumsum(rng.normal(size=(23, 3)), axis=0)
    b = np.cumsum(rng.normal(size=(31, 3)), axis=0)
    res = dtw_warp(a, b, 0.5, 0.25)
    va, vb = np.gradient(a, 0.5, axis=0), np.gradient(b, 0.25, axis=0)
    expected, _ = _naive_dtw_cost(va, vb)
    assert res.cost == pytest.approx(expected, rel=1e-10)
    # The path is a valid monotone DTW path whose summed cost is the optimum.
    p = res.path
    assert tuple(p[0]) == (0, 0) and tuple(p[-1]) == (22, 30)
    steps = {tuple(s) for s in np.diff(p, axis=0)}
    assert steps <= {(1, 0), (0, 1), (1, 1)}
    assert _path_cost(p, va, vb) == pytest.approx(expected, rel=1e-10)


def test_recovers_a_known_warp():
    # B = A o gamma^{-1} sampled on B's frames, so B's frame j shows A at gamma^{-1}; DTW must find A -> B ~ gamma.
    n_a, n_b = 200, 260
    t_a = np.linspace(0.0, 1.0, n_a)

    def curve(t):
        return np.stack([np.sin(6 * np.pi * t), np.cos(4 * np.pi * t), np.sin(10 * np.pi * t + 1.0)], axis=1)

    def gamma(t):  # A's normalised time -> B's, increasing, slopes between 0.6 and 1.4
        return t + 0.4 * np.sin(2 * np.pi * t) / (2 * np.pi)

    t_b = np.linspace(0.0, 1.0, n_b)
    # invert gamma numerically on a fine grid (independent of the code under test)
    fine = np.linspace(0.0, 1.0, 20001)
    a_time_of_b = np.interp(t_b, gamma(fine), fine)
    a = curve(t_a)
    b = curve(a_time_of_b)
    res = dtw_warp(a, b, 1 / 120, 1 / 120)
    truth_b = gamma(t_a) * (n_b - 1)
    # DTW on velocities is biased where the warp's slope departs from 1 (B's velocities are A's times a slope),
    # so the bound is relative: well under the error of a uniform stretch (about 16.5 B frames here).
    uniform_err = np.max(np.abs(t_a * (n_b - 1) - truth_b))
    assert uniform_err > 15.0
    assert np.max(np.abs(res.warp_frames - truth_b)) < 0.6 * uniform_err
    truth_a = a_time_of_b * (n_a - 1)
    assert np.max(np.abs(res.inverse_frames - truth_a)) < 0.6 * np.max(np.abs(t_b * (n_a - 1) - truth_a))
    # Away from the steepest parts the recovery is close: median error below 3 B frames.
    assert np.median(np.abs(res.warp_frames - truth_b)) < 3.0
    assert np.all(np.diff(res.warp_frames) >= 0) and np.all(np.diff(res.inverse_frames) >= 0)
    assert res.inverse(np.array([0.0, n_b - 1.0])) == pytest.approx([0.0, n_a - 1.0], abs=1.0)


def test_identical_clips_give_the_identity():
    rng = np.random.default_rng(5)
    a = np.cumsum(rng.normal(size=(40, 4)), axis=0)
    res = dtw_warp(a, a)
    assert np.array_equal(res.path, np.stack([np.arange(40)] * 2, axis=1))
    assert res.cost == 0.0


def test_inputs_not_modified_and_errors():
    a = np.linspace(0, 1, 30)[:, None] * np.ones((1, 2))
    b = a.copy()
    a0 = a.copy()
    dtw_warp(a, b)
    assert np.array_equal(a, a0)
    with pytest.raises(ValueError, match="same d"):
        dtw_warp(a, np.ones((10, 3)))
    with pytest.raises(ValueError, match="positive"):
        joint_angle_velocities(a, 0.0)
