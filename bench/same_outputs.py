"""Byte-identity of the outputs across a revision: ``python bench/same_outputs.py [REV]`` (issue #27).

A move of code (the house's folders) must change no output. This script runs the same commands with the package
of revision ``REV`` (default ``HEAD``; its tree unpacked by ``git archive`` into a temporary folder) and with the
working tree's package, each in a fresh output folder, and compares every file written and every command's
standard output byte for byte (a sidecar of a revision before issue #27's ``schema_version`` line is compared
with the tree's without that one line, and the count of such sidecars is printed):

* the demo of ``make demo`` (``inspect``, ``retime`` with USD, warp table, player page and figure, ``blend`` with
  USD and page, ``compare``, ``loop``) on ``sample_bvh/``;
* a retime and a blend of shared real clips (Bandai-Namco walks, from tests/shared_data.py's folder), where it is
  present (said so where not).

Both runs read the same input files (the working tree's ``sample_bvh/`` and the shared clips, by absolute path) and
write under relative paths, so that nothing but the code differs. Each command runs as ``python -m pipeline.cli``
with ``PYTHONPATH`` set to the tree under test (which takes precedence over the editable install). The revision's
numba kernels compile once into a cache folder of their own (about half a minute). Exit status 1 on any
difference, naming the files.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
from shared_data import BANDAI  # noqa: E402

SAMPLES = REPO / "sample_bvh"


def commands() -> list[tuple[str, list[str]]]:
    """``(name, arguments)`` of every command compared; outputs go under the current folder."""
    s = {k: str(SAMPLES / f"{k}.bvh") for k in ("walk_6steps", "walk_limp_late", "walk_obstacle")}
    cmds = [
        ("inspect", ["inspect", s["walk_6steps"], s["walk_limp_late"]]),
        ("retime", ["retime", "--reference", s["walk_6steps"], s["walk_limp_late"], "-o", "retime/limp_on_6steps.bvh",
                    "--usd", "retime/limp_on_6steps.usda", "--warp-out", "retime/warp.csv",
                    "--view", "retime/limp_on_6steps.html", "--plot", "retime/warp.png"]),
        ("blend", ["blend", s["walk_6steps"], s["walk_obstacle"], "--tau", "0.5", "-o", "blend/obstacle_half.bvh",
                   "--usd", "blend/obstacle_half.usda", "--view", "blend/obstacle_half.html"]),
        ("compare", ["compare", s["walk_6steps"], s["walk_limp_late"], "-o", "compare"]),
        ("loop", ["loop", s["walk_6steps"], "-o", "loop/cycle.bvh", "--usd", "loop/cycle.usda"]),
    ]
    normal, tired = BANDAI / "dataset-1_walk_normal_001.bvh", BANDAI / "dataset-1_walk_tired_001.bvh"
    if normal.exists() and tired.exists():
        cmds += [
            ("bandai-retime", ["retime", "--reference", str(normal), str(tired), "-o", "bandai/tired_on_normal.bvh",
                               "--usd", "bandai/tired_on_normal.usda", "--warp-out", "bandai/warp.json"]),
            ("bandai-blend", ["blend", str(normal), str(tired), "--tau", "0.5", "-o", "bandai/half.bvh",
                              "--usd", "bandai/half.usdc"]),
        ]
    else:
        print(f"shared clips not found under {BANDAI}: the real-clip retime and blend are left out")
    return cmds


def unpack(rev: str, into: Path) -> Path:
    """The tree of ``rev`` (``git archive``) under ``into``."""
    data = subprocess.run(["git", "archive", "--format=tar", rev], cwd=REPO, capture_output=True, check=True).stdout
    with tarfile.open(fileobj=BytesIO(data)) as tar:
        tar.extractall(into, filter="data")
    return into


def run_all(tree: Path, out: Path, numba_cache: Path) -> float:
    """Every command of :func:`commands` with the package of ``tree``, outputs under ``out``; the seconds taken."""
    env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=str(numba_cache))
    out.mkdir(parents=True)
    where = subprocess.run([sys.executable, "-c", "import pipeline.cli; print(pipeline.cli.__file__)"], cwd=out,
                           env=env, capture_output=True, text=True, check=True).stdout.strip()
    if not Path(where).resolve().is_relative_to(tree.resolve()):
        raise SystemExit(f"the package under test is {where}, not the one in {tree}")
    t0 = time.perf_counter()
    for name, args in commands():
        res = subprocess.run([sys.executable, "-m", "pipeline.cli", *args], cwd=out, env=env, capture_output=True)
        if res.returncode != 0:
            raise SystemExit(f"{name} failed with the package of {tree} (exit {res.returncode}):\n"
                             f"{res.stderr.decode(errors='replace')}")
        (out / f"{name}.stdout").write_bytes(res.stdout)
    return time.perf_counter() - t0


#: The one line issue #27 added to every sidecar (docs/sidecar.md); keys are sorted, so it is matched wherever it
#: stands.
VERSION_LINE = b' "schema_version": 1,\n'


def _same(old: bytes, new: bytes, rel: str) -> tuple[bool, bool]:
    """``(equal, equal only without the schema_version line)``: a sidecar of a revision before the line existed
    is compared with the tree's with that one line taken out, every other byte as it is."""
    if old == new:
        return True, False
    if rel.endswith(".bvh.json") and b'"schema_version"' not in old and new.count(VERSION_LINE) == 1:
        return old == new.replace(VERSION_LINE, b"", 1), True
    return False, False


def compare_trees(a: Path, b: Path) -> tuple[int, list[str], list[str]]:
    """Number of files compared, the relative paths that differ (or exist on one side only), and the sidecars
    that equal the revision's but for the ``schema_version`` line (:func:`_same`)."""
    fa = {p.relative_to(a).as_posix() for p in a.rglob("*") if p.is_file()}
    fb = {p.relative_to(b).as_posix() for p in b.rglob("*") if p.is_file()}
    diff, versioned = sorted(fa ^ fb), []
    for r in sorted(fa & fb):
        equal, by_version = _same((a / r).read_bytes(), (b / r).read_bytes(), r)
        if not equal:
            diff.append(r)
        elif by_version:
            versioned.append(r)
    return len(fa | fb), diff, versioned


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", nargs="?", default="HEAD", help="the revision to compare with (default HEAD)")
    args = ap.parse_args(argv)
    rev = subprocess.run(["git", "rev-parse", "--short", args.rev], cwd=REPO, capture_output=True, text=True,
                         check=True).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="same_outputs_") as tmp:
        tmp = Path(tmp)
        old = unpack(rev, tmp / "rev")
        t_old = run_all(old, tmp / "out_rev", tmp / "numba_rev")
        t_new = run_all(REPO, tmp / "out_tree", Path(os.environ.get("NUMBA_CACHE_DIR", REPO / ".numba_cache")))
        n, diff, versioned = compare_trees(tmp / "out_rev", tmp / "out_tree")
    print(f"{len(commands())} commands, {n} files (outputs and standard outputs) with the package of {rev} "
          f"({t_old:.1f} s) and of the working tree ({t_new:.1f} s): "
          + ("all byte-identical" if not diff else f"{len(diff)} differ")
          + (f" ({len(versioned)} sidecars but for the schema_version line the revision did not write)"
             if versioned else ""))
    for r in diff:
        print(f"  differs: {r}")
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())
