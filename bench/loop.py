"""Benchmark of ``elastic-mocap loop`` (issue #19): a seamless cycle of a 2000-frame clip, target under 1 s warm.

    python bench/loop.py            a 2000-frame, 120 fps synthetic walk (pipeline.synth.gait, truncated to exactly
                                    2000 frames): the job through the Python API (loop_job: BVH and sidecar
                                    bytes; best of 5 after one warm-up run) with the time of each stage, and the
                                    ``elastic-mocap loop`` process (BVH and sidecar written, then with a USD too;
                                    best of 3 each: the process adds Python's and the libraries' imports, and the
                                    USD pxr's)
    python bench/loop.py --quick    a 400-frame clip, one run of each (used by the test suite)

Prints each figure with its ratio to the target (under 1 means the target is met).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO / ".numba_cache"))
sys.path.insert(0, str(REPO))

from pipeline.config import Config  # noqa: E402
from pipeline.io.bvh import write_bvh  # noqa: E402
from pipeline.loop import loop_job  # noqa: E402
from pipeline.synth.gait import GaitParams, generate  # noqa: E402

TARGET_S = 1.0


def clip(frames: int):
    """A 120 fps synthetic walk of exactly ``frames`` frames (enough steps, then truncated)."""
    steps = max(4, int(frames / 120.0 * 110.0 / 60.0) + 2)
    m, _ = generate(GaitParams(n_steps=steps, fps=120.0, start_frames=30, stop_frames=30))
    return m.with_values(m.values[:frames])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="400 frames, one run each")
    args = ap.parse_args()
    frames = 400 if args.quick else 2000
    runs_api, runs_cli = (1, 1) if args.quick else (5, 3)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "walk.bvh"
        write_bvh(clip(frames), path, precision=4)
        cfg = Config()
        loop_job(path, cfg)  # warm-up: imports, numba's cache, first-call costs
        best, stages = float("inf"), {}
        for _ in range(runs_api):
            marks: list[tuple[str, float]] = []

            def mark(msg: str, marks: list = marks) -> None:
                marks.append((msg.split()[0], time.perf_counter()))

            t0 = time.perf_counter()
            res = loop_job(path, cfg, progress=mark)
            total = time.perf_counter() - t0
            if total < best:
                best = total
                ends = [t for _, t in marks[1:]] + [t0 + total]
                stages = {name: end - t for (name, t), end in zip(marks, ends, strict=True)}
        out = res.record
        print(f"loop of a {frames}-frame 120 fps clip: cycle of {out['frames_out']} frames, seam "
              f"{out['seam']['raw_ratio']:.2f}x -> {out['seam']['closed_ratio']:.2f}x the median frame step")
        print(f"loop_job (API) warm: {best:.3f} s (best of {runs_api}), ratio to the {TARGET_S:g} s target "
              f"{best / TARGET_S:.2f}")
        print("  stages: " + ", ".join(f"{k} {v * 1000:.0f} ms" for k, v in stages.items()))
        for usd in (False, True):
            walls = []
            for i in range(runs_cli):
                o = Path(tmp) / f"c{i}.bvh"
                cmd = [sys.executable, "-m", "pipeline.cli.main", "loop", str(path), "-o", str(o), "-q"]
                t0 = time.perf_counter()
                subprocess.run(cmd + (["--usd", str(o.with_suffix(".usda"))] if usd else []), cwd=REPO, check=True,
                               capture_output=True)
                walls.append(time.perf_counter() - t0)
            what = "BVH, sidecar and USD" if usd else "BVH and sidecar"
            print(f"elastic-mocap loop process warm ({what}): {min(walls):.3f} s (best of {runs_cli}), "
                  f"ratio to the {TARGET_S:g} s target {min(walls) / TARGET_S:.2f}")

if __name__ == "__main__":
    main()
