"""The ahead-of-time compiled kernels (pipeline.elastic.aot) that ``make install`` builds.

They must be present and current after ``make install`` (which ``make test`` runs first), give the numba
kernels' results, and spare a retime process the numba import.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.elastic import aot

REPO = Path(__file__).resolve().parents[1]

# Runs the DP in its modes and the refinement on seeded pairs; prints what they return as JSON.
_PROBE = r"""
import json, sys
import numpy as np
from pipeline.elastic.align import AlignOptions, align
from pipeline.elastic.dp import dp_warp
from pipeline.elastic.warp_cases import smooth_gamma, strong_gamma, warped_pair

out = {}
for name, gamma, d, n in (("smooth", smooth_gamma, 3, 181), ("strong", strong_gamma, 60, 121)):
    q0, q1, _ = warped_pair(n, n, d, gamma, seed=3)
    th0, th1 = np.array([0.3, 0.7]), np.array([0.33, 0.68])
    runs = {
        "full": dict(lam=2.0),
        "sym": dict(lam=2.0, symmetric=True),
        "exact": dict(lam=1.0, exact=True),
        "band": dict(lam=2.0, band=4),
    }
    for mode, kw in runs.items():
        r = dp_warp(q0, q1, th0, th1, M=6, **kw)
        out[f"{name}/{mode}"] = [r.energy, r.phi.tolist()]
    a = align(q0, q1, th0, th1, options=AlignOptions(M=6))
    out[f"{name}/align"] = [a.energy, a.phi.tolist()]
print(json.dumps({"numba": "numba" in sys.modules, "out": out}))
"""


def _probe(env_aot: str) -> dict:
    env = dict(os.environ, ELASTIC_MOCAP_AOT=env_aot)
    p = subprocess.run([sys.executable, "-c", _PROBE], env=env, cwd=REPO, capture_output=True, text=True,
                       timeout=600, check=True)  # fmt: skip
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_make_install_built_a_current_module():
    mod = aot.load()
    assert mod is not None, "no current ahead-of-time kernels: run `make install` (it builds them)"
    meta = json.loads((Path(aot.__file__).parent / f"{aot.MODULE_NAME}.json").read_text())
    assert meta["tag"] == aot.source_tag()
    for name in (*aot.EXPORTS, "sweep_M6"):
        assert name in meta["exports"] and callable(getattr(mod, name))


def test_compiled_kernels_give_the_numba_results_without_importing_numba():
    if aot.load() is None:
        pytest.fail("no current ahead-of-time kernels: run `make install`")
    compiled, jit = _probe("1"), _probe("0")
    assert compiled["numba"] is False  # the DP, banding and refinement ran without numba
    assert jit["numba"] is True
    assert compiled["out"].keys() == jit["out"].keys()
    for key, (energy, phi) in jit["out"].items():
        e_c, phi_c = compiled["out"][key]
        # the same numba code for the same CPU: equal to rounding at most
        assert e_c == pytest.approx(energy, rel=1e-12, abs=1e-15), key
        np.testing.assert_allclose(phi_c, phi, rtol=0, atol=1e-12, err_msg=key)


def test_stale_or_disabled_module_is_not_used(monkeypatch, tmp_path):
    assert len(aot.source_tag()) == 40
    # a tag file that does not match the sources: the module is stale
    so, meta = aot._paths(tmp_path)
    so.write_bytes(b"")
    meta.write_text(json.dumps({"tag": "0" * 40, "exports": []}))
    monkeypatch.setattr(aot, "_HERE", tmp_path)
    for name in aot._SOURCES:
        (tmp_path / name).write_bytes((REPO / "pipeline" / "elastic" / name).read_bytes())
    aot._load.cache_clear()
    try:
        assert aot.load() is None
        # an edited source changes the tag
        tag = aot.source_tag()
        (tmp_path / "dp.py").write_bytes((tmp_path / "dp.py").read_bytes() + b"\n# edited\n")
        assert aot.source_tag() != tag
        monkeypatch.setenv("ELASTIC_MOCAP_AOT", "0")
        monkeypatch.setattr(aot, "_HERE", Path(aot.__file__).parent)
        aot._load.cache_clear()
        assert aot.load() is None
    finally:
        aot._load.cache_clear()


def test_arrays_of_another_layout_go_to_numba():
    """A compiled kernel would misread a Fortran-ordered array; the argument check sends such calls to numba."""
    if aot.load() is None:
        pytest.fail("no current ahead-of-time kernels: run `make install`")
    from pipeline.elastic import dp_kernels

    used: list[str] = []

    def fallback():
        used.append("numba")
        return dp_kernels._path_cross

    cross = aot.compiled("path_cross", fallback)
    assert cross is not None
    rng = np.random.default_rng(5)
    q0, q1 = rng.standard_normal((40, 3)), rng.standard_normal((40, 3))
    path = np.stack([np.arange(41), np.arange(41)], axis=1).astype(np.int64)
    expected = float(np.sum(q0 * q1)) / 40  # diagonal path: sum_k <q0_k, q1_k> / N
    assert cross(q0, q1, path, 40, 40) == pytest.approx(expected, rel=1e-12)
    assert used == []  # C-contiguous float64: the compiled kernel
    assert cross(np.asfortranarray(q0), q1, path, 40, 40) == pytest.approx(expected, rel=1e-12)
    assert used == ["numba"]
    assert cross(q0, q1, path.astype(np.int32), 40, 40) == pytest.approx(expected, rel=1e-12)
    assert used == ["numba", "numba"]
