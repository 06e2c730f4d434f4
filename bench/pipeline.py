"""End-to-end benchmark of ``elastic-mocap retime`` (docs/design.md section 7, "End to end"), printed in one run.

    python bench/pipeline.py            2000-frame, 120 fps, 30-joint clips: CLI process warm (numba's disk cache,
                                        best of 5), the first call after make install (a fresh cache warmed by
                                        pipeline.elastic.warm) and from nothing (every kernel compiled), peak
                                        RSS, the time of imports and of each stage, and a cProfile of the CLI
                                        process if the 2 s target is missed
    python bench/pipeline.py --quick    400-frame clips, one warm run, no cold run (used by the test suite)

Clips: :mod:`pipeline.synth.gait` walks at 120 fps (A: cadence 110 steps/min; B: cadence 96, a slight limp, another
seed), truncated to exactly the frame count. synth's skeleton has 21 joints; this script appends 9 bench-only
joints (four finger bases per hand and a head-top joint, ZXY rotations with small seeded motion) to reach 30, so
the clips have 30 joints and 93 channels. Targets (issue 15): under 2 s wall with a warm numba cache, the first
call after ``make clean && make install`` under 15 s, peak RSS under 500 MB (a compile from an empty cache is
printed, without a target: ``make install`` warms the cache so that no user command pays it). The CLI writes the
BVH, its sidecar and a USD (``--usd out.usda``); landmarks are the default knee crossings. It also prints the time
``blend.contacts: preserve`` adds to a blend of the two clips (issue 17: under 100 ms at 2000 frames).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import pstats  # noqa: E402
import re  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO / ".numba_cache"))
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from pipeline.body.motion import Joint, Motion, Skeleton  # noqa: E402
from pipeline.io.bvh import write_bvh  # noqa: E402
from pipeline.synth.gait import GaitParams, generate  # noqa: E402

VENV_BIN = Path(sys.executable).parent  # the environment running this script (make bench: .venv)
CLI = VENV_BIN / "elastic-mocap"
PYTHON = VENV_BIN / "python"
TARGET_WALL_S = 2.0
TARGET_COLD_S = 15.0
TARGET_RSS_MB = 500.0
#: What ``blend.contacts: preserve`` may add to a blend of two 2000-frame clips (issue 17).
TARGET_CONTACTS_S = 0.1
#: Warm CLI runs: this VM's speed drifts by 30-50 % within minutes, and the minimum over runs is the figure
#: least affected by it (bench/dp.py takes the minimum over 7 repeats likewise); all runs' median is printed too.
WARM_RUNS = 5
_ZXY = ("Zrotation", "Xrotation", "Yrotation")


def extend_to_30_joints(motion: Motion, seed: int) -> Motion:
    """Append 9 bench-only joints (finger bases, head top) with small seeded ZXY motion; returns a new Motion."""
    sk = motion.skeleton
    names = [j.name for j in sk.joints]
    extra: list[tuple[str, str, tuple[float, float, float]]] = []
    for side, sx in (("Left", 1.0), ("Right", -1.0)):
        for k, finger in enumerate(("Thumb1", "Index1", "Middle1", "Ring1")):
            extra.append((f"{side}Hand{finger}", f"{side}Hand", (sx * 8.0, 0.0, 3.0 - 2.0 * k)))
    extra.append(("HeadTop", "Head", (0.0, 18.0, 0.0)))
    joints = list(sk.joints)
    for name, parent, offset in extra:
        joints.append(Joint(name, names.index(parent), offset, _ZXY))
    new_sk = Skeleton(tuple(joints))
    n = motion.n_frames
    t = np.arange(n) * motion.frame_time_s
    rng = np.random.default_rng(seed)
    cols = []
    for _ in extra:
        f = rng.uniform(0.3, 1.2, size=3)
        ph = rng.uniform(0, 2 * math.pi, size=3)
        cols.append(10.0 * np.sin(2 * math.pi * f[None, :] * t[:, None] + ph[None, :]))
    values = np.concatenate([motion.values, *cols], axis=1)
    assert values.shape[1] == new_sk.n_channels
    return replace(motion, skeleton=new_sk, values=values)


def make_clip(n_frames: int, cadence: float, limp: float, seed: int) -> Motion:
    """A synth walk at 120 fps with enough steps for ``n_frames``, truncated to exactly ``n_frames``, 30 joints."""
    step_s = 60.0 / cadence
    n_steps = max(2, int(math.ceil((n_frames / 120.0 - 0.5) / step_s)) + 1)
    motion, _ = generate(GaitParams(n_steps=n_steps, cadence=cadence, limp=limp, fps=120.0, seed=seed,
                                    jitter_deg=0.2))
    if motion.n_frames < n_frames:
        raise RuntimeError(f"synth gave {motion.n_frames} frames, wanted {n_frames}")
    motion = motion.with_values(motion.values[:n_frames])
    return extend_to_30_joints(motion, seed)


def timed_process(args: list[str], env: dict) -> tuple[float, float]:
    """(wall s, peak RSS MB) of one process (peak from os.wait4's resource usage)."""
    with tempfile.TemporaryFile() as err_file:
        t = time.perf_counter()
        proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=err_file)
        _pid, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            err_file.seek(0)
            raise RuntimeError(f"{' '.join(map(str, args))} failed ({proc.returncode}):\n{err_file.read().decode()}")
    return wall, usage.ru_maxrss / 1024.0  # Linux: kilobytes


