"""Jumps are clearances (pipeline.landmarks.events, kind ``clearance`` with ``flight`` 1; issues #16, #24): the
generator's two-footed jump (``synth --jump-step``) is one flight clearance at its height peak (mid-flight, the
``sin^2`` rise is symmetric) and no knee crossing, and jumps pair across clips whose jumps come at different steps
(pipeline.landmarks.correspondence through pipeline.jobs.retime_blend's matched landmarks)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_run import cli

from pipeline.config import Config
from pipeline.io.bvh import read_bvh
from pipeline.jobs.pair import prepare_pair
from pipeline.landmarks.correspondence import CorrespondenceOptions, pair_cost
from pipeline.landmarks.events import EVENT_KINDS, Event, detect_events
from pipeline.synth.gait import GaitParams, generate


def _mid_flight(truth: dict) -> float:
    return 0.5 * (truth["jump"]["takeoff_frame"] + truth["jump"]["landing_frame"])


@pytest.mark.parametrize(("fps", "step"), [(30.0, 2), (30.0, 4), (120.0, 3)])
def test_a_two_footed_jump_is_one_flight_clearance_at_mid_flight_and_no_knee_crossing(fps, step):
    motion, truth = generate(GaitParams(n_steps=7, jump_step=step, fps=fps))
    ev = detect_events(motion)
    (jump,) = ev.of_kind("clearance")
    assert abs(jump.frame - _mid_flight(truth)) <= 1.0
    assert jump.side is None and jump.features["flight"] == 1.0
    assert jump.features["height"] > 0.3  # 30 cm over a leg of about 0.9 m
    # The contacts see the feet leave and meet the floor straight up and down (issue #24: they used to stay down
    # 0.07 s into the flight at both ends): the flight spans the true one to a frame at either end.
    flight_s = truth["jump"]["landing_s"] - truth["jump"]["takeoff_s"]
    assert abs(jump.features["duration"] - flight_s) <= 2.0 * motion.frame_time_s + 1e-9
    a, b = truth["jump"]["span_frame"]
    assert not [e for e in ev.of_kind("knee") if a <= e.frame <= b]
    assert len(ev.of_kind("knee")) == 7


def test_walks_without_a_jump_have_no_flight():
    for prm in (GaitParams(n_steps=6, fps=30.0), GaitParams(n_steps=6, obstacle_step=3, fps=30.0),
                GaitParams(n_steps=6, spot_turn_step=3, fps=30.0)):
        assert [e for e in detect_events(generate(prm)[0]).of_kind("clearance") if e.features["flight"]] == []


def test_the_landmarks_command_shows_the_jump(tmp_path):
    clip = tmp_path / "j.bvh"
    cli("synth", clip, "--steps", "6", "--jump-step", "3", "--fps", "30")
    truth = json.loads((tmp_path / "j.bvh.json").read_text())
    png = tmp_path / "ev.png"
    out = json.loads(cli("landmarks", "--json", "--plot", png, clip).stdout)
    assert out["events"]["counts"]["clearance"] == 1 and set(out["events"]["counts"]) == set(EVENT_KINDS)
    (jump,) = [e for e in out["events"]["events"] if e["kind"] == "clearance"]
    assert abs(jump["frame"] - _mid_flight(truth)) <= 1.0
    assert set(jump["features"]) == {"duration", "height", "flight", "ratio"} and jump["side"] is None
    assert png.read_bytes().startswith(b"\x89PNG")
    assert read_bvh(clip).n_frames == truth["n_frames"]


def test_a_jump_pairs_with_a_step_over_the_same_obstacle_at_a_price():
    """Issue #24: a clearance jumped (a flight) pairs with one stepped over (one foot), the flight mismatch
    costs, a knee crossing never pairs with either."""
    jump = Event("clearance", 10.0, 1.0, None, {"duration": 0.2, "height": 0.3, "flight": 1.0})
    step_over = Event("clearance", 10.0, 1.0, "left", {"duration": 0.2, "height": 0.3, "flight": 0.0})
    knee = Event("knee", 10.0, 1.0, "left", {"amplitude": 0.3})
    opts = CorrespondenceOptions()
    assert "clearance" in opts.kinds and "clearance" in opts.landmark_kinds
    assert pair_cost(jump, jump, 1.0, opts) == 0.0
    assert 0.0 < pair_cost(jump, step_over, 1.0, opts) < opts.salient_unmatched_cost
    assert pair_cost(jump, knee, 1.0, opts) == np.inf
    higher = Event("clearance", 10.0, 1.0, None, {"duration": 0.2, "height": 0.6, "flight": 1.0})
    assert pair_cost(jump, higher, 1.0, opts) > 0.2  # the feature term: log(2)^2 / 2


def test_jumps_at_different_steps_pair_across_two_clips():
    a, ta = generate(GaitParams(n_steps=8, jump_step=3, fps=30.0))
    b, tb = generate(GaitParams(n_steps=10, jump_step=5, fps=30.0))
    p = prepare_pair(a, b, Config())
    ca, cb, la, lb, record = p.ca, p.cb, p.la, p.lb, p.record
    pairs = record["correspondence"]["pairs"]
    jumps = [p for p in pairs if p["a"]["kind"] == "clearance"]
    assert len(jumps) == 1
    (pair,) = jumps
    assert pair["b"]["kind"] == "clearance"
    assert abs(pair["a"]["frame"] + ca.first_frame - _mid_flight(ta)) <= 1.0
    assert abs(pair["b"]["frame"] + cb.first_frame - _mid_flight(tb)) <= 1.0
    # The jump pair is a landmark of the energy.
    assert np.any(np.isclose(la, pair["a"]["frame"])) and np.any(np.isclose(lb, pair["b"]["frame"]))


@pytest.mark.parametrize("fps", [30.0, 60.0, 120.0])
def test_the_feet_leave_and_meet_the_floor_at_the_jumps_truth(fps):
    """The contacts see a foot rise straight up and come straight down (issue #24): a jump in place has no
    horizontal speed, and the feet stayed planted through the whole height band, 0.07 s into the flight at both
    ends; now each foot's stance ends within a frame of the take-off and the next begins within a frame of the
    landing (the generator's truth)."""
    from pipeline.contacts.detect import detect_contacts, mask_intervals

    motion, truth = generate(GaitParams(n_steps=8, fps=fps, jump_steps=(3,)))
    c = detect_contacts(motion)
    up, down = truth["jump"]["takeoff_frame"], truth["jump"]["landing_frame"]
    for side in ("left", "right"):
        runs = mask_intervals(c.planted[side])
        end = min((b for _, b in runs), key=lambda b: abs(b - up))
        start = min((a for a, _ in runs), key=lambda a: abs(a - down))
        assert abs(end - up) <= 1.0 and abs(start - down) <= 1.0, (side, end, up, start, down)
