"""Every stage's options come from the YAML config, built once at the job's edge (issue #27).

``events``, ``contacts`` and ``correspondence`` are config sections now (pipeline/config.py): a value in the YAML
file must reach the stage that uses it, the sections' defaults must be the options' own defaults, and a sidecar
records the sections only where they differ from their defaults (so that a default run's sidecar is the one
written before they existed).
"""

from __future__ import annotations

import json
import warnings
from dataclasses import asdict
from pathlib import Path

import pytest
from click.testing import CliRunner
from shared_data import SAMPLES

from pipeline.cli.main import main
from pipeline.config import Config, load_config
from pipeline.contacts.detect import ContactOptions
from pipeline.io.outputs import config_dump
from pipeline.jobs.options import stage_options
from pipeline.jobs.pair import prepare_pair
from pipeline.landmarks.correspondence import CorrespondenceOptions
from pipeline.landmarks.events import EventOptions


@pytest.mark.parametrize(("section", "cls"), [("events", EventOptions), ("contacts", ContactOptions),
                                               ("correspondence", CorrespondenceOptions)])
def test_section_defaults_are_the_options_defaults(section, cls) -> None:
    # The pydantic section repeats the dataclass's fields (config.py sits below the stages): the two must agree,
    # field for field, or a default run would change when the options are built from the config.
    built = getattr(stage_options(Config()), section)
    assert built == cls()
    assert set(getattr(Config(), section).model_dump()) == set(asdict(cls()))


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "cfg.yaml"
    p.write_text(text)
    return p


def test_yaml_values_reach_the_options(tmp_path) -> None:
    cfg = load_config(_write(tmp_path, "events:\n  turn_deg_per_s: 12.5\ncontacts:\n  height_on_leg: 0.07\n"
                                       "correspondence:\n  unmatched_cost: 2.5\n  kinds: [knee, turn]\n"))
    opts = stage_options(cfg)
    assert opts.events.turn_deg_per_s == 12.5
    assert opts.contacts.height_on_leg == 0.07
    assert opts.correspondence.unmatched_cost == 2.5 and opts.correspondence.kinds == ("knee", "turn")
    assert opts.up_axis == cfg.landmarks.up_axis


def test_a_misspelt_key_names_its_section(tmp_path) -> None:
    from pipeline.config import ConfigError

    with pytest.raises(ConfigError, match="events.clearance_ration"):
        load_config(_write(tmp_path, "events:\n  clearance_ration: 2.0\n"))


def _pair_record(cfg: Config) -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return prepare_pair(SAMPLES / "walk_6steps.bvh", SAMPLES / "walk_obstacle.bvh", cfg).record


def test_the_event_stage_uses_the_yaml_thresholds(tmp_path) -> None:
    # The obstacle walk's step over the box is a clearance; a clearance ratio no swing can reach removes it, and
    # the pair's record (the job's own detection) says so.
    default = _pair_record(Config())
    assert default["events"][1]["clearance"] >= 1
    high = _pair_record(load_config(_write(tmp_path, "events:\n  clearance_ratio: 1000.0\n"
                                                     "  clearance_fallback_leg: 100.0\n")))
    assert high["events"][1]["clearance"] == 0
    assert high["events"][1]["knee"] == default["events"][1]["knee"]


def test_the_correspondence_uses_the_yaml_kinds(tmp_path) -> None:
    default = _pair_record(Config())
    assert {p["a"]["kind"] for p in default["correspondence"]["pairs"]} - {"knee"}  # the clearance is paired
    knees = _pair_record(load_config(_write(tmp_path, "correspondence:\n  kinds: [knee]\n  landmark_kinds: [knee]\n")))
    assert {p["a"]["kind"] for p in knees["correspondence"]["pairs"]} == {"knee"}


