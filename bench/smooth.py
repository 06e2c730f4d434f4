"""Smooth warps (issue #23), printed in one run: what smoothing does to real retimes, and what it costs.

    python bench/smooth.py           every shared Bandai walk onto dataset-1_walk_normal_001 and CMU 131_01/02 both
                                     ways, with match.smoothing rate (the default) and off; then a retime of two
                                     2000-frame 120 fps clips (bench/pipeline.py's) with and without smoothing,
                                     interleaved, median of 5 each
    python bench/smooth.py --quick   the Bandai pair of the issue only, and 400-frame clips

Per pair and setting: the speed ratio's rate of change (per second of A, from the warp table: p99 and max), its
range, the joints' median jerk of the written file against B's scaled by the mean speed ratio cubed (parsed back
and measured by pipeline.metrics.smoothness), and the largest landmark residual in A frames (where the warp table
reaches B's landmark, against A's). Targets: rate p99 <= 3/s, jerk <= 1.25x, residual <= 1 frame; smoothing adds
at most 15 % to the 2000-frame retime.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO / ".numba_cache"))
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

from pipeline.config import Config  # noqa: E402
from pipeline.io.bvh import parse_bvh, write_bvh  # noqa: E402
from pipeline.jobs.retime_blend import retime_job  # noqa: E402

DATA = Path(os.environ.get("ELASTIC_MOCAP_DATA", REPO.parent / "shared" / "data")) / "bvh"
RATE_TARGET, JERK_TARGET, RESIDUAL_TARGET, COST_TARGET = 3.0, 1.25, 1.0, 1.15


def pairs(quick: bool) -> list[tuple[Path, Path]]:
    ref = DATA / "bandai-namco" / "dataset-1_walk_normal_001.bvh"
    if quick:
        return [(ref, DATA / "bandai-namco" / "dataset-1_walk_tired_001.bvh")]
    out = [(ref, p) for p in sorted((DATA / "bandai-namco").glob("*.bvh")) if p != ref]
    cmu = DATA / "cmu"
    return out + [(cmu / "131_01.bvh", cmu / "131_02.bvh"), (cmu / "131_02.bvh", cmu / "131_01.bvh")]


def figures(ref: Path, clip: Path, smoothing: str) -> dict:
    cfg = Config()
    cfg.match.smoothing = smoothing
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = retime_job(ref, clip, cfg)
    t = res.warp_table
    a_t, b_t = np.asarray(t["a_time_s"]), np.asarray(t["b_time_s"])
    s = np.diff(b_t) / np.diff(a_t)
    rate = np.abs(np.diff(s)) / np.diff(a_t)[1:]
    lm = res.record["match"]
    reached = np.interp(lm["landmarks_b_frames"], t["b_frame"], t["a_frame"])
    resid = float(np.abs(reached - np.asarray(lm["landmarks_a_frames"])).max()) if reached.size else 0.0
    q = res.record["motion_quality"]
    parse_bvh(res.files["bvh"].decode(), "check")  # the file the figure was measured on parses
    return {"p99": float(np.percentile(rate, 99)), "max": float(rate.max()), "smin": float(s.min()),
            "smax": float(s.max()), "jerk": q["jerk_ratio"], "resid": resid,
            "warned": sum("force" in str(w.message) or "jerkier" in str(w.message) for w in caught)}


def timing(quick: bool) -> None:
    spec = importlib.util.spec_from_file_location("bench_pipeline", REPO / "bench" / "pipeline.py")
    bp = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bp)
    n = 400 if quick else 2000
    runs = 1 if quick else 5
    with tempfile.TemporaryDirectory() as tmp:
        pa, pb = Path(tmp) / "a.bvh", Path(tmp) / "b.bvh"
        write_bvh(bp.make_clip(n, 110.0, 0.0, 1), pa)
        write_bvh(bp.make_clip(n, 96.0, 0.15, 2), pb)
        times: dict[str, list[float]] = {"rate": [], "off": []}
        smooth_s: list[float] = []
        for _ in range(runs + 1):  # the first round warms caches and is dropped
            for mode in ("off", "rate"):
                cfg = Config()
                cfg.match.smoothing = mode
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    t0 = time.perf_counter()
                    res = retime_job(pa, pb, cfg)
                    times[mode].append(time.perf_counter() - t0)
                if mode == "rate":
                    smooth_s.append(res.match.timings_s["smooth"])
        off, on = np.median(times["off"][1:] or times["off"]), np.median(times["rate"][1:] or times["rate"])
        share = np.median(smooth_s[1:] or smooth_s) / on
        print(f"\nretime of two {n}-frame 120 fps clips (API, median of {runs}): smoothing off {off:.3f} s, "
              f"rate {on:.3f} s, ratio {on / off:.3f} (target <= {COST_TARGET}); the smoothing itself "
              f"{share:.1%} of the retime")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    if not DATA.is_dir():
        print(f"no shared clips at {DATA} (set ELASTIC_MOCAP_DATA): real pairs skipped")
    else:
        print(f"{'pair':<58} {'smoothing':>9} {'rate p99':>9} {'max':>7} {'speed':>12} {'jerk x':>7} "
              f"{'resid fr':>8} {'warn':>4}")
        for ref, clip in pairs(args.quick):
            for mode in ("off", "rate"):
                f = figures(ref, clip, mode)
                name = f"{clip.stem} onto {ref.stem}"
                print(f"{name:<58} {mode:>9} {f['p99']:>9.2f} {f['max']:>7.2f} "
                      f"{f['smin']:>5.2f}-{f['smax']:<5.2f}x {f['jerk']:>7.2f} {f['resid']:>8.3f} {f['warned']:>4}")
        print(f"targets with smoothing: rate p99 <= {RATE_TARGET}/s, jerk <= {JERK_TARGET}x, residual <= "
              f"{RESIDUAL_TARGET} frame of A")
    timing(args.quick)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
