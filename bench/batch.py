"""Benchmark: batch retiming throughput (docs/design.md section 7: 40 clips of >= 1000 frames, warm workers, BLAS
pinned to one thread, speed-up >= 1.7 with 2 workers; Dask outputs byte-identical).

Generates the clips in a temporary directory (synthetic walks at 120 fps, 10 steps at 70-80 steps/min, so every
clip has the reference's knee-crossing count and >= 1000 frames), then for the process pool and a Dask
LocalCluster with 1 and 2 workers: starts the executor (warm: the initializer / worker plugin loads the numba
kernels), runs a warm-up batch, then times one full batch (``--force``, so every clip is computed). Prints clips/s,
the speed-up of 2 workers over 1, and whether all outputs are byte-identical.

Usage: ``python bench/batch.py [--quick] [--clips N] [--no-dask] [--keep DIR]`` (``--keep``: the clips and the
outputs stay in DIR, as ``reference.bvh``, ``clips/`` and ``out_<executor><workers>/``).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.batch import STATE_NAME, run_batch  # noqa: E402
from pipeline.batch.executors import open_executor  # noqa: E402
from pipeline.config import Config  # noqa: E402
from pipeline.io.bvh import format_bvh  # noqa: E402
from pipeline.synth.gait import GaitParams, generate  # noqa: E402

SPEEDUP_TARGET = 1.7


def make_clips(folder: Path, n: int, quick: bool) -> tuple[Path, list[int]]:
    """The reference and ``n`` clips (seeded cadence, jitter); returns the reference and the frame counts."""
    base = {"fps": 30.0, "n_steps": 4, "start_frames": 10, "stop_frames": 10} if quick else \
        {"fps": 120.0, "n_steps": 10, "start_frames": 30, "stop_frames": 30}
    cad0 = 110.0 if quick else 70.0
    ref, _ = generate(GaitParams(cadence=cad0, **base))
    ref_path = folder / "reference.bvh"
    ref_path.write_text(format_bvh(ref, 4))
    frames = []
    for i in range(n):
        cad = cad0 + (-5.0 + 10.0 * ((i * 7) % 11) / 10.0)
        m, _ = generate(GaitParams(cadence=cad, seed=i, jitter_deg=0.5, **base))
        p = folder / "clips" / f"group{i % 4}" / f"clip{i:03d}.bvh"
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(format_bvh(m, 4))
        frames.append(m.n_frames)
    return ref_path, frames


def outputs(root: Path) -> dict[str, bytes]:
    skip = {"summary.json", "summary.csv", STATE_NAME}
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name not in skip}


def timed(kind: str, workers: int, ref: Path, clips: Path, out: Path, warm_clips: Path) -> tuple[float, int, str]:
    """Seconds for one forced batch on a started, warmed executor; the clips done; and a note on where the time
    went: the mean seconds of one clip inside a worker, the client's CPU seconds (reading, hashing, writing and
    for Dask the in-process scheduler) and the 1-minute load average before and after (the machine is shared)."""
    with open_executor(kind, workers=workers, dask_local=workers if kind == "dask" else None) as (ex, n):
        run_batch(ref, warm_clips, out.with_name(out.name + "_warm"), Config(), force=True, executor=ex, workers=n)
        load0 = os.getloadavg()[0]
        t0, c0 = time.perf_counter(), time.process_time()
        res = run_batch(ref, clips, out, Config(), force=True, executor=ex, workers=n)
        seconds, client_s = time.perf_counter() - t0, time.process_time() - c0
        load1 = os.getloadavg()[0]
    per_clip = [r["seconds"] for r in res.rows if r.get("seconds")]
    cpu = [r["cpu_seconds"] for r in res.rows if r.get("cpu_seconds")]
    note = (f"clip in worker {sum(per_clip) / max(len(per_clip), 1):5.2f} s wall, "
            f"{sum(cpu) / max(len(cpu), 1):5.2f} s CPU; client CPU {client_s:5.2f} s, "
            f"load {load0:.2f} -> {load1:.2f}")
    return seconds, sum(r["status"] in ("done", "done-with-warnings") for r in res.rows), note


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a few short clips (for the test suite)")
    ap.add_argument("--clips", type=int, default=None)
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--keep", type=Path, default=None, help="write the clips and outputs here (kept)")
    args = ap.parse_args()
    n = args.clips or (4 if args.quick else 40)
    os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".numba_cache"))
    kinds = ["pool"] + ([] if args.no_dask else ["dask"])
    with tempfile.TemporaryDirectory() as scratch:
        tmp = args.keep or Path(scratch)
        tmp.mkdir(parents=True, exist_ok=True)
        ref, frames = make_clips(tmp, n, args.quick)
        warm = tmp / "warm"
        for p in sorted((tmp / "clips").rglob("*.bvh"))[:4]:
            (warm / p.name).parent.mkdir(parents=True, exist_ok=True)
            (warm / p.name).write_bytes(p.read_bytes())
        print(f"{n} clips, {min(frames)}..{max(frames)} frames, {os.cpu_count()} cores")
        rates: dict[tuple[str, int], float] = {}
        for kind in kinds:
            for w in (1, 2):
                s, done, note = timed(kind, w, ref, tmp / "clips", tmp / f"out_{kind}{w}", warm)
                if done != n:
                    print(f"{kind} x{w}: only {done}/{n} clips done")
                    return 1
                rates[(kind, w)] = n / s
                print(f"{kind:5s} {w} worker(s): {s:8.3f} s  {n / s:7.3f} clips/s  ({note})")
        ok = True
        for kind in kinds:
            ratio = rates[(kind, 2)] / rates[(kind, 1)]
            flag = "ok" if ratio >= SPEEDUP_TARGET else f"below target {SPEEDUP_TARGET}"
            print(f"{kind:5s} speed-up 2 vs 1 workers: {ratio:.3f}x ({flag})")
            ok &= ratio >= SPEEDUP_TARGET
        ref_out = outputs(tmp / "out_pool1")
        same = True
        for k in kinds:
            for w in (1, 2):
                other = outputs(tmp / f"out_{k}{w}")
                diff = sorted(f for f in set(ref_out) | set(other) if ref_out.get(f) != other.get(f))
                if diff:
                    same = False
                    print(f"{k}x{w} differs from poolx1 in {len(diff)} file(s), e.g. {diff[:3]}")
        runs = " ".join(f"{k}x{w}" for k in kinds for w in (1, 2))
        print(f"byte-identical: {'yes' if same else 'NO'} ({len(ref_out)} files, {runs})")
        if not args.quick and not ok:
            print("speed-up target missed (shared machine? rerun when idle)")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
