"""Benchmark: parse and write a BVH clip (docs/design.md section 7: 2000 frames, 30 joints, parse under 0.1 s).

Generates a synthetic clip in a temporary directory (a 30-joint tree, root and one more joint with 6 channels,
the rest with 3, i.e. 96 channels; smooth seeded random angles), then times ``read_bvh`` and ``write_bvh`` (best
of 5) and, if bvhio is importable, ``bvhio.readAsBvh`` (plain parse) and ``bvhio.readAsHierarchy`` (parse
plus transforms) on the same file, and prints the ratios.

Usage: ``python bench/parse.py [--quick] [--frames N] [--repeat R]``
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.io.bvh import read_bvh, write_bvh  # noqa: E402

PARSE_TARGET_S = 0.1  # docs/design.md section 7, for 2000 frames x 30 joints
WRITE_TARGET_S = 0.2


def synthetic_bvh(n_frames: int, n_joints: int = 30, seed: int = 0) -> str:
    """BVH text of a random tree skeleton with smooth random motion (sums of a few seeded sinusoids)."""
    rng = np.random.default_rng(seed)
    parents = [-1] + [int(rng.integers(0, i)) if i > 3 else i - 1 for i in range(1, n_joints)]
    six = "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
    orders = ["Zrotation Xrotation Yrotation", "Zrotation Yrotation Xrotation", "Xrotation Yrotation Zrotation"]
    n_ch = [6 if j < 2 else 3 for j in range(n_joints)]
    children = {j: [k for k in range(n_joints) if parents[k] == j] for j in range(n_joints)}

    lines = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        ind = "\t" * depth
        kw = "ROOT" if parents[j] < 0 else "JOINT"
        off = rng.normal(scale=5.0, size=3)
        lines.append(f"{ind}{kw} joint_{j:02d}")
        lines.append(f"{ind}{{")
        lines.append(f"{ind}\tOFFSET {off[0]:.5f} {off[1]:.5f} {off[2]:.5f}")
        lines.append(f"{ind}\t{six}" if n_ch[j] == 6 else f"{ind}\tCHANNELS 3 {orders[j % 3]}")
        for c in children[j]:
            emit(c, depth + 1)
        if not children[j]:
            lines.append(f"{ind}\tEnd Site\n{ind}\t{{\n{ind}\t\tOFFSET 0.00000 2.00000 0.00000\n{ind}\t}}")
        lines.append(f"{ind}}}")

    emit(0, 0)
    total = sum(n_ch)
    t = np.arange(n_frames)[:, None] / 120.0
    freq = rng.uniform(0.3, 2.0, size=(3, total))
    phase = rng.uniform(0, 2 * np.pi, size=(3, total))
    amp = rng.uniform(5, 40, size=(3, total))
    values = sum(amp[k] * np.sin(2 * np.pi * freq[k] * t + phase[k]) for k in range(3))
    lines += ["MOTION", f"Frames: {n_frames}", "Frame Time: .0083333"]
    lines += [" ".join(f"{v:.4f}" for v in row) for row in values]
    return "\n".join(lines) + "\n"


def best_of(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small clip (200 frames), for the test suite")
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-bvhio", action="store_true", help="skip the bvhio comparison")
    args = ap.parse_args(argv)
    n_frames = args.frames or (200 if args.quick else 2000)
    repeat = 2 if args.quick else args.repeat

    with tempfile.TemporaryDirectory() as d:
        src = Path(d) / "synthetic.bvh"
        src.write_text(synthetic_bvh(n_frames), encoding="utf-8")
        m = read_bvh(src)
        print(f"clip: {m.n_frames} frames, {len(m.skeleton)} joints, {m.skeleton.n_channels} channels, "
              f"{src.stat().st_size / 1e6:.2f} MB")
        t_parse = best_of(lambda: read_bvh(src), repeat)
        out = Path(d) / "out.bvh"
        t_write = best_of(lambda: write_bvh(m, out), repeat)
        print(f"parse (read_bvh, best of {repeat}): {t_parse * 1e3:.1f} ms"
              + (f"  [target < {PARSE_TARGET_S * 1e3:.0f} ms: {'ok' if t_parse < PARSE_TARGET_S else 'MISSED'}]"
                 if n_frames == 2000 else ""))
        print(f"write (write_bvh, best of {repeat}): {t_write * 1e3:.1f} ms"
              + (f"  [target < {WRITE_TARGET_S * 1e3:.0f} ms: {'ok' if t_write < WRITE_TARGET_S else 'MISSED'}]"
                 if n_frames == 2000 else ""))
        if not args.no_bvhio:
            try:
                import bvhio
            except ImportError:
                print("bvhio: not installed, no comparison")
            else:
                bvhio_repeat = 1 if args.quick else min(repeat, 3)
                t_bvhio = best_of(lambda: bvhio.readAsBvh(str(src)), bvhio_repeat)
                t_hier = best_of(lambda: bvhio.readAsHierarchy(str(src)), bvhio_repeat)
                print(f"bvhio.readAsBvh (best of {bvhio_repeat}): {t_bvhio * 1e3:.1f} ms")
                print(f"bvhio.readAsHierarchy (best of {bvhio_repeat}): {t_hier * 1e3:.1f} ms")
                print(f"ratio bvhio.readAsBvh / read_bvh: {t_bvhio / t_parse:.1f}x")
                print(f"ratio bvhio.readAsHierarchy / read_bvh: {t_hier / t_parse:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
