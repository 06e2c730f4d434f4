"""Long takes (issue #24, "Scale with the take"): frames vs seconds and peak memory of a retime of two long takes.

    python bench/long_takes.py                 2k, 8k, 20k and 72k frames (120 fps: 17 s to 10 minutes)
    python bench/long_takes.py --sizes 2000    any sizes
    python bench/long_takes.py --quick         2k frames only (the test suite's check that it runs)

Takes: :mod:`pipeline.synth.gait` walks looped. One gait cycle from the middle of a generated walk (A: 132 frames a
cycle at 120 fps, cadence 109; B: 150 frames, cadence 96, a slight limp, another seed) is repeated with the root's
travel accumulated, every tenth cycle taken from the same walk generated with an obstacle in that cycle (a
clearance; B's obstacles four cycles later in its pattern than A's), between the walks' own standing start and end;
each take is cut to exactly the frame count. (Generating a 72k-frame walk directly takes minutes; looping takes
milliseconds.) Both takes have the same frame count, so B (slower) has fewer cycles: free ends (the default) match
the common part.

Each size runs in its own process (``retime_job`` with the default config, warm numba cache, BLAS threads 1);
peak memory is that process's ``ru_maxrss`` (the generation's share printed apart: RSS before the retime). The
time of each stage of the retime and of the correspondence alone (:func:`pipeline.landmarks.correspondence.
match_events`, timed by a wrapper) are printed, so that whatever dominates is visible. Target (issue #24): two
20,000-frame takes in <= 8 s and <= 800 MB.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO / ".numba_cache"))
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

SIZES = (2000, 8000, 20000, 72000)
TARGET_FRAMES, TARGET_S, TARGET_MB = 20000, 8.0, 800.0


def looped_take(n_frames: int, cycle: int, seed: int, obstacle_phase: int, limp: float = 0.0):
    """A walk of exactly ``n_frames`` frames at 120 fps: a generated walk's middle gait cycle (``cycle`` frames)
    repeated with the root's horizontal travel accumulated, every tenth cycle (``obstacle_phase`` mod 10) with an
    obstacle, between the generated walk's standing start and its end."""
    from pipeline.synth.gait import GaitParams, generate

    cadence = 2 * 60 * 120.0 / cycle
    base = {"n_steps": 12, "fps": 120.0, "cadence": cadence, "seed": seed, "limp": limp}
    plain, _ = generate(GaitParams(**base))
    obst, _ = generate(GaitParams(**base, obstacle_step=7))
    labels = plain.skeleton.channel_labels()
    root = plain.skeleton.joints[0].name
    horiz = [labels.index(f"{root}.{ax}position") for ax in ("X", "Z")]
    k0 = 2 * cycle + cycle // 4  # a cycle start in the steady walk
    # The cycle holding the obstacle: where the two walks differ most (the obstacle step's higher swing).
    diff = np.abs(obst.values - plain.values).max(axis=1)
    k_obst = k0 + ((int(np.argmax(diff)) - k0) // cycle) * cycle
    normal = plain.values[k0:k0 + cycle]
    obstacle = obst.values[k_obst:k_obst + cycle]
    step = plain.values[k0 + cycle, horiz] - plain.values[k0, horiz]
    head, tail = plain.values[:k0], plain.values[k0 + cycle:]
    n_cycles = max(1, (n_frames - head.shape[0]) // cycle + 1)
    parts = [head]
    offset = np.zeros(2)
    for c in range(n_cycles):
        src = obstacle if c % 10 == obstacle_phase else normal
        part = src.copy()
        part[:, horiz] += offset - src[0, horiz] + plain.values[k0, horiz]
        parts.append(part)
        offset += step
    end = tail.copy()
    end[:, horiz] += offset
    parts.append(end)
    values = np.concatenate(parts)[:n_frames]
    return plain.with_values(values)


def child(n_frames: int) -> dict:
    from threadpoolctl import threadpool_limits

    import pipeline.jobs.pair as pair_stages
    import pipeline.jobs.retime_blend as run
    import pipeline.landmarks.correspondence as corr
    from pipeline.config import load_config

    spent = {"correspondence": 0.0}
    inner = corr.match_events

    def timed(*args, **kw):
        t = time.perf_counter()
        try:
            return inner(*args, **kw)
        finally:
            spent["correspondence"] += time.perf_counter() - t

    pair_stages.match_events = timed  # where the job's landmark stage looks it up
    t = time.perf_counter()
    a = looped_take(n_frames, 132, seed=1, obstacle_phase=5)
    b = looped_take(n_frames, 150, seed=2, obstacle_phase=9, limp=0.1)
    gen_s = time.perf_counter() - t
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    with threadpool_limits(1), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t = time.perf_counter()
        res = run.retime_job(a, b, load_config(None))
        total = time.perf_counter() - t
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    lm = res.record["landmarks"]
    return {"frames": n_frames, "seconds": total, "generate_s": gen_s, "rss_before_mb": rss_before,
            "peak_mb": rss, "stages": {k: v for k, v in res.timings_s.items() if k != "total"},
            "correspondence_s": spent["correspondence"], "events": lm.get("found"), "matched": lm.get("matched")}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default=",".join(str(s) for s in SIZES))
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        print(json.dumps(child(args.child)))
        return 0
    sizes = [2000] if args.quick else [int(s) for s in args.sizes.split(",")]
    print("frames  events(A,B)  matched  retime s  correspondence s  peak MB (before retime)  stages s")
    for n in sizes:
        out = subprocess.run([sys.executable, __file__, "--child", str(n)], capture_output=True, text=True,
                             cwd=REPO, timeout=3600)
        if out.returncode != 0:
            print(f"{n}: failed (exit {out.returncode})\n{out.stderr[-2000:]}")
            return 1
        r = json.loads(out.stdout.strip().splitlines()[-1])
        stages = ", ".join(f"{k} {v:.2f}" for k, v in sorted(r["stages"].items(), key=lambda kv: -kv[1]))
        print(f"{r['frames']:6d}  {str(r['events']):12s} {r['matched']:7d}  {r['seconds']:8.2f}  "
              f"{r['correspondence_s']:16.3f}  {r['peak_mb']:7.0f} ({r['rss_before_mb']:.0f})  {stages}")
        if r["frames"] == TARGET_FRAMES:
            hit = r["seconds"] <= TARGET_S and r["peak_mb"] <= TARGET_MB
            print(f"        target {TARGET_FRAMES} frames: <= {TARGET_S:g} s and <= {TARGET_MB:g} MB: "
                  f"{'met' if hit else 'MISSED'}")
    return 0  # figures are printed (a missed target says MISSED), as the other benchmarks do


if __name__ == "__main__":
    raise SystemExit(main())
