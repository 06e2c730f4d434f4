"""Events that hold on any take (issue #24), the detection half, on every shared clip and on the generator: no
clearance on an ordinary walk of any style, the obstacles' clearances at their analytic peaks, the knee crossings
inside a swing of their leading leg by an independent height-and-speed definition, the contacts' stances one per
step, and ``loop`` finding a cycle in every shared walk of at least 2.5 s."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
from shared_data import DATA, needs_data

from pipeline.body.kinematics import forward_kinematics
from pipeline.body.semantics import find_leg_joints
from pipeline.io.bvh import read_bvh
from pipeline.landmarks.events import detect_events
from pipeline.synth.courses import COMBINATIONS, COURSES, STYLES, clearance_peaks
from pipeline.synth.gait import generate

SHARED = sorted((DATA / "bandai-namco").glob("*.bvh")) + sorted((DATA / "cmu").glob("*.bvh")) if DATA.is_dir() else []
NAMES = [p.name for p in SHARED] or ["absent"]


def _header_duration_s(path) -> float:
    """(Frames - 1) x Frame Time from a BVH's MOTION header (cheap: for choosing test cases at collection)."""
    text = path.read_text(errors="replace")
    frames = re.search(r"Frames:\s*(\d+)", text)
    ft = re.search(r"Frame Time:\s*([0-9.eE+-]+)", text)
    return (int(frames.group(1)) - 1) * float(ft.group(1)) if frames and ft else 0.0


#: The shared walks of at least 2.5 s (issue #24: each must loop).
LONG_NAMES = [p.name for p in SHARED if _header_duration_s(p) >= 2.5] or ["absent"]


