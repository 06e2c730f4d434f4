"""Correspondence by salience (pipeline.landmarks.correspondence, issue #24): the sparse alignment against brute
force, obstacles of other kinds and other spacings paired through a clock a second off, knee crossings paired
inside each segment, memory that does not grow with events x events, and a generator retime whose jump lands on
the reference's step-over."""

import tracemalloc
import warnings

import numpy as np
import pytest
from fk_reference import world_positions

from pipeline.config import load_config
from pipeline.jobs.retime_blend import retime_job
from pipeline.landmarks.correspondence import (
    CorrespondenceOptions,
    align_events,
    brute_force_alignment,
    event_class,
    match_events,
    sparse_alignment,
)
from pipeline.landmarks.events import Event, detect_events
from pipeline.synth.gait import GaitParams, generate


@pytest.mark.parametrize("seed", range(40))
def test_the_sparse_alignment_equals_brute_force_and_the_dense_dp(seed):
    rng = np.random.default_rng(100 + seed)
    n, m = rng.integers(0, 6, size=2)
    price = float(rng.uniform(0.2, 1.5))
    cost = rng.uniform(0.0, 3.0 * price, size=(n, m))
    cost[rng.uniform(size=(n, m)) < 0.4] = np.inf
    ii, jj = np.nonzero(np.isfinite(cost))
    perm = rng.permutation(ii.size)  # the candidates in any order
    chosen, total = sparse_alignment(ii[perm], jj[perm], cost[ii, jj][perm], n, m, price)
    assert total == pytest.approx(brute_force_alignment(cost, price), abs=1e-12)
    assert total == pytest.approx(align_events(cost, price)[1], abs=1e-12)
    pairs = [(ii[perm][c], jj[perm][c]) for c in chosen]
    assert all(i0 < i1 and j0 < j1 for (i0, j0), (i1, j1) in zip(pairs, pairs[1:], strict=False))
    again = sum(cost[i, j] for i, j in pairs) + (n + m - 2 * len(pairs)) * price
    assert again == pytest.approx(total, abs=1e-12)


def test_clearance_kinds_are_one_class():
    assert {event_class(k) for k in ("lift", "jump", "clearance")} == {"clearance"}
    assert event_class("knee") == "knee" and event_class("turn") == "turn"


def _course():
    """A's three obstacles stepped over (the third as two foot lifts), B's three jumped, B's spacings 1.43x and
    1.68x A's; knee crossings everywhere else. Truth: the piecewise-linear map ``g`` from A's time to B's."""
    ka = np.array([0.0, 3.0, 7.0, 10.0, 13.0])
    kb = np.array([0.0, 2.5, 2.5 + 4.0 * 1.43, 2.5 + 4.0 * 1.43 + 3.0 * 1.68, 0.0])
    kb[4] = kb[3] + 3.0

    def g(t):
        return np.interp(t, ka, kb)

    rng = np.random.default_rng(7)
    knee_t = np.arange(0.3, 12.9, 0.55)
    knee_t = knee_t[np.min(np.abs(knee_t[:, None] - ka[None, 1:4]), axis=1) > 0.2]
    a, b = [], []
    for k, t in enumerate(knee_t):
        side = "left" if k % 2 == 0 else "right"
        amp = 0.4 + 0.05 * np.sin(k)
        a.append(Event("knee", t * 100, t, side, {"amplitude": amp}))
        tb = float(g(t) + rng.uniform(-0.02, 0.02))
        b.append(Event("knee", tb * 100, tb, side, {"amplitude": amp * 1.05}))
    for t in (3.0, 7.0):
        a.append(Event("lift", t * 100, t, "left", {"amplitude": 0.6, "duration": 0.3}))
    for t, side in ((9.95, "left"), (10.05, "right")):  # the third obstacle: both feet lift over it
        a.append(Event("lift", t * 100, t, side, {"amplitude": 0.55, "duration": 0.25}))
    for t in ka[1:4]:
        tb = float(g(t))
        b.append(Event("jump", tb * 100, tb, None, {"duration": 0.3, "height": 0.5}))
    a.sort(key=lambda e: e.frame)
    b.sort(key=lambda e: e.frame)
    # The landmark-free clock: a uniform stretch of A over B, the obstacles 0.5-1.25 s off.
    return a, b, g, (lambda t: np.asarray(t) * kb[4] / ka[4])


