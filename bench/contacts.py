"""What ``blend.contacts: preserve`` costs (issues 17 and 25): a blend of two 2000-frame, 120 fps, 30-joint clips
(bench/pipeline.py's clips) at tau 0.5, elastic-landmarks.

    python bench/contacts.py            2000-frame clips, best of 5 (target < 100 ms)
    python bench/contacts.py --quick    400-frame clips, best of 2
    python bench/contacts.py --profile  also a cProfile of one call

Times :func:`pipeline.contacts.apply.preserve_blend` on the raw blend: detection on A and B, the schedule through
gamma_tau (dominant input, the same step's edges weighted, the low-foot phase, the guard; no detection on the blend),
the IK solve and the Euler write-back. Apart from it, the viewer's sliding measure (:mod:`pipeline.metrics.sliding`)
that the sidecar adds, and its ratio to the worse input.
"""

from __future__ import annotations

import argparse
import importlib.util
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location("bench_pipeline", HERE / "pipeline.py")
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)  # sets the thread counts and the numba cache, puts the repo on sys.path

import numpy as np  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="400-frame clips, best of 2")
    ap.add_argument("--frames", type=int, default=None, help="frames per clip (default 2000, quick 400)")
    ap.add_argument("--profile", action="store_true", help="a cProfile of one call too")
    args = ap.parse_args(argv)
    n = args.frames or (400 if args.quick else 2000)
    repeats = 2 if args.quick else 5
    from pipeline.config import Config
    from pipeline.io.bvh import write_bvh
    from pipeline.jobs.retime_blend import blend_job

    with tempfile.TemporaryDirectory() as tmp:
        pa, pb = Path(tmp) / "a.bvh", Path(tmp) / "b.bvh"
        write_bvh(bench.make_clip(n, 110.0, 0.0, 1), pa)
        write_bvh(bench.make_clip(n, 96.0, 0.3, 2), pb)
        ct, rec = bench.contact_time(pa, pb, repeats, profile=args.profile)
        t = time.perf_counter()
        sliding = blend_job(pa, pb, Config(), tau=0.5, usd=False).record["sliding"]
        total = time.perf_counter() - t
    ok = ct < bench.TARGET_CONTACTS_S
    print(f"contacts (blend.contacts preserve) add {ct * 1e3:.1f} ms to a blend of two {n}-frame clips at tau 0.5 "
          f"(best of {repeats}; target < {bench.TARGET_CONTACTS_S * 1e3:.0f} ms: {'met' if ok else 'NOT met'}); "
          f"{rec.get('frames_changed', 0)} frames corrected, max correction {rec.get('max_correction', 0.0):.2f} "
          f"units, max pelvis drop {rec.get('max_pelvis_drop', 0.0):.2f} units")
    ratio = sliding["ratio"]
    print(f"sliding where a viewer expects a planted foot: {sliding['output_m_s']:.4f} m/s, worse input "
          f"{sliding['worse_input_m_s']:.4f} m/s, ratio {ratio:.3f} (the whole blend job took {total:.2f} s)")
    return 0 if ok or args.quick else 1


if __name__ == "__main__":
    np.seterr(all="ignore")
    raise SystemExit(main())
