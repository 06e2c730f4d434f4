"""``loop`` (issue #19) on the shared real walks (Bandai-Namco, 30 fps, and the same takes resampled to 120 fps,
the usual capture rate, where one frame's step is a quarter as large and a raw cut's jump stands out): the seam
closed, the raw cut's several times larger, the feet planted, and a take without a cycle refused. Skips, saying
so, only where the shared folder is absent."""

import numpy as np
import pytest
from shared_data import BANDAI, needs_bandai

from pipeline.blend.retime import retime
from pipeline.config import load_config
from pipeline.io.bvh import read_bvh
from pipeline.loop import NoCycleError, loop_clip

WALKS = ["dataset-1_walk_old_001.bvh", "dataset-2_walk_exhausted_001.bvh", "dataset-1_walk_giant_001.bvh",
         "dataset-2_walk_elderly_001.bvh"]


def _at_120(m):
    return retime(m, np.arange(0.0, m.n_frames - 1 + 1e-9, 0.25), m.frame_time_s / 4.0)


@needs_bandai
@pytest.mark.parametrize("name", WALKS)
def test_real_walk_seam_and_feet(name):
    m = read_bvh(BANDAI / name)
    for clip in (m, _at_120(m)):
        res = loop_clip(clip)
        seam, feet = res.record["seam"], res.record["feet"]
        assert seam["closed"] <= 1.5 * seam["median_step"], (name, clip.fps, seam)
        assert feet["cycle_sliding_m_s"] <= feet["input_sliding_m_s"], (name, clip.fps, feet)
        assert res.motion.n_frames == res.span.n_frames
    # At 120 fps a frame's step is small against the cycle-to-cycle variation the raw cut carries.
    assert seam["raw"] >= 2.5 * seam["closed"], (name, seam)


@needs_bandai
def test_real_walk_feet_need_the_pinning():
    m = read_bvh(BANDAI / "dataset-2_walk_exhausted_001.bvh")
    pinned = loop_clip(m).record["feet"]
    raw = loop_clip(m, load_config(None, {"loop": {"contacts": "off"}})).record["feet"]
    # The closing moves the legs a little all through the cycle: unpinned, the planted feet slide more than the
    # input's; pinned, less.
    assert raw["cycle_sliding_m_s"] > pinned["input_sliding_m_s"] > pinned["cycle_sliding_m_s"]


@needs_bandai
def test_real_walk_travel_repeats_on():
    res = loop_clip(read_bvh(BANDAI / "dataset-2_walk_normal_001.bvh"))
    from pipeline.body.kinematics import forward_kinematics

    loco = res.curve.locomotion_joint
    p = forward_kinematics(res.repeated).positions[:, loco][:, [0, 2]]
    step = np.linalg.norm(np.diff(p, axis=0), axis=1)
    L = res.motion.n_frames
    assert max(step[L - 1], step[2 * L - 1]) <= 1.5 * np.median(step)
    assert min(step[L - 1], step[2 * L - 1]) >= 0.5 * np.median(step)


@needs_bandai
def test_real_take_without_a_cycle():
    with pytest.raises(NoCycleError, match="2 knee crossing"):
        loop_clip(read_bvh(BANDAI / "dataset-1_walk_normal_002.bvh"))


@needs_bandai
def test_real_walk_that_turns_all_along_loops_near_its_turn():
    # A walk that turns all along loops the closest cycle, saying that it is near a turn (issue #24).
    with pytest.warns(UserWarning, match="near a turn"):
        res = loop_clip(read_bvh(BANDAI / "dataset-2_walk-turn-left_normal_001.bvh"))
    assert res.span.candidates and all("refused" in c for c in res.span.candidates if "distance" not in c)


@needs_bandai
def test_real_walk_in_place_keeps_the_sway_and_comes_round():
    from pipeline.body.kinematics import forward_kinematics
    from pipeline.loop.assemble import repeat_motion

    res = loop_clip(read_bvh(BANDAI / "dataset-2_walk_normal_001.bvh"), root="in-place")
    rep = repeat_motion(res.motion, res.curve, res.root, 3)
    p = forward_kinematics(rep).positions[:, res.curve.locomotion_joint][:, [0, 2]]
    L = res.motion.n_frames
    np.testing.assert_allclose(p[L], p[0], atol=1e-6)  # every repeat starts where the first did
    assert 1.0 < np.ptp(p, axis=0).max() < 15.0  # the sway (cm), not a 1.3 m stride
    step = np.linalg.norm(np.diff(p, axis=0), axis=1)
    assert step[L - 1] <= 2.0 * np.median(step)
