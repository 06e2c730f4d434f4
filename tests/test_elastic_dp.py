"""Tests of pipeline.elastic.dp (docs/design.md section 4, "Dynamic programming"): exactness against brute force,
energies against independent recomputations, warp recovery, landmarks, banded mode, validation."""

from __future__ import annotations

import importlib.util
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from dp_reference import ref_dp

from pipeline.elastic.dp import coprime_stencil, dp_warp
from pipeline.elastic.energy import landmark_energy, symmetric_energy

REPO = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------------------------------------------------
# independent reference computations (pure Python / numpy, no code from dp.py)
# ------------------------------------------------------------------------------------------------------------


def ref_energy(q0, q1, path, th0, th1, lam, symmetric):
    """E(phi) for the piecewise-linear phi through ``path`` by dense merging on the whole of [0, 1].

    Breakpoints: c0's grid, the preimages of c1's grid under phi, and the path's nodes; on each piece the
    integrand |q0_u - sqrt(phi') q1_v|^2 is constant.
    """
    N0, N1 = q0.shape[0], q1.shape[0]
    t_nodes = np.array([p[0] for p in path], dtype=float) / N0
    s_nodes = np.array([p[1] for p in path], dtype=float) / N1
    bps = set(np.arange(N0 + 1) / N0) | set(np.interp(np.arange(N1 + 1) / N1, s_nodes, t_nodes)) | set(t_nodes)
    bps = np.array(sorted(bps))
    data = 0.0
    for x0, x1 in zip(bps[:-1], bps[1:], strict=True):
        if x1 - x0 < 1e-14:
            continue
        tm = 0.5 * (x0 + x1)
        e = np.searchsorted(t_nodes, tm) - 1
        slope = (s_nodes[e + 1] - s_nodes[e]) / (t_nodes[e + 1] - t_nodes[e])
        u = min(int(math.floor(tm * N0)), N0 - 1)
        v = min(int(math.floor(np.interp(tm, t_nodes, s_nodes) * N1)), N1 - 1)
        diff = q0[u] - math.sqrt(slope) * q1[v]
        data += (x1 - x0) * float(diff @ diff)
    lm = 0.0
    for a, b in zip(th0, th1, strict=True):
        lm += lam * (np.interp(a, t_nodes, s_nodes) - b) ** 2
        if symmetric:
            lm += lam * (np.interp(b, s_nodes, t_nodes) - a) ** 2
    return data + lm


def all_paths(N0, N1, moves, through=None):
    """Every stencil path from (0, 0) to (N0, N1) (optionally through the given node), recursively."""
    out = []

    def rec(node, acc):
        if node == (N0, N1):
            if through is None or through in acc:
                out.append(list(acc))
            return
        for a, b in moves:
            nxt = (node[0] + a, node[1] + b)
            if nxt[0] <= N0 and nxt[1] <= N1:
                acc.append(nxt)
                rec(nxt, acc)
                acc.pop()

    rec((0, 0), [(0, 0)])
    return out


def smooth_curve(n, d, seed):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n)[:, None]
    freq = rng.uniform(0.5, 2.5, size=(1, d))
    ph = rng.uniform(0, 2 * np.pi, size=(1, d))
    amp = rng.uniform(0.5, 1.5, size=(1, d))
    return amp * np.sin(2 * np.pi * freq * t + ph) + 0.3 * t


def srv_of(c):
    """SRV of the piecewise-linear curve (written out here, independent of srv.py)."""
    v = np.diff(c, axis=0) * (c.shape[0] - 1)
    nv = np.linalg.norm(v, axis=1)
    q = np.zeros_like(v)
    nz = nv > 0
    q[nz] = v[nz] / np.sqrt(nv[nz])[:, None]
    return q


def gamma(t):
    """Smooth warp with slopes in [0.4, 1.6]."""
    return t + 0.6 * np.sin(2 * np.pi * t) / (2 * np.pi)


def warped_pair(n, d, seed):
    """q0 = srv(c0), q1 = srv(c0 o gamma) on the same grid; the optimal phi is gamma^-1."""
    t = np.linspace(0.0, 1.0, n)
    dense = np.linspace(0.0, 1.0, 20001)
    c_dense = smooth_curve(20001, d, seed)
    c0 = np.array([np.interp(t, dense, c_dense[:, k]) for k in range(d)]).T
    c1 = np.array([np.interp(gamma(t), dense, c_dense[:, k]) for k in range(d)]).T
    return srv_of(c0), srv_of(c1)


