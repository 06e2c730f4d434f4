"""A verdict per clip in batch (issue 26): every warning a clip's job raises is that clip's, in summary.csv /
summary.json with its status (done, done-with-warnings, skipped, failed) and reason and in the printed table;
none reaches stderr as a raw Python warning; ``-q`` silences progress, not verdicts; ``--strict`` fails on any
clip that is not clean; a rerun carries every unchanged clip's row over whole (``reused``), one format per column."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from shared_data import BANDAI, needs_bandai, synth_clip

from pipeline.batch import run_batch
from pipeline.batch.summary import CSV_COLUMNS, format_table
from pipeline.batch.worker import _row_from_summary, clip_warnings
from pipeline.cli.main import main
from pipeline.config import Config
from pipeline.io.bvh import BVHWarning, format_bvh, read_bvh
from pipeline.jobs.results import JobSummary, MotionQuality

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def library(tmp_path_factory) -> dict[str, Path]:
    """A reference, two good takes, a take cut at a line boundary (``Frames:`` says more than the rows) and a
    standing take (one pose held)."""
    root = tmp_path_factory.mktemp("library")
    ref = synth_clip(root / "ref" / "ref.bvh", cadence=110.0)
    src = root / "in"
    synth_clip(src / "good_a.bvh", cadence=100.0, seed=1, jitter_deg=0.5)
    synth_clip(src / "good_b.bvh", cadence=115.0, seed=2, jitter_deg=0.5)
    walk = read_bvh(synth_clip(root / "tmp" / "walk.bvh", cadence=105.0, seed=3))
    head, rows = format_bvh(walk, 4).split("Frame Time:", 1)
    lines = rows.split("\n")
    (src / "truncated.bvh").write_text(head + "Frame Time:" + "\n".join(lines[:1 + walk.n_frames // 2]) + "\n")
    (src / "standing.bvh").write_text(format_bvh(walk.with_values(np.repeat(walk.values[:1], 90, axis=0)), 4))
    return {"ref": ref, "src": src, "walk": root / "tmp" / "walk.bvh"}


def _rows(out: Path) -> dict[str, dict]:
    return {r["clip"]: r for r in json.loads((out / "summary.json").read_text())["clips"]}


def _csv(out: Path) -> dict[str, dict]:
    with open(out / "summary.csv", newline="") as fh:
        return {r["clip"]: r for r in csv.DictReader(fh)}


def test_each_clip_gets_its_verdict_and_its_own_warnings(library, tmp_path):
    out = tmp_path / "out"
    res = run_batch(library["ref"], library["src"], out, Config(), executor="serial")
    rows = _rows(out)
    assert rows["good_a.bvh"]["status"] == rows["good_b.bvh"]["status"] == "done"
    assert rows["good_a.bvh"]["warnings"] == [] and rows["good_b.bvh"]["warnings"] == []
    # The truncated take is done, and warned about, naming the file and the frame counts.
    cut = rows["truncated.bvh"]
    assert cut["status"] == "done-with-warnings"
    assert any(w.startswith("truncated.bvh:") and "Frames:" in w for w in cut["warnings"])
    assert cut["frames_in"] < read_bvh(library["walk"]).n_frames
    # The standing take cannot be retimed: failed, the reason naming it.
    stand = rows["standing.bvh"]
    assert stand["status"] == "failed" and "standing.bvh" in stand["reason"] and "no joint moves" in stand["reason"]
    # The CSV holds the same verdicts, the warnings in their column.
    table = _csv(out)
    assert {k: r["status"] for k, r in table.items()} == {k: r["status"] for k, r in rows.items()}
    assert "Frames:" in table["truncated.bvh"]["warnings"] and table["good_a.bvh"]["warnings"] == ""
    assert set(CSV_COLUMNS) <= set(table["good_a.bvh"])
    # The printed table shows the verdict and the warning.
    printed = format_table(res).splitlines()
    i = next(k for k, x in enumerate(printed) if x.startswith("truncated.bvh"))
    assert "done-with-warnings" in printed[i] and printed[i + 1].lstrip().startswith("warning: truncated.bvh:")
    assert max(len(x) for x in printed) <= 100  # fits a terminal; summary.csv keeps the text whole
    assert [r["clip"] for r in res.not_clean()] == ["standing.bvh", "truncated.bvh"]


def test_strict_fails_on_a_clip_that_is_not_clean_and_quiet_keeps_the_verdicts(library, tmp_path):
    src = tmp_path / "in"
    src.mkdir()
    for name in ("good_a.bvh", "truncated.bvh"):
        (src / name).write_bytes((library["src"] / name).read_bytes())
    args = ["batch", "-r", str(library["ref"]), str(src), str(tmp_path / "out"), "--serial"]
    loose = CliRunner().invoke(main, [*args, "-q"])
    assert loose.exit_code == 0, loose.output  # nothing failed
    assert "[1/2]" not in loose.stderr + loose.stdout  # -q: no progress
    assert "truncated.bvh" in loose.stdout and "done-with-warnings" in loose.stdout  # but the verdict
    assert "good_a.bvh" not in loose.stdout  # -q lists only what is not clean
    strict = CliRunner().invoke(main, [*args, "-q", "--strict"])
    assert strict.exit_code == 1
    assert "--strict: 1 clip(s) not clean" in strict.stderr
    clean = CliRunner().invoke(main, ["batch", "-r", str(library["ref"]), str(library["src"]),
                                      str(tmp_path / "out2"), "--serial", "--strict", "--manifest",
                                      str(_manifest(tmp_path, ["good_a.bvh", "good_b.bvh"]))])
    assert clean.exit_code == 0, clean.output


def _manifest(tmp_path: Path, clips: list[str]) -> Path:
    man = tmp_path / "jobs.csv"
    man.write_text("clip\n" + "".join(f"{c}\n" for c in clips))
    return man


def test_no_raw_warning_reaches_stderr_from_the_workers(library, tmp_path):
    """Two worker processes: a warning raised in a worker is the clip's row, never a line on stderr."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(ROOT / ".numba_cache")}
    proc = subprocess.run([sys.executable, "-m", "pipeline.cli.main", "batch", "-r", str(library["ref"]),
                           str(library["src"]), str(tmp_path / "out"), "--workers", "2", "-q"],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1  # the standing take failed
    assert "Warning" not in proc.stderr and "warnings.warn" not in proc.stderr, proc.stderr
    assert _rows(tmp_path / "out")["truncated.bvh"]["status"] == "done-with-warnings"


def test_a_rerun_reproduces_every_column(library, tmp_path):
    out = tmp_path / "out"
    run_batch(library["ref"], library["src"], out, Config(), executor="serial")
    first_csv, first = _csv(out), _rows(out)
    again = run_batch(library["ref"], library["src"], out, Config(), executor="serial")
    second_csv, second = _csv(out), _rows(out)
    done = {k for k, r in first.items() if r["status"] in ("done", "done-with-warnings")}
    assert done == {"good_a.bvh", "good_b.bvh", "truncated.bvh"}
    for clip in done:
        assert second[clip]["reused"] is True and second_csv[clip]["reused"] == "yes"
        assert first_csv[clip]["reused"] == "no"
        assert {k: v for k, v in second_csv[clip].items() if k != "reused"} == \
            {k: v for k, v in first_csv[clip].items() if k != "reused"}
        assert {k: v for k, v in second[clip].items() if k != "reused"} == \
            {k: v for k, v in first[clip].items() if k not in ("reused", "hash")} | {"hash": second[clip]["hash"]}
    # The failed take is retried, not reused.
    assert second["standing.bvh"]["status"] == "failed" and second["standing.bvh"]["reused"] is False
    assert "reused" in format_table(again).splitlines()[-1]


def test_warnings_of_any_class_are_recorded_once_and_housekeeping_is_not():
    """:func:`clip_warnings` over real :func:`warnings.catch_warnings` records: a class a later stage may add
    reaches the verdict with no change to the batch."""

    class SlidingWarning(UserWarning):
        pass

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        warnings.warn("clip.bvh: feet slide 3x the input's", SlidingWarning, stacklevel=1)
        warnings.warn("clip.bvh: feet slide 3x the input's", SlidingWarning, stacklevel=1)
        warnings.warn("clip.bvh: 'Frames: 9'\nbut 4 rows", BVHWarning, stacklevel=1)
        warnings.warn("overflow in the jerk", RuntimeWarning, stacklevel=1)
        warnings.warn("old API", DeprecationWarning, stacklevel=1)
    assert clip_warnings(caught) == ["clip.bvh: feet slide 3x the input's", "clip.bvh: 'Frames: 9' but 4 rows",
                                     "overflow in the jerk"]


def test_quality_figures_reach_the_summary_when_the_job_computes_them():
    summary = JobSummary(90, 80, residual_ms=(1.0, -2.0), energy={"total": 1.0},
                         quality=MotionQuality(jerk_ratio=1.7, accel_ratio=1.2), sliding_ratio=2.5)
    row = _row_from_summary(summary, None)
    assert (row["jerk_ratio"], row["sliding_ratio"]) == (1.7, 2.5)
    assert (row["landmarks_matched"], row["residual_max_ms"]) == (2, 2.0)
    without = _row_from_summary(replace(summary, quality=None, sliding_ratio=None), None)
    assert without["jerk_ratio"] is None and without["sliding_ratio"] is None


@needs_bandai
def test_the_one_second_bandai_take_is_not_just_done(tmp_path):
    """The issue's case: dataset-1_walk_normal_002 (1 s) on walk_normal_001 becomes a long, partly frozen
    output; its verdict says so (a warning), where it used to be a plain ``done``."""
    man = _manifest(tmp_path, ["dataset-1_walk_normal_002.bvh"])
    res = run_batch(BANDAI / "dataset-1_walk_normal_001.bvh", BANDAI, tmp_path / "out", Config(),
                    manifest=man, executor="serial")
    row = res.rows[0]
    print(f"\n{row['clip']}: {row['status']}, {row['frames_in']}->{row['frames_out']}, {row['warnings']}")
    assert row["status"] == "done-with-warnings" and row["warnings"]
