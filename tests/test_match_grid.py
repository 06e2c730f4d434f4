"""match_curves on clips of different frame rates: the working grid and the warp it recovers.

A 30 fps-like curve A (120 frames) against B = A∘gamma sampled at 4x A's rate (477 frames): the working grid is
B's N = 477 nodes, A is upsampled to it (by cubic spline, match.py's default), and the warp must come back to
gamma^{-1} (computed by bisection in warp_cases, independently of the matcher) within a few hundredths of an
A frame, the accuracy retime(A∘gamma, onto=A) needs for 0.2% of the skeleton height (tests/test_end_to_end.py).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from gait_curves import gait_like, gamma

from pipeline.config import MatchConfig
from pipeline.elastic.warp_cases import inverse_warp
from pipeline.match.pair import match_curves

N_A = 120
N_B = 4 * (N_A - 1) + 1


def test_match_upsampled_clip_recovers_the_warp_within_hundredths_of_a_frame():
    a = gait_like(np.linspace(0.0, 1.0, N_A), 20, 1)
    b = gait_like(gamma(np.linspace(0.0, 1.0, N_B)), 20, 1)
    a_before, b_before = a.copy(), b.copy()
    m = match_curves(a, b, [], [], MatchConfig(), frame_time_a_s=1 / 30, frame_time_b_s=1 / 120,
                     use_landmarks=False)
    assert m.grid.size == N_B
    frames_a = np.arange(N_A, dtype=np.float64)
    got_b_frames = m.warp_frames(frames_a)
    want_b_frames = inverse_warp(gamma, frames_a / (N_A - 1)) * (N_B - 1)
    err_a_frames = np.abs(got_b_frames - want_b_frames).max() / 4.0
    print(f"\nmax |phi - gamma^-1| = {err_a_frames:.4f} A frames (winner {m.winner})")
    assert err_a_frames < 0.03
    np.testing.assert_array_equal(a, a_before)
    np.testing.assert_array_equal(b, b_before)


def test_config_keys_select_the_resampling_and_the_judge():
    """``match.resample`` and ``match.refine.judge`` reach the matcher: linear resampling with the exact judge (the
    pre-spline behaviour) recovers the warp markedly worse on the same problem, and the judge is recorded."""
    a = gait_like(np.linspace(0.0, 1.0, N_A), 20, 1)
    b = gait_like(gamma(np.linspace(0.0, 1.0, N_B)), 20, 1)
    frames_a = np.arange(N_A, dtype=np.float64)
    want = inverse_warp(gamma, frames_a / (N_A - 1)) * (N_B - 1)
    errs = {}
    for resample, judge in (("cubic", "smoothed"), ("linear", "exact")):
        cfg = MatchConfig.model_validate({"resample": resample, "refine": {"judge": judge}})
        m = match_curves(a, b, [], [], cfg, frame_time_a_s=1 / 30, frame_time_b_s=1 / 120, use_landmarks=False)
        assert m.alignment.judge == judge
        errs[resample] = np.abs(m.warp_frames(frames_a) - want).max() / 4.0
    print(f"\nmax |phi - gamma^-1| in A frames: cubic/smoothed {errs['cubic']:.4f}, linear/exact {errs['linear']:.4f}")
    assert errs["linear"] > 3 * errs["cubic"]


def test_landmarks_the_stencil_cannot_reach_are_reported():
    """Hand-given landmarks that squeeze 60 frames of B into 2 of A (slope 30 > M = 6): the DP alone ends them far
    apart and a warning names the worst one; the refinement (slopes up to 1 / min_slope) reaches them, silently.
    The engine's optimum (match.smoothing: off): a smooth warp would pass through them by construction."""
    a = gait_like(np.linspace(0.0, 1.0, N_A), 6, 2)
    b = gait_like(gamma(np.linspace(0.0, 1.0, N_A)), 6, 2)
    dp_only = MatchConfig(refine={"enabled": False}, smoothing="off")
    says = r"2 of 2 landmarks end more.*worst: landmark \d at A frame 3[02]\.0.*slopes \[1/6, 6\] \(refinement off\)"
    with pytest.warns(UserWarning, match=says) as rec:
        m = match_curves(a, b, [30.0, 32.0], [30.0, 90.0], dp_only, frame_time_a_s=1 / 30, frame_time_b_s=1 / 30)
    assert abs(m.residual_frames[1]) > 1.0
    assert len([w for w in rec if "landmarks end more than" in str(w.message)]) == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ok = match_curves(a, b, [30.0, 32.0], [30.0, 90.0], MatchConfig(smoothing="off"), frame_time_a_s=1 / 30,
                          frame_time_b_s=1 / 30)
    assert ok.winner == "refined" and np.abs(ok.residual_frames).max() < 0.1
    with warnings.catch_warnings():  # without landmarks (elastic-reparam) there is nothing to warn about
        warnings.simplefilter("error")
        free = match_curves(a, b, [30.0, 32.0], [30.0, 90.0], dp_only, frame_time_a_s=1 / 30,
                            frame_time_b_s=1 / 30, use_landmarks=False)
    assert abs(free.residual_frames[1]) > 1.0