def norms(q0, q1):
    return float(np.sum(q0 * q0) / q0.shape[0] + np.sum(q1 * q1) / q1.shape[0])


# ------------------------------------------------------------------------------------------------------------
# stencil
# ------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("M", "K"), [(1, 1), (6, 23), (7, 35), (10, 63)])
def test_stencil_sizes(M, K):
    st = coprime_stencil(M)
    assert st.shape == (K, 2)
    assert len({tuple(r) for r in st.tolist()}) == K
    assert all(1 <= a <= M and 1 <= b <= M and math.gcd(a, b) == 1 for a, b in st.tolist())


# ------------------------------------------------------------------------------------------------------------
# brute force
# ------------------------------------------------------------------------------------------------------------

BRUTE_CASES = {
    "plain": dict(th0=[], th1=[], lam=0.0, symmetric=False),
    "on_nodes": dict(th0=[3 / 7], th1=[2 / 6], lam=3.0, symmetric=False),
    "between_nodes": dict(th0=[0.37, 0.81], th1=[0.55, 0.7], lam=5.0, symmetric=False),
    "theta0_zero": dict(th0=[0.0, 0.5], th1=[0.2, 0.4], lam=4.0, symmetric=False),
    "symmetric": dict(th0=[0.37, 0.81], th1=[0.55, 0.7], lam=5.0, symmetric=True),
    "symmetric_zero_ends": dict(th0=[0.0, 0.6, 1.0], th1=[0.3, 0.1, 1.0], lam=2.0, symmetric=True),
    "symmetric_theta1_zero": dict(th0=[0.45], th1=[0.0], lam=2.0, symmetric=True),
}


@pytest.mark.parametrize("case", sorted(BRUTE_CASES))
@pytest.mark.parametrize(("N0", "N1", "M"), [(7, 6, 3), (5, 7, 4)])
def test_dp_equals_brute_force(case, N0, N1, M):
    c = BRUTE_CASES[case]
    rng = np.random.default_rng(N0 * 10 + N1)
    q0 = rng.normal(size=(N0, 3))
    q1 = rng.normal(size=(N1, 3))
    moves = coprime_stencil(M).tolist()
    paths = all_paths(N0, N1, moves)
    assert len(paths) > 20
    energies = [ref_energy(q0, q1, p, c["th0"], c["th1"], c["lam"], c["symmetric"]) for p in paths]
    best = min(energies)
    res = dp_warp(q0, q1, c["th0"], c["th1"], lam=c["lam"], M=M, symmetric=c["symmetric"], band=None)
    assert res.energy == pytest.approx(best, rel=1e-10, abs=1e-12)
    # the reported energy is the energy of the reported path
    e_path = ref_energy(q0, q1, [tuple(p) for p in res.path.tolist()], c["th0"], c["th1"], c["lam"], c["symmetric"])
    assert res.energy == pytest.approx(e_path, rel=1e-10, abs=1e-12)
    assert res.data + res.landmark == pytest.approx(res.energy, rel=1e-14)


@pytest.mark.parametrize("symmetric", [False, True])
def test_exact_mode_brute_force(symmetric):
    """Exact mode = the optimum over the paths through the snapped landmark node."""
    N0, N1, M = 7, 7, 3
    rng = np.random.default_rng(5)
    q0 = rng.normal(size=(N0, 2))
    q1 = rng.normal(size=(N1, 2))
    th0, th1 = [0.41], [0.66]  # snaps to (round(2.87), round(4.62)) = (3, 5)
    paths = all_paths(N0, N1, coprime_stencil(M).tolist(), through=(3, 5))
    best = min(ref_energy(q0, q1, p, [], [], 0.0, False) for p in paths)
    res = dp_warp(q0, q1, th0, th1, M=M, exact=True, symmetric=symmetric, band=None)
    assert res.energy == pytest.approx(best, rel=1e-10)
    assert [3, 5] in res.path.tolist()
    assert res.landmark == 0.0
    assert abs(res.residuals[0]) <= 0.5 / 7 + M * 0.5 / 7  # half a frame on c1, plus half a frame on c0 times slope


