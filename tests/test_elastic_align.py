"""Tests of pipeline.elastic.align: DP + refinement on pairs c1 = c0 o gamma with a known gamma."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.elastic.align import Alignment, AlignOptions, align
from pipeline.elastic.energy import landmark_energy, landmark_lambda, symmetric_energy
from pipeline.elastic.warp_cases import WARPS, smooth_gamma, strong_gamma, warped_pair

ROOT = Path(__file__).resolve().parents[1]
N = 200  # test size; bench/refine.py measures n = 1000


def _pair(n: int, d: int, gamma, seed: int = 3):
    return warped_pair(n, n, d, gamma, seed)


@pytest.fixture(scope="module")
def cases():
    out = {}
    for name, g in WARPS.items():
        for d in (3, 60):
            q0, q1, truth = _pair(N, d, g)
            out[name, d] = (q0, q1, truth, align(q0, q1))
    return out


@pytest.mark.parametrize("warp", ["smooth", "strong"])
@pytest.mark.parametrize("d", [3, 60])
def test_align_recovers_the_inverse_warp(cases, warp, d):
    """align finds phi = gamma^-1; the returned energy never exceeds the DP's.

    Tolerance 5e-4 = h/10 at n = 200. Reason: the refined warp minimises a smoothed model whose minimiser is
    O(h^2) from gamma^-1 (bench/refine.py: < 1e-5 at n = 1000; scaled by 25 that is ~2e-4 at n = 200, measured
    7e-6 .. 2e-4 here); the DP alone is 5 to 20 times worse than the bound, so a broken refinement fails.
    """
    q0, q1, truth, al = cases[warp, d]
    assert isinstance(al, Alignment)
    err_dp = np.max(np.abs(al.dp_phi - truth))
    err = np.max(np.abs(al.phi - truth))
    assert err_dp > 2.5e-3  # the DP's own discretisation: the test would be vacuous otherwise
    assert err < 5e-4
    assert al.winner == "refined"
    assert al.energy.total <= al.dp_energy.total
    assert al.refined_energy is not None
    # energies are energy.py's independent recomputation
    e = landmark_energy(q0, q1, al.phi, [], [], 0.0)
    assert al.energy.total == pytest.approx(e.total, rel=1e-12)
    assert al.energy.data == pytest.approx(e.data, rel=1e-12)
    assert al.phi[0] == 0.0 and al.phi[-1] == 1.0 and np.all(np.diff(al.phi) > 0)
    assert al.dp_seconds >= 0 and al.refine_seconds > 0 and al.seconds >= al.refine_seconds


@pytest.mark.parametrize("warp", ["smooth", "strong"])
def test_swapping_the_curves_gives_the_same_energy_within_the_dp_discretisation(cases, warp):
    """E(c0, c1) vs E(c1, c0): in the continuum both are ||q0 - q1 * phi||^2 = ||q1 - q0 * phi^-1||^2; the
    discrete values may differ by at most what the DP's discretisation costs (E_dp - E_refined)."""
    q0, q1, _, al = cases[warp, 3]
    back = align(q1, q0)
    gap = al.dp_energy.total - al.energy.total
    assert gap > 0
    assert abs(back.energy.total - al.energy.total) <= gap
    assert abs(back.energy.total - al.energy.total) <= 0.2 * al.energy.total
    # phi^-1 of one is the other's warp
    t = np.linspace(0.0, 1.0, N)
    assert np.max(np.abs(np.interp(t, back.phi, t) - al.phi)) < 1e-3


