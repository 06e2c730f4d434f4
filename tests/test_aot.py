"""The ahead-of-time compiled kernels (pipeline.elastic.aot) that ``make install`` builds.

They must be present and current after ``make install`` (which ``make test`` runs first), give the numba
kernels' results, and spare a retime process the numba import.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.elastic import aot

REPO = Path(__file__).resolve().parents[1]

# The build's own probe problems (every kernel, every DP mode, the refinement), in a fresh process.
_PROBE = "import json, sys; from pipeline.elastic import aot; r = aot.probe_results(); " \
         "print(json.dumps({'numba': 'numba' in sys.modules, 'out': r}))"


def _probe(env_aot: str) -> dict:
    env = dict(os.environ, ELASTIC_MOCAP_AOT=env_aot)
    env.pop("ELASTIC_MOCAP_AOT_DIR", None)
    p = subprocess.run([sys.executable, "-c", _PROBE], env=env, cwd=REPO, capture_output=True, text=True,
                       timeout=600, check=True)  # fmt: skip
    return json.loads(p.stdout.strip().splitlines()[-1])


def _require_module() -> None:
    if aot.load() is None:
        if shutil.which("cc") is None and shutil.which("gcc") is None:
            pytest.skip("no C compiler on this machine: make install cannot build the ahead-of-time kernels")
        pytest.fail("no current ahead-of-time kernels: run `make install` (it builds them)")


def test_make_install_built_a_current_module():
    _require_module()
    mod = aot.load()
    meta = json.loads((Path(aot.__file__).parent / f"{aot.MODULE_NAME}.json").read_text())
    assert meta["tag"] == aot.source_tag()
    for name in (*aot.EXPORTS, "sweep_M6"):
        assert name in meta["exports"] and callable(getattr(mod, name))
    # `python -m pipeline.elastic.aot --check` (what make install asks) agrees, also with ELASTIC_MOCAP_AOT=0
    env = dict(os.environ, ELASTIC_MOCAP_AOT="0")
    p = subprocess.run([sys.executable, "-m", "pipeline.elastic.aot", "--check"], env=env, cwd=REPO,
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert p.returncode == 0 and "current" in p.stdout


def test_compiled_kernels_give_the_numba_results_without_importing_numba():
    _require_module()
    compiled, jit = _probe("1"), _probe("0")
    assert compiled["numba"] is False  # the DP, banding and refinement ran without numba
    assert jit["numba"] is True
    assert compiled["out"].keys() == jit["out"].keys()
    for key, (energy, phi) in jit["out"].items():
        e_c, phi_c = compiled["out"][key]
        # the same numba code for the same CPU: equal to rounding at most
        assert e_c == pytest.approx(energy, rel=1e-12, abs=1e-15), key
        np.testing.assert_allclose(phi_c, phi, rtol=0, atol=1e-12, err_msg=key)


@pytest.mark.parametrize("source", aot._SOURCES)
def test_an_edited_kernel_source_makes_the_module_stale(source, tmp_path):
    # the compiled code comes from these files; each one's bytes are in the tag
    assert {"dp_kernels.py", "refine.py", "dp.py"} <= set(aot._SOURCES)
    for name in aot._SOURCES:
        (tmp_path / name).write_bytes((REPO / "pipeline" / "elastic" / name).read_bytes())
    tag = aot.source_tag(tmp_path)
    assert tag == aot.source_tag() and len(tag) == 40
    (tmp_path / source).write_bytes((tmp_path / source).read_bytes() + b"\n# edited\n")
    assert aot.source_tag(tmp_path) != tag


def test_stale_or_disabled_module_is_not_used(monkeypatch, tmp_path):
    _require_module()
    # a module file beside a tag that does not match the sources: not loaded (the tag decides, not the file)
    so, meta = aot._paths(tmp_path)
    shutil.copyfile(aot._paths(aot._HERE)[0], so)
    info = json.loads(aot._paths(aot._HERE)[1].read_text())
    meta.write_text(json.dumps(dict(info, tag="0" * 40)))
    monkeypatch.setenv("ELASTIC_MOCAP_AOT_DIR", str(tmp_path))
    aot._load.cache_clear()
    try:
        assert aot.load() is None
        meta.write_text(json.dumps(info))  # the right tag: the same file is loaded
        aot._load.cache_clear()
        assert aot.load() is not None
        monkeypatch.setenv("ELASTIC_MOCAP_AOT", "0")  # disabled
        aot._load.cache_clear()
        assert aot.load() is None
    finally:
        aot._load.cache_clear()


def test_arguments_of_another_type_go_to_numba():
    """A compiled kernel would misread a Fortran-ordered or byte-swapped array or a float where it takes an int,
    and write into a read-only array; the argument check sends such calls to numba."""
    _require_module()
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
    assert used == ["numba"] * 2
    with pytest.raises(Exception):  # noqa: B017 - numba does not take byte-swapped arrays (the AOT one misreads them)
        cross(q0.astype(">f8"), q1, path, 40, 40)
    assert used == ["numba"] * 3
    assert cross(q0, q1, path, 40.0, 40) == pytest.approx(expected, rel=1e-12)  # a float where it takes an int
    assert used == ["numba"] * 4
    # a kernel that writes: band_gram fills Gbuf; a read-only Gbuf goes to numba, which refuses to write it
    band_gram = aot.compiled("band_gram", lambda: used.append("numba") or dp_kernels._band_gram)
    assert band_gram is not None
    c_lo = np.zeros(40, dtype=np.int64)
    c_hi = np.full(40, 39, dtype=np.int64)
    gbase = np.arange(40, dtype=np.int64) * 40
    gbuf = np.zeros(1600)
    band_gram(q0, q1, c_lo, c_hi, gbase, gbuf)
    np.testing.assert_allclose(gbuf.reshape(40, 40), q0 @ q1.T, rtol=1e-12, atol=1e-12)
    assert used == ["numba"] * 4
    frozen = np.zeros(1600)
    frozen.setflags(write=False)
    with pytest.raises(Exception):  # noqa: B017 - numba: cannot write a read-only array
        band_gram(q0, q1, c_lo, c_hi, gbase, frozen)
    assert used == ["numba"] * 5 and not frozen.any()
