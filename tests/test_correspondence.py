"""Correspondence of events (pipeline.landmarks.correspondence, landmarks.select: matched; issue #16): the DP
against brute force, unmatched events and their reasons, the no-event fallback, and generator pairs with
analytic ground truth (an obstacle at another step)."""

import warnings
from dataclasses import replace

import numpy as np
import pytest

from pipeline.config import load_config
from pipeline.jobs.options import unroll_options
from pipeline.jobs.pair import matched_landmarks
from pipeline.jobs.retime_blend import blend_job, retime_job
from pipeline.landmarks import LandmarkWarning
from pipeline.landmarks.correspondence import (
    CorrespondenceOptions,
    align_events,
    alignment_cost,
    brute_force_alignment,
    match_events,
)
from pipeline.landmarks.events import Event, detect_events
from pipeline.synth.gait import GaitParams, generate
from pipeline.unroll.pair_lift import unroll_pair

OLD = {"landmarks": {"select": "first:3"}, "match": {"ends": "fixed"}}


@pytest.mark.parametrize("seed", range(40))
def test_the_event_dp_equals_brute_force_on_small_sequences(seed):
    rng = np.random.default_rng(seed)
    n, m = rng.integers(0, 5, size=2)
    cost = rng.uniform(0.0, 3.0, size=(n, m))
    cost[rng.uniform(size=(n, m)) < 0.3] = np.inf
    price = float(rng.uniform(0.2, 1.5))
    pairs, total = align_events(cost, price)
    assert total == pytest.approx(brute_force_alignment(cost, price), abs=1e-12)
    assert alignment_cost(cost, price) == pytest.approx(total, abs=1e-12)
    stacked = alignment_cost(np.stack([cost, cost + 0.1]), price)  # a stack of matrices, as the clocks use
    assert stacked[0] == pytest.approx(total, abs=1e-12)
    assert stacked[1] == pytest.approx(brute_force_alignment(cost + 0.1, price), abs=1e-12)
    # The pairs are monotone and their cost is the total.
    assert all(i0 < i1 and j0 < j1 for (i0, j0), (i1, j1) in zip(pairs, pairs[1:], strict=False))
    again = sum(cost[i, j] for i, j in pairs) + (n + m - 2 * len(pairs)) * price
    assert again == pytest.approx(total, abs=1e-12)


def _knee(t: float, side: str) -> Event:
    return Event("knee", t * 100, t, side, {"amplitude": 0.4})


def test_unmatched_events_are_reported_with_why():
    a = [_knee(1.0, "left"), _knee(1.5, "right"), Event("clearance", 170, 1.7, "left", {"height": 0.4}),
         _knee(2.0, "left")]
    b = [_knee(0.2, "right"), _knee(1.02, "left"), _knee(1.49, "right"), _knee(2.01, "left")]
    em = match_events(a, b, lambda t: t, CorrespondenceOptions())
    assert [(a[i].time_s, b[j].time_s) for i, j in em.pairs] == [(1.0, 1.02), (1.5, 1.49), (2.0, 2.01)]
    (ia, why_a), = em.unmatched_a
    assert a[ia].kind == "clearance" and "no clearance event" in why_a
    (jb, why_b), = em.unmatched_b
    assert b[jb].time_s == 0.2 and "beyond" in why_b
    rec = em.record()
    assert len(rec["pairs"]) == 3 and rec["unmatched_a"][0]["reason"] == why_a


def test_a_clip_without_events_falls_back_to_landmark_free_matching_with_a_warning():
    a, _ = generate(GaitParams(n_steps=4, fps=30.0))
    b, _ = generate(GaitParams(n_steps=4, fps=30.0, cadence=100.0))
    cfg = load_config(None)
    ca, cb = unroll_pair(a, b, unroll_options(cfg))
    ev_a, ev_b = detect_events(a), detect_events(b)
    with pytest.warns(LandmarkWarning, match="no event"):
        la, lb, rec = matched_landmarks(ca, cb, cfg, (ev_a, replace(ev_b, events=[])))
    assert la.size == 0 and lb.size == 0 and "landmark-free" in rec["fallback"]


