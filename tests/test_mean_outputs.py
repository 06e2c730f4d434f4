"""The mean's files (BVH, sidecar, USD, mean_summary.csv/json, mean_warps.csv), the CLI, ``job.kind: mean`` and
the refusal of outputs onto inputs."""

from __future__ import annotations

import csv
import json
from dataclasses import replace

import pytest
from click.testing import CliRunner
from mean_family import family_params, write_family

from pipeline.cli.main import main
from pipeline.io.bvh import read_bvh
from pipeline.io.safe_paths import OverwriteError
from pipeline.mean import mean_clips
from pipeline.mean.outputs import check_mean_outputs, write_mean_outputs
from pipeline.run_config import run_config


@pytest.fixture(scope="module")
def walks(tmp_path_factory):
    folder = tmp_path_factory.mktemp("walks")
    write_family(folder, [replace(p, n_steps=4) for p in family_params(3, seed=5)])
    return folder


def test_files_and_summary_outliers_first(walks, tmp_path):
    res = mean_clips(walks, executor="serial", max_iter=2)
    out = tmp_path / "out" / "mean.bvh"
    paths = write_mean_outputs(res, out, tmp_path / "out" / "mean.usda")
    names = {p.name for p in paths}
    assert names == {"mean.bvh", "mean.bvh.json", "mean_summary.csv", "mean_summary.json", "mean_warps.csv",
                     "mean.usda"}
    m = read_bvh(out)
    assert m.n_frames == res.motion.n_frames and m.skeleton.names == res.motion.skeleton.names
    side = json.loads((out.parent / "mean.bvh.json").read_text())
    assert side["kind"] == "mean" and side["clips_used"] == ["walk_00.bvh", "walk_01.bvh", "walk_02.bvh"]
    assert side["energies"] == res.karcher.energies and side["tolerance"] == res.settings["tol"]
    assert side["config"]["mean"]["max_iter"] == 10
    assert side["contact_quality"]["foot_sliding_m_s"] < 0.02
    rows = list(csv.DictReader((out.parent / "mean_summary.csv").open()))
    d = [float(r["distance"]) for r in rows]
    assert d == sorted(d, reverse=True) and d[0] > 0
    js = json.loads((out.parent / "mean_summary.json").read_text())["rows"]
    assert [r["clip"] for r in js] == [r["clip"] for r in rows]
    assert all(len(r["phi_samples"]) == 11 and r["phi_samples"][0] == 0 and abs(r["phi_samples"][-1] - 1) < 1e-9
               and 0 < r["slope_min"] <= r["slope_max"] for r in js)
    # a smooth warp (issue #23) of a clip slower than the mean throughout stays below 1: no slope need cross 1,
    # but the clips' sustained speeds straddle the mean's
    assert min(r["slope_min"] for r in js) <= 1 <= max(r["slope_max"] for r in js)
    warps = list(csv.reader((out.parent / "mean_warps.csv").open()))
    assert warps[0] == ["mean_frame", "walk_00.bvh", "walk_01.bvh", "walk_02.bvh"]
    assert len(warps) == 1 + res.motion.n_frames
    assert "customLayerData" in (out.parent / "mean.usda").read_text()


def test_outputs_onto_inputs_are_refused_before_work(walks):
    clip = walks / "walk_00.bvh"
    before = clip.read_bytes()
    r = CliRunner().invoke(main, ["mean", str(walks), "-o", str(clip), "-q"])
    assert r.exit_code == 1 and "refusing" in r.output and clip.read_bytes() == before
    with pytest.raises(OverwriteError, match="folder of clips"):
        check_mean_outputs(walks, walks)
    with pytest.raises(OverwriteError, match="refusing"):
        check_mean_outputs(walks / "new" / "mean.bvh", walks, usd_path=walks / "walk_01.bvh")
    r = CliRunner().invoke(main, ["mean", str(walks), "-o", "x.bvh", "--workers", "1", "--dask-local", "1"])
    assert r.exit_code == 2


def test_cli_and_yaml_job(walks, tmp_path):
    out = tmp_path / "cli" / "mean.bvh"
    r = CliRunner().invoke(main, ["mean", str(walks), "-o", str(out), "--workers", "1", "--max-iter", "1",
                                  "--reference", "walk_01.bvh"])
    assert r.exit_code == 0, r.output
    assert "[start] [1/3] walk_00.bvh" in r.output and "stopped on" in r.output
    assert json.loads((out.parent / "mean.bvh.json").read_text())["reference"] == "walk_01.bvh"
    cfg = tmp_path / "mean.yaml"
    cfg.write_text(f"mean:\n  max_iter: 1\n  workers: 1\njob:\n  kind: mean\n  clip: {walks}\n  output: y/m.bvh\n")
    paths = run_config(cfg)
    assert (tmp_path / "y" / "m.bvh") in paths and (tmp_path / "y" / "mean_summary.csv").exists()