@pytest.mark.parametrize("symmetric", [False, True])
@pytest.mark.parametrize(("N0", "N1", "M"), [(24, 20, 3), (18, 22, 7)])
def test_dp_equals_independent_dp_medium(symmetric, N0, N1, M):
    """Grids large enough that most rows go through the generated fast kernel, landmarks on and off nodes."""
    rng = np.random.default_rng(N0 + 7 * N1 + M)
    q0 = rng.normal(size=(N0, 3))
    q1 = rng.normal(size=(N1, 3))
    th0 = [0.0, 0.31, 0.5, 0.9]
    th1 = [0.1, 0.4, 0.45, 0.9]
    lam = 4.0
    ref = ref_dp(q0, q1, M, th0, th1, lam, symmetric)
    res = dp_warp(q0, q1, th0, th1, lam=lam, M=M, symmetric=symmetric, band=None)
    assert res.energy == pytest.approx(ref, rel=1e-10)
    ref0 = ref_dp(q0, q1, M, [], [], 0.0, False)
    assert dp_warp(q0, q1, M=M, band=None).energy == pytest.approx(ref0, rel=1e-10)


# ------------------------------------------------------------------------------------------------------------
# energies against energy.py
# ------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("symmetric", [False, True])
@pytest.mark.parametrize(("n0", "n1", "M"), [(61, 61, 6), (50, 71, 7), (80, 45, 10)])
def test_energy_matches_energy_module(symmetric, n0, n1, M):
    rng = np.random.default_rng(n0 + n1 + M)
    q0 = rng.normal(size=(n0 - 1, 5))
    q1 = rng.normal(size=(n1 - 1, 5))
    th0 = np.array([0.0, 0.23, 0.5, 0.77, 1.0])
    th1 = np.array([0.1, 0.2, 0.61, 0.7, 1.0])
    lam = 3.0
    q0c, q1c, th0c, th1c = q0.copy(), q1.copy(), th0.copy(), th1.copy()
    res = dp_warp(q0, q1, th0, th1, lam=lam, M=M, symmetric=symmetric, band=None)
    f = symmetric_energy if symmetric else landmark_energy
    ref = f(q0, q1, res.phi, th0, th1, lam)
    tol = 1e-9 * norms(q0, q1)
    assert abs(res.energy - ref.total) <= tol
    assert abs(res.data - ref.data) <= tol
    assert abs(res.landmark - ref.landmark) <= tol
    # inputs untouched
    for x, y in [(q0, q0c), (q1, q1c), (th0, th0c), (th1, th1c)]:
        np.testing.assert_array_equal(x, y)
    # phi: node values, 0 to 1, strictly increasing, agrees with the path
    assert res.phi.shape == (n0,)
    assert res.phi[0] == 0.0 and res.phi[-1] == 1.0
    assert np.all(np.diff(res.phi) > 0)
    np.testing.assert_allclose(res.phi[res.path[:, 0]], res.path[:, 1] / (n1 - 1), rtol=0, atol=1e-15)
    # optimality sanity: the identity-like diagonal warp is never better
    if n0 == n1:
        assert res.energy <= f(q0, q1, np.linspace(0, 1, n0), th0, th1, lam).total + tol


# ------------------------------------------------------------------------------------------------------------
# warp recovery, landmarks
# ------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("d", "n"), [(3, 201), (60, 151)])
def test_known_warp_recovered(d, n):
    q0, q1 = warped_pair(n, d, seed=d)
    res = dp_warp(q0, q1, M=6, band=None)
    t = np.linspace(0.0, 1.0, n)
    dense = np.linspace(0.0, 1.0, 20001)
    ginv = np.interp(t, gamma(dense), dense)
    err = np.max(np.abs(res.phi - ginv))
    assert err < 3.0 / (n - 1), err  # within a few grid cells
    # the data energy is close to zero (c1 o phi = c0 up to the grid)
    assert res.data < 1e-3 * norms(q0, q1)
    # the identity warp is much worse
    ident = landmark_energy(q0, q1, t, [], [], 0.0).total
    assert ident > 20 * res.energy


