"""The three CLI figures of issue 27, printed in one run (docs/design.md section 7):

1. ``elastic-mocap retime`` of two 2000-frame, 120 fps, 30-joint clips with ``--usd``, warm numba cache: the whole
   process, best and median of 5 after a warm-up run. Target: <= 2.5 s on 2 cores.
2. The DP at n = 1000, d = 60, M = 7 with landmarks against fdasrsf 2.7.3's DP2 (nbhd_dim 7) on the same pair:
   in a fresh process, after :func:`pipeline.elastic.warm.warm` (what ``make install`` runs), the first
   full-size call and the best of 7 later ones, wall and thread CPU. Target: >= 1000x for both (CPU against CPU,
   the ratio a busy machine moves least).
3. A Dask worker's time per clip against a process pool worker's, one worker each, the same clips (the
   ``seconds`` of each clip's row, measured inside the worker; also its thread's CPU seconds), the median over
   three alternating rounds. Target: <= 1.15x.

    python bench/cli_figures.py [--quick]    (--quick: 400-frame clips, n = 200, 3 batch clips; no targets)

The machine may be shared: each figure prints the load average beside it; wall figures are the minimum (and
median) over runs, the batch's also the CPU seconds of the thread that ran each clip.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
BENCH = Path(__file__).resolve().parent
os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO / ".numba_cache"))
sys.path.insert(0, str(REPO))

CLI = Path(sys.executable).parent / "elastic-mocap"
TARGET_RETIME_S = 2.5
TARGET_DP_RATIO = 1000.0
TARGET_DASK_RATIO = 1.15


def _bench_module(name: str):
    """A sibling benchmark script as a module (``bench/pipeline.py`` cannot be imported as ``pipeline``)."""
    spec = importlib.util.spec_from_file_location(f"bench_{name}", BENCH / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def retime_figure(tmp: Path, n_frames: int, runs: int) -> tuple[float, float]:
    """(best, median) wall seconds of the whole retime process with --usd, after one warm-up run."""
    from pipeline.io.bvh import write_bvh

    pb = _bench_module("pipeline")
    a, b = tmp / "a.bvh", tmp / "b.bvh"
    write_bvh(pb.make_clip(n_frames, cadence=110.0, limp=0.0, seed=1), a)
    write_bvh(pb.make_clip(n_frames, cadence=96.0, limp=0.2, seed=2), b)
    args = [str(CLI), "retime", "-r", str(a), str(b), "-o", str(tmp / "o.bvh"), "--usd", str(tmp / "o.usda"), "-q"]
    walls = []
    for k in range(runs + 1):
        t = time.perf_counter()
        subprocess.run(args, check=True, capture_output=True)
        if k:  # the first run is the warm-up (page cache, numba's index files)
            walls.append(time.perf_counter() - t)
    return min(walls), statistics.median(walls)


#: The DP figure's process: warm as after make install, then the first full-size call, then the best of REPS.
_DP_PROCESS = """
import json, sys, time
sys.path.insert(0, sys.argv[1])
from threadpoolctl import threadpool_limits
threadpool_limits(1)
import importlib.util
spec = importlib.util.spec_from_file_location("bench_dp", sys.argv[2]); bdp = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bdp)
from pipeline.elastic.dp import dp_warp
from pipeline.elastic.warm import warm
n, reps = int(sys.argv[3]), int(sys.argv[4])
q0, q1, th1 = bdp.make_pair(n)
lam = bdp.lam_for(q0, q1)
warm()
def one():
    t, c = time.perf_counter(), time.thread_time()
    dp_warp(q0, q1, bdp.THETA0, th1, lam=lam, M=7, band=None)
    return time.perf_counter() - t, time.thread_time() - c
first = one()
runs = [one() for _ in range(reps)]
later = (min(r[0] for r in runs), min(r[1] for r in runs))
fd = bdp.fdasrsf_funcs()
dp2 = None
if fd is not None:
    t, c = time.perf_counter(), time.thread_time()
    fd[0](q0, q1)
    dp2 = (time.perf_counter() - t, time.thread_time() - c)
