"""The fast DP kernel's code paths that the small-grid tests do not reach (pipeline.elastic.dp).

Rows longer than the landmark-row chunk (several chunks per row), the per-thread scratch buffers reused across
calls of different sizes, the stencil M = 10 with its three generated passes, and grids of several blocks of G
rows (the full-grid sweep computes G block by block), each against the independent pure-Python DP of
tests/dp_reference.py (no code from dp.py).
"""

from __future__ import annotations

import numpy as np
import pytest
from dp_reference import ref_dp

import pipeline.elastic.dp as dp
import pipeline.elastic.dp_sweep as dps
from pipeline.elastic.dp import GRAM_ROWS, dp_warp


@pytest.mark.parametrize("symmetric", [False, True])
@pytest.mark.parametrize(("N0", "N1", "M"), [(120, 120, 3), (100, 120, 4)])
def test_long_landmark_rows_equal_independent_dp(symmetric, N0, N1, M):
    """Rows of up to ~100 cells with landmark terms (more than one chunk of the landmark-row path)."""
    i = N0 // 2  # the cone's width at the middle row (slopes 1/M .. M from both ends)
    width = min(M * i, N1 - -(-(N0 - i) // M)) - max(-(-i // M), N1 - M * (N0 - i)) + 1
    assert width > dps.LM_CHUNK + 8
    rng = np.random.default_rng(N0 * 1000 + N1 + M)
    q0 = rng.normal(size=(N0, 2))
    q1 = rng.normal(size=(N1, 2))
    th0 = [0.0, 0.2, 0.5 + 0.5 / N0, 0.77]  # at 0, on nodes and between nodes
    th1 = [0.05, 0.3, 0.5, 0.8]
    lam = 3.0
    ref = ref_dp(q0, q1, M, th0, th1, lam, symmetric)
    res = dp_warp(q0, q1, th0, th1, lam=lam, M=M, symmetric=symmetric, band=None)
    assert res.energy == pytest.approx(ref, rel=1e-10)


@pytest.mark.parametrize("symmetric", [False, True])
@pytest.mark.parametrize(
    ("rows", "N0", "N1", "M"), [(GRAM_ROWS, 2 * GRAM_ROWS + 1, 60, 3), (2, 41, 30, 3), (5, 36, 40, 4)]
)
def test_several_gram_blocks_equal_independent_dp(monkeypatch, symmetric, rows, N0, N1, M):
    """The full-grid sweep computes G in blocks of ``rows`` rows, each block reading the M rows before it from the
    block before (2 GRAM_ROWS + 1 rows: three blocks, the last of one row merged into the one before; blocks of
    2 and 5 rows: a block edge every few rows, so that the optimal path crosses many), with landmarks and E_sym's
    recomputed cells."""
    monkeypatch.setattr(dp, "GRAM_ROWS", rows)
    rng = np.random.default_rng(N0 + rows + symmetric)
    q0 = rng.normal(size=(N0, 2))
    q1 = rng.normal(size=(N1, 2))
    th0 = [0.3, (rows + 0.5) / N0, 0.99]  # the second one on the edges into the second block
    th1 = [0.35, 0.5, 0.97]
    lam = 2.0
    ref = ref_dp(q0, q1, M, th0, th1, lam, symmetric)
    res = dp_warp(q0, q1, th0, th1, lam=lam, M=M, symmetric=symmetric, band=None)
    assert res.energy == pytest.approx(ref, rel=1e-10)


def test_m10_equals_independent_dp():
    """M = 10 (63 moves in three passes of the generated kernel), with landmarks."""
    rng = np.random.default_rng(10)
    q0 = rng.normal(size=(22, 2))
    q1 = rng.normal(size=(70, 2))
    th0, th1, lam = [0.3, 0.65], [0.4, 0.6], 2.0
    ref = ref_dp(q0, q1, 10, th0, th1, lam, False)
    res = dp_warp(q0, q1, th0, th1, lam=lam, M=10, band=None)
    assert res.energy == pytest.approx(ref, rel=1e-10)


def test_results_bitwise_stable_across_calls_of_other_sizes():
    """The reused full-grid buffers carry nothing from one call to the next: same inputs, same bits."""
    rng = np.random.default_rng(3)
    qa0, qa1 = rng.normal(size=(300, 4)), rng.normal(size=(280, 4))
    qb0, qb1 = rng.normal(size=(420, 4)), rng.normal(size=(400, 4))
    kw = dict(theta0=[0.4], theta1=[0.45], lam=1.0, M=7, band=None)
    first = dp_warp(qa0, qa1, **kw)
    dp_warp(qb0, qb1, **kw)  # larger: the buffers grow and hold other values
    dp_warp(qa0[:100], qa1[:90], **kw)  # smaller: a prefix of the buffers is reused
    again = dp_warp(qa0, qa1, **kw)
    assert np.array_equal(first.path, again.path)
    assert np.array_equal(first.phi, again.phi)
    assert first.energy == again.energy


def test_stale_generated_kernels_are_pruned(tmp_path, monkeypatch):
    """A day-old generated module of another source version goes, with numba's cache files; the current one,
    a recent other version (maybe another checkout's, in use) and other stencils' modules stay."""
    import os

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    kdir = tmp_path / "elastic_dp_kernels"
    cdir = tmp_path / "elastic_dp_kernels_0123abcd"  # numba's folder for that source folder
    kdir.mkdir()
    cdir.mkdir()
    names = {"keep": "elastic_dp_kernel_M6_aaaa", "old": "elastic_dp_kernel_M6_bbbb",
             "recent": "elastic_dp_kernel_M6_cccc", "other_m": "elastic_dp_kernel_M7_dddd"}  # fmt: skip
    day = dps.STALE_KERNEL_AGE_S
    for label, name in names.items():
        py = kdir / f"{name}.py"
        py.write_text("# generated\n")
        cache = [cdir / f"{name}.sweep-11.py311.nbi", cdir / f"{name}.sweep-11.py311.1.nbc"]
        for f in cache:
            f.write_bytes(b"x")
        age = 0.0 if label == "recent" else 2 * day
        os.utime(py, (py.stat().st_atime - age, py.stat().st_mtime - age))
    removed = dps._prune_stale_kernels(kdir, 6, keep=names["keep"])
    gone = {p.name for p in removed}
    assert gone == {f"{names['old']}.py", f"{names['old']}.sweep-11.py311.nbi", f"{names['old']}.sweep-11.py311.1.nbc"}
    for label in ("keep", "recent", "other_m"):
        assert (kdir / f"{names[label]}.py").exists()
        assert (cdir / f"{names[label]}.sweep-11.py311.nbi").exists()
    assert not (kdir / f"{names['old']}.py").exists()
