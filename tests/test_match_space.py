"""``match.space: positions`` (pipeline.unroll.positions, joined in pipeline.jobs.retime_blend.landmark_stage; issue
#16): joint
positions in the walker's own frame as the matched curve, invariant to a global heading and the figure's size."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.body.kinematics import clip_kinematics
from pipeline.config import Config, ConfigError, load_config
from pipeline.jobs.options import unroll_options
from pipeline.jobs.pair import prepare_pair
from pipeline.jobs.retime_blend import retime_job
from pipeline.synth.gait import GaitParams, generate
from pipeline.unroll.pair_lift import unroll_pair
from pipeline.unroll.positions import position_curve, with_position_space

BASE = {"n_steps": 6, "fps": 30.0, "limp": 0.2}


def _curves(a, b, space: str):
    cfg = Config()
    ca, cb = unroll_pair(a, b, unroll_options(cfg))
    return with_position_space(a, b, ca, cb, space)


def test_positions_drop_a_global_heading_and_a_scale():
    a, _ = generate(GaitParams(**BASE))
    b, _ = generate(GaitParams(**BASE, heading_deg=70.0, scale=1.25))
    pa, pb = _curves(a, b, "positions")
    assert pa.matching_values.shape == pb.matching_values.shape
    assert pa.matching_values.shape[1] == 3 * (len(a.skeleton) - 1)
    np.testing.assert_allclose(pb.matching_values, pa.matching_values, atol=1e-6)
    ga, gb = _curves(a, b, "angles")
    # So do the joint angles: unroll splits the root's heading off, and angles do not see the figure's size.
    np.testing.assert_allclose(gb.matching_values, ga.matching_values, atol=1e-9)
    # Only matching sees the positions: the curves' joint angles are those of the angle space.
    np.testing.assert_array_equal(pa.values, ga.values)


def test_position_curve_is_root_relative_and_in_leg_lengths():
    a, _ = generate(GaitParams(**BASE))
    ca, _ = _curves(a, a, "angles")
    x = position_curve(a, ca, clip_kinematics(a)).reshape(ca.n_frames, -1, 3)
    # A standing figure's joints lie within about two leg lengths of the hips, whatever the clip's unit (cm).
    assert 0.3 < np.abs(x).max() < 2.5
    # Forward and up axes: the head is above the hips in every frame.
    head = [i for i, j in enumerate(a.skeleton.joints) if j.name == "Head"][0]
    keep = [i for i in range(len(a.skeleton)) if i != max(ca.locomotion_joint, 0)]
    assert np.all(x[:, keep.index(head), 2] > 0.5)


@pytest.mark.parametrize("source", ["none", "knees"])
def test_a_pair_differing_by_heading_scale_and_cadence_retimes_as_well_as_with_angles(source):
    a, ta = generate(GaitParams(**BASE, cadence=110.0))
    b, tb = generate(GaitParams(**BASE, cadence=90.0, heading_deg=70.0, scale=1.25))
    la, lb = np.array(ta["knee_crossings_frame"]), np.array(tb["knee_crossings_frame"])
    err = {}
    for space in ("angles", "positions"):
        # the data terms compared on the energy's optimum (the engine's): a smooth warp lags where B starts to
        # walk when no landmark pins it (issue #23)
        cfg = load_config(None, {"landmarks": {"source": source},
                                 "match": {"space": space, "ends": "fixed", "smoothing": "off"}})
        res = retime_job(a, b, cfg)
        err[space] = np.abs(res.match.warp_frames(la) - lb).max()
    # Landmark-free (the data term alone) the positions space does at least as well (0.09 against 0.14 frames
    # when written); with the knee crossings as landmarks both put them within 0.03 frames.
    assert err["positions"] <= err["angles"] + 0.02, err
    assert err["positions"] < 0.3, err
    if source == "knees":
        assert err["angles"] < 0.1 and err["positions"] < 0.1, err


def test_the_positions_space_reaches_the_landmark_free_clock_and_blends_keep_angles():
    a, _ = generate(GaitParams(**BASE))
    b, _ = generate(GaitParams(**BASE, cadence=95.0))
    p = prepare_pair(a, b, load_config(None, {"match": {"space": "positions"}}))
    ca, la, lb, record = p.ca, p.la, p.lb, p.record
    assert ca.matching_values.shape[1] == 3 * (len(a.skeleton) - 1)
    assert record["matched"] >= 6 and la.size == lb.size >= 6


def test_match_space_config():
    assert Config().match.space == "angles"
    assert load_config(None, {"match": {"space": "positions"}}).match.space == "positions"
    with pytest.raises(ConfigError, match="space"):
        load_config(None, {"match": {"space": "joints"}})
    with pytest.raises(ValueError, match="match.space"):
        a, _ = generate(GaitParams(**BASE))
        with_position_space(a, a, *_curves(a, a, "angles"), "joints")