def _obstacle_pair():
    a, _ = generate(GaitParams(n_steps=8, obstacle_step=3, fps=30.0, start_frames=8, stop_frames=8, seed=1))
    b, _ = generate(GaitParams(n_steps=10, obstacle_step=5, fps=30.0, start_frames=8, stop_frames=8, seed=2,
                               cadence=100.0))
    return a, b


def test_obstacle_at_step_3_of_8_against_step_5_of_10_lands_within_a_frame():
    a, b = _obstacle_pair()
    (lift_a,) = detect_events(a).of_kind("clearance")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = retime_job(a, b, load_config(None))
        old = retime_job(a, b, load_config(None, OLD))
    lifts = detect_events(res.motion).of_kind("clearance")
    assert len(lifts) == 1
    got = lifts[0].frame + res.record["span"]["a_frames"][0]
    old_got = detect_events(old.motion).of_kind("clearance")[0].frame
    print(f"\nclearance: A frame {lift_a.frame:.2f}, retimed B {got:.2f} (first:3, fixed ends: {old_got:.2f})")
    assert abs(got - lift_a.frame) < 1.0
    assert abs(old_got - lift_a.frame) > 5.0  # the paper's first three crossings lose it: the case for matching
    rec = res.record["landmarks"]
    assert rec["select"] == "matched" and any(p["a"]["kind"] == "clearance" for p in rec["correspondence"]["pairs"])


def test_the_blend_clears_the_obstacle_once_at_nearly_the_inputs_lift():
    a, b = _obstacle_pair()
    lift = min(detect_events(m).of_kind("clearance")[0].features["height"] for m in (a, b))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = blend_job(a, b, load_config(None), tau=0.5)
    lifts = detect_events(out.motion).of_kind("clearance")
    print(f"\nblend lifts {[round(e.features['height'], 3) for e in lifts]}, inputs' lower lift {lift:.3f}")
    assert len(lifts) == 1 and lifts[0].features["height"] >= 0.9 * lift


def test_turns_at_different_steps_line_up_within_a_frame():
    a, _ = generate(GaitParams(n_steps=8, turn_step=3, fps=30.0, start_frames=8, stop_frames=8, seed=1))
    b, _ = generate(GaitParams(n_steps=10, turn_step=5, fps=30.0, start_frames=8, stop_frames=8, seed=2,
                               cadence=100.0))
    (turn_a,) = detect_events(a).of_kind("turn")
    assert turn_a.side == "left" and 80 < turn_a.features["amplitude"] < 100
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = retime_job(a, b, load_config(None))
        old = retime_job(a, b, load_config(None, OLD))
    (got,) = detect_events(res.motion).of_kind("turn")
    frame = got.frame + res.record["span"]["a_frames"][0]
    (old_got,) = detect_events(old.motion).of_kind("turn")
    print(f"\nturn: A frame {turn_a.frame:.2f}, retimed B {frame:.2f} (first:3, fixed ends: {old_got.frame:.2f})")
    assert abs(frame - turn_a.frame) < 1.0
    assert abs(old_got.frame - turn_a.frame) > 5.0


def test_matched_with_manual_landmarks_pairs_them_all_in_order(tmp_path):
    from shared_data import SAMPLES

    man = tmp_path / "lm.yaml"
    man.write_text("walk_6steps.bvh: {frames: [20, 60, 90, 125, 157]}\n"
                   "walk_limp_late.bvh: {frames: [63, 96, 127, 154, 185]}\n")
    cfg = load_config(None, {"landmarks": {"source": "manual", "manual_file": str(man)}})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = retime_job(SAMPLES / "walk_6steps.bvh", SAMPLES / "walk_limp_late.bvh", cfg)
    rec = res.record["landmarks"]
    assert rec["select"] == "matched (manual: common-prefix)"
    assert rec["a_frames"] == [20, 60, 90, 125, 157] and rec["b_frames"] == [63, 96, 127, 154, 185]