def _truth_pairs(em, g):
    good = sum(abs(g(em.events_a[i].time_s) - em.events_b[j].time_s) < 0.1 for i, j in em.pairs
               if em.events_a[i].kind == "knee")
    knees = sum(e.kind == "knee" for e in em.events_a)
    wrong = sum(abs(g(em.events_a[i].time_s) - em.events_b[j].time_s) >= 0.1 for i, j in em.pairs)
    return good, knees, wrong


def test_obstacles_of_other_kinds_and_spacings_pair_through_a_clock_a_second_off():
    a, b, g, clock = _course()
    em = match_events(a, b, clock, free_ends=True, max_rate=2.5)
    clear = [(em.events_a[i], em.events_b[j]) for i, j in em.pairs if event_class(em.events_a[i].kind) == "clearance"]
    assert len(clear) == 3
    for ea, eb in clear:
        assert ea.kind == "lift" and eb.kind == "jump" and abs(g(ea.time_s) - eb.time_s) < 0.1
    good, knees, wrong = _truth_pairs(em, g)
    print(f"\nsalience: {good} of {knees} knee crossings paired right, {wrong} wrong; segments "
          f"{[s['clock'] for s in em.segments]}")
    assert wrong == 0 and good >= 0.9 * knees
    # The second lift of the third obstacle has no partner, and says why; the record lists every event.
    rec = em.record()
    assert len(rec["pairs"]) + len(rec["unmatched_a"]) == len(em.events_a)
    assert all(u["reason"] for u in rec["unmatched_a"] + rec["unmatched_b"])
    assert len(rec["segments"]) == 4 and all(s["window_s"] > 0 for s in rec["segments"])
    # Without the salient stage (knee crossings only, one clock over the whole take) the same pair goes wrong.
    knees_only = match_events(a, b, clock, CorrespondenceOptions(kinds=("knee",)), free_ends=True, max_rate=2.5)
    good_k, _, wrong_k = _truth_pairs(knees_only, g)
    print(f"knee crossings alone: {good_k} right, {wrong_k} wrong")
    assert good_k < 0.7 * knees or wrong_k > 0


def test_a_salient_event_outweighs_knee_crossings_that_disagree():
    """Two clips with one obstacle each; the clock puts B's obstacle one step later. The obstacle pairs anyway
    (its unmatched price outweighs a knee crossing's), and the knee crossings follow it."""
    a = [Event("knee", t * 100, t, s, {"amplitude": 0.4})
         for t, s in zip(np.arange(0.5, 6.0, 0.5), ["left", "right"] * 6, strict=False)]
    b = [Event("knee", (t + 0.5) * 100, t + 0.5, s, {"amplitude": 0.4}) for t, s in
         zip(np.arange(0.5, 6.0, 0.5), ["left", "right"] * 6, strict=False)]
    a.append(Event("jump", 300.0 + 25, 3.25, None, {"duration": 0.3, "height": 0.5}))
    b.append(Event("clearance", 375.0, 3.75, "left", {"duration": 0.3, "height": 0.5, "flight": 0.0}))
    a.sort(key=lambda e: e.frame)
    b.sort(key=lambda e: e.frame)
    em = match_events(a, b, lambda t: np.asarray(t), max_rate=2.5)
    kinds = {(em.events_a[i].kind, em.events_b[j].kind) for i, j in em.pairs}
    assert ("jump", "clearance") in kinds
    shifts = [em.events_b[j].time_s - em.events_a[i].time_s for i, j in em.pairs]
    assert np.allclose(shifts, 0.5)


