"""``compare --tau/--methods`` chooses what runs, with clear usage errors; ``retime --plot`` draws the warp and
B's speed ratio, its path checked before any work (issue #18)."""

from __future__ import annotations

import json

import pytest
from cli_run import cli, files_in
from shared_data import SAMPLES

from pipeline.jobs.compare import METHODS, TAUS, compare_outputs, compare_steps

A = SAMPLES / "walk_4steps.bvh"
B = SAMPLES / "walk_fast.bvh"


def test_compare_runs_only_the_chosen_methods_at_the_chosen_taus(tmp_path):
    out = tmp_path / "cmp"
    res = cli("compare", A, B, "-o", out, "--methods", "linear", "--tau", "0.3,0.6", "--no-figures")
    stems = [f"linear_tau{t}" for t in ("0.3", "0.6")]
    want = sorted([f"{s}{ext}" for s in stems for ext in (".bvh", ".bvh.json", ".usda")] +
                  ["index.html", "metrics.json", "table.txt"])
    assert files_in(out) == want
    metrics = json.loads((out / "metrics.json").read_text())
    assert list(metrics["methods"]) == ["linear"] and sorted(metrics["methods"]["linear"]) == ["0.3", "0.6"]
    assert sorted(metrics["checks"]["linear"]) == ["0", "1"]  # the checks still run
    rows = [line.split()[:2] for line in (out / "table.txt").read_text().splitlines()[2:]]
    assert rows == [["A", "0"], ["B", "1"], ["linear", "0.3"], ["linear", "0.6"]]
    assert f"{len(want)} files in" in res.stdout
    # What the checks list is what is written (figures off).
    listed = sorted(p.name for p, _, _ in compare_outputs(out, (0.3, 0.6), ("linear",), figures=False))
    assert listed == want


@pytest.mark.parametrize(("args", "says"), [
    (["--tau", "0.3,1.5"], "1.5 is not in [0, 1]"),
    (["--tau", "-0.1"], "-0.1 is not in [0, 1]"),
    (["--tau", "0.3,x"], "'x' is not a number"),
    (["--tau", "0.3,0.3"], "0.3 is given twice"),
    (["--methods", "linear,elastik"], "unknown method 'elastik' (choose from linear, elastic, elastic-reparam"),
    (["--methods", "linear,linear"], "linear is given twice"),
])
def test_compare_choice_errors_are_usage_errors_before_any_work(tmp_path, args, says):
    res = cli("compare", A, B, "-o", tmp_path / "cmp", *args, ok=False)
    assert res.exit_code == 2
    assert says in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "cmp").exists()


def test_the_defaults_are_the_papers():
    assert TAUS == (0.25, 0.5, 0.75) and METHODS == ("linear", "elastic", "elastic-reparam", "elastic-landmarks")
    assert compare_steps() == 1 + 4 * 5 + 1
    assert compare_steps((0.5,), ("linear",), figures=False) == 4


def test_retime_plot_writes_the_warp_figure(tmp_path):
    png = tmp_path / "figs" / "warp.png"
    res = cli("retime", "-r", SAMPLES / "walk_6steps.bvh", SAMPLES / "walk_limp_late.bvh", "-o",
              tmp_path / "out.bvh", "--plot", png, "-q")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and str(png) in res.stdout
    assert sorted(p.name for p in png.parent.iterdir()) == ["warp.png"]  # atomic: no temporary left


def test_retime_plot_path_is_checked_before_any_work(tmp_path):
    clip = tmp_path / "b.bvh"
    clip.write_bytes((SAMPLES / "walk_limp_late.bvh").read_bytes())
    before = clip.read_bytes()
    res = cli("retime", "-r", SAMPLES / "walk_6steps.bvh", clip, "-o", tmp_path / "out.bvh", "--plot", clip,
              ok=False)
    assert res.exit_code == 1 and "error:" in res.stderr
    assert clip.read_bytes() == before and not (tmp_path / "out.bvh").exists()
    res = cli("retime", "-r", SAMPLES / "walk_6steps.bvh", clip, "-o", tmp_path / "out.bvh", "--plot",
              tmp_path / "warp.txt", ok=False)
    assert res.exit_code == 1 and "--plot" in res.stderr and not (tmp_path / "out.bvh").exists()


def test_the_printed_table_fits_100_columns_and_the_file_keeps_every_name(tmp_path):
    """Issue #26: compare's printed table comes in blocks of columns that fit 100 characters, its headers
    shortened in the middle; table.txt keeps the whole names."""
    from pipeline.jobs.compare import TABLE_METRICS

    out = tmp_path / "cmp"
    res = cli("compare", A, B, "-o", out, "--methods", "linear,elastic-landmarks", "--tau", "0.5", "--no-figures")
    printed = [ln for ln in res.stdout.splitlines() if ln.startswith(("method", "A ", "linear"))]
    assert printed and max(len(ln) for ln in res.stdout.splitlines()) <= 100
    assert sum(ln.startswith("method") for ln in printed) >= 2  # more than one block
    assert set(TABLE_METRICS) <= set((out / "table.txt").read_text().splitlines()[0].split())
