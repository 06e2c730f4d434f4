"""The one timing helper (issue 27): every timing of the package goes through :class:`pipeline.timing.Stopwatch`."""

from __future__ import annotations

import re
from pathlib import Path

from pipeline.timing import Stopwatch

PACKAGE = Path(__file__).resolve().parents[1] / "pipeline"


def test_no_timing_outside_the_stopwatch():
    clocks = re.compile(r"\btime\.(perf_counter|thread_time|process_time)\b|\bfrom time import\b")
    found = [f"{p.relative_to(PACKAGE)}:{i}" for p in PACKAGE.rglob("*.py") if p.name != "timing.py"
             for i, line in enumerate(p.read_text().splitlines(), 1) if clocks.search(line)]
    assert found == []


def test_splits_add_up_to_the_total_and_never_run_backwards():
    clock = Stopwatch()
    splits = [clock.split() for _ in range(3)]
    total = clock.seconds
    assert all(s >= 0.0 for s in splits)
    assert sum(splits) <= total
    assert clock.seconds >= total  # later reads never go back
    assert clock.cpu_seconds >= 0.0
