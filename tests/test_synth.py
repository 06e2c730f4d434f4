"""Tests of the synthetic gait generator against an independent scipy-only forward kinematics of the files
(tests/fk_reference.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from fk_reference import joint_names, knee_difference, positions_by_name, world_positions

from pipeline.io.bvh import read_bvh
from pipeline.synth.gait import GaitParams, generate, write_clip
from pipeline.synth.samples import SAMPLES, write_samples

REPO = Path(__file__).resolve().parents[1]
SAMPLE_DIR = REPO / "sample_bvh"


def upward_crossings(f: np.ndarray, eps: float) -> list[float]:
    """Subframe positions where f goes from < -eps to > +eps, by linear interpolation at the sign change."""
    out = []
    sign = np.where(f > eps, 1, np.where(f < -eps, -1, 0))
    last_sign, last_i = 0, None
    for i, s in enumerate(sign):
        if s == 0:
            continue
        if last_sign == -1 and s == 1:
            # locate the zero between the last negative and this positive sample
            seg = f[last_i:i + 1]
            k = int(np.nonzero(seg[:-1] * seg[1:] <= 0)[0][0]) + last_i
            out.append(k + f[k] / (f[k] - f[k + 1]))
        last_sign, last_i = s, i
    return out


def _truth(name: str) -> dict:
    return json.loads((SAMPLE_DIR / f"{name}.bvh.json").read_text())


@pytest.fixture(scope="module")
def samples() -> dict:
    return {name: (read_bvh(SAMPLE_DIR / f"{name}.bvh"), _truth(name)) for name in SAMPLES}


def test_samples_parse_and_are_small(samples) -> None:
    for name, (m, truth) in samples.items():
        assert (SAMPLE_DIR / f"{name}.bvh").stat().st_size < 150_000, name
        assert m.n_frames == truth["n_frames"]
        assert m.frame_time_s == pytest.approx(truth["frame_time_s"], rel=1e-9)
        assert 20 <= len(m.skeleton) <= 30
        assert m.skeleton.joints[0].name == "Hips"
        assert m.skeleton.joints[0].channels == ("Xposition", "Yposition", "Zposition",
                                                 "Zrotation", "Xrotation", "Yrotation")
        assert all(j.rotation_order == "ZXY" for j in m.skeleton.joints)


def test_regeneration_is_byte_identical(tmp_path: Path) -> None:
    written = write_samples(tmp_path)
    assert len(written) == 2 * len(SAMPLES)
    for p in written:
        assert p.read_bytes() == (SAMPLE_DIR / p.name).read_bytes(), f"{p.name} differs from sample_bvh/"


@pytest.mark.parametrize("name", list(SAMPLES))
def test_knee_crossings_match_independent_fk(samples, name: str) -> None:
    m, truth = samples[name]
    f = knee_difference(world_positions(m), joint_names(m))
    leg = 86.0 * truth["params"]["scale"]
    found = upward_crossings(f, eps=1e-4 * leg)
    expected = truth["knee_crossings_frame"]
    n_steps = truth["params"]["n_steps"]
    assert len(expected) == (n_steps + 1) // 2  # one per left swing
    assert len(found) == len(expected), (found, expected)
    np.testing.assert_allclose(found, expected, atol=0.1)
    np.testing.assert_allclose(truth["knee_crossings_s"], np.array(expected) * truth["frame_time_s"], rtol=1e-9)


@pytest.mark.parametrize("name", list(SAMPLES))
def test_no_crossings_while_standing(samples, name: str) -> None:
    m, truth = samples[name]
    f = knee_difference(world_positions(m), joint_names(m))
    first = 1 if truth["tpose_frame"] else 0
    a, b = truth["walk_start_frame"], truth["walk_end_frame"]
    before = f[first:int(np.floor(a)) + 1]
    after = f[int(np.ceil(b)):]
    for seg in (before, after):
        assert len(seg) > 3
        assert np.all(np.sign(seg) == np.sign(seg[0])) and abs(seg[0]) > 0.01 * 86.0
        assert np.ptp(seg) < 1e-3
    assert all(a < c < b for c in truth["knee_crossings_frame"])


@pytest.mark.parametrize("name", list(SAMPLES))
def test_feet_static_in_declared_contacts(samples, name: str) -> None:
    m, truth = samples[name]
    P = positions_by_name(m)
    fps = 1.0 / truth["frame_time_s"]
    # The toe joint is planted over foot_contacts (the whole stance), the ankle over ankle_contacts (until the heel
    # rise begins; after that it rises about the toe: tests/test_synth_feet.py).
    for foot, key, truth_key in (("LeftToeBase", "left", "foot_contacts"), ("RightToeBase", "right", "foot_contacts"),
                                 ("LeftFoot", "left", "ankle_contacts"), ("RightFoot", "right", "ankle_contacts")):
        xz = P[foot][:, [0, 2]]
        speed = np.linalg.norm(np.diff(xz, axis=0), axis=1) * fps  # cm/s between consecutive frames
        moving = speed.max()
        assert moving > 200.0  # the swing really moves
        for s, e in truth[truth_key][key]:
            i0, i1 = int(np.ceil(s)), int(np.floor(e))
            if i1 > i0:
                assert speed[i0:i1].max() < 0.5, (foot, s, e, speed[i0:i1].max())
        # and the foot moves between contacts (the intervals are not just everything)
        ivs = truth["foot_contacts"][key]
        for (_, e0), (s1, _) in zip(ivs[:-1], ivs[1:], strict=True):
            mid = int(round((e0 + s1) / 2))
            assert speed[mid] > 50.0


def test_tpose_frame_is_a_tpose(samples) -> None:
    m, truth = samples["walk_30fps"]
    assert truth["tpose_frame"]
    sk = m.skeleton
    rot_cols = [sk.channel_index(j, c) for j, jt in enumerate(sk.joints) for c in jt.channels
                if c.endswith("rotation") and j > 0]
    assert np.all(m.values[0, rot_cols] == 0.0)
    assert np.any(m.values[1, rot_cols] != 0.0)
    P = positions_by_name(m)
    # arms horizontal and straight out sideways; legs straight down
    for side in ("Left", "Right"):
        arm = P[f"{side}Hand"][0] - P[f"{side}Arm"][0]
        assert abs(arm[1]) < 1e-6 * np.linalg.norm(arm)
        leg = P[f"{side}Foot"][0] - P[f"{side}UpLeg"][0]
        assert leg[1] < 0 and np.hypot(leg[0], leg[2]) < 1e-6 * abs(leg[1])
    # the first animated frame has arms down
    arm1 = P["LeftHand"][1] - P["LeftArm"][1]
    assert arm1[1] < -0.8 * np.linalg.norm(arm1)


def test_same_seed_same_clip_other_seed_other_jitter(tmp_path: Path) -> None:
    base = dict(n_steps=2, fps=30.0, start_frames=3, stop_frames=3, jitter_deg=0.5)
    a, ta = generate(GaitParams(seed=11, **base))
    b, tb = generate(GaitParams(seed=11, **base))
    c, tc = generate(GaitParams(seed=12, **base))
    np.testing.assert_array_equal(a.values, b.values)
    assert ta == tb
    assert not np.array_equal(a.values, c.values)
    # the jitter touches neither the legs nor the truth
    sk = a.skeleton
    leg_cols = [i for j, jt in enumerate(sk.joints) if "Leg" in jt.name or "Foot" in jt.name or j == 0
                for i in range(sk.channel_slice(j).start, sk.channel_slice(j).stop)]
    np.testing.assert_array_equal(a.values[:, leg_cols], c.values[:, leg_cols])
    assert ta["knee_crossings_frame"] == tc["knee_crossings_frame"]
    diff = (a.values - c.values)[:, [i for i in range(sk.n_channels) if i not in leg_cols]]
    assert 0.3 < diff.std() < 1.2  # two independent N(0, 0.5^2): std of the difference about 0.71
    p1, j1 = write_clip(tmp_path / "x" / "a.bvh", a, ta)
    p2, j2 = write_clip(tmp_path / "y" / "a.bvh", b, tb)
    assert p1.read_bytes() == p2.read_bytes() and j1.read_bytes() == j2.read_bytes()
    assert j1.name == "a.bvh.json"


def test_limp_is_asymmetric_and_turning_turns(samples) -> None:
    _, t = samples["walk_limp_left"]
    c = t["foot_contacts"]
    left = [e - s for s, e in c["left"][1:-1]]
    right = [e - s for s, e in c["right"][1:-1]]
    assert np.mean(left) < 0.9 * np.mean(right)  # the painful leg carries the body for less time
    m, t = samples["walk_turning"]
    P = positions_by_name(m)["Hips"]
    d0 = P[40] - P[30]
    d1 = P[-30] - P[-40]
    ang = np.degrees(np.arctan2(d1[0], d1[2]) - np.arctan2(d0[0], d0[2]))
    assert ang > 40.0  # 6 steps at 15 degrees per step turn left (towards +X)


def test_obstacle_step_lifts_knee_higher(samples) -> None:
    m, t = samples["walk_obstacle"]
    P = positions_by_name(m)
    normal, _ = samples["walk_6steps"]
    Pn = positions_by_name(normal)
    # step 2 is a left swing: the left knee rises far higher than in the plain walk
    assert P["LeftLeg"][:, 1].max() > Pn["LeftLeg"][:, 1].max() + 10.0


@pytest.mark.parametrize("bad", [dict(n_steps=1), dict(limp=1.5), dict(limp_side="up"),
                                 dict(obstacle_step=9), dict(gimbal_joint="LeftLeg"), dict(fps=0.0)])
def test_bad_params_raise(bad) -> None:
    with pytest.raises(ValueError):
        generate(GaitParams(**bad))


def _jump_cases(samples) -> list[tuple[str, object, GaitParams]]:
    cases = [(name, m, SAMPLES[name]) for name, (m, _) in samples.items()]
    for kw in (dict(limp=0.8, limp_side="right"), dict(obstacle_step=1), dict(turn_rate_deg_per_step=-20.0),
               dict(fps=30.0)):
        prm = GaitParams(**kw)
        cases.append((str(kw), generate(prm)[0], prm))
    return cases


def test_no_one_frame_jumps(samples) -> None:
    """Rotation channels and toe heights change by bounded amounts per frame (no phase-change discontinuity).

    Rotations: a smooth channel's largest per-frame change is a small multiple of its typical (90th-percentile)
    change; 5x allows the kinks of the model (hip height is a min of the two legs' limits) but not a jump, which
    adds the whole discontinuity (the old toe-off jump was 30+ deg on the knee, 7x the p90 in walk_4steps).
    A floor of 360 deg/s keeps near-static channels (jitter only) from failing on noise.
    Toe height: the toe joint stays on the ground through a stance (the heel rises about it) and is lifted by the
    sin^2 swing lift (peak pi * lift / T_swing); twice that, per frame, is the bound (the old jump was the full
    8 cm of the heel rise).
    """
    for name, m, prm in _jump_cases(samples):
        v = m.values[1:] if prm.tpose_frame else m.values  # the T-pose frame is a deliberate jump
        dt = m.frame_time_s
        sk = m.skeleton
        rot = [sk.channel_index(j, c) for j, jt in enumerate(sk.joints) for c in jt.channels if c.endswith("rotation")]
        d = np.abs(np.diff(v[:, rot], axis=0))
        bound = np.maximum(5.0 * np.percentile(d, 90, axis=0), 360.0 * dt)
        bad = [(sk.channel_labels()[rot[i]], float(d[:, i].max()), float(bound[i]))
               for i in np.nonzero(d.max(axis=0) > bound)[0]]
        assert not bad, (name, bad)
        # toe height
        T = 60.0 / prm.cadence * (1.0 - 0.3 * prm.limp)  # shortest step
        lift = max(prm.swing_lift, prm.obstacle_lift if prm.obstacle_step is not None else 0.0) * prm.scale
        v_ref = np.pi * lift / (0.8 * T)  # cm/s
        P = positions_by_name(m)
        for toe in ("LeftToeBase", "RightToeBase"):
            y = P[toe][1:, 1] if prm.tpose_frame else P[toe][:, 1]
            assert np.abs(np.diff(y)).max() < 2.0 * v_ref * dt, (name, toe, np.abs(np.diff(y)).max(), 2 * v_ref * dt)


@pytest.mark.parametrize("bad", [dict(n_steps=6, jump_step=1), dict(n_steps=6, jump_step=5),
                                 dict(n_steps=6, spot_turn_step=5), dict(n_steps=6, jump_step=3, spot_turn_step=3),
                                 dict(n_steps=6, jump_step=3, spot_turn_step=4),
                                 dict(n_steps=6, jump_step=3, jump_height=0.0),
                                 dict(n_steps=6, spot_turn_step=3, spot_turn_deg=200.0)])
def test_bad_jump_and_spot_turn_params_raise(bad) -> None:
    with pytest.raises(ValueError):
        generate(GaitParams(**bad))


def test_jumps_and_turns_on_the_spot_have_no_one_frame_jumps() -> None:
    """The rotation channels of clips with pauses are as smooth as a walk's (the bound of test_no_one_frame_jumps),
    and a pause lengthens the clip by its duration without moving the steps before it."""
    from pipeline.synth.gait import JUMP_S, SPOT_TURN_S

    plain_m, plain = generate(GaitParams(n_steps=6, fps=60.0))
    for kw, dur in ((dict(jump_step=3), JUMP_S), (dict(spot_turn_step=2, spot_turn_deg=-150.0), SPOT_TURN_S),
                    (dict(jump_step=4, spot_turn_step=2, limp=0.5), JUMP_S + SPOT_TURN_S)):
        m, truth = generate(GaitParams(n_steps=6, fps=60.0, **kw))
        sk = m.skeleton
        rot = [sk.channel_index(j, c) for j, jt in enumerate(sk.joints) for c in jt.channels if c.endswith("rotation")]
        d = np.abs(np.diff(m.values[:, rot], axis=0))
        bound = np.maximum(5.0 * np.percentile(d, 90, axis=0), 360.0 * m.frame_time_s)
        bad = [(sk.channel_labels()[rot[i]], float(d[:, i].max())) for i in np.nonzero(d.max(axis=0) > bound)[0]]
        assert not bad, (kw, bad)
        assert m.n_frames - plain_m.n_frames == pytest.approx(dur * 60.0, abs=1.0)
        if kw.get("jump_step") == 3:  # step 0 is a plain walk's (a pause at step 2 would make it a stopping step)
            assert truth["knee_crossings_frame"][0] == pytest.approx(plain["knee_crossings_frame"][0], abs=1e-6)
