"""The benchmarks bench/quality.py and bench/pipeline.py run in --quick mode and print their figures."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BANDAI = REPO.parent / "shared" / "data" / "bvh" / "bandai-namco"


def _run(script: str) -> str:
    env = dict(os.environ)
    env.setdefault("NUMBA_CACHE_DIR", str(REPO / ".numba_cache"))
    res = subprocess.run([sys.executable, str(REPO / "bench" / script), "--quick"], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, f"{script} --quick exited {res.returncode}:\n{res.stdout}\n{res.stderr}"
    return res.stdout


def _floats(text: str) -> list[float]:
    return [float(x) for x in re.findall(r"-?\d+\.\d+", text)]


@pytest.mark.skipif(not BANDAI.is_dir(), reason=f"shared Bandai-Namco clips absent ({BANDAI})")
def test_quality_quick_prints_the_method_table_and_sweep():
    out = _run("quality.py")
    assert "dataset-1_walk_normal_001 onto dataset-1_walk_tired_001" in out
    header = next(line for line in out.splitlines() if line.startswith("pair (B onto A)"))
    for method in ("uniform", "dtw", "elastic-reparam", "elastic-landmarks"):
        assert method in header
    row = next(line for line in out.splitlines() if line.startswith("dataset-1 normal->tired"))
    vals = _floats(row)
    # mean / max per method: 4 pairs of non-negative figures in ms, max >= mean
    assert len(vals) >= 8
    for mean, mx in zip(vals[0:8:2], vals[1:8:2], strict=True):
        assert 0.0 <= mean <= mx
    assert "landmark_weight sweep" in out
    sweep_rows = [line for line in out.splitlines() if re.match(r"1e\+0[4-6]\s", line)]
    assert len(sweep_rows) >= 2
    # residuals at the used landmarks shrink (or stay) as the weight grows
    max_res = [_floats(r)[3] for r in sweep_rows]
    assert max_res[-1] <= max_res[0] + 1e-9
    assert "summary: elastic-landmarks closest on every pair?" in out


def test_pipeline_quick_prints_wall_rss_and_stages():
    out = _run("pipeline.py")
    line = next(ln for ln in out.splitlines() if ln.strip().startswith("warm, best of"))
    wall, _, rss, _ = _floats(line)[:4]
    assert 0.0 < wall < 120.0
    assert 10.0 < rss < 100000.0  # MB, a real process was measured
    assert "30 joints" in out
    for stage in ("parse", "unroll", "landmarks", "match", "retime", "export", "total"):
        assert re.search(rf"^\s+{stage}\s+\d+\.\d+\s+\d+\.\d+", out, re.M), stage
    assert "import pipeline.cli" in out
    assert re.search(r"out\.usda \d+\.\d+ MB", out)