IMPORT_CLI = "import pipeline.cli.main"
#: What a retime process imports beyond the CLI module (the CLI imports these lazily).
IMPORT_ALL = "import pipeline.cli.main, pipeline.jobs.retime_blend; from pxr import Gf, Sdf, Vt"


def import_time(env: dict, code: str, repeats: int) -> tuple[float, list[tuple[float, str]]]:
    """Best wall of ``python -c code`` and the top cumulative entries (top-level imports) of ``-X importtime``."""
    best = min(timed_process([str(PYTHON), "-c", code], env)[0] for _ in range(repeats))
    res = subprocess.run([str(PYTHON), "-X", "importtime", "-c", code], env=env,
                         capture_output=True, text=True, check=True)
    rows = []
    for line in res.stderr.splitlines():
        m = re.match(r"import time:\s+(\d+) \|\s+(\d+) \|( *)(\S+)", line)
        if m and len(m.group(3)) <= 1:  # top-level imports only
            rows.append((int(m.group(2)) / 1e6, m.group(4)))
    rows.sort(key=lambda r: -r[0])
    return best, rows[:8]


def stage_times(path_a: Path, path_b: Path, repeats: int) -> tuple[dict, dict]:
    """Per-stage seconds of :func:`pipeline.jobs.retime_blend.retime_job` in this process: the first call (what every
    CLI process pays: numba cache loads, the lazy pxr import) and the best total of ``repeats`` later calls."""
    from pipeline.jobs.retime_blend import retime_job

    def one() -> dict:
        with threadpool_limits(1):
            out = retime_job(path_a, path_b, usd=True)
        t = dict(out.timings_s)
        t.update({f"match.{k}": v for k, v in out.match.timings_s.items()})
        t["_record"] = out.record
        return t

    first = one()
    best = min((one() for _ in range(repeats)), key=lambda t: t["total"])
    return first, best


def contact_time(path_a: Path, path_b: Path, repeats: int, profile: bool = False) -> tuple[float, dict]:
    """Seconds that ``blend.contacts: preserve`` adds to a blend (tau 0.5, elastic-landmarks) of the two clips:
    :func:`pipeline.contacts.apply.preserve_blend` on the raw blend (detection on A and B, the schedule
    through gamma_tau, the IK solve and the Euler write-back), best of ``repeats``; and its record."""
    from pipeline.blend.pair import blend_pair
    from pipeline.config import BlendConfig, Config
    from pipeline.contacts.apply import preserve_blend
    from pipeline.io.load import load_clip
    from pipeline.jobs.pair import prepare_pair

    cfg = Config()
    p = prepare_pair(load_clip(path_a, cfg), load_clip(path_b, cfg), cfg)
    ca, cb, la, lb, at, bt = p.ca, p.cb, p.la, p.lb, p.a_trimmed, p.b_trimmed
    raw = blend_pair(at, bt, 0.5, "elastic-landmarks", la, lb, match_config=cfg.match,
                     blend_config=BlendConfig(contacts="off"), curves=(ca, cb))
    shown = raw.output_times_a
    frames_a = shown * (ca.n_frames - 1)
    frames_b = np.interp(shown, raw.match.grid, raw.match.phi) * (cb.n_frames - 1)
    best, record = math.inf, {}
    with threadpool_limits(1):
        for _ in range(repeats):
            t = time.perf_counter()
            _, record = preserve_blend(raw.motion, at, bt, 0.5, frames_a, frames_b, ca.up_axis)
            best = min(best, time.perf_counter() - t)
        if profile:
            import cProfile

            prof = cProfile.Profile()
            prof.runcall(preserve_blend, raw.motion, at, bt, 0.5, frames_a, frames_b, ca.up_axis)
            pstats.Stats(prof).sort_stats("tottime").print_stats(15)
    return best, record


