"""The elastic core as plain code: ``make install``'s cache warm-up runs and fills numba's cache, and no module of
pipeline/elastic reaches into numba's internals, its ahead-of-time compiler or llvmlite."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ELASTIC = REPO / "pipeline" / "elastic"


def test_warm_entry_point_fills_the_numba_cache(tmp_path):
    """``python -m pipeline.elastic.warm 3`` compiles every kernel (M = 3 keeps it quick) into NUMBA_CACHE_DIR."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    p = subprocess.run([sys.executable, "-m", "pipeline.elastic.warm", "3"], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=600)  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "numba cache warm for M = 3" in p.stdout
    index = {f.name.split("-")[0] for f in tmp_path.rglob("*.nbi")}
    kernels = ["dp_kernels._" + k for k in ("traceback", "path_cross", "band_gram", "coarsen_srv", "fix_cells")]
    kernels += ["refine_kernels._" + k for k in ("smoothed_sums", "lbfgs_pull", "lbfgs_push", "lbfgs_transport")]
    for kernel in kernels:
        assert kernel in index, (kernel, sorted(index))
    assert any(name.startswith("elastic_dp_kernel_M3_") and name.endswith(".sweep") for name in index), index
    generated = list((tmp_path / "elastic_dp_kernels").glob("elastic_dp_kernel_M3_*.py"))
    assert len(generated) == 1
    compile(generated[0].read_text(), str(generated[0]), "exec")  # the generated sweep is plain Python


def _imports(path: Path) -> set[str]:
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
    return out


def test_no_numba_internals_in_the_elastic_core():
    forbidden = ("llvmlite", "numba.core", "numba.pycc", "numba.extending", "numba.np")
    sources = sorted(ELASTIC.glob("*.py"))
    assert len(sources) > 10
    for path in sources:
        bad = sorted(m for m in _imports(path) if m.startswith(forbidden))
        assert not bad, (path.name, bad)
        text = path.read_text()
        for word in ("llvmlite", "numba.core", "numba.pycc", "numba.extending"):
            assert word not in text, (path.name, word)
    # the generated sweep imports numba, math, numpy and the kernels only
    from pipeline.elastic.dp_sweep import sweep_source

    src = sweep_source(6)
    tree = ast.parse(src)
    mods = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    mods |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert mods == {"math", "numba", "numpy", "pipeline.elastic.dp_kernels"}
