"""Events per clip (pipeline.landmarks.events): knee crossings of both sides only in swing, clearances, turns,
starts and stops; the `landmarks` command shows them (issues #16, #24)."""

import json
import re

import numpy as np
import pytest
from cli_run import cli
from shared_data import SAMPLES

from pipeline.io.bvh import read_bvh
from pipeline.landmarks.events import EVENT_KINDS, EventOptions, _knee_events, detect_events
from pipeline.landmarks.knee_crossings import LandmarkOptions
from pipeline.synth.gait import GaitParams, generate


def _in_contact(frame: float, intervals) -> bool:
    return any(a <= frame <= b for a, b in intervals)


@pytest.mark.parametrize("name", ["walk_4steps", "walk_6steps", "walk_fast", "walk_limp_left", "walk_limp_late",
                                  "walk_obstacle", "walk_turning", "walk_30fps"])
def test_every_knee_crossing_of_the_generator_lies_in_a_swing_of_its_leading_leg(name):
    motion = read_bvh(SAMPLES / f"{name}.bvh")
    truth = json.loads((SAMPLES / f"{name}.bvh.json").read_text())
    ev = detect_events(motion)
    knees = ev.of_kind("knee")
    # Both directions: one crossing per step (the generator's left crossings are its truth's knee crossings).
    assert len(knees) >= 2 * len(truth["knee_crossings_frame"]) - 1
    assert {e.side for e in knees} == {"left", "right"}
    for e in knees:
        assert not _in_contact(e.frame, truth["foot_contacts"][e.side]), (name, e)
    left = [e.frame for e in knees if e.side == "left"]
    np.testing.assert_allclose(left, truth["knee_crossings_frame"], atol=0.5)


def test_knee_crossings_of_a_walk_turning_at_one_step_lie_in_swings():
    motion, truth = generate(GaitParams(n_steps=8, turn_step=3, turn_deg=120.0, fps=30.0))
    ev = detect_events(motion)
    knees = ev.of_kind("knee")
    assert len(knees) >= 7  # one per step
    for e in knees:
        assert not _in_contact(e.frame, truth["foot_contacts"][e.side]), e
    (turn,) = ev.of_kind("turn")
    assert turn.side == "left" and 110 < turn.features["amplitude"] < 130


def test_a_crossing_with_the_leading_foot_on_the_ground_and_still_is_rejected():
    dt = 1 / 60
    t = np.arange(120) * dt
    f = np.sin(2 * np.pi * t)  # crosses - to + at 1 s (left leads) and + to - at 0.5 s (right leads)
    speed = np.full(t.size, 10.0)
    planted = np.ones((t.size, 2), dtype=bool)  # both feet planted throughout (foot contacts)
    still = np.zeros(t.size)
    events, rejected = _knee_events(f, speed, 1.0, dt, LandmarkOptions(), planted, 0, 0.02, still, EventOptions())
    assert events == [] and rejected and all("not in swing" in r.reason for _, r in rejected)
    swinging = np.zeros((t.size, 2), dtype=bool)
    events, _ = _knee_events(f, speed, 1.0, dt, LandmarkOptions(), swinging, 0, 0.02, still, EventOptions())
    assert {e.side for e in events} == {"left", "right"}
    # A flickering contact: planted on one of the two frames around each crossing is enough to reject it.
    flicker = np.zeros((t.size, 2), dtype=bool)
    for e in events:
        flicker[int(np.floor(e.frame)) + 1, 0 if e.side == "left" else 1] = True
    again, rejected = _knee_events(f, speed, 1.0, dt, LandmarkOptions(), flicker, 0, 0.02, still, EventOptions())
    assert again == [] and len(rejected) == len(events)


