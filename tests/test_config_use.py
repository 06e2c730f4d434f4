"""Config keys a command does not read draw a warning naming the key and the command (pipeline.config_use, issue
#24); keys at their defaults (configs/default.yaml) do not."""

import warnings
from pathlib import Path

import pytest
from cli_run import cli
from shared_data import SAMPLES

from pipeline.config import load_config
from pipeline.config_use import COMMAND_SECTIONS, UnusedConfigWarning, unused_keys, warn_unused_keys

REPO = Path(__file__).resolve().parents[1]


def test_a_key_outside_the_commands_sections_is_named():
    cfg = load_config(None, {"blend": {"tau": 0.3}, "loop": {"cycles": 2}, "match": {"ends": "fixed"}})
    assert unused_keys(cfg, "retime") == [("blend.tau", 0.3), ("loop.cycles", 2)]
    assert unused_keys(cfg, "blend") == [("loop.cycles", 2)]  # blend reads match (match.ends: issue #24)
    with pytest.warns(UnusedConfigWarning, match=r"cfg.yaml: retime does not use blend.tau = 0.3, loop.cycles = 2"):
        warn_unused_keys(cfg, "retime", "cfg.yaml")


def test_run_reads_the_sections_of_its_job_kind():
    cfg = load_config(None, {"job": {"kind": "loop"}, "match": {"ends": "fixed"}, "loop": {"cycles": 2}})
    assert unused_keys(cfg, "run") == [("match.ends", "fixed")]


@pytest.mark.parametrize("command", sorted(COMMAND_SECTIONS))
def test_the_default_config_file_draws_no_warning(command):
    cfg = load_config(REPO / "configs" / "default.yaml")
    assert unused_keys(cfg, command) == []


@pytest.mark.parametrize("name", ["retime", "blend", "loop", "mean"])
def test_the_ready_made_configs_draw_none_for_their_command_or_run(name):
    cfg = load_config(REPO / "configs" / f"{name}.yaml")
    assert unused_keys(cfg, name) == [] and unused_keys(cfg, "run") == []


def test_the_cli_warns_about_a_key_the_command_ignores(tmp_path):
    conf = tmp_path / "c.yaml"
    conf.write_text("blend:\n  tau: 0.25\n")
    out = tmp_path / "r.bvh"
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        res = cli("retime", "--reference", SAMPLES / "walk_6steps.bvh", SAMPLES / "walk_limp_late.bvh", "-o", out,
                  "--config", conf)
    text = res.output + (res.stderr if hasattr(res, "stderr") else "")
    assert "retime does not use blend.tau = 0.25" in text
