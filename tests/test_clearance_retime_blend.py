"""Obstacles through a retime and a blend (issue #24, "done when"), on the generator's pairs of every combination
(``pipeline.synth.courses.COMBINATIONS``: step-over against step-over with the same and the other lead leg, jump
against jump, step-over against jump, obstacle spacings alike and 1.7-1.8x apart; each pair both ways), at 120 fps:

* the retimed clip's clearances land within 2 frames of the reference's;
* a tau 0.5 blend clears each obstacle at least 0.9 times as high as the lower input (and where the clips lead over
  it with different legs, steps over with the dominant input's leg, its other foot on the floor).

Every figure is measured here on the written BVH, parsed back, by the tests' own forward kinematics
(``tests/fk_reference.py``): a foot's clearance is its lower joint (ankle or toe) above that joint's floor (its 2nd
height percentile over the clip); a clearance's time is the centre of the run of frames around its top where it
stays above 95 % of the top (the top of a flat or stretched peak is not one frame), its ends interpolated. Neither
the event detector nor the landmarks are consulted. Plus the pieces that made these hold: the detector's own
timing on a flat top, the smooth warp's still mask through a flight.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from fk_reference import world_positions

from pipeline.config import load_config
from pipeline.io.bvh import parse_bvh
from pipeline.jobs.retime_blend import blend_job, retime_job
from pipeline.synth.courses import COMBINATIONS, clearance_peaks
from pipeline.synth.gait import generate

FEET = {"left": ("LeftFoot", "LeftToeBase"), "right": ("RightFoot", "RightToeBase")}


def _clearance(motion) -> np.ndarray:
    """(F, 2): the left and right foot's lower joint above that joint's floor (file units)."""
    p = world_positions(motion)
    names = [j.name for j in motion.skeleton.joints]
    out = []
    for side in ("left", "right"):
        y = np.stack([p[:, names.index(n), 1] for n in FEET[side]], axis=1)
        out.append((y - np.percentile(y, 2.0, axis=0)).min(axis=1))
    return np.stack(out, axis=1)


def _channel(h: np.ndarray, side: str | None) -> np.ndarray:
    """A step-over's foot, or for a jump the lower foot (both feet clear it)."""
    return h[:, ("left", "right").index(side)] if side is not None else h.min(axis=1)


def _plateau_centre(y: np.ndarray, near: float, half: int) -> tuple[float, float]:
    """(centre, top) of the highest peak of ``y`` within ``half`` frames of ``near``: the middle of the run around
    it above 95 % of the top, its ends interpolated linearly."""
    lo, hi = max(0, int(near) - half), min(y.size, int(near) + half + 1)
    i = lo + int(np.argmax(y[lo:hi]))
    level = 0.95 * y[i]
    a, b = i, i
    while a > 0 and y[a - 1] >= level:
        a -= 1
    while b < y.size - 1 and y[b + 1] >= level:
        b += 1
    left = a - (y[a] - level) / (y[a] - y[a - 1]) if a > 0 else float(a)
    right = b + (y[b] - level) / (y[b] - y[b + 1]) if b < y.size - 1 else float(b)
    return 0.5 * (left + right), float(y[i])


def _clips(name: str, flipped: bool):
    pa, pb = COMBINATIONS[name]
    if flipped:
        pa, pb = pb, pa
    return pa, pb, generate(pa)[0], generate(pb)[0]


@pytest.mark.parametrize("flipped", [False, True], ids=["B-onto-A", "A-onto-B"])
@pytest.mark.parametrize("name", list(COMBINATIONS))
def test_retimed_clearances_land_within_two_frames_of_the_references(name, flipped):
    pa, pb, a, b = _clips(name, flipped)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = retime_job(a, b, load_config(None))
    out = parse_bvh(res.files["bvh"].decode(), "the retime")
    a0 = res.record["span"]["a_frames"][0]  # the output's frame 0 is this frame of A
    h_ref, h_out = _clearance(a), _clearance(out)
    half = int(0.5 / a.frame_time_s)
    got = []
    for ref, clip in zip(clearance_peaks(pa), clearance_peaks(pb), strict=True):
        t_ref, _ = _plateau_centre(_channel(h_ref, ref["side"]), ref["peak_frame"], half)
        t_out, _ = _plateau_centre(_channel(h_out, clip["side"]), t_ref - a0, half)
        got.append(t_out + a0 - t_ref)
    print(f"\n{name} {'A onto B' if flipped else 'B onto A'}: retimed clearances off by "
          f"{', '.join(f'{x:+.2f}' for x in got)} frames")
    assert np.all(np.abs(got) <= 2.0), got


