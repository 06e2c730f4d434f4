"""The events' swing gate is the foot contacts (pipeline.landmarks.events over pipeline.contacts.detect; issue #16):
a knee crossing counts only where its leading leg's foot is not planted, one detection for both."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from shared_data import BANDAI, SAMPLES, needs_bandai

from pipeline.contacts.detect import detect_contacts
from pipeline.io.bvh import read_bvh
from pipeline.landmarks.events import detect_events
from pipeline.synth.gait import GaitParams, generate

CASES = {
    "jump": GaitParams(n_steps=6, jump_step=3, fps=30.0),
    "spot_turn": GaitParams(n_steps=6, spot_turn_step=3, fps=30.0),
    "spot_turn_120": GaitParams(n_steps=6, spot_turn_step=3, spot_turn_deg=-180.0, fps=120.0),
    "both": GaitParams(n_steps=8, jump_step=2, spot_turn_step=5, spot_turn_deg=-180.0, fps=30.0, limp=0.3),
    "turn": GaitParams(n_steps=8, turn_step=3, turn_deg=120.0, fps=30.0),
    "obstacle": GaitParams(n_steps=8, obstacle_step=3, fps=30.0, start_frames=8, stop_frames=8),
}
SIDE = {"left": 0, "right": 1}


@pytest.fixture(scope="module")
def clips() -> dict:
    return {name: generate(prm) for name, prm in CASES.items()}


def _planted_around(planted: np.ndarray, frame: float, side: str) -> bool:
    """The foot planted on either frame around ``frame`` (the leading foot must be airborne on both)."""
    i = int(np.floor(frame))
    return bool(planted[i, SIDE[side]] or planted[min(i + 1, len(planted) - 1), SIDE[side]])


def _check_gate(motion) -> tuple:
    ev = detect_events(motion)
    first = ev.knees.first_frame
    trimmed = motion.with_values(motion.values[first:]) if first else motion
    contacts = detect_contacts(trimmed, "Y")
    # The gate's contacts are the contacts module's, frame for frame.
    for side, c in SIDE.items():
        np.testing.assert_array_equal(ev.planted[first:, c], contacts.planted[side])
        assert not ev.planted[:first].any()
    for e in ev.of_kind("knee"):
        assert not _planted_around(ev.planted, e.frame, e.side), e
    gated = [(s, r) for s, r in ev.rejected if "not in swing" in r.reason or r.reason.startswith("turning")]
    for side, r in gated:
        if "not in swing" in r.reason:
            assert _planted_around(ev.planted, r.frame, side) and "foot contacts" in r.reason
    return ev, gated


@pytest.mark.parametrize("name", list(CASES))
def test_every_knee_crossing_has_its_leading_foot_off_the_ground_by_the_contacts(clips, name):
    motion, truth = clips[name]
    ev, _ = _check_gate(motion)
    knees = ev.of_kind("knee")
    # One per step, but for the crossings inside a fast turn (the turn gate, issue #24: 120 degrees over one
    # step turns faster than the gate)
    pauses = [truth[k]["span_frame"] for k in ("jump", "spot_turn") if k in truth]
    turning = [r for _, r in ev.rejected if r.reason.startswith("turning")
               and not any(a <= r.frame <= b for a, b in pauses)]
    assert len(knees) == CASES[name].n_steps - len(turning)
    assert len(turning) <= (1 if name == "turn" else 0)
    for e in knees:
        # and in a swing of the generator's truth, outside any jump or turn on the spot
        assert not any(a <= e.frame <= b for a, b in truth["foot_contacts"][e.side]), (name, e)
        assert not any(a <= e.frame <= b for a, b in pauses), (name, e)


def test_the_contacts_reject_a_crossing_inside_a_turn_on_the_spot(clips):
    motion, truth = clips["spot_turn"]
    _, gated = _check_gate(motion)
    a, b = truth["spot_turn"]["span_frame"]
    # The pivoting knees pass each other with the feet planted: the speed gate lets this one through (the hips
    # move as the walker pivots), the turn gate or the contacts do not.
    assert gated and all(a <= r.frame <= b for _, r in gated)


@pytest.mark.parametrize("name", ["walk_4steps", "walk_obstacle", "walk_turning", "walk_30fps"])
def test_samples_gate_by_the_contacts(name):
    ev, _ = _check_gate(read_bvh(SAMPLES / f"{name}.bvh"))
    assert ev.of_kind("knee")


@needs_bandai
@pytest.mark.parametrize("name", ["dataset-1_walk_normal_001", "dataset-2_walk-turn-left_normal_001",
                                  "dataset-2_walk_elderly_001"])
def test_bandai_crossings_lie_in_swings_by_the_contacts(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        motion = read_bvh(BANDAI / f"{name}.bvh")
    ev, _ = _check_gate(motion)
    assert len(ev.of_kind("knee")) >= 6
