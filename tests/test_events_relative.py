"""Events that hold on any take (issue #24), the detection half, on every shared clip and on the generator: no
clearance on an ordinary walk of any style, the obstacles' clearances at their analytic peaks, the knee crossings
inside a swing of their leading leg by an independent height-and-speed definition, the contacts' stances one per
step, and ``loop`` finding a cycle in every shared walk of at least 2.5 s."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from shared_data import DATA, needs_data

from pipeline.bvh import read_bvh
from pipeline.kinematics import forward_kinematics
from pipeline.landmarks.events import detect_events
from pipeline.synth import GaitParams, generate

SHARED = sorted((DATA / "bandai-namco").glob("*.bvh")) + sorted((DATA / "cmu").glob("*.bvh")) if DATA.is_dir() else []
NAMES = [p.name for p in SHARED] or ["absent"]


def _clip(name: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_bvh(next(p for p in SHARED if p.name == name))


def _joint(m, *names: str) -> int:
    """The first joint whose lower-cased name is one of ``names`` (the test's own lookup, no body heuristics)."""
    low = [j.name.lower() for j in m.skeleton.joints]
    for n in names:
        if n in low:
            return low.index(n)
    raise KeyError(names)


def _independent_swing(m) -> dict[str, np.ndarray]:
    """Per side, a frame mask of the foot in swing, by a definition of its own (no code of the detectors): the
    foot (its ankle and toe) counts as in swing where its lower joint stands more than 4 % of the leg above that
    joint's 5th height percentile, or where its toe moves horizontally faster than 15 % of the toe's 95th speed
    percentile (central differences, Y up)."""
    p = forward_kinematics(m).positions
    dt = m.frame_time_s
    out = {}
    for side, pre in (("left", ("left", "l")), ("right", ("right", "r"))):
        hip = _joint(m, f"{pre[0]}upleg", f"{pre[0]}hip", f"{pre[0]}_upperleg", "upperleg_" + pre[1])
        knee = _joint(m, f"{pre[0]}leg", f"{pre[0]}knee", f"{pre[0]}_lowerleg", "lowerleg_" + pre[1])
        ankle = _joint(m, f"{pre[0]}foot", f"{pre[0]}ankle", "foot_" + pre[1])
        toe = _joint(m, f"{pre[0]}toebase", f"{pre[0]}toe", "toe_" + pre[1])
        leg = np.median(np.linalg.norm(p[:, hip] - p[:, knee], axis=1) + np.linalg.norm(p[:, knee] - p[:, ankle],
                                                                                          axis=1))
        h = np.stack([p[:, j, 1] - np.percentile(p[:, j, 1], 5.0) for j in (ankle, toe)], axis=1).min(axis=1)
        xz = p[:, toe][:, [0, 2]]
        v = np.zeros(len(xz))
        v[1:-1] = np.linalg.norm(xz[2:] - xz[:-2], axis=1) / (2 * dt)
        out[side] = (h > 0.04 * leg) | (v > 0.15 * np.percentile(v, 95.0))
    return out


@pytest.fixture(scope="module")
def shared_events():
    if not SHARED:
        pytest.skip(f"shared real clips not found at {DATA}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {p.name: (m := _clip(p.name), detect_events(m)) for p in SHARED}


@needs_data
@pytest.mark.parametrize("name", NAMES)
def test_no_clearance_on_a_shared_walk(shared_events, name):
    _, ev = shared_events[name]
    assert ev.of_kind("clearance") == [], [e.to_dict() for e in ev.of_kind("clearance")]


@needs_data
def test_knee_crossings_lie_in_a_swing_of_their_leading_leg_by_an_independent_rule(shared_events):
    inside = total = 0
    worst = {}
    for name, (m, ev) in shared_events.items():
        swing = _independent_swing(m)
        for e in ev.of_kind("knee"):
            i = int(round(e.frame))
            ok = bool(swing[e.side][max(i - 1, 0):i + 2].all())
            inside += ok
            total += 1
            if not ok:
                worst.setdefault(name, []).append(round(e.frame, 1))
    print(f"\nknee crossings inside a swing of the leading leg: {inside} / {total}; outside: {worst}")
    assert total > 100 and inside >= 0.95 * total, worst


@needs_data
@pytest.mark.parametrize("name", NAMES)
def test_a_stance_per_step(shared_events, name):
    """The contacts' stances per foot: a walk with ``k`` crossings led by a foot has about ``k + 1`` stances of it
    (one between each two swings); a contact that flickers inside a stance would split it. At most 2 more (a step
    the crossings' gates reject at a start or a stop, a stylised shuffle)."""
    from pipeline.contacts.detect import mask_intervals

    _, ev = shared_events[name]
    first = ev.knees.first_frame
    for c, side in enumerate(("left", "right")):
        stances = len(mask_intervals(ev.planted[first:, c]))
        k = sum(e.side == side for e in ev.of_kind("knee"))
        assert stances <= k + 3, (side, stances, k)


STYLES = {
    "plain": GaitParams(n_steps=8, fps=60.0),
    "catwalk": GaitParams(n_steps=8, fps=60.0, swing_lift=28.0, stride_length=110.0),
    "stomp": GaitParams(n_steps=8, fps=60.0, swing_lift=42.0, cadence=95.0),
    "high-knees": GaitParams(n_steps=8, fps=60.0, swing_lift=30.0, high_knee_steps=(1, 3, 5, 7),
                             high_knee_lift=40.0),
    "turn-around": GaitParams(n_steps=10, fps=60.0, turn_step=4, turn_deg=160.0),
    "spot-turn": GaitParams(n_steps=8, fps=60.0, spot_turn_step=4, spot_turn_deg=160.0),
    "turning": GaitParams(n_steps=8, fps=60.0, turn_rate_deg_per_step=20.0),
    "limp": GaitParams(n_steps=8, fps=60.0, limp=0.7),
}


@pytest.mark.parametrize("style", list(STYLES))
def test_no_clearance_on_a_generator_walk_without_an_obstacle(style):
    motion, _ = generate(STYLES[style])
    ev = detect_events(motion)
    assert ev.of_kind("clearance") == [], [e.to_dict() for e in ev.of_kind("clearance")]
    assert len(ev.of_kind("knee")) >= STYLES[style].n_steps - 2


COURSES = {
    "step-over": GaitParams(n_steps=11, fps=120.0, obstacle_steps=(2, 5, 8)),
    "step-over-far": GaitParams(n_steps=13, fps=120.0, obstacle_steps=(2, 7, 11)),
    "jump": GaitParams(n_steps=11, fps=120.0, jump_steps=(2, 5, 8)),
    "mixed": GaitParams(n_steps=11, fps=120.0, obstacle_steps=(2, 5), jump_steps=(8,)),
    "stomp-obstacle": GaitParams(n_steps=9, fps=120.0, swing_lift=30.0, obstacle_steps=(4,), obstacle_lift=70.0),
}


@pytest.mark.parametrize("course", list(COURSES))
def test_obstacle_clearances_within_two_frames_of_the_analytic_peak(course):
    motion, truth = generate(COURSES[course])
    ev = detect_events(motion)
    got = ev.of_kind("clearance")
    want = truth["clearances"]
    assert len(got) == len(want), ([e.to_dict() for e in got], want)
    for e, w in zip(got, want, strict=True):
        assert abs(e.frame - w["peak_frame"]) <= 2.0, (e.to_dict(), w)
        assert e.side == w["side"] and e.features["flight"] == (1.0 if w["side"] is None else 0.0)
        assert e.features["height"] > 0 and e.features["duration"] > 0


@needs_data
@pytest.mark.parametrize("name", NAMES)
def test_loop_finds_a_cycle_in_every_shared_walk_of_at_least_2_5_s(name):
    from pipeline.loop import loop_clip

    m = _clip(name)
    if (m.n_frames - 1) * m.frame_time_s < 2.5:
        pytest.skip(f"{name} lasts under 2.5 s")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = loop_clip(m)
    assert res.motion.n_frames == res.span.n_frames > 0