def _landmarks(truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Landmarks off the true warp by 2 to 4 frames: a large weight must overrule the data term."""
    th0 = np.array([0.2, 0.5, 0.77])
    th1 = np.interp(th0, np.linspace(0.0, 1.0, N), truth) + np.array([0.01, -0.02, 0.015])
    return th0, th1


@pytest.mark.parametrize("warp", ["smooth", "strong"])
def test_large_landmark_weights_drive_residuals_to_zero(warp):
    q0, q1, truth = _pair(N, 3, WARPS[warp])
    th0, th1 = _landmarks(truth)
    frames = {}
    for w in (1e3, 1e7):
        al = align(q0, q1, th0, th1, landmark_weight=w)
        frames[w] = np.max(np.abs(al.residuals)) * (N - 1)
        assert al.energy.total <= al.dp_energy.total
        assert al.lam == pytest.approx(landmark_lambda(q0, q1, w))
        e = landmark_energy(q0, q1, al.phi, th0, th1, al.lam)
        assert al.energy.landmark == pytest.approx(e.landmark, rel=1e-12)
        np.testing.assert_allclose(al.residuals, np.interp(th0, np.linspace(0, 1, N), al.phi) - th1, atol=1e-15)
    assert frames[1e3] > 1e-2  # a small weight lets the data term pull the landmarks
    assert frames[1e7] < 1e-3  # a large one hits them (a thousandth of a frame)


def test_exact_landmark_mode_hits_subframe_landmarks():
    q0, q1, truth = _pair(N, 3, strong_gamma)
    th0, th1 = _landmarks(truth)
    al = align(q0, q1, th0, th1, options=AlignOptions(exact_landmarks=True))
    dp_frames = np.max(np.abs(np.interp(th0, np.linspace(0, 1, N), al.dp_phi) - th1)) * (N - 1)
    assert 0.05 < dp_frames <= 1.0  # the DP snaps to grid nodes (at most half a frame on each curve)
    assert np.max(np.abs(al.residuals)) * (N - 1) < 1e-3
    assert al.energy.total <= al.dp_energy.total


def test_symmetric_mode_uses_the_symmetric_energy():
    q0, q1, truth = _pair(N, 3, smooth_gamma)
    th0, th1 = _landmarks(truth)
    al = align(q0, q1, th0, th1, landmark_weight=1e6, options=AlignOptions(symmetric=True))
    e = symmetric_energy(q0, q1, al.phi, th0, th1, al.lam)
    assert al.energy.total == pytest.approx(e.total, rel=1e-12)
    assert al.energy.total <= al.dp_energy.total
    assert np.max(np.abs(al.residuals)) * (N - 1) < 0.05
    assert np.max(np.abs(al.residuals_inverse)) * (N - 1) < 0.05


def test_without_refinement_the_dp_warp_is_returned():
    q0, q1, _ = _pair(N, 3, smooth_gamma)
    al = align(q0, q1, options=AlignOptions(refine=False))
    assert al.winner == "dp" and al.refined_energy is None and al.iterations == 0
    np.testing.assert_array_equal(al.phi, al.dp_phi)


def test_invalid_inputs_raise_value_error():
    q0, q1, _ = _pair(40, 3, smooth_gamma)
    bad = q0.copy()
    bad[5, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        align(bad, q1)
    with pytest.raises(ValueError, match="dimension"):
        align(q0, q1[:, :2])
    with pytest.raises(ValueError):
        align(q0[:, 0], q1)
    with pytest.raises(ValueError):
        align(q0, q1, [0.2, 0.4], [0.3])
    with pytest.raises(ValueError):
        align(q0, q1, [np.nan], [0.3])
    with pytest.raises(ValueError):
        align(q0, q1, [0.2], [0.3], landmark_weight=-1.0)
    with pytest.raises(ValueError):
        align(q0, np.ones((400, 3)))  # 39 against 400 segments: no stencil path with slopes in [1/6, 6]


def test_inputs_are_not_modified():
    q0, q1, truth = _pair(60, 3, strong_gamma)
    th0, th1 = np.array([0.3, 0.6]), np.array([0.35, 0.58])
    copies = [x.copy() for x in (q0, q1, th0, th1)]
    align(q0, q1, th0, th1, options=AlignOptions(symmetric=True))
    for x, y in zip((q0, q1, th0, th1), copies, strict=True):
        np.testing.assert_array_equal(x, y)


def test_bench_refine_quick_runs():
    env = dict(os.environ)
    env.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba_cache"))
    out = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "refine.py"), "--quick"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    h = float(re.search(r"\(h = ([\d.e+-]+)\)", out.stdout).group(1))
    rows = re.findall(r"^(smooth|strong)\s+([\d.e+-]+)\s+([\d.e+-]+)\s+\d+x .*?([\d.e+-]+) / ([\d.e+-]+) / "
                      r"([\d.e+-]+)\s+\(winner: (dp|refined)\)$", out.stdout, re.M)
    assert {r[0] for r in rows} == {"smooth", "strong"}
    for _warp, after_dp, after_ref, e_dp, e_ref, e_true in (r[:6] for r in rows):
        after_dp, after_ref, e_dp, e_ref, e_true = map(float, (after_dp, after_ref, e_dp, e_ref, e_true))
        # Refinement recovers gamma^-1 far better than the DP's stencil slopes, to a tenth of a grid step,
        assert after_ref < min(0.2 * after_dp, 0.1 * h)
        # lowers the energy, and ends near the energy of the true warp gamma^-1 (the bench evaluates both).
        assert e_ref <= e_dp and abs(e_ref - e_true) <= 0.05 * e_true


def test_package_reexports_without_shadowing_submodules():
    import importlib
    import types

    pkg = importlib.import_module("pipeline.elastic")
    from pipeline.elastic import AlignOptions as Reexported
    from pipeline.elastic import dp_warp, landmark_energy, refine_warp  # noqa: F401

    assert Reexported is AlignOptions
    import pipeline.elastic.align as align_module
    import pipeline.elastic.srv as srv_module

    assert isinstance(align_module, types.ModuleType) and isinstance(srv_module, types.ModuleType)
    assert align_module.align is align
    assert set(pkg.__all__) >= {"AlignOptions", "Alignment", "dp_warp", "refine_warp", "landmark_energy"}