print(json.dumps({"first": first, "later": later, "dp2": dp2}))
"""


def dp_figure(n: int, reps: int) -> dict:
    out = subprocess.run([sys.executable, "-c", _DP_PROCESS, str(REPO), str(BENCH / "dp.py"), str(n), str(reps)],
                         check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def batch_figure(tmp: Path, n_clips: int, quick: bool, rounds: int = 3) -> dict[str, tuple[float, float]]:
    """Median (wall, CPU) seconds of one clip inside a worker, per executor, one warm worker each.

    Both executors stay open and take turns, ``rounds`` times (the order swapped each round), so that a change of
    the machine's load falls on both alike: one batch each gave ratios from 0.9x to 1.4x on a shared VM."""
    from contextlib import ExitStack

    from pipeline.batch import run_batch
    from pipeline.batch.executors import open_executor
    from pipeline.config import Config

    bb = _bench_module("batch")
    ref, _frames = bb.make_clips(tmp, n_clips, quick)
    warm = tmp / "warm"
    for p in sorted((tmp / "clips").rglob("*.bvh"))[:2]:
        (warm / p.name).parent.mkdir(parents=True, exist_ok=True)
        (warm / p.name).write_bytes(p.read_bytes())
    kinds = ("pool", "dask")
    rows: dict[str, list[dict]] = {kind: [] for kind in kinds}
    with ExitStack() as stack:
        opened = {kind: stack.enter_context(open_executor(kind, workers=1, dask_local=1 if kind == "dask" else None))
                  for kind in kinds}
        for kind, (ex, n) in opened.items():
            run_batch(ref, warm, tmp / f"warm_{kind}", Config(), force=True, executor=ex, workers=n)
        for r in range(rounds):
            for kind in (kinds if r % 2 == 0 else kinds[::-1]):
                ex, n = opened[kind]
                res = run_batch(ref, tmp / "clips", tmp / f"out_{kind}", Config(), force=True, executor=ex, workers=n)
                rows[kind] += [row for row in res.rows if row.get("seconds")]
    return {kind: (statistics.median(r["seconds"] for r in rs), statistics.median(r["cpu_seconds"] for r in rs))
            for kind, rs in rows.items()}


def _verdict(ok: bool, quick: bool) -> str:
    return "(quick: no target)" if quick else ("OK" if ok else "MISSED")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (seconds), no targets")
    args = ap.parse_args()
    quick = args.quick
    print(f"CLI figures (issue 27), {os.cpu_count()} cores, load average {_load()}")
    with tempfile.TemporaryDirectory() as scratch:
        tmp = Path(scratch)
        n_frames = 400 if quick else 2000
        (tmp / "retime").mkdir()
        best, med = retime_figure(tmp / "retime", n_frames, 2 if quick else 5)
        print(f"1. retime --usd, two {n_frames}-frame clips, warm: best {best:.2f} s, median {med:.2f} s "
              f"(target <= {TARGET_RETIME_S} s) {_verdict(best <= TARGET_RETIME_S, quick)}  [load {_load()}]")

        n = 200 if quick else 1000
        dp = dp_figure(n, 3 if quick else 7)
        (fw, fc), (lw, lc) = dp["first"], dp["later"]
        line = f"2. DP n={n} M=7 with landmarks: first full-size call {fw * 1e3:.1f} ms wall / {fc * 1e3:.1f} ms " \
               f"CPU, later best {lw * 1e3:.1f} / {lc * 1e3:.1f} ms"
        if dp["dp2"] is None:
            print(line + "; fdasrsf unavailable (pip install -e '.[bench]'), no ratio")
        else:
            dw, dc = dp["dp2"]
            # wall against wall and CPU against CPU: on a busy machine the CPU ratio is the steadier one
            ratios = {"wall": (dw / fw, dw / lw), "CPU": (dc / fc, dc / lc)}
            text = ", ".join(f"{k} {a:.0f}x first, {b:.0f}x later" for k, (a, b) in ratios.items())
            ok = min(ratios["CPU"]) >= TARGET_DP_RATIO
            print(line + f"; fdasrsf DP2 {dw:.2f} s wall / {dc:.2f} s CPU: {text} (target >= "
                  f"{TARGET_DP_RATIO:.0f}x both, CPU) {_verdict(ok, quick)}  [load {_load()}]")

        (tmp / "batch").mkdir()
        per = batch_figure(tmp / "batch", 3 if quick else 8, quick, rounds=1 if quick else 3)
        ratio = per["dask"][0] / per["pool"][0]
        print(f"3. time per clip in a worker: Dask {per['dask'][0]:.2f} s ({per['dask'][1]:.2f} s CPU), pool "
              f"{per['pool'][0]:.2f} s ({per['pool'][1]:.2f} s CPU): {ratio:.2f}x wall, "
              f"{per['dask'][1] / per['pool'][1]:.2f}x CPU (target <= {TARGET_DASK_RATIO}x) "
              f"{_verdict(ratio <= TARGET_DASK_RATIO, quick)}  [load {_load()}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
