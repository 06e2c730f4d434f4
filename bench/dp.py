"""Benchmark of pipeline.elastic.dp (docs/design.md section 7: DP figures), printed as figures and ratios in one run.

    python bench/dp.py            full run (full grid up to n = 1000 (+3000 at M = 7), banded 1000/3000/7200,
                                  cold/warm compile, fdasrsf 2.7.3 stencil for stencil)
    python bench/dp.py --quick    tiny sizes (used by the test suite)
    python bench/dp.py --against REV
                                  the same DP exported from git revision REV (``git archive``) against this
                                  tree's, timed in two worker processes in alternating rounds on the same inputs

Problem: d = 60 smooth curves, c1 = c0 o gamma, three landmarks, lambda from the scale-free weight; the Gram
matrix is computed inside every timed call. One thread (NUMBA_NUM_THREADS=1, BLAS pinned by threadpoolctl).
Timings are the minimum over repeats (the machine is shared).
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402
from pathlib import Path  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO / ".numba_cache"))
# a revision that still has the ahead-of-time build (--against) uses numba's kernels too: kernels against kernels
os.environ.setdefault("ELASTIC_MOCAP_AOT", "0")
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from pipeline.elastic.dp import dp_warp  # noqa: E402
from pipeline.elastic.dp_free import dp_warp_free  # noqa: E402

D = 60
THETA0 = np.array([0.25, 0.5, 0.75])
LANDMARK_WEIGHT = 1.0


def free_bounds(N: int, th1: np.ndarray) -> tuple[tuple[int, int], tuple[int, int]]:
    """Bounds (start, end) of the free-end DP in cells: up to the first landmark and from the last, both curves."""
    start = (int(THETA0[0] * N) - 1, int(th1[0] * N) - 1)
    end = (int((1.0 - THETA0[-1]) * N) - 1, int((1.0 - th1[-1]) * N) - 1)
    return start, end


def make_pair(n: int, d: int = D, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q0, q1 (n-1, d) of c0 and c0 o gamma (smooth warp, slopes 0.5 to 1.5) and theta1 = gamma^-1(theta0)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n)
    freq = rng.uniform(0.5, 3.0, size=d)
    ph = rng.uniform(0.0, 2 * np.pi, size=d)

    def curve(x: np.ndarray) -> np.ndarray:
        return np.sin(2 * np.pi * freq[None, :] * x[:, None] + ph[None, :]) + 0.2 * x[:, None]

    def gamma(x: np.ndarray) -> np.ndarray:
        return x + 0.5 * np.sin(2 * np.pi * x) / (2 * np.pi)

    def srv(c: np.ndarray) -> np.ndarray:
        v = np.diff(c, axis=0) * (c.shape[0] - 1)
        nv = np.linalg.norm(v, axis=1)
        return v / np.sqrt(nv)[:, None]

    dense = np.linspace(0.0, 1.0, 100001)
    theta1 = np.interp(THETA0, gamma(dense), dense)  # phi = gamma^-1 maps theta0 onto theta1
    return srv(curve(t)), srv(curve(gamma(t))), theta1


def lam_for(q0: np.ndarray, q1: np.ndarray) -> float:
    return LANDMARK_WEIGHT * 0.5 * (np.sum(q0 * q0) / q0.shape[0] + np.sum(q1 * q1) / q1.shape[0])


CPU_S: dict[int, float] = {}


def best_time(fn, repeats: int) -> tuple[float, object]:
    """Minimum wall time over ``repeats`` warm calls; the matching minimum CPU time goes to CPU_S[id(result)]."""
    out = fn()  # warm (compiled, caches)
    ts, cs = [], []
    for _ in range(repeats):
        c0 = time.thread_time()
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
        cs.append(time.thread_time() - c0)
    CPU_S[id(out)] = min(cs)
    return min(ts), out


def cold_compile_seconds(M: int) -> tuple[float, float]:
    """First call (import + compile/load + a full-grid and a banded DP) in a fresh process with an empty cache
    dir, then the same in a second process with that (now warm) cache."""
    code = (
        "import time; t=time.perf_counter(); import numpy as np; from pipeline.elastic.dp import dp_warp; "
        "r=np.random.default_rng(0); q0=r.normal(size=(300,3)); q1=r.normal(size=(300,3)); "
        f"dp_warp(q0,q1,[0.5],[0.5],lam=1.0,M={M},band=None); "
        f"dp_warp(q0,q1,[0.5],[0.5],lam=1.0,M={M},band=4,symmetric=True); "
        "print(time.perf_counter()-t)"
    )
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp)
        for _ in range(2):
            p = subprocess.run([sys.executable, "-c", code], env=env, cwd=REPO, capture_output=True, text=True,
                               check=True)  # fmt: skip
            out.append(float(p.stdout.strip().splitlines()[-1]))
    return out[0], out[1]


def fdasrsf_funcs():
    try:
        import optimum_reparamN2  # noqa: F401
        from fdasrsf.curve_functions import optimum_reparam_curve
    except Exception:  # noqa: BLE001 - any import problem means "unavailable"
        return None
    import optimum_reparamN2 as o2

    def dp2(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        # fdasrsf samples q at n points (d, n); ours are n-1 segment values: pad the last value
        a = np.ascontiguousarray(np.vstack([q0, q0[-1:]]).T)
        b = np.ascontiguousarray(np.vstack([q1, q1[-1:]]).T)
        return o2.coptimum_reparam_curve(a, np.linspace(0, 1, a.shape[1]), b, 0.0, 7)

    def dp63(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        a = np.ascontiguousarray(np.vstack([q0, q0[-1:]]).T)
        b = np.ascontiguousarray(np.vstack([q1, q1[-1:]]).T)
        return optimum_reparam_curve(a, b, 0.0, "DP")

    return dp2, dp63


#: A worker of --against: imports ``pipeline.elastic.dp`` from the folder given as argv[1], loads the inputs
#: (argv[2], .npz), then answers each line "<case>" on stdin with the minimum wall time (ms) of REPS calls and the
#: energy. Cases: "<M> lm" (three landmarks) and "<M> free" (lambda = 0), full grid.
_WORKER = """
import sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
from threadpoolctl import threadpool_limits
threadpool_limits(1)
from pipeline.elastic.dp import dp_warp
z = np.load(sys.argv[2])
q0, q1, th0, th1, lam, reps = z["q0"], z["q1"], z["th0"], z["th1"], float(z["lam"]), int(z["reps"])
print("ready", flush=True)
for line in sys.stdin:
    M, mode = line.split()
    kw = dict(theta0=th0, theta1=th1, lam=lam) if mode == "lm" else {}
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        r = dp_warp(q0, q1, M=int(M), band=None, **kw)
        best = min(best, time.perf_counter() - t0)
    print(best * 1e3, repr(r.energy), flush=True)
