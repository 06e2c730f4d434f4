"""Benchmark: ``elastic-mocap mean`` over 20 synthetic walks of 1000 frames, with 1 and 2 pool workers.

The clips (120 fps, 11 steps; 30 fps with ``--quick``; cadence, stride and arm swing spread by +-5 / 5 / 20 %
around 110 steps/min, 130 cm, 20 degrees, seeded; standing frames pad each to exactly 1000 frames) are written to
a temporary folder;
then :func:`pipeline.mean.mean_clips` runs on a process pool of 1 and of 2 workers (the pool's start-up and
warm-up included, as a user meets it), ``--max-iter`` steps at most. Prints both times, the speed-up, the
iterations and why the iteration stopped, a digest of the mean's values, and whether both pools gave the same
mean (to 1e-12).

Usage: ``python bench/mean.py [--quick] [--clips N] [--frames F] [--max-iter K] [--workers W ...]``
(``--quick``: 6 clips of 300 frames; ``--workers 1``: only the one-worker pool, no speed-up or comparison).
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.mean import mean_clips  # noqa: E402
from pipeline.synth.gait import GaitParams, generate, write_clip  # noqa: E402


def make_clips(folder: Path, n: int, frames: int) -> None:
    """``n`` walks of exactly ``frames`` frames (module docstring)."""
    rng = np.random.default_rng(19)
    fps = 120.0 if frames >= 600 else 30.0
    steps = max(4, int((frames / fps - 1.5) * 100.0 / 60.0))
    for i in range(n):
        p = GaitParams(n_steps=steps, cadence=110.0 * (1 + 0.05 * rng.uniform(-1, 1)),
                       stride_length=130.0 * (1 + 0.05 * rng.uniform(-1, 1)),
                       arm_swing=20.0 * (1 + 0.2 * rng.uniform(-1, 1)), fps=fps, start_frames=10, stop_frames=0,
                       seed=i)
        m, _ = generate(p)
        if m.n_frames > frames:
            raise SystemExit(f"clip {i} has {m.n_frames} frames before padding, more than {frames}")
        m, truth = generate(replace(p, stop_frames=frames - m.n_frames))
        write_clip(folder / f"walk_{i:02d}.bvh", m, truth)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--clips", type=int, default=None)
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--max-iter", type=int, default=4)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="pool sizes to time (default 1 2)")
    args = ap.parse_args()
    n = args.clips or (6 if args.quick else 20)
    frames = args.frames or (300 if args.quick else 1000)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        make_clips(folder, n, frames)
        times, results = {}, {}
        for workers in args.workers:
            t0 = time.perf_counter()
            results[workers] = mean_clips(folder, executor="pool", workers=workers, max_iter=args.max_iter)
            times[workers] = time.perf_counter() - t0
            k = results[workers].karcher
            print(f"mean of {n} clips x {frames} frames, {workers} worker(s): {times[workers]:.1f} s "
                  f"({k.iterations} iterations, {len(k.rejected)} rejected steps, stopped on {k.stop}; "
                  f"energy {k.energies[0]:.4g} -> {k.energies[-1]:.4g}; mean values sha256 "
                  f"{hashlib.sha256(results[workers].motion.values.tobytes()).hexdigest()[:12]})")
    if 1 in results and 2 in results:
        same = np.max(np.abs(results[1].motion.values - results[2].motion.values)) <= 1e-12
        print(f"speed-up with 2 workers: {times[1] / times[2]:.2f}x; same mean with 1 and 2 workers: {same}")


if __name__ == "__main__":
    main()
