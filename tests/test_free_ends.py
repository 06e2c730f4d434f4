"""Free ends (match.ends: free; issue #16): B's extra steps before the first and after the last matched event
are cut, the matched span is reported, the warp's speed is recorded."""

import warnings

import numpy as np
import pytest

from pipeline.config import load_config
from pipeline.landmarks.events import detect_events
from pipeline.match import free_end_span
from pipeline.run import retime_job
from pipeline.synth import GaitParams, generate


def test_free_end_span_cuts_the_longer_lead_and_tail():
    # B has 30 frames more before the first landmark and 20 more after the last, same rate.
    la, lb = np.array([10.0, 50.0]), np.array([40.0, 80.0])
    assert free_end_span(la, lb, 61, 101, 1 / 30, 1 / 30) == (0, 60, 30, 90)
    # The reverse: A has the extra material; B covers only its part of A.
    assert free_end_span(lb, la, 101, 61, 1 / 30, 1 / 30) == (30, 90, 0, 60)
    # Nothing to cut below the threshold, or without landmarks.
    assert free_end_span(la, la + 1, 61, 62, 1 / 30, 1 / 30) == (0, 60, 0, 61)
    assert free_end_span(np.empty(0), np.empty(0), 61, 101, 1 / 30, 1 / 30) == (0, 60, 0, 100)


@pytest.fixture(scope="module")
def extra_steps():
    a, ta = generate(GaitParams(n_steps=8, fps=30.0, start_frames=8, stop_frames=8, seed=1))
    b, tb = generate(GaitParams(n_steps=13, fps=30.0, start_frames=8, stop_frames=8, seed=2, cadence=100.0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = retime_job(a, b, load_config(None))
    return a, ta, b, tb, res


def test_extra_steps_before_and_after_are_cut_and_crossings_match_within_half_a_frame(extra_steps):
    a, ta, b, tb, res = extra_steps
    rec = res.record
    b0, b1 = rec["span"]["b_frames"]
    # B's left crossings: steps 0, 2, 4, ...; its step 2 is A's step 0, its last 3 steps are extra.
    kb = tb["knee_crossings_frame"]
    pairs = rec["landmarks"]["correspondence"]["pairs"]
    assert kb[0] < b0 < kb[1]  # the two extra steps before are cut
    assert pairs[-1]["b"]["frame"] < b1 <= kb[-2] + 1 < b.n_frames - 30  # and the three after
    assert rec["span"]["a_frames"] == [0, a.n_frames - 1] and res.motion.n_frames == a.n_frames
    left_b = [p["b"]["frame"] for p in pairs if p["a"]["side"] == "left"]
    np.testing.assert_allclose(left_b, kb[1:1 + len(left_b)], atol=0.5)
    assert len(rec["landmarks"]["correspondence"]["unmatched_b"]) == 5  # 2 extra steps before, 3 after
    assert max(abs(x) for x in rec["match"]["residual_frames"]) < 0.5
    # On the output: every knee crossing of A has one of the retimed B within half a frame.
    ka = [e.frame for e in detect_events(a).of_kind("knee")]
    ko = [e.frame for e in detect_events(res.motion).of_kind("knee")]
    worst = max(min(abs(x - y) for y in ko) for x in ka)
    print(f"\nworst crossing of the retimed B vs A: {worst:.3f} frames (30 fps); span of B {b0}-{b1}")
    assert worst < 0.5


def test_the_sidecar_records_the_warps_speed(extra_steps):
    a, ta, *_, res = extra_steps
    sp = res.record["speed"]
    assert 0 < sp["min"] <= sp["max"] and sp["max_speed_ratio"] == 2.5
    # Within A's walk B plays at its own pace: the only slow stretch is where A stops and stands while B
    # (cut mid-walk) is slowed to a stand, and the fast one no longer than the warned 0.1 s.
    assert sp["longest_fast_s"] <= 0.1
    if sp["longest_slow_s"] > 0.1:
        assert sp["longest_slow_start_frame"] > ta["knee_crossings_frame"][-1]


def test_a_fast_forward_is_warned_about():
    a, _ = generate(GaitParams(n_steps=10, fps=30.0, start_frames=8, stop_frames=8))
    b, _ = generate(GaitParams(n_steps=3, fps=30.0, start_frames=8, stop_frames=8))
    cfg = load_config(None, {"landmarks": {"select": "first:3"}, "match": {"ends": "fixed"}})
    with pytest.warns(UserWarning, match="plays B (faster|slower)"):
        res = retime_job(a, b, cfg)
    sp = res.record["speed"]
    assert sp["longest_fast_s"] > 0.1 or sp["longest_slow_s"] > 0.1