def test_memory_does_not_grow_with_events_squared():
    """3,000 events a clip (a 20-minute take): the dense cost array of the old correspondence would need
    clocks x 3000 x 3000 floats (72 MB a clock); the sparse one stays at a few MB."""
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.45, 0.6, 3000))
    a = [Event("knee", x * 100, x, "left" if k % 2 else "right", {"amplitude": 0.4}) for k, x in enumerate(t)]
    b = [Event("knee", x * 110, x * 1.1 + 0.3, e.side, {"amplitude": 0.4}) for x, e in zip(t, a, strict=True)]
    tracemalloc.start()
    em = match_events(a, b, lambda s: np.asarray(s) * 1.1 + 0.3, free_ends=True, max_rate=2.5)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    print(f"\n3000 x 3000 events: {len(em.pairs)} pairs, traced peak {peak / 1e6:.1f} MB")
    assert len(em.pairs) == 3000
    assert peak < 40e6


def test_a_jump_lands_on_the_references_step_over_in_a_retime():
    """Generator: A steps over an obstacle at step 3 of 8, B jumps at step 5 of 10 (120 fps): the retimed B's
    jump lands within 2 frames of A's clearance."""
    a, _ = generate(GaitParams(n_steps=8, obstacle_step=3, fps=120.0, start_frames=30, stop_frames=30, seed=1))
    b, _ = generate(GaitParams(n_steps=10, jump_step=5, fps=120.0, start_frames=30, stop_frames=30, seed=2,
                               cadence=100.0))
    clear_a = [e for e in detect_events(a).events if event_class(e.kind) == "clearance"]
    assert len(clear_a) == 1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = retime_job(a, b, load_config(None))
    pairs = res.record["landmarks"]["correspondence"]["pairs"]
    assert any(event_class(p["a"]["kind"]) == "clearance" and event_class(p["b"]["kind"]) == "clearance"
               for p in pairs)
    # Where the jump's apex is in the written motion, by the tests' own FK (not the event detector, whose flight
    # gate a jump played fast can fall under): the peak of the lower foot's height near A's clearance.
    out = res.motion
    p = world_positions(out)
    names = [j.name for j in out.skeleton.joints]
    feet = [[names.index(n) for n in (f"{side}Foot", f"{side}ToeBase")] for side in ("Left", "Right")]
    lower = np.min([p[:, f, 1].min(axis=1) for f in feet], axis=0)
    a0 = res.record["span"]["a_frames"][0]
    near = np.arange(max(0, int(clear_a[0].frame) - a0 - 60), min(out.n_frames, int(clear_a[0].frame) - a0 + 60))
    got = abs(near[np.argmax(lower[near])] + a0 - clear_a[0].frame)
    print(f"\nstep-over at A frame {clear_a[0].frame:.1f}; retimed jump {got:.2f} frames from it")
    assert got <= 2.0


def test_an_obstacle_cleared_with_the_other_lead_leg_keeps_its_knee_crossings_paired():
    """A steps over with the right leg (step 3), B with the left (step 6): next to the obstacle, A's right
    crossings fall where B's left ones do. A clock through the obstacle pairing the same sides only pairs none
    of them; the segment's other clocks (the landmark-free warp unshifted, sides swapped) pair them."""
    from pipeline.jobs.pair import prepare_pair

    a, _ = generate(GaitParams(n_steps=8, obstacle_step=3, fps=30.0, seed=1))
    b, _ = generate(GaitParams(n_steps=10, obstacle_step=6, fps=30.0, seed=2, cadence=100.0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        record = prepare_pair(a, b, load_config(None)).record
    corr = record["correspondence"]
    knees = [p for p in corr["pairs"] if p["a"]["kind"] == "knee"]
    n_a = sum(e.kind == "knee" for e in detect_events(a).events)
    print(f"\n{len(knees)} of {n_a} knee crossings of A paired; segments {[s['clock'] for s in corr['segments']]}")
    assert any(event_class(p["a"]["kind"]) == "clearance" for p in corr["pairs"])
    assert len(knees) >= 0.75 * n_a