def _clip(name: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_bvh(next(p for p in SHARED if p.name == name))


def _independent_swing(m) -> dict[str, np.ndarray]:
    """Per side, a frame mask of the foot in swing, by a definition of its own (none of the detectors' code; the
    joints by :func:`pipeline.body.semantics.find_leg_joints`, the positions by plain forward kinematics): the foot
    counts
    as in swing where its lower joint (ankle or toe) stands more than 4 % of the leg above that joint's 5th height
    percentile, or where its toe moves horizontally faster than 15 % of the toe's 95th speed percentile (central
    differences, Y up)."""
    legs = find_leg_joints(m)
    p = forward_kinematics(m).positions
    dt = m.frame_time_s
    out = {}
    for side in ("left", "right"):
        hip, knee = legs.hip[side], legs.knee[side]
        ankle, toe = legs.ankle[side], legs.toe[side]
        toe = toe if toe is not None else ankle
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
@pytest.mark.parametrize("name", [n for n in NAMES if n.startswith("dataset-")] or ["absent"])
def test_a_stance_per_step(shared_events, name):
    """The contacts' stances per foot on the ordinary walks (Bandai): a walk with ``k`` crossings led by a foot
    has about ``k + 1`` stances of it (one between each two swings); a contact that flickers inside a stance (a
    foot rolling at 0.1-0.45 leg/s, over the old fixed 0.1 leg/s gate) would split it: the fixed gate gave
    youthful_001 14 left stances for 7 crossings. At most 2 more (a step rejected at a start or a stop). CMU 131's
    stylised feet glide on the floor between steps (0.2-0.5 leg/s): sliding is not planted, so not here."""
    from pipeline.contacts.detect import mask_intervals

    _, ev = shared_events[name]
    first = ev.knees.first_frame
    for c, side in enumerate(("left", "right")):
        stances = len(mask_intervals(ev.planted[first:, c]))
        k = sum(e.side == side for e in ev.of_kind("knee"))
        assert stances <= k + 3, (side, stances, k)


@pytest.mark.parametrize("style", list(STYLES))
def test_no_clearance_on_a_generator_walk_without_an_obstacle(style):
    """Catwalk, stomp, stylised high knees, turn-arounds: ordinary swings of 0.3-0.5 leg lengths and high steps
    without an obstacle give no clearance; the steps stay (at most one crossing lost to a turn-around's gate)."""
    motion, _ = generate(STYLES[style])
    ev = detect_events(motion)
    assert ev.of_kind("clearance") == [], [e.to_dict() for e in ev.of_kind("clearance")]
    assert len(ev.of_kind("knee")) >= STYLES[style].n_steps - 1


@pytest.mark.parametrize("course", list(COURSES) + list(COMBINATIONS))
def test_obstacle_clearances_within_half_a_frame_of_the_analytic_peak(course):
    """Both clips of every course pair and combination (step-over against jump, jump against jump, the other lead
    leg, spacings 1.3-1.8 times apart), at 120 fps: one clearance per obstacle, each within half a frame of the
    model's peak (measured: 0.013 frame at most, the plateau centre), with its foot (none for a jump)."""
    for prm in {**COURSES, **COMBINATIONS}[course]:
        motion, _ = generate(prm)
        got = detect_events(motion).of_kind("clearance")
        want = clearance_peaks(prm)
        assert len(got) == len(want) == 3, ([e.to_dict() for e in got], want)
        for e, w in zip(got, want, strict=True):
            assert abs(e.frame - w["peak_frame"]) <= 0.5, (e.to_dict(), w)
            assert e.side == w["side"] and e.features["flight"] == (1.0 if w["kind"] == "jump" else 0.0)
            assert e.features["height"] > 0.3 and e.features["duration"] > 0


def test_the_courses_spacings_differ_as_asked():
    """The generator's pairs: the obstacle spacings (in time) of one clip 1.3-1.8 times the other's, 1.4 or more
    somewhere."""
    for name in ("stepover-vs-jump", "spacing-1.4-1.7", "spacing-1.7-jump"):
        a, b = (np.diff([c["peak_frame"] for c in clearance_peaks(p)]) for p in COURSES[name])
        r = np.maximum(b / a, a / b)
        assert np.all((r >= 1.3) & (r <= 1.8)) and r.max() >= 1.4, (name, r)


@needs_data
@pytest.mark.parametrize("name", LONG_NAMES)
def test_loop_finds_a_cycle_in_every_shared_walk_of_at_least_2_5_s(name):
    from pipeline.loop import loop_clip

    m = _clip(name)
    assert (m.n_frames - 1) * m.frame_time_s >= 2.5
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = loop_clip(m)
    assert res.motion.n_frames == res.span.n_frames > 0


@pytest.mark.parametrize("fps", [30.0, 120.0])
def test_a_landing_with_residual_motion_stays_planted(fps):
    """A generator walk whose feet keep sliding forward after each landing (0.35 leg/s, easing to rest over the
    first 40 % of the stance, as real landing feet do at 0.1-0.45 leg/s): the clip-relative contacts keep one
    planted interval per stance covering at least 85 % of it; the absolute 0.1 leg/s gate
    (``relative=False``) loses the landings."""
    from pipeline.contacts.detect import ContactOptions, detect_contacts, mask_intervals

    motion, truth = generate(STYLES["plain"].__class__(n_steps=8, fps=fps, start_frames=20, stop_frames=20))
    p = forward_kinematics(motion).positions.copy()
    legs = find_leg_joints(motion)
    leg = legs.leg_length(p)
    dt = motion.frame_time_s
    for side in ("left", "right"):
        joints = legs.foot(side)
        prev_end = None
        for a, b in truth["foot_contacts"][side]:
            i0, i1 = int(np.ceil(a)), int(np.floor(b))
            if prev_end is not None:  # a landing: the foot arrives short and slides on into its place
                n_slide = max(2, int(0.4 * (i1 - i0)))
                v = 0.35 * leg * np.clip(1.0 - np.arange(n_slide + 1) / n_slide, 0.0, 1.0)  # per second
                rest = v.sum() * dt
                offset = -rest + np.concatenate([[0.0], np.cumsum(v[:-1]) * dt])  # 0 at the slide's end
                # eased in over the second half of the swing before (moving fast there anyway)
                s0 = (prev_end + i0) // 2
                u = (np.arange(s0, i0) - s0) / max(i0 - s0, 1)
                for j in joints:
                    p[s0:i0, j, 2] -= rest * u * u * (3 - 2 * u)
                    p[i0:i0 + n_slide + 1, j, 2] += offset
            prev_end = i1

    def coverage(options):
        c = detect_contacts(motion, positions=p, options=options)
        out = []
        for side in ("left", "right"):
            runs = mask_intervals(c.planted[side])
            for a, b in truth["foot_contacts"][side][1:]:
                i0, i1 = int(np.ceil(a)), int(np.floor(b))
                inside = [r for r in runs if r[1] >= i0 and r[0] <= i1]
                covered = sum(min(r[1], i1) - max(r[0], i0) + 1 for r in inside)
                out.append((len(inside), covered / (i1 - i0 + 1)))
        return out

    rel = coverage(ContactOptions())
    assert all(n == 1 and f >= 0.85 for n, f in rel), rel
    absolute = coverage(ContactOptions(relative=False))
    assert min(f for _, f in absolute) < 0.8, absolute


def test_synth_command_writes_an_obstacle_course(tmp_path):
    """``synth --obstacle-steps / --jump-steps``: the course's clearances, found by ``landmarks``."""
    import json

    from cli_run import cli

    clip = tmp_path / "course.bvh"
    cli("synth", clip, "--steps", "11", "--obstacle-steps", "2,5", "--jump-steps", "8", "--fps", "60")
    out = json.loads(cli("landmarks", "--json", clip).stdout)
    found = [(e["side"], e["features"]["flight"]) for e in out["events"]["events"] if e["kind"] == "clearance"]
    assert found == [("left", 0.0), ("right", 0.0), (None, 1.0)]
    assert cli("synth", tmp_path / "bad.bvh", "--obstacle-steps", "2,x", ok=False).exit_code != 0


def test_a_hop_whose_trailing_foot_stays_low_is_the_leading_foot_clearance():
    """Clearances from given contacts (pipeline.landmarks.clearance): one swing of a plain generator walk raised
    to 0.5 leg lengths is a clearance of its foot; with the other foot off the ground too around its peak, but
    low (a hop), the flight is no clearance, and the swing is, its ``flight`` feature 1; with the other foot as
    high, it is one flight clearance without a side."""
    from dataclasses import replace

    from pipeline.contacts.detect import detect_contacts, mask_intervals
    from pipeline.landmarks.clearance import clearance_events

    motion, _ = generate(STYLES["plain"])
    p = forward_kinematics(motion).positions
    c = detect_contacts(motion, positions=p)
    leg = c.leg_length
    a, b = [r for r in mask_intervals(~c.planted["left"]) if r[0] > 0][2]  # the left foot's third swing
    mid = (a + b) // 2
    bump = np.zeros(len(p))
    bump[a:b + 1] = np.sin(np.linspace(0.0, np.pi, b - a + 1)) ** 2
    heights = dict(c.heights, left=c.heights["left"] + 0.5 * leg * bump[:, None])
    one, _ = clearance_events(replace(c, heights=heights), p, (0, 2))
    assert [(e[1], e[2]["flight"]) for e in one] == [("left", 0.0)] and abs(one[0][0] - mid) <= 1.0
    hop = dict(c.planted, right=c.planted["right"].copy())
    hop["right"][mid - 10:mid + 11] = False
    low = dict(heights, right=c.heights["right"].copy())
    low["right"][mid - 10:mid + 11] = np.maximum(low["right"][mid - 10:mid + 11], 0.06 * leg)
    got, _ = clearance_events(replace(c, heights=low, planted=hop), p, (0, 2))
    assert [(e[1], e[2]["flight"]) for e in got] == [("left", 1.0)]
    high = dict(low, right=low["right"] + 0.5 * leg * bump[:, None])
    got, _ = clearance_events(replace(c, heights=high, planted=hop), p, (0, 2))
    assert [(e[1], e[2]["flight"]) for e in got] == [(None, 1.0)]
