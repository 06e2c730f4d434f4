"""Free ends (match.ends: free; issue #16): B's extra steps before the first and after the last matched event
are cut by the free-end DP, standing still is not taken for extra material, the matched span is reported, the
warp's speed is recorded."""

import warnings

import numpy as np
import pytest

from pipeline.config import load_config
from pipeline.jobs.retime_blend import retime_job
from pipeline.landmarks.events import detect_events
from pipeline.match.free_ends import free_end_dp_span, moving_seconds
from pipeline.synth.gait import GaitParams, generate


def test_without_landmarks_nothing_is_cut():
    v = np.random.default_rng(0).normal(size=(40, 3)).cumsum(axis=0)
    span, rec = free_end_dp_span(v, v[:30], np.empty(0), np.empty(0), load_config(None).match, 1 / 30, 1 / 30)
    assert span == (0, 39, 0, 29) and rec["dropped_landmarks"] == 0


def test_moving_seconds_counts_movement_not_jitter():
    dt = 1 / 60
    rng = np.random.default_rng(1)
    t = np.arange(300) * dt
    walk = np.stack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t)], axis=1)
    walk[:100] = walk[100]  # standing for the first 100 frames
    v = walk + 0.01 * rng.normal(size=walk.shape)  # capture jitter: its raw rate is a fair part of the walk's
    mov = moving_seconds(v, dt)
    assert mov[90] < 0.05  # 1.5 s of standing: under 0.05 s of movement
    assert mov[-1] - mov[110] == pytest.approx(189 * dt, rel=0.1)  # walking counts its duration


def test_standing_still_at_the_ends_is_not_cut_from_the_reference():
    # A and B both stand before and after their six steps: A 15 frames each side, B 60 before and 10 after. The
    # ratio alone prefers to cut A's final stand (its jitter does not correlate with B's); the rule for standing
    # keeps A's timeline whole and cuts B's extra standing at real time.
    a, _ = generate(GaitParams(n_steps=6, fps=60.0, start_frames=15, stop_frames=15, seed=2, cadence=110.0))
    b, _ = generate(GaitParams(n_steps=6, fps=60.0, start_frames=60, stop_frames=10, seed=8, cadence=125.0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = retime_job(a, b, load_config(None))
    rec = res.record
    print(f"\nspan A {rec['span']['a_frames']}, B {rec['span']['b_frames']}; DP span {rec['free_ends']}")
    assert rec["free_ends"]["dp_span_a"][1] < a.n_frames - 1 - 10  # the DP alone cut A's final stand
    assert rec["span"]["a_frames"] == [0, a.n_frames - 1] and res.motion.n_frames == a.n_frames
    b0, b1 = rec["span"]["b_frames"]
    assert b1 == b.n_frames - 1 and abs(b0 - 45) <= 5  # B keeps about A's 15 standing frames of its 60
    assert rec["speed"]["longest_fast_s"] <= 0.25 and rec["speed"]["longest_slow_s"] <= 0.25


@pytest.fixture(scope="module")
def extra_steps():
    """A: steps 2-9 of a 13-step walk B (cut from it: frame k of A is frame f0 + k of B, the analytic truth), so B
    has 2 extra steps before A's and 3 after."""
    b, tb = generate(GaitParams(n_steps=13, fps=30.0, start_frames=8, stop_frames=8, seed=2, cadence=100.0))
    kb = tb["knee_crossings_frame"]  # B's left crossings: steps 0, 2, 4, ...
    f0 = int(0.5 * (kb[0] + kb[1])) + 3  # after step 1's crossing, before step 2's
    f1 = int(0.5 * (kb[4] + kb[5]))  # after step 9's crossing (kb[4] is step 8's), before step 10's
    a = b.with_values(b.values[f0:f1 + 1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = retime_job(a, b, load_config(None))
    return a, b, f0, f1, res


def test_extra_steps_before_and_after_are_cut_and_crossings_match_within_half_a_frame(extra_steps):
    a, b, f0, f1, res = extra_steps
    rec = res.record
    b0, b1 = rec["span"]["b_frames"]
    assert abs(b0 - f0) <= 2 and abs(b1 - f1) <= 2, (b0, b1, f0, f1)  # the extra steps are cut
    assert rec["span"]["a_frames"] == [0, a.n_frames - 1] and res.motion.n_frames == a.n_frames
    pairs = [p for p in rec["landmarks"]["correspondence"]["pairs"] if p["a"]["kind"] == "knee"]
    assert len(pairs) >= 7
    err = [abs(p["b"]["frame"] - (p["a"]["frame"] + f0)) for p in pairs]
    print(f"\nmatched knee crossings vs the truth: max {max(err):.3f} frames; span of B {b0}-{b1} (truth {f0}-{f1})")
    assert max(err) < 0.5
    unmatched = [u for u in rec["landmarks"]["correspondence"]["unmatched_b"] if u["kind"] == "knee"]
    assert len(unmatched) >= 4  # B's crossings outside A: 2 steps before, 3 after (the last may be rejected)
    # The retimed B: every knee crossing of A has one of the output within half a frame.
    ka = [e.frame for e in detect_events(a).of_kind("knee")]
    ko = [e.frame for e in detect_events(res.motion).of_kind("knee")]
    worst = max(min(abs(x - y) for y in ko) for x in ka)
    print(f"worst crossing of the retimed B vs A: {worst:.3f} frames (30 fps)")
    assert worst < 0.5


def test_the_sidecar_records_the_warps_speed(extra_steps):
    *_, res = extra_steps
    sp = res.record["speed"]
    assert sp["max_speed_ratio"] == 2.5
    # A is a part of B: B plays at about its own pace (the span's edges within a frame of the truth), no stretch
    # beyond the limits.
    assert 0.5 < sp["min"] <= sp["max"] < 2.0 and sp["longest_fast_s"] == sp["longest_slow_s"] == 0.0


def test_a_fast_forward_is_warned_about():
    # A short take (two steps, no standing) onto a longer reference, whole clips: stretched over all of A.
    a, _ = generate(GaitParams(n_steps=6, fps=30.0, start_frames=8, stop_frames=8))
    b, _ = generate(GaitParams(n_steps=2, fps=30.0, start_frames=0, stop_frames=0, cadence=130.0))
    # matched events: B's one gated crossing (its first, at the clip's start, is not in swing) pairs with A's
    cfg = load_config(None, {"match": {"ends": "fixed"}})
    with pytest.warns(UserWarning, match="plays B slower"):
        res = retime_job(a, b, cfg)
    assert res.record["speed"]["longest_slow_s"] > 0.25
    # Free ends: B covers only its part of A, at a plausible speed.
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        free = retime_job(a, b, load_config(None))
    a0, a1 = free.record["span"]["a_frames"]
    assert (a1 - a0 + 1) < 1.5 * b.n_frames and free.record["speed"]["longest_slow_s"] <= 0.25
