"""Contacts on the shared real pairs (issue 17): Bandai normal against every other Bandai clip and the two CMU
clips, blended by the default method at tau 0.25, 0.5, 0.75, with ``blend.contacts`` preserve and off, all measured by
:func:`pipeline.metrics.contact_quality` (the inputs the same way, on their own contacts)."""

import warnings

import pytest
from shared_data import BANDAI, DATA, needs_bandai, needs_data

from pipeline.config import Config
from pipeline.job_inputs import load_clip
from pipeline.metrics import contact_quality, guess_unit
from pipeline.run import blend_job, prepare_pair, trimmed

pytestmark = [needs_data, needs_bandai]

#: Bandai normal_001 against every other Bandai clip. dataset-2 normal_001 is the pair whose swinging knee, nearly
#: straight and slightly hyperextended where the lifted foot would dip under the floor, flipped over in the IK
#: before the knee's swivel came from its hinge in the thigh's frame (pipeline.leg_ik.knee_direction).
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


def _bounds(q: dict, qa: dict, qb: dict) -> dict[str, bool]:
    """The issue's three bounds for one blend against its inputs."""
    return {
        "sliding": q["foot_sliding_m_s"] <= 1.1 * max(qa["foot_sliding_m_s"], qb["foot_sliding_m_s"]),
        "height": abs(q["planted_height_cm"]) <= 1.0 and q["penetration_cm"] <= 1.0,
        "angular": q["max_angular_speed_deg_s"] <= 1.2 * max(qa["max_angular_speed_deg_s"],
                                                             qb["max_angular_speed_deg_s"]),
    }


@pytest.fixture(scope="module")
def measured():
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name, (pa, pb) in PAIRS.items():
            cfg = Config()
            pair = prepare_pair(load_clip(pa, cfg), load_clip(pb, cfg), cfg, None)
            a, b, ca, cb = pair[:4]
            at, bt = trimmed(a, ca), trimmed(b, cb)
            mpu = guess_unit(at)[1]
            qa, qb = contact_quality(at, meters_per_unit=mpu), contact_quality(bt, meters_per_unit=mpu)
            matches: dict = {}
            for mode in ("preserve", "off"):
                c = Config()
                c.blend.contacts = mode
                for tau in TAUS:
                    res = blend_job(a, b, c, tau=tau, usd=False, _pair=pair, _matches=matches)
                    q = contact_quality(res.motion, meters_per_unit=mpu)
                    out[name, mode, tau] = (q, _bounds(q, qa, qb))
    return out


@pytest.mark.parametrize("tau", TAUS)
@pytest.mark.parametrize("name", list(PAIRS))
def test_preserved_blend_keeps_the_inputs_contacts(measured, name, tau):
    q, ok = measured[name, "preserve", tau]
    assert all(ok.values()), (ok, q)


@pytest.mark.parametrize("name", list(PAIRS))
def test_raw_blend_fails_a_bound(measured, name):
    """The same bounds catch the uncorrected blend (so the test above can fail)."""
    failed = [tau for tau in TAUS if not all(measured[name, "off", tau][1].values())]
    assert failed, {tau: measured[name, "off", tau] for tau in TAUS}
