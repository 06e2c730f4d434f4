"""The generator's two-footed jumps and turns on the spot (pipeline.synth.gait ``jump_step`` / ``spot_turn_step``) and
what the events detector (pipeline.landmarks.events) finds on them (issue #16): every detected knee crossing lies
in a swing of its leading leg, and a jump or a turn on the spot gives none."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_run import cli
from fk_reference import joint_names, knee_difference, positions_by_name, world_positions

from pipeline.landmarks.events import detect_events
from pipeline.synth.gait import GaitParams, generate

CASES = {
    "jump": GaitParams(n_steps=6, jump_step=3, fps=30.0),
    "spot_turn": GaitParams(n_steps=6, spot_turn_step=3, fps=30.0),
    "both": GaitParams(n_steps=8, jump_step=2, spot_turn_step=5, spot_turn_deg=-180.0, fps=30.0, limp=0.3),
}


@pytest.fixture(scope="module")
def clips() -> dict:
    out = {}
    for name, prm in CASES.items():
        motion, truth = generate(prm)
        out[name] = (motion, truth, detect_events(motion))
    return out


def _spans(truth: dict) -> list[tuple[float, float]]:
    return [tuple(truth[k]["span_frame"]) for k in ("jump", "spot_turn") if k in truth]


def _in(frame: float, intervals) -> bool:
    return any(a <= frame <= b for a, b in intervals)


@pytest.mark.parametrize("name", list(CASES))
def test_knee_crossings_lie_in_swings_and_none_in_a_jump_or_a_turn_on_the_spot(clips, name):
    motion, truth, ev = clips[name]
    knees = ev.of_kind("knee")
    spans = _spans(truth)
    assert len(spans) == (name == "both") + 1
    # One crossing per walking step, each inside a swing of its leading leg, none inside a pause.
    assert len(knees) == CASES[name].n_steps, knees
    for e in knees:
        assert not _in(e.frame, spans), (name, e)
        assert not _in(e.frame, truth["foot_contacts"][e.side]), (name, e)
    # The left ones are the generator's knee crossings, which skip the pauses too.
    left = [e.frame for e in knees if e.side == "left"]
    np.testing.assert_allclose(left, truth["knee_crossings_frame"], atol=0.5)
    assert not any(_in(c, spans) for c in truth["knee_crossings_frame"])


@pytest.mark.parametrize("name", ["jump", "both"])
def test_a_jump_leaves_and_lands_on_both_feet_together_and_the_knees_do_not_pass(clips, name):
    motion, truth, ev = clips[name]
    jump = truth["jump"]
    up, down = jump["takeoff_frame"], jump["landing_frame"]
    a, b = jump["span_frame"]
    assert a < up < down < b
    # Both feet's contacts break at the take-off and resume at the landing.
    for side in ("left", "right"):
        ends = [iv[1] for iv in truth["foot_contacts"][side]]
        starts = [iv[0] for iv in truth["foot_contacts"][side]]
        assert min(abs(np.array(ends) - up)) < 1e-9 and min(abs(np.array(starts) - down)) < 1e-9
    P = positions_by_name(motion)
    mid = int(round((up + down) / 2))
    for foot in ("LeftToeBase", "RightToeBase"):
        y = P[foot][:, 1]
        ground = np.percentile(y, 2.0)
        assert y[mid] - ground > 0.8 * jump["height"]  # both feet in the air together
        for fr in (int(np.floor(up)) - 1, int(np.ceil(down)) + 1):
            assert y[fr] - ground < 2.0, (foot, fr)  # and on the ground either side
    f = knee_difference(world_positions(motion), joint_names(motion))[int(np.ceil(a)):int(np.floor(b)) + 1]
    assert np.all(np.sign(f) == np.sign(f[0])) and np.min(np.abs(f)) > 1.0  # cm: the knees never pass
    # The flight is one clearance (tests/test_jump_events.py), a flight, not a foot's.
    jumps = [e for e in ev.of_kind("clearance") if a <= e.frame <= b]
    assert len(jumps) == 1 and up < jumps[0].frame < down
    assert jumps[0].features["height"] > 0.3 and jumps[0].side is None and jumps[0].features["flight"] == 1.0


@pytest.mark.parametrize("name", ["spot_turn", "both"])
def test_a_turn_on_the_spot_turns_in_place_and_gives_one_turn_event(clips, name):
    motion, truth, ev = clips[name]
    st = truth["spot_turn"]
    a, b = st["span_frame"]
    P = positions_by_name(motion)
    hips = P["Hips"][:, [0, 2]]
    inside = hips[int(np.ceil(a)):int(np.floor(b)) + 1]
    assert np.ptp(inside, axis=0).max() < 1e-6  # no travel during the turn
    lr = P["LeftUpLeg"] - P["RightUpLeg"]
    before, after = lr[int(np.floor(a))], lr[int(np.ceil(b))]
    cos = before @ after / np.linalg.norm(before) / np.linalg.norm(after)
    assert cos < -0.999  # facing the other way
    # and walks on the way it came: the hips' last move is against their first
    d0 = hips[int(a)] - hips[0]
    d1 = hips[-1] - hips[int(np.ceil(b))]
    assert d0 @ d1 < -0.9 * np.linalg.norm(d0) * np.linalg.norm(d1)
    turns = ev.of_kind("turn")
    assert len(turns) == 1
    (turn,) = turns
    assert a < turn.frame < b
    assert turn.side == ("left" if st["deg"] > 0 else "right")
    assert 150 < turn.features["amplitude"] < 190


@pytest.mark.parametrize("name", list(CASES))
def test_feet_stay_put_in_the_declared_contacts_of_a_pause(clips, name):
    motion, truth, _ = clips[name]
    P = positions_by_name(motion)
    # The toe joint is planted over foot_contacts, the ankle over ankle_contacts (until a heel rise begins).
    for foot, key, truth_key in (("LeftToeBase", "left", "foot_contacts"), ("RightToeBase", "right", "foot_contacts"),
                                 ("LeftFoot", "left", "ankle_contacts"), ("RightFoot", "right", "ankle_contacts")):
        speed = np.linalg.norm(np.diff(P[foot][:, [0, 2]], axis=0), axis=1) / truth["frame_time_s"]
        for s, e in truth[truth_key][key]:
            i0, i1 = int(np.ceil(s)), int(np.floor(e))
            if i1 > i0:
                assert speed[i0:i1].max() < 0.5, (foot, s, e)


def test_synth_command_writes_the_jump_and_the_turn_on_the_spot(tmp_path):
    out = tmp_path / "j.bvh"
    cli("synth", out, "--steps", "6", "--jump-step", "2", "--spot-turn-step", "4", "--spot-turn-deg", "-90",
        "--fps", "30")
    truth = json.loads((tmp_path / "j.bvh.json").read_text())
    assert truth["jump"]["step"] == 2 and truth["spot_turn"]["step"] == 4 and truth["spot_turn"]["deg"] == -90.0
    assert truth["params"]["jump_step"] == 2 and truth["params"]["spot_turn_step"] == 4
    res = cli("synth", tmp_path / "bad.bvh", "--steps", "6", "--jump-step", "5", ok=False)
    assert res.exit_code != 0 and "jump_step" in res.output
    assert not (tmp_path / "bad.bvh").exists()
