"""Contacts on the shared real pairs (issues 17 and 25): Bandai normal against every other Bandai clip and the two
CMU clips, blended by the default method at tau 0.25, 0.5, 0.75 with ``blend.contacts`` preserve (and off at 0.5),
measured the way a viewer sees them (:mod:`pipeline.metrics.sliding`: on the frames a viewer expects a planted foot,
not on the output's own detected contacts), against the inputs on the same definition."""


import pytest
from blend_bounds import measure_blends
from shared_data import BANDAI, DATA, needs_bandai, needs_data

from pipeline.io.load import load_clip

pytestmark = [needs_data, needs_bandai]

#: Bandai normal_001 against every other Bandai clip. dataset-2 normal_001 is the pair whose swinging knee, nearly
#: straight and slightly hyperextended where the lifted foot would dip under the floor, flipped over in the IK
#: before the knee's swivel came from its hinge in the thigh's frame (pipeline.body.leg_ik.knee_direction); tired and
#: elderly are issue 25's pairs (1.43x and 1.59x the worse input by an independent measure, at tau 0.5, before).
OTHERS = {
    "tired": "dataset-1_walk_tired_001", "old": "dataset-1_walk_old_001", "giant": "dataset-1_walk_giant_001",
    "normal-002": "dataset-1_walk_normal_002", "normal-d2": "dataset-2_walk_normal_001",
    "turn-left": "dataset-2_walk-turn-left_normal_001", "elderly": "dataset-2_walk_elderly_001",
    "exhausted": "dataset-2_walk_exhausted_001", "youthful": "dataset-2_walk_youthful_001",
}
PAIRS = {
    **{f"normal-{k}": (BANDAI / "dataset-1_walk_normal_001.bvh", BANDAI / f"{v}.bvh") for k, v in OTHERS.items()},
    "cmu": (DATA / "cmu" / "131_01.bvh", DATA / "cmu" / "131_02.bvh"),
}
TAUS = (0.25, 0.5, 0.75)


@pytest.fixture(scope="module")
def measured():
    return measure_blends(PAIRS, load_clip, TAUS)


@pytest.mark.parametrize("tau", TAUS)
@pytest.mark.parametrize("name", list(PAIRS))
def test_preserved_blend_keeps_the_inputs_contacts(measured, name, tau):
    ok, s = measured[name, "preserve", tau]
    assert all(ok.values()), (ok, s["ratio"], s["output"])


@pytest.mark.parametrize("name", list(PAIRS))
def test_raw_blend_fails_a_bound(measured, name):
    """The same bounds catch the uncorrected blend (so the test above can fail)."""
    ok, s = measured[name, "off", 0.5]
    assert not all(ok.values()), (ok, s["ratio"])
