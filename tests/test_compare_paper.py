"""compare reproduces the paper's comparison: its landmarks are the first three knee crossings unless the config
chooses a selection itself (the retime and blend default is ``matched``)."""

from __future__ import annotations

import json

from shared_data import SAMPLES

from pipeline.config import Config, load_config
from pipeline.jobs.compare import compare_job


def _sidecar(out_dir) -> dict:
    return json.loads((out_dir / "elastic-landmarks_tau0.5.bvh.json").read_text())


def test_compare_uses_the_papers_three_landmarks_by_default(tmp_path):
    assert Config().landmarks.select == "matched"  # the default it overrides
    out = tmp_path / "cmp"
    compare_job(SAMPLES / "walk_6steps.bvh", SAMPLES / "walk_limp_late.bvh", out, Config(), taus=(0.5,),
                methods=("elastic-landmarks",), figures=False)
    side = _sidecar(out)
    assert side["config"]["landmarks"]["select"] == "first:3"
    assert len(side["landmarks"]["a_frames"]) == 3


def test_compare_keeps_a_selection_the_config_sets(tmp_path):
    cfg_file = tmp_path / "c.yaml"
    cfg_file.write_text("landmarks:\n  select: matched\n")
    out = tmp_path / "cmp"
    compare_job(SAMPLES / "walk_6steps.bvh", SAMPLES / "walk_obstacle.bvh", out, load_config(cfg_file),
                taus=(0.5,), methods=("elastic-landmarks",), figures=False, inputs=(cfg_file,))
    side = _sidecar(out)
    assert side["config"]["landmarks"]["select"] == "matched"
    assert len(side["landmarks"]["a_frames"]) > 3  # knee crossings of both sides, and lift peaks
