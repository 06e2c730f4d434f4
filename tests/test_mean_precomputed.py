"""The mean's precomputed stage-3 inputs (``pipeline.mean.align_unit.landmark_data``): each clip's events and
kinematics computed once and passed to :func:`pipeline.jobs.pair.landmark_stage` give what the stage computes
itself (bit
for bit, for either clip or both, with the turn and knee-signal channels and in position space), the stage really
uses what it is given, and a clip whose detection fails is an alignment error, as before."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest
from shared_data import SAMPLES

from pipeline.config import Config
from pipeline.io.bvh import read_bvh
from pipeline.jobs.options import unroll_options
from pipeline.jobs.pair import landmark_stage
from pipeline.landmarks.events import detect_events
from pipeline.landmarks.knee_crossings import LandmarkOptions
from pipeline.landmarks.steps import NoStepsError
from pipeline.mean.align_unit import LandmarkData, align_to_estimate, landmark_data
from pipeline.unroll.pair_lift import unroll_pair


def _pair():
    a, b = read_bvh(SAMPLES / "walk_6steps.bvh"), read_bvh(SAMPLES / "walk_30fps.bvh")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ca, cb = unroll_pair(a, b, unroll_options(Config()))
    return a, b, ca, cb


def _stage(a, b, ca, cb, cfg, kinematics=None, events=None):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = landmark_stage(a, b, ca, cb, cfg, kinematics, events)
    return s.curve_a, s.curve_b, s.frames_a, s.frames_b, s.record


CONFIGS = {
    "default": {},
    "channels": {"match": {"turn_weight": 0.5, "knee_signal_weight": 1.0}},
    "positions": {"match": {"space": "positions"}},
    "first-k": {"landmarks": {"select": "first:3"}},
}


@pytest.mark.parametrize("name", list(CONFIGS))
def test_precomputed_inputs_give_the_stage_s_own_result(name) -> None:
    cfg = Config.model_validate(CONFIGS[name])
    a, b, ca, cb = _pair()
    ca0, cb0, la0, lb0, rec0 = _stage(a, b, ca, cb, cfg)
    da, db = landmark_data(a, cfg), landmark_data(b, cfg)
    assert da.error is None and db.error is None
    matched = cfg.landmarks.select == "matched"
    assert (da.events is not None) == matched
    assert (da.kinematics is not None) == (name in ("positions", "first-k"))  # kept only where the stage uses them
    none = LandmarkData()
    for x, y in ((da, db), (da, none), (none, db)):
        ca1, cb1, la1, lb1, rec1 = _stage(a, b, ca, cb, cfg, (x.kinematics, y.kinematics), (x.events, y.events))
        assert ca1.matching_values.tobytes() == ca0.matching_values.tobytes()
        assert cb1.matching_values.tobytes() == cb0.matching_values.tobytes()
        assert la1.tobytes() == la0.tobytes() and lb1.tobytes() == lb0.tobytes() and rec1 == rec0
    assert la0.size >= 3


def test_the_stage_uses_the_events_it_is_given() -> None:
    cfg = Config()
    a, b, ca, cb = _pair()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        eb = detect_events(b, LandmarkOptions.from_config(cfg.landmarks, cfg.unroll))
    # B's given events (none) are used, not detected again: B has steps, yet the stage finds none (issue #24).
    with pytest.raises(NoStepsError):
        _stage(a, b, ca, cb, cfg, events=(None, replace(eb, events=[])))


def test_a_clip_whose_detection_fails_is_an_alignment_error() -> None:
    cfg = Config()
    a, b, ca, cb = _pair()
    short = a.with_values(a.values[:4])
    with pytest.raises(ValueError) as raised, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        detect_events(short, LandmarkOptions.from_config(cfg.landmarks, cfg.unroll))
    bad = landmark_data(short, cfg)
    assert bad.error == str(raised.value).splitlines()[0] and bad.events is None
    res = align_to_estimate(a, ca, landmark_data(a, cfg), b, cb, bad, cfg.model_dump(mode="json"))
    assert res == {"error": bad.error}
    assert np.isfinite(align_to_estimate(a, ca, landmark_data(a, cfg), b, cb, landmark_data(b, cfg),
                                         cfg.model_dump(mode="json"))["energy"]["total"])