def test_the_contacts_command_uses_the_yaml_thresholds(tmp_path) -> None:
    # Contacts shorter than min_duration_s are dropped: a bound longer than the clip leaves none.
    clip = str(SAMPLES / "walk_6steps.bvh")
    runner = CliRunner()
    default = json.loads(runner.invoke(main, ["contacts", clip, "--json"]).output)
    assert all(f["intervals_frame"] for f in default["feet"].values())
    cfg = _write(tmp_path, "contacts:\n  min_duration_s: 1000.0\n")
    res = runner.invoke(main, ["contacts", clip, "--json", "--config", str(cfg)])
    assert res.exit_code == 0, res.output
    assert not any(f["intervals_frame"] for f in json.loads(res.output)["feet"].values())


def test_a_sidecar_records_the_sections_only_where_they_differ_from_the_defaults() -> None:
    assert not {"events", "contacts", "correspondence"} & set(config_dump(Config()))
    cfg = Config.model_validate({"events": {"turn_min_s": 0.5}})
    dump = config_dump(cfg)
    assert dump["events"]["turn_min_s"] == 0.5 and "contacts" not in dump


def test_the_contacts_section_reaches_the_events_contacts(tmp_path) -> None:
    """The knee crossings' gate and the clearances read the foot contacts: the job's ``contacts`` section, from
    the YAML file, sets them (issue #27); the defaults give the events detected with no options at all."""
    from pipeline.config_use import unused_keys
    from pipeline.contacts.detect import detect_contacts
    from pipeline.io.bvh import read_bvh
    from pipeline.jobs.options import clip_events
    from pipeline.landmarks.events import detect_events

    motion = read_bvh(SAMPLES / "walk_6steps.bvh")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        default = clip_events(motion, stage_options(load_config(None)))
        assert default.to_dict() == detect_events(motion).to_dict()
        cfg = load_config(_write(tmp_path, "contacts:\n  min_duration_s: 0.4\n"))
        longer = clip_events(motion, stage_options(cfg))
        want = detect_contacts(motion, cfg.landmarks.up_axis, ContactOptions(min_duration_s=0.4))
    for i, side in enumerate(("left", "right")):
        assert (longer.planted[:, i] == want.planted[side]).all()
    # contacts shorter than 0.4 s are dropped: fewer planted frames than with the default 0.05 s
    assert longer.planted.sum() < default.planted.sum()
    # every command that detects events reads the section: none calls it unused
    assert all(unused_keys(cfg, c) == [] for c in ("landmarks", "loop", "batch", "mean", "retime"))


def test_the_view_pages_draw_the_configs_contacts(tmp_path) -> None:
    """A page's planted feet (and its strips' events) come from the config's ``contacts`` and ``events`` sections,
    built once at the command's edge (cli.common.page_options): not from the defaults (issue #27)."""
    from pipeline.cli.common import page_options
    from pipeline.config_use import unused_keys
    from pipeline.contacts.detect import detect_contacts
    from pipeline.io.bvh import read_bvh
    from pipeline.viz.player.clip_data import clip_data

    motion = read_bvh(SAMPLES / "walk_6steps.bvh")
    cfg = load_config(_write(tmp_path, "contacts:\n  min_duration_s: 0.4\nevents:\n  knee_hysteresis: 0.3\n"))
    options = page_options(cfg)
    assert options.contacts == ContactOptions(min_duration_s=0.4)
    assert options.events == EventOptions(knee_hysteresis=0.3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        drawn = clip_data(motion, name="A", label="A", contact_options=options.contacts)["contacts"]
        plain = clip_data(motion, name="A", label="A")["contacts"]
        want = detect_contacts(motion, "Y", ContactOptions(min_duration_s=0.4))
    dt = motion.frame_time_s
    assert drawn == {side: [[a * dt, b * dt] for a, b in want.intervals(side)] for side in ("left", "right")}
    assert drawn != plain  # the default 0.05 s keeps shorter contacts
    assert unused_keys(cfg, "view") == []