def test_large_weight_drives_residuals_to_zero():
    n = 101
    q0, q1 = warped_pair(n, 3, seed=1)
    # landmarks on grid nodes that disagree with the warp
    th0 = np.array([0.3, 0.7])
    th1 = np.array([0.4, 0.6])  # gamma^-1 gives about 0.21 and 0.79
    free = dp_warp(q0, q1, M=6, band=None)
    r_free = np.abs(np.interp(th0, np.linspace(0, 1, n), free.phi) - th1)
    assert r_free.min() > 0.02
    prev = np.inf
    for lam in [1.0, 100.0, 1e6]:
        res = dp_warp(q0, q1, th0, th1, lam=lam, M=6, band=None)
        r = np.max(np.abs(res.residuals))
        assert r <= prev + 1e-12
        prev = r
    assert prev < 1e-9
    assert np.all(np.abs(res.residuals_inverse) < 1e-9)


def test_exact_mode_hits_landmarks():
    n0, n1 = 101, 121
    q0, _ = warped_pair(n0, 3, seed=2)
    _, q1 = warped_pair(n1, 3, seed=2)
    th0 = np.array([0.25, 0.5, 0.75])
    th1 = np.array([0.1, 0.6, 0.85])  # on c1's nodes (120 segments)
    res = dp_warp(q0, q1, th0, th1, M=6, exact=True, band=None)
    np.testing.assert_allclose(res.residuals, 0.0, atol=1e-14)
    # subframe landmarks: the snapped node is hit, residual at most half a frame of each grid (times slope)
    th0s = np.array([0.253, 0.5049])
    th1s = np.array([0.1037, 0.6012])
    res = dp_warp(q0, q1, th0s, th1s, M=6, exact=True, band=None)
    path = {tuple(p) for p in res.path.tolist()}
    for a, b in zip(th0s, th1s, strict=True):
        assert (round(a * 100), round(b * 120)) in path
    assert np.all(np.abs(res.residuals) <= 0.5 / 120 + 6 * 0.5 / 100)
    # exact mode energy is the data energy of its phi and at least the unconstrained optimum
    free = dp_warp(q0, q1, M=6, band=None)
    assert res.energy == pytest.approx(landmark_energy(q0, q1, res.phi, [], [], 0.0).total, rel=1e-12)
    assert res.energy >= free.energy - 1e-12


# ------------------------------------------------------------------------------------------------------------
# banded mode
# ------------------------------------------------------------------------------------------------------------


def test_banded_equals_full_n500():
    n = 500
    q0, q1 = warped_pair(n, 3, seed=7)
    th0, th1 = np.array([0.3, 0.6]), np.array([0.35, 0.62])
    full = dp_warp(q0, q1, th0, th1, lam=1.0, M=7, band=None)
    msgs: list[str] = []
    bd = dp_warp(q0, q1, th0, th1, lam=1.0, M=7, band=8, log=msgs.append)
    assert bd.banded and not full.banded
    assert bd.cells < full.cells / 5
    assert abs(bd.energy - full.energy) <= 1e-6 * abs(full.energy)
    ref = landmark_energy(q0, q1, bd.phi, th0, th1, 1.0).total
    assert abs(bd.energy - ref) <= 1e-9 * norms(q0, q1)


def test_banded_exact_and_symmetric_match_full():
    n0, n1 = 300, 260
    q0, _ = warped_pair(n0, 4, seed=3)
    _, q1 = warped_pair(n1, 4, seed=3)
    th0, th1 = np.array([0.3, 0.61]), np.array([0.2, 0.5])
    for kw in [dict(exact=True), dict(lam=2.0, symmetric=True)]:
        full = dp_warp(q0, q1, th0, th1, M=6, band=None, **kw)
        bd = dp_warp(q0, q1, th0, th1, M=6, band=4, **kw)
        assert bd.banded
        assert abs(bd.energy - full.energy) <= 1e-6 * abs(full.energy)


