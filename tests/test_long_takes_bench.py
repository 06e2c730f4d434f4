"""bench/long_takes.py runs in --quick mode (issue #24) and its printed figures agree with each other; the looped
takes it builds are walks of exactly the asked length whose obstacle cycles are clearances."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

from pipeline.landmarks.correspondence import event_class
from pipeline.landmarks.events import detect_events

REPO = Path(__file__).resolve().parents[1]


def _bench_module():
    """bench/long_takes.py as a module, loaded from its file (bench/ on sys.path would shadow the package: it
    holds a pipeline.py, and spawned workers inherit sys.path)."""
    spec = importlib.util.spec_from_file_location("long_takes_bench", REPO / "bench" / "long_takes.py")
    module = importlib.util.module_from_spec(spec)
    env, path = dict(os.environ), list(sys.path)
    try:
        spec.loader.exec_module(module)
    finally:  # the script pins thread counts and its path for its own process: not for the test session
        os.environ.clear()
        os.environ.update(env)
        sys.path[:] = path
    return module


def test_the_looped_take_has_the_asked_length_steps_throughout_and_its_obstacles():
    m = _bench_module().looped_take(3000, 132, seed=1, obstacle_phase=5)
    assert m.n_frames == 3000
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ev = detect_events(m)
    knees = [e.frame for e in ev.of_kind("knee")]
    assert len(knees) >= 0.8 * 3000 / 66  # a crossing every step (66 frames) through the loop's seams
    clear = [e for e in ev.events if event_class(e.kind) == "clearance"]
    assert len(clear) == 2 and abs(clear[1].frame - clear[0].frame - 10 * 132) < 2  # every tenth cycle


def test_the_quick_bench_prints_consistent_figures():
    env = dict(os.environ)
    env.setdefault("NUMBA_CACHE_DIR", str(REPO / ".numba_cache"))
    res = subprocess.run([sys.executable, str(REPO / "bench" / "long_takes.py"), "--quick"], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    (row,) = [ln for ln in res.stdout.splitlines() if re.match(r"\s*2000\s", ln)]
    m = re.match(r"\s*(\d+)\s+\[(\d+), (\d+)\]\s+(\d+)\s+([\d.]+)\s+([\d.]+)\s+(\d+) \((\d+)\)\s+(.*)", row)
    assert m, row
    frames, ea, eb, matched, total, corr, peak, before = (float(x) for x in m.groups()[:8])
    stages = {k: float(v) for k, v in re.findall(r"(\w+) ([\d.]+)", m.group(9))}
    assert frames == 2000 and 0 < matched <= min(ea, eb)
    assert peak >= before > 0
    assert sum(stages.values()) <= total + 0.05
    assert corr <= stages["landmarks"] + 0.01
