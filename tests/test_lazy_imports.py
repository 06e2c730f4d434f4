"""The heavy libraries are imported only by the commands that use them (issue 27: the CLI figure): pxr for
``--usd``, matplotlib for figures, dask for ``batch --scheduler / --dask-local``. Checked in a fresh interpreter
(``sys.modules`` after the real command ran), so that no test's own import hides one."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
HEAVY = ("pxr", "matplotlib", "dask", "distributed")

_PROBE = """
import json, sys
from pipeline.cli.main import main
args = json.loads(sys.argv[1])
if args:
    try:
        main(args, standalone_mode=False)
    except SystemExit:
        pass
print(json.dumps(sorted(m for m in {heavy!r} if m in sys.modules)))
"""


def _heavy_after(args: list[str], cwd: Path) -> list[str]:
    env = dict(os.environ, NUMBA_CACHE_DIR=os.environ.get("NUMBA_CACHE_DIR", str(REPO / ".numba_cache")))
    out = subprocess.run([sys.executable, "-c", _PROBE.format(heavy=HEAVY), json.dumps(args)], cwd=cwd, env=env,
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_importing_the_cli_imports_no_heavy_library(tmp_path):
    assert _heavy_after([], tmp_path) == []


def test_a_retime_without_usd_imports_no_pxr_matplotlib_or_dask(tmp_path, sample_pair):
    a, b = sample_pair
    assert _heavy_after(["retime", "-r", str(a), str(b), "-o", str(tmp_path / "o.bvh"), "-q"], tmp_path) == []
    assert (tmp_path / "o.bvh").is_file()


def test_the_probe_sees_pxr_when_the_retime_writes_usd(tmp_path, sample_pair):
    """The check above can fail: with ``--usd`` the same probe finds pxr."""
    a, b = sample_pair
    found = _heavy_after(["retime", "-r", str(a), str(b), "-o", str(tmp_path / "o.bvh"), "--usd",
                          str(tmp_path / "o.usda"), "-q"], tmp_path)
    assert found == ["pxr"]