def test_banded_without_shared_structure_is_valid():
    """Banding is a heuristic: on unrelated curves it returns a valid stencil path, never below the optimum."""
    rng = np.random.default_rng(11)
    q0 = rng.normal(size=(299, 3))
    q1 = rng.normal(size=(299, 3))
    full = dp_warp(q0, q1, M=6, band=None)
    bd = dp_warp(q0, q1, M=6, band=4)
    assert bd.energy >= full.energy - 1e-9 * norms(q0, q1)
    steps = np.diff(bd.path, axis=0)
    moves = {tuple(m) for m in coprime_stencil(6).tolist()}
    assert all(tuple(s) in moves for s in steps.tolist())
    ref = landmark_energy(q0, q1, bd.phi, [], [], 0.0).total
    assert abs(bd.energy - ref) <= 1e-9 * norms(q0, q1)


def test_auto_band_switch(monkeypatch):
    import pipeline.elastic.dp as dpmod

    q0, q1 = warped_pair(201, 2, seed=4)
    monkeypatch.setattr(dpmod, "AUTO_BAND_CELLS", 10_000)
    msgs: list[str] = []
    res = dp_warp(q0, q1, M=6, log=msgs.append)
    assert res.banded and any("banded" in m for m in msgs)
    monkeypatch.setattr(dpmod, "AUTO_BAND_CELLS", 10**9)
    assert not dp_warp(q0, q1, M=6).banded


# ------------------------------------------------------------------------------------------------------------
# validation
# ------------------------------------------------------------------------------------------------------------


def test_infeasible_slope_names_counts():
    rng = np.random.default_rng(0)
    q0 = rng.normal(size=(10, 2))
    q1 = rng.normal(size=(100, 2))
    with pytest.raises(ValueError, match=r"11 samples.*101 samples"):
        dp_warp(q0, q1, M=6)
    dp_warp(q0, q1, M=10, band=None)  # 100 / 10 = 10 fits M = 10
    # exact landmarks too close on c1 for the stencil between them
    q1b = rng.normal(size=(20, 2))
    with pytest.raises(ValueError, match="infeasible"):
        dp_warp(q0, q1b, [0.2, 0.5], [0.5, 0.52], M=6, exact=True)


@pytest.mark.parametrize(
    "bad",
    [
        dict(q0=np.array([[np.nan, 0.0], [1.0, 1.0]])),
        dict(q0=np.zeros((0, 2))),
        dict(q0=np.zeros(5)),
        dict(q1=np.ones((4, 3))),
        dict(theta0=[np.nan], theta1=[0.5]),
        dict(theta0=[0.5], theta1=[]),
        dict(theta0=[1.5], theta1=[0.5]),
        dict(lam=-1.0, theta0=[0.5], theta1=[0.5]),
        dict(lam=np.inf),
        dict(band="wide"),
        dict(band=0),
        dict(M=0),
        dict(M=13),
    ],
)
def test_invalid_inputs(bad):
    kw = dict(q0=np.ones((4, 2)), q1=np.ones((5, 2)))
    kw.update(bad)
    with pytest.raises(ValueError):
        dp_warp(**kw)


def test_bench_quick_runs():
    out = subprocess.run(
        [sys.executable, str(REPO / "bench" / "dp.py"), "--quick"],
        capture_output=True, text=True, timeout=300, cwd=REPO,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    rows = {}
    for line in out.stdout.splitlines():
        m = re.match(r"^\s*(\d+)\s+(\d+)\s+(full|full/0|banded)\s+([\d.]+)\s+([\d.]+)\s+(\d+)\s+([\d.]+)", line)
        if m:
            rows[(int(m.group(1)), int(m.group(2)), m.group(3))] = float(m.group(7))
    # A larger stencil holds the smaller one's moves (M = 6 within 7 within 10): its optimum is never higher.
    for n in (60, 100):
        assert rows[(n, 10, "full")] <= rows[(n, 7, "full")] <= rows[(n, 6, "full")] + 1e-8, n
    # Dropping the landmark penalty can only lower the optimum.
    for M in (6, 7, 10):
        assert rows[(100, M, "full/0")] <= rows[(100, M, "full")] + 1e-8
    # The printed optimum is the one an independent pure-Python DP finds on the bench's own problem.
    spec = importlib.util.spec_from_file_location("bench_dp", REPO / "bench" / "dp.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    q0, q1, th1 = bench.make_pair(60)
    ref = ref_dp(q0, q1, 6, list(bench.THETA0), list(th1), bench.lam_for(q0, q1), False)
    assert rows[(60, 6, "full")] == pytest.approx(ref, abs=1e-8)