def _obstacle_tops(h: np.ndarray, sides: list, n: int, gap: int) -> tuple[list[float], list[float]]:
    """The ``n`` highest tops of the output, at least ``gap`` frames apart, in time order: per obstacle the higher
    foot (a step-over) or, where ``sides`` says both inputs jump it, the lower foot; and the other foot's height on
    the frame of a step-over's top."""
    top = h.max(axis=1).copy()
    picks = []
    for _ in range(n):
        i = int(np.argmax(top))
        picks.append(i)
        top[max(0, i - gap):i + gap + 1] = -np.inf
    picks.sort()
    tops, other = [], []
    for i, jump in zip(picks, sides, strict=True):
        lo = max(0, i - gap // 2)
        seg = h[lo:i + gap // 2 + 1]
        tops.append(float(seg.min(axis=1).max() if jump else seg.max()))
        k = lo + int(np.argmax(seg.max(axis=1)))
        other.append(float(h[k].min()))
    return tops, other


@pytest.mark.parametrize("name", list(COMBINATIONS) + ["step-step-1.8-other-leg:flipped"])
def test_a_half_blend_clears_each_obstacle_at_least_nine_tenths_as_high_as_the_lower_input(name):
    base, _, flip = name.partition(":")
    pa, pb, a, b = _clips(base, bool(flip))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = blend_job(a, b, load_config(None), tau=0.5)
    out = parse_bvh(res.files["bvh"].decode(), "the blend")
    ca, cb = clearance_peaks(pa), clearance_peaks(pb)
    lower = []
    for clip, want in ((a, ca), (b, cb)):
        h = _clearance(clip)
        lower.append([_plateau_centre(_channel(h, w["side"]), w["peak_frame"], 40)[1] for w in want])
    lower_in = np.minimum(*lower)
    higher_in = np.maximum(*lower)
    jumps = [x["side"] is None and y["side"] is None for x, y in zip(ca, cb, strict=True)]
    tops, other = map(np.array, _obstacle_tops(_clearance(out), jumps, 3, int(0.6 / out.frame_time_s)))
    print(f"\n{name}: inputs {np.round(lower[0], 1)} / {np.round(lower[1], 1)} cm, blend {np.round(tops, 1)} cm "
          f"({np.round(tops / lower_in, 2)} of the lower)")
    assert np.all(tops >= 0.9 * lower_in), (tops, lower_in)
    assert np.all(tops <= 1.1 * higher_in), (tops, higher_in)  # kept, not thrown up
    crossed = [str(w.message) for w in caught if "different legs" in str(w.message)]
    other_leg = any(x["side"] and y["side"] and x["side"] != y["side"] for x, y in zip(ca, cb, strict=True))
    assert bool(crossed) == other_leg, crossed
    if other_leg:  # the dominant input's step-over, its support foot on the floor (both were half up: a shuffle)
        print(f"the other foot at the tops: {np.round(other, 1)} cm")
        assert np.all(other < 0.1 * lower_in), other


def test_a_flat_topped_clearance_is_timed_at_its_plateau_centre():
    """A swing whose foot (both joints) follows a plateau instead (0.5 leg lengths, held for half the swing, rising
    0.5 % along it so that its argmax is at the plateau's far end): the event is at the plateau's middle, not at
    the argmax."""
    from dataclasses import replace

    from pipeline.contacts.detect import detect_contacts, mask_intervals
    from pipeline.landmarks.clearance import clearance_events
    from pipeline.synth.courses import STYLES

    motion, _ = generate(STYLES["plain"])
    p = world_positions(motion)
    c = detect_contacts(motion, positions=p)
    a, b = [r for r in mask_intervals(~c.planted["left"]) if r[0] > 0][2]
    n = b - a + 1
    k = max(2, n // 4)
    u = np.clip(np.concatenate([np.linspace(0, 1, k), np.ones(n - 2 * k), np.linspace(1, 0, k)]), 0, 1)
    bump = u * u * (3 - 2 * u) * (1.0 + 0.005 * np.linspace(0.0, 1.0, n))
    lift = np.zeros(len(p))
    lift[a:b + 1] = 0.5 * c.leg_length * bump
    left = c.heights["left"].copy()
    left[a:b + 1] = lift[a:b + 1, None]
    heights = dict(c.heights, left=left)
    (ev,) = clearance_events(replace(c, heights=heights), p, (0, 2))[0]
    flat = np.flatnonzero(lift >= 0.5 * c.leg_length * 0.999)
    middle = 0.5 * (flat[0] + flat[-1])
    argmax = int(np.argmax(heights["left"].min(axis=1)))
    print(f"\nplateau {flat[0]}-{flat[-1]}, argmax {argmax}, event {ev[0]:.2f}")
    assert abs(argmax - middle) > 5  # the argmax is far off: the test tells the two apart
    assert abs(ev[0] - middle) <= 1.0


def test_a_flight_is_not_standing_still_for_the_smooth_warp():
    """The smooth warp's still mask (pipeline.match.pair.moving_frames): a pose held while the body rises and
    falls (a jump's flight) moves when the body is given, and is still by the pose alone; a body that only sways
    stays still."""
    from pipeline.match.pair import moving_frames

    dt = 1.0 / 120.0
    n = 240
    t = np.arange(n) * dt
    pose = np.column_stack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t)])
    pose[100:160] = pose[100]  # held
    body = np.zeros((n, 3))
    body[:, 2] = 120.0 * t  # walking at 1.2 m/s (cm)
    body[100:160, 2] = body[100, 2]
    body[100:160, 1] = 30.0 * np.sin(np.linspace(0.0, np.pi, 60)) ** 2  # the flight
    assert not moving_frames(pose, dt)[115:145].any()
    assert moving_frames(pose, dt, body=body)[100:160].all()
    sway = body.copy()
    sway[100:160, 1] = 0.2 * np.sin(np.linspace(0.0, 8 * np.pi, 60))  # 2 mm of sway
    assert not moving_frames(pose, dt, body=sway)[115:145].any()