"""


def against(rev: str, n: int, rounds: int, reps: int) -> int:
    """The DP of revision ``rev`` against this tree's, interleaved: per case (M = 6, 7, 10, with and without
    landmarks) each round times both once (``reps`` calls each, minimum), alternating which goes first; prints
    both medians over the rounds and their ratio."""
    pair = make_pair(n)
    q0, q1, th1 = pair
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        old.mkdir()
        archive = subprocess.run(["git", "-C", str(REPO), "archive", rev, "pipeline/__init__.py", "pipeline/elastic"],
                                 capture_output=True, check=True).stdout  # fmt: skip
        subprocess.run(["tar", "-x", "-C", str(old)], input=archive, check=True)
        inputs = Path(tmp) / "inputs.npz"
        np.savez(inputs, q0=q0, q1=q1, th0=THETA0, th1=th1, lam=lam_for(q0, q1), reps=reps)
        workers = {}
        for label, root in (("old", old), ("new", REPO)):
            workers[label] = subprocess.Popen([sys.executable, "-c", _WORKER, str(root), str(inputs)], cwd=tmp,
                                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)  # fmt: skip
        try:
            for w in workers.values():
                assert w.stdout is not None and w.stdout.readline().strip() == "ready"

            def ask(label: str, case: str) -> tuple[float, float]:
                w = workers[label]
                assert w.stdin is not None and w.stdout is not None
                w.stdin.write(case + "\n")
                w.stdin.flush()
                ms, energy = w.stdout.readline().split()
                return float(ms), float(energy)

            print(f"DP of revision {rev} (old) against this tree (new): full grid n={n}, d={D}, one thread, "
                  f"{rounds} alternating rounds of {reps} calls each (median of the per-round minima)")
            print(f"{'M':>3} {'landmarks':>9} {'old ms':>9} {'new ms':>9} {'new/old':>8} {'energy rel diff':>16}")
            for M in (6, 7, 10):
                for mode in ("lm", "free"):
                    case = f"{M} {mode}"
                    ask("old", case)  # compile or load, first touches
                    ask("new", case)
                    t_old, t_new = [], []
                    for k in range(rounds):
                        order = ("old", "new") if k % 2 == 0 else ("new", "old")
                        for label in order:
                            ms, e = ask(label, case)
                            (t_old if label == "old" else t_new).append(ms)
                            if label == "old":
                                e_old = e
                            else:
                                e_new = e
                    mo, mn = float(np.median(t_old)), float(np.median(t_new))
                    rel = abs(e_new - e_old) / abs(e_old)
                    print(f"{M:>3} {'yes' if mode == 'lm' else 'no':>9} {mo:>9.2f} {mn:>9.2f} {mn / mo:>8.3f} "
                          f"{rel:>16.1e}")  # fmt: skip
        finally:
            for w in workers.values():
                if w.stdin is not None:
                    w.stdin.close()
                w.wait(timeout=60)
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="tiny sizes only (seconds)")
    ap.add_argument("--no-fdasrsf", action="store_true", help="skip the fdasrsf comparison")
    ap.add_argument("--against", metavar="REV", help="time the DP of git revision REV against this tree's, "
                    "interleaved (e.g. 4ffb3f0, the last tree with the LLVM IR kernel)")  # fmt: skip
    ap.add_argument("--rounds", type=int, default=9, help="alternating rounds per case of --against")
    args = ap.parse_args()
    threadpool_limits(1)
    if args.against:
        return against(args.against, 1000, args.rounds, 5)
    quick = args.quick
    full_ns = [60, 100] if quick else [100, 250, 500, 1000]
    band_ns = [200, 400] if quick else [1000, 3000, 7200]
    reps = 2 if quick else 7

    print(f"elastic DP benchmark: d={D}, landmarks K={THETA0.size}, one thread, Gram matrix inside the timing")
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())} ({os.cpu_count()} CPUs; "
          "wall ms = min over repeats, cpu ms = min thread CPU time)")  # fmt: skip
    print(f"{'n':>6} {'M':>3} {'mode':>7} {'wall ms':>10} {'cpu ms':>8} {'cells':>10} {'energy':>14}")
    full_t: dict[tuple[int, int], float] = {}
    full_e: dict[tuple[int, int], float] = {}
    full0_t: dict[tuple[int, int], float] = {}
    pairs = {}
    for n in sorted(set(full_ns + band_ns + ([3000] if not quick else []))):
        pairs[n] = make_pair(n)
    for n in full_ns + ([] if quick else [3000]):
        q0, q1, th1 = pairs[n]
        lam = lam_for(q0, q1)
        for M in (6, 7, 10):
            if n == 3000 and M != 7:
                continue
            def run(q0=q0, q1=q1, th1=th1, lam=lam, M=M):
                return dp_warp(q0, q1, THETA0, th1, lam=lam, M=M, band=None)

            t, r = best_time(run, 2 if n > 1000 else reps)
            full_t[(n, M)] = t
            full_e[(n, M)] = r.energy
            print(f"{n:>6} {M:>3} {'full':>7} {t * 1e3:>10.2f} {CPU_S[id(r)] * 1e3:>8.2f} {r.cells:>10} "
                  f"{r.energy:>14.8f}")  # fmt: skip
            if n <= 1000:  # free ends: start and end anywhere before the first / after the last landmark
                def run_free(q0=q0, q1=q1, th1=th1, lam=lam, M=M):
                    start, end = free_bounds(q0.shape[0], th1)
                    return dp_warp_free(q0, q1, THETA0, th1, lam=lam, M=M, start=start, end=end)

                tf, rf = best_time(run_free, reps)
                print(f"{n:>6} {M:>3} {'free':>7} {tf * 1e3:>10.2f} {CPU_S[id(rf)] * 1e3:>8.2f} {rf.cells:>10} "
                      f"{rf.energy:>14.8f}  ({len(rf.ratios) + 1} DPs, free/fixed {tf / t:.2f}x, start "
                      f"{rf.start}, end {rf.end})")  # fmt: skip
            if n == max(full_ns):  # the same pair without landmarks (lambda = 0)
                def run0(q0=q0, q1=q1, M=M):
                    return dp_warp(q0, q1, M=M, band=None)

                t0, r0 = best_time(run0, reps)
                full0_t[(n, M)] = t0
                print(f"{n:>6} {M:>3} {'full/0':>7} {t0 * 1e3:>10.2f} {CPU_S[id(r0)] * 1e3:>8.2f} {r0.cells:>10} "
                      f"{r0.energy:>14.8f}  (no landmarks)")  # fmt: skip

    band_t: dict[tuple[int, int], float] = {}
    peak_mb: dict[tuple[int, int], float] = {}
    for n in band_ns:
        q0, q1, th1 = pairs[n]
        lam = lam_for(q0, q1)
        for M in (6, 7, 10):
            def run(q0=q0, q1=q1, th1=th1, lam=lam, M=M):
                return dp_warp(q0, q1, THETA0, th1, lam=lam, M=M, band=8)

            t, r = best_time(run, reps)
            band_t[(n, M)] = t
            tracemalloc.start()
            run()
            peak_mb[(n, M)] = tracemalloc.get_traced_memory()[1] / 1e6
            tracemalloc.stop()
            extra = ""
            if (n, M) in full_e:
                rel = abs(r.energy - full_e[(n, M)]) / abs(full_e[(n, M)])
                extra = f"  |E_band - E_full|/E_full = {rel:.1e}"
            print(f"{n:>6} {M:>3} {'banded':>7} {t * 1e3:>10.2f} {CPU_S[id(r)] * 1e3:>8.2f} {r.cells:>10} "
                  f"{r.energy:>14.8f}  "
                  f"peak {peak_mb[(n, M)]:.1f} MB (tracemalloc){extra}")  # fmt: skip

    print()
    print("targets (docs/design.md section 7):")
    if not quick:
        for M, target in ((7, 15.0), (10, 25.0)):
            t = full_t[(1000, M)] * 1e3
            ok = "OK" if t < target else "MISSED"
            print(f"  full grid n=1000 M={M}: {t:.2f} ms (target < {target:.0f} ms): {ok}")
        print(f"  full grid n=1000 M=6: {full_t[(1000, 6)] * 1e3:.2f} ms (throw-away prototype: 6.7 ms)")
        for M in (6, 7, 10):
            t3 = band_t[(3000, M)] * 1e3
            g = math.log(band_t[(3000, M)] / band_t[(1000, M)]) / math.log(3.0)
            t72 = band_t[(7200, M)] * 1e3
            print(f"  banded M={M}: n=3000 {t3:.2f} ms (target < 15 ms), growth exponent 1000->3000 {g:.2f} "
                  f"(target < 1.1), 7200x7200 {t72:.2f} ms (target < 50 ms), peak {peak_mb[(7200, M)]:.1f} MB "
                  f"(target < 200 MB)")  # fmt: skip
        print(f"  full n=3000 M=7 / banded: {full_t[(3000, 7)] / band_t[(3000, 7)]:.1f}x")
    else:
        n0, n1 = band_ns
        g = math.log(band_t[(n1, 7)] / band_t[(n0, 7)]) / math.log(n1 / n0)
        print(f"  (quick) banded growth exponent {n0}->{n1} at M=7: {g:.2f}")

    if quick:
        print("  cold compile: skipped in --quick")
    else:
        for M in (6, 7, 10):
            cold, warm = cold_compile_seconds(M)
            print(f"  first call (full + banded, M={M}) in a fresh process: empty NUMBA_CACHE_DIR {cold:.2f} s "
                  f"(target < 10 s), warm cache {warm:.2f} s")  # fmt: skip

    print(f"load average now: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print()
    funcs = None if args.no_fdasrsf else fdasrsf_funcs()
    if funcs is None:
        print("fdasrsf unavailable (pip install fdasrsf==2.7.3, the 'bench' extra), comparison skipped")
        return 0
    dp2, dp63 = funcs
    print("fdasrsf 2.7.3, stencil for stencil (no landmarks on either side, lambda = 0):")
    f_ns = [40, 60] if quick else [100, 250, 500]
    last: dict[str, tuple[int, float]] = {}
    for n in f_ns + ([] if quick else [1000, 3000]):
        small = n in f_ns  # the large sizes reuse the pairs and timings of the full-grid section above
        q0, q1, _ = make_pair(n) if small else pairs[n]
        for name, fn, M in (("DP2 nbhd_dim 7", dp2, 7), ("DP (63 moves)", dp63, 10)):
            if not small:
                n_prev, t_prev = last[name]
                est = t_prev * (n / n_prev) ** 2.2
                if est > 600.0:  # n = 3000 takes fdasrsf about 2.5 and 4.5 min here: run unless absurd
                    print(f"  n={n:>5} {name:<16} fdasrsf skipped (estimated {est:.0f} s from n={n_prev}, > 600 s)")
                    continue
            t0 = time.perf_counter()
            fn(q0, q1)
            tf = time.perf_counter() - t0
            last[name] = (n, tf)
            to = None if small else full0_t.get((n, M))
            if to is None:
                to = best_time(lambda q0=q0, q1=q1, M=M: dp_warp(q0, q1, M=M, band=None), reps if small else 2)[0]
            extra = ""
            if not small and (n, M) in full_t:
                tl = full_t[(n, M)]
                extra = f"   (ours with landmarks {tl * 1e3:.2f} ms: {tf / tl:.0f}x; target >= 1000x)"
            print(f"  n={n:>5} {name:<16} fdasrsf {tf * 1e3:>10.1f} ms   ours M={M:<2} {to * 1e3:>8.2f} ms   "
                  f"ratio {tf / to:>8.0f}x{extra}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
