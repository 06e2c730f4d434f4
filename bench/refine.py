"""Benchmark: warp recovery by DP + refinement (docs/design.md section 7: max |phi - gamma^-1| < 1e-4 at n = 1000).

Pairs c1 = c0 o gamma: c0 a smooth seeded curve in R^60 sampled at n uniform times, c1 the same function
sampled at gamma(s_j), so the true warp (c0's time -> c1's time) is phi = gamma^-1. Two warps: "smooth"
(slopes 0.7 .. 1.3) and "strong" (slopes 0.3 .. 3.5). For each, prints max |phi - gamma^-1| after the DP
(M = 6) and after the refinement (default smoothed model; and, for comparison, smoothed followed by an
exact-energy stage), the refinement's own time and steps, and the energies (exact, energy.py) of the DP
warp, the refined warp and gamma^-1 itself. A second table shows how the refined error scales with n
(the smoothed model's O(h^2) bias).

Usage: ``python bench/refine.py [--quick]`` (quick: n = 200, d = 3, no scaling table).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.elastic.align import AlignOptions, align  # noqa: E402
from pipeline.elastic.energy import data_energy  # noqa: E402
from pipeline.elastic.warp_cases import smooth_gamma, strong_gamma, warped_pair  # noqa: E402

TARGET = 1e-4  # docs/design.md section 7, at n = 1000 after refinement


def pair(n: int, d: int, gamma, seed: int = 3):
    return warped_pair(n, n, d, gamma, seed)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="n = 200, d = 3 (for the test suite)")
    args = ap.parse_args(argv)
    n, d = (200, 3) if args.quick else (1000, 60)
    warps = {"smooth": smooth_gamma, "strong": strong_gamma}
    # Warm the numba cache so that the first DP's compile time does not count (the DP is timed in bench/dp.py).
    q0, q1, _ = pair(50, d, smooth_gamma)
    align(q0, q1)
    print(f"warp recovery, n = {n}, d = {d}, M = 6; max |phi - gamma^-1| in normalised time (h = {1 / (n - 1):.1e})")
    print(
        f"{'warp':7s} {'after DP':>10s} {'after refinement':>17s} {'ratio':>7s} {'refine s':>9s} {'steps':>6s}"
        f" {'+exact stage':>12s} {'its s':>7s}   E_dp / E_refined / E(gamma^-1)"
    )
    worst = 0.0
    for name, g in warps.items():
        q0, q1, truth = pair(n, d, g)
        al = align(q0, q1)
        ex = align(q0, q1, options=AlignOptions(refine_model="smoothed+exact", max_iter=2000))
        e_dp = float(np.max(np.abs(al.dp_phi - truth)))
        e_ref = float(np.max(np.abs(al.phi - truth)))
        e_ex = float(np.max(np.abs(ex.phi - truth)))
        worst = max(worst, e_ref)
        print(
            f"{name:7s} {e_dp:10.2e} {e_ref:17.2e} {e_dp / e_ref:6.0f}x {al.refine_seconds:9.3f} {al.iterations:6d}"
            f" {e_ex:12.2e} {ex.refine_seconds:7.3f}   {al.dp_energy.total:.4e} / {al.energy.total:.4e} /"
            f" {data_energy(q0, q1, truth):.4e}  (winner: {al.winner})"
        )
    if args.quick:
        print(f"worst error after refinement {worst:.2e} (quick run at n = {n}: the target applies at n = 1000)")
    else:
        verdict = "met" if worst < TARGET else "MISSED"
        print(f"worst error after refinement {worst:.2e}: target < {TARGET:.0e} at n = 1000 {verdict}")
    if not args.quick:
        print("\nscaling of the refined error with n (strong warp, d = 60): smoothed model / smoothed+exact")
        for m in (250, 500, 1000, 2000):
            q0, q1, truth = pair(m, d, strong_gamma)
            t0 = time.perf_counter()
            al = align(q0, q1)
            wall = time.perf_counter() - t0
            ex = align(q0, q1, options=AlignOptions(refine_model="smoothed+exact", max_iter=2000))
            print(
                f"  n = {m:5d}: {np.max(np.abs(al.phi - truth)):.2e} / {np.max(np.abs(ex.phi - truth)):.2e}"
                f"   (align {wall:.3f} s, refine {al.refine_seconds:.3f} s, {al.iterations} steps)"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