def test_no_crossing_while_the_heading_turns_fast_nor_inside_the_hysteresis():
    dt = 1 / 60
    t = np.arange(120) * dt
    f = np.sin(2 * np.pi * t)
    speed = np.full(t.size, 10.0)
    air = np.zeros((t.size, 2), dtype=bool)
    opts = EventOptions()
    turning = np.full(t.size, 1.5 * opts.turn_gate_deg_s)
    events, rejected = _knee_events(f, speed, 1.0, dt, LandmarkOptions(), air, 0, 0.02, turning, opts)
    assert events == [] and rejected and all("turning" in r.reason for _, r in rejected)
    slow = np.full(t.size, 0.5 * opts.turn_gate_deg_s)
    assert len(_knee_events(f, speed, 1.0, dt, LandmarkOptions(), air, 0, 0.02, slow, opts)[0]) == 3
    # A hysteresis above the signal's amplitude keeps none.
    events, _ = _knee_events(f, speed, 1.0, dt, LandmarkOptions(), air, 0, 1.01, slow, opts)
    assert events == []


def test_the_obstacle_step_gives_one_clearance_on_its_foot():
    motion, truth = generate(GaitParams(n_steps=8, obstacle_step=3, fps=30.0, start_frames=8, stop_frames=8))
    lifts = detect_events(motion).of_kind("clearance")
    assert len(lifts) == 1
    (lift,) = lifts
    # step 3: the generator's steps alternate, the left foot first
    assert lift.side == "right" and lift.features["flight"] == 0.0
    swing = [iv for iv in zip([c[1] for c in truth["foot_contacts"]["right"][:-1]],
                              [c[0] for c in truth["foot_contacts"]["right"][1:]], strict=True)]
    lo, hi = swing[1]  # the right foot's second swing is step 3
    assert lo < lift.frame < hi
    assert lift.features["height"] > 0.3 and lift.features["duration"] > 0 and lift.features["ratio"] > 3.0


def test_a_turning_walk_has_turn_events_and_a_straight_one_none():
    turning, _ = generate(GaitParams(n_steps=6, turn_rate_deg_per_step=40.0, fps=30.0))
    straight, _ = generate(GaitParams(n_steps=6, fps=30.0))
    turns = detect_events(turning).of_kind("turn")
    assert turns and all(e.side == "left" for e in turns)
    assert sum(e.features["amplitude"] for e in turns) > 90
    assert detect_events(straight).of_kind("turn") == []


def test_starts_and_stops_come_from_the_speed_gate():
    motion, truth = generate(GaitParams(n_steps=6, fps=30.0, start_frames=20, stop_frames=20))
    ev = detect_events(motion)
    (start,), (stop,) = ev.of_kind("start"), ev.of_kind("stop")
    assert truth["walk_start_frame"] - 2 < start.frame < truth["knee_crossings_frame"][0] + 5
    assert truth["walk_end_frame"] - 15 < stop.frame < truth["walk_end_frame"] + 2


def test_landmarks_command_shows_every_kind(tmp_path):
    png = tmp_path / "ev.png"
    out = json.loads(cli("landmarks", "--json", "--plot", png, SAMPLES / "walk_obstacle.bvh").stdout)
    assert set(out["events"]["counts"]) == set(EVENT_KINDS)
    kinds = {e["kind"] for e in out["events"]["events"]}
    assert {"knee", "clearance", "start", "stop"} <= kinds
    assert png.read_bytes().startswith(b"\x89PNG")
    text = cli("landmarks", SAMPLES / "walk_obstacle.bvh").stdout
    assert re.search(r"clearance\s+left", text) and re.search(r"knee\s+right", text)  # step 2: the left foot


def test_landmarks_plot_on_the_clip_is_refused_before_any_work(tmp_path):
    clip = tmp_path / "c.bvh"
    clip.write_bytes((SAMPLES / "walk_4steps.bvh").read_bytes())
    res = cli("landmarks", "--plot", clip, clip, ok=False)
    assert res.exit_code != 0
    assert clip.read_bytes() == (SAMPLES / "walk_4steps.bvh").read_bytes()
