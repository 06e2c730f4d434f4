"""Blends of clips of unequal length (pipeline.blend.span, issue #24): ``match.ends: free`` (the default) blends
over the matched span and says what it left out; the shared Bandai straight-and-turn blend keeps full steps
(measured by foot touchdowns, a definition of this test: not the package's contacts or knee crossings)."""

import warnings

import numpy as np
import pytest
from shared_data import BANDAI, needs_bandai

from pipeline.blend.span import SpanWarning, crop_curve
from pipeline.body.kinematics import forward_kinematics
from pipeline.config import load_config
from pipeline.io.bvh import read_bvh
from pipeline.jobs.options import unroll_options
from pipeline.jobs.retime_blend import blend_job
from pipeline.synth.gait import GaitParams, generate
from pipeline.unroll.pair_lift import unroll_pair


def touchdown_steps(motion, feet=("Foot_L", "Foot_R")) -> np.ndarray:
    """Durations between consecutive touchdowns of either foot (s). A touchdown: the foot's horizontal speed
    falls below 20 % of its 95th percentile after having risen above 50 % of it (a swing ended)."""
    pos = forward_kinematics(motion).positions
    names = motion.skeleton.names
    up = 1  # Y up
    horiz = [c for c in range(3) if c != up]
    times = []
    for foot in feet:
        p = pos[:, names.index(foot)][:, horiz]
        v = np.linalg.norm(np.diff(p, axis=0), axis=1) / motion.frame_time_s
        top = np.percentile(v, 95)
        swinging = False
        for k, x in enumerate(v):
            if x > 0.5 * top:
                swinging = True
            elif x < 0.2 * top and swinging:
                times.append(k * motion.frame_time_s)
                swinging = False
    return np.diff(np.sort(times))


@needs_bandai
def test_the_straight_and_turn_blend_has_no_step_shorter_than_half_the_inputs_median():
    a = read_bvh(BANDAI / "dataset-2_walk_normal_001.bvh")  # 9.1 s
    b = read_bvh(BANDAI / "dataset-2_walk-turn-left_normal_001.bvh")  # 3.4 s
    with pytest.warns(SpanWarning, match=r"dataset-2_walk_normal_001.bvh \(A\): \d+\.\d\d s of 9\.07 s"):
        out = blend_job(a, b, load_config(None), tau=0.5)
    steps = touchdown_steps(out.motion)
    median_in = float(np.median(np.concatenate([touchdown_steps(a), touchdown_steps(b)])))
    print(f"\nblend steps {np.round(steps, 2)} s; inputs' median step {median_in:.3f} s")
    assert steps.size >= 3
    assert steps.min() >= 0.5 * median_in
    span = out.record["matched_span"]
    assert span["left_out_s"]["a"][0] + span["left_out_s"]["a"][1] > 4.0  # most of the long walk has no partner
    # Whole clips (match.ends: fixed): the key is honoured, the long walk is squeezed against the short one.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        whole = blend_job(a, b, load_config(None, {"match": {"ends": "fixed"}}), tau=0.5)
    assert "matched_span" not in whole.record
    assert whole.motion.n_frames > out.motion.n_frames + 30
    print(f"fixed ends: steps {np.round(touchdown_steps(whole.motion), 2)}")
    assert touchdown_steps(whole.motion).min() < steps.min()  # squeezed steps, which free ends remove


def test_crop_curve_cuts_every_per_frame_array_and_nothing_else():
    a, _ = generate(GaitParams(n_steps=4, fps=30.0))
    ca, _ = unroll_pair(a, a, unroll_options(load_config(None)))
    cut = crop_curve(ca, 5, 40)
    assert cut.n_frames == 36
    np.testing.assert_array_equal(cut.values, ca.values[5:41])
    np.testing.assert_array_equal(cut.locomotion_positions, ca.locomotion_positions[5:41])
    np.testing.assert_array_equal(cut.heading_rad, ca.heading_rad[5:41])
    np.testing.assert_array_equal(cut.source_values, ca.source_values[5:41])
    np.testing.assert_array_equal(cut.weights, ca.weights)  # per channel, not per frame
    assert cut.columns == ca.columns and cut.skeleton is ca.skeleton