def profile_cli(args: list[str], env: dict, top: int) -> None:
    """cProfile of one CLI process; prints the top functions by own time and by cumulative time."""
    with tempfile.TemporaryDirectory() as tmp:
        prof = Path(tmp) / "cli.prof"
        subprocess.run([str(PYTHON), "-m", "cProfile", "-o", str(prof), *args], env=env, check=True,
                       capture_output=True)
        st = pstats.Stats(str(prof))
        total = st.total_tt
        for key, title in (("tottime", "own time"), ("cumulative", "cumulative time")):
            print(f"\ncProfile of the CLI process (total {total:.3f} s under the profiler), top {top} by {title}:")
            print(f"  {'seconds':>8s}  {'calls':>8s}  function")
            entries = sorted(st.stats.items(), key=lambda kv: -(kv[1][2] if key == "tottime" else kv[1][3]))
            for (file, line, fn), (_cc, nc, tt, ct, _callers) in entries[:top]:
                sec = tt if key == "tottime" else ct
                short = file.replace(str(REPO) + "/", "").replace(str(REPO / ".venv/lib/python3.11/site-packages"),
                                                                   "site-packages")
                print(f"  {sec:8.3f}  {nc:8d}  {short}:{line}:{fn}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small clips, one warm run, no cold run or profile")
    ap.add_argument("--frames", type=int, default=None, help="frames per clip (default 2000, quick 400)")
    ap.add_argument("--profile", action="store_true", help="profile the CLI process even if the target is met")
    args = ap.parse_args(argv)
    n = args.frames or (400 if args.quick else 2000)
    repeats = 1 if args.quick else 3
    env = dict(os.environ)
    env.setdefault("NUMBA_CACHE_DIR", str(REPO / ".numba_cache"))
    print(f"bench/pipeline.py{' --quick' if args.quick else ''}: elastic-mocap retime, two {n}-frame 120 fps "
          f"30-joint clips, BVH + sidecar + USD written; one BLAS thread; NUMBA_CACHE_DIR={env['NUMBA_CACHE_DIR']}")
    with tempfile.TemporaryDirectory(prefix="bench_pipeline_") as tmp:
        tmp = Path(tmp)
        t = time.perf_counter()
        a = make_clip(n, cadence=110.0, limp=0.0, seed=1)
        b = make_clip(n, cadence=96.0, limp=0.2, seed=2)
        path_a, path_b = tmp / "a.bvh", tmp / "b.bvh"
        write_bvh(a, path_a)
        write_bvh(b, path_b)
        print(f"clips: A {a.n_frames} frames, B {b.n_frames} frames, {len(a.skeleton.joints)} joints, "
              f"{a.skeleton.n_channels} channels, {path_a.stat().st_size / 1e6:.2f} + {path_b.stat().st_size / 1e6:.2f}"
              f" MB of BVH (generated in {time.perf_counter() - t:.2f} s)")
        cli_args = [str(CLI), "retime", "-q", "--reference", str(path_a), str(path_b), "-o", str(tmp / "out.bvh"),
                    "--usd", str(tmp / "out.usda")]

        rows = []
        cold = None
        if not args.quick:
            with tempfile.TemporaryDirectory(prefix="numba_empty_") as empty_dir:
                rows.append(("compile from nothing", *timed_process(cli_args, dict(env, NUMBA_CACHE_DIR=empty_dir))))
            with tempfile.TemporaryDirectory(prefix="numba_install_") as install_dir:
                install_env = dict(env, NUMBA_CACHE_DIR=install_dir)
                subprocess.run([str(PYTHON), "-m", "pipeline.elastic.warm"], env=install_env, check=True,
                               capture_output=True)  # what make install does
                cold = timed_process(cli_args, install_env)
            rows.append(("cold: first call after install", *cold))
        timed_process(cli_args, env)  # warm numba's cache
        warm_runs = 1 if args.quick else WARM_RUNS
        warm = [timed_process(cli_args, env) for _ in range(warm_runs)]
        best_wall = min(w for w, _ in warm)
        peak = max(r for _, r in warm)
        rows.append((f"warm, best of {warm_runs}", best_wall, peak))
        if warm_runs > 1:
            rows.append((f"warm, all {warm_runs} runs", float(np.median([w for w, _ in warm])), peak))
        outputs = {p.name: p.stat().st_size for p in tmp.iterdir() if p.name.startswith("out")}

        print("\nelastic-mocap retime process")
        print(f"  {'run':32s} {'wall s':>8s} {'/target':>8s} {'peak RSS MB':>12s} {'/target':>8s}")
        for label, wall, rss in rows:
            name = label if "all" not in label else label + " (median)"
            target = {"cold": TARGET_COLD_S, "comp": math.inf}.get(label[:4], TARGET_WALL_S)
            print(f"  {name:32s} {wall:8.3f} {wall / target:7.2f}x {rss:12.1f} {rss / TARGET_RSS_MB:7.2f}x")
        print(f"  targets: wall < {TARGET_WALL_S:.1f} s warm, < {TARGET_COLD_S:.0f} s first call after install; "
              f"peak RSS < {TARGET_RSS_MB:.0f} MB")
        print("  outputs: " + ", ".join(f"{k} {v / 1e6:.2f} MB" for k, v in sorted(outputs.items())))
        print("  warm runs, s: " + " ".join(f"{w:.3f}" for w, _ in warm))
        if cold is not None:
            print(f"  first call after install / warm = {cold[0] / best_wall:.1f}x")

        imp, _ = import_time(env, IMPORT_CLI, repeats)
        imp_all, top_imports = import_time(env, IMPORT_ALL, repeats)
        print(f"\npython imports: `python -c \"{IMPORT_CLI}\"` {imp:.3f} s wall; with what a retime process loads "
              f"lazily (`{IMPORT_ALL}`) {imp_all:.3f} s (best of {repeats}, process start included); "
              "-X importtime of the latter, largest top-level cumulative (s):")
        for sec, name in top_imports:
            print(f"  {sec:7.3f}  {name}")

        first, st = stage_times(path_a, path_b, repeats)
        rec = st.pop("_record")
        first.pop("_record")
        total = st["total"]
        print("\nstages of pipeline.jobs.retime_blend.retime_job in this process (excludes imports and file writes): "
              "the first call "
              f"(numba cache loads, lazy pxr import: what each CLI process pays) and the best of {repeats} later calls")
        print(f"  {'stage':22s} {'first s':>8s} {'later s':>8s} {'share':>7s}")
        for k, v in st.items():
            print(f"  {k:22s} {first[k]:8.3f} {v:8.3f} {v / total:7.1%}")
        m = rec["match"]
        print(f"  landmarks: found A/B {rec['landmarks']['found']}, used {len(m['residual_frames'])}, worst residual "
              f"{max(abs(x) for x in m['residual_ms']) if m['residual_ms'] else 0:.2f} ms; grid {m['grid_nodes']} "
              f"nodes, winner {m['winner']}; matched span A {rec['span']['a_frames']}, B {rec['span']['b_frames']}")
        print(f"  a CLI process pays the imports ({imp_all:.3f} s, pxr included) and first-call stages "
              f"({first['total']:.3f} s, numba's cache loads and the pxr import again in export); later calls take "
              f"{total:.3f} s")

        ct, ct_rec = contact_time(path_a, path_b, repeats)
        print(f"\ncontacts (blend.contacts preserve) add {ct * 1e3:.1f} ms to a blend of the two clips at tau 0.5 "
              f"(elastic-landmarks; detection on A and B, schedule, leg IK, Euler write-back; best of "
              f"{repeats}; target < {TARGET_CONTACTS_S * 1e3:.0f} ms: {'met' if ct < TARGET_CONTACTS_S else 'NOT met'})"
              f"; {ct_rec.get('frames_changed', 0)} frames corrected, max pelvis drop "
              f"{ct_rec.get('max_pelvis_drop', 0.0):.2f} units")
        if ct >= TARGET_CONTACTS_S and not args.quick:
            contact_time(path_a, path_b, 1, profile=True)

        met = best_wall < TARGET_WALL_S and peak < TARGET_RSS_MB and (cold is None or cold[0] < TARGET_COLD_S)
        cold_txt = "" if cold is None else (
            f", first call after install {cold[0]:.2f} s ({'<' if cold[0] < TARGET_COLD_S else '>='} "
            f"{TARGET_COLD_S:.0f} s)")
        print(f"\ntargets {'MET' if met else 'NOT met'}: warm wall {best_wall:.3f} s "
              f"({'<' if best_wall < TARGET_WALL_S else '>='} {TARGET_WALL_S} s){cold_txt}, peak RSS {peak:.0f} MB "
              f"({'<' if peak < TARGET_RSS_MB else '>='} {TARGET_RSS_MB:.0f} MB)")
        if (not met and not args.quick) or args.profile:
            profile_cli(cli_args, env, top=25)
    return 0


if __name__ == "__main__":
    sys.exit(main())
