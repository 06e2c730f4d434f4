"""Metrics on hand-made motions whose answers are known independently, on real clips and on synthetic gait."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from shared_data import DATA, needs_data

from pipeline.body.motion import EndSite, Joint, Motion, Skeleton
from pipeline.body.semantics import find_leg_joints
from pipeline.body.units import guess_unit
from pipeline.metrics.clip import (
    clip_metrics,
    compare_metrics,
    end_pose_drift,
    intervals,
    landmark_residuals,
    step_amplitudes,
)

ROT = ("Zrotation", "Xrotation", "Yrotation")
POS = ("Xposition", "Yposition", "Zposition")
FPS = 30.0


def _legged_skeleton() -> Skeleton:
    """A figure in centimetres facing +Z, Y up, left at +X: hips at 88 put the ankles at 8 and toes at 0."""
    joints = [Joint("Hips", -1, (0.0, 88.0, 0.0), POS + ROT)]
    for side, x in (("Left", 10.0), ("Right", -10.0)):
        base = len(joints)
        joints += [
            Joint(f"{side}UpLeg", 0, (x, 0.0, 0.0), ROT),
            Joint(f"{side}Leg", base, (0.0, -40.0, 0.0), ROT),
            Joint(f"{side}Foot", base + 1, (0.0, -40.0, 0.0), ROT),
            Joint(f"{side}ToeBase", base + 2, (0.0, -8.0, 10.0), ROT, end_sites=(EndSite((0.0, 0.0, 5.0)),)),
        ]
    spine = len(joints)
    joints += [Joint("Spine", 0, (0.0, 10.0, 0.0), ROT),
               Joint("Neck", spine, (0.0, 50.0, 0.0), ROT, end_sites=(EndSite((0.0, 15.0, 0.0)),))]
    return Skeleton(tuple(joints))


def _still(n_frames: int) -> Motion:
    sk = _legged_skeleton()
    v = np.zeros((n_frames, sk.n_channels))
    v[:, sk.channel_index(0, "Yposition")] = 88.0
    return Motion(sk, v, 1.0 / FPS, source="hand-made")


def _set(m: Motion, joint: str, channel: str, frames, value) -> None:
    sk = m.skeleton
    m.values[frames, sk.channel_index(sk.index(joint), channel)] = value


# ---------------------------------------------------------------------------------------------------------------
# Hand-made motions with known answers


def test_sliding_equals_the_known_speed_of_a_planted_foot():
    """Both feet translate with the body at 0.5 m/s; the left foot swings (lifted) in frames 20-39.

    Sliding must be 0.5 m/s exactly: the swing's own (much faster) motion must not leak in.
    """
    m = _still(60)
    speed_m_s = 0.5
    _set(m, "Hips", "Zposition", slice(None), np.arange(60) * speed_m_s / 0.01 / FPS)  # cm per frame
    _set(m, "LeftUpLeg", "Xrotation", slice(20, 40), -40.0)
    r = clip_metrics(m, meters_per_unit=0.01)
    assert r["contact"]["left"]["intervals"] == [[0, 19], [40, 59]]
    assert r["contact"]["right"]["intervals"] == [[0, 59]]
    assert r["leg_length_m"] == pytest.approx(0.80)
    assert r["ground_m"] == pytest.approx(0.0, abs=1e-12)
    assert r["foot_sliding_m_s"] == pytest.approx(speed_m_s, rel=1e-9)
    assert r["foot_sliding_per_foot_m_s"]["left"] == pytest.approx(speed_m_s, rel=1e-9)
    assert r["hop"]["frames"] == 0


def test_sliding_is_zero_for_planted_feet_and_unit_scales_it():
    m = _still(40)
    _set(m, "LeftUpLeg", "Xrotation", slice(10, 20), -40.0)
    assert clip_metrics(m, meters_per_unit=0.01)["foot_sliding_m_s"] == pytest.approx(0.0, abs=1e-12)
    # Same clip in metres: 1 m/s in a metre-unit clip, measured with the guessed unit.
    sk = _legged_skeleton()
    scaled = Skeleton(tuple(Joint(j.name, j.parent, tuple(np.array(j.offset) / 100.0), j.channels,
                                  end_sites=tuple(EndSite(tuple(np.array(e.offset) / 100.0)) for e in j.end_sites))
                            for j in sk.joints))
    v = np.zeros((30, sk.n_channels))
    v[:, sk.channel_index(0, "Yposition")] = 0.88
    v[:, sk.channel_index(0, "Xposition")] = np.arange(30) * 1.0 / FPS
    r = clip_metrics(Motion(scaled, v, 1.0 / FPS))
    assert r["unit"] == "m" and r["foot_sliding_m_s"] == pytest.approx(1.0, rel=1e-9)


def test_airborne_phase_counts_hop_frames():
    m = _still(60)
    _set(m, "Hips", "Yposition", slice(20, 30), 98.0)  # 10 cm up: far above 3% of an 80 cm leg
    _set(m, "LeftUpLeg", "Xrotation", slice(45, 50), -40.0)  # one foot up is not a hop
    r = clip_metrics(m, meters_per_unit=0.01)
    assert r["hop"]["frames"] == 10
    assert r["hop"]["intervals"] == [[20, 29]]
    assert r["hop"]["fraction"] == pytest.approx(10 / 60)


def test_lean_equals_a_known_torso_tilt():
    m = _still(20)
    _set(m, "Hips", "Xrotation", slice(None), 17.0)
    r = clip_metrics(m, meters_per_unit=0.01)
    assert r["lean_deg"]["max"] == pytest.approx(17.0, abs=1e-9)
    assert r["lean_deg"]["mean"] == pytest.approx(17.0, abs=1e-9)

    # Varying tilt about two axes: expected from scipy (angle between R e_y and e_y), independently of our FK.
    m = _still(20)
    z = np.linspace(0.0, 20.0, 20)
    x = np.linspace(-5.0, 15.0, 20)
    _set(m, "Hips", "Zrotation", slice(None), z)
    _set(m, "Hips", "Xrotation", slice(None), x)
    R = Rotation.from_euler("ZXY", np.stack([z, x, np.zeros(20)], axis=1), degrees=True).as_matrix()
    expected = np.degrees(np.arccos(R[:, 1, 1]))
    r = clip_metrics(m, meters_per_unit=0.01, per_frame=True)
    np.testing.assert_allclose(r["lean_deg"]["per_frame"], expected, atol=1e-9)
    assert r["lean_deg"]["max"] == pytest.approx(expected.max(), abs=1e-9)


def test_step_amplitudes_flag_a_jitter_through_zero():
    t = np.arange(400)
    period = 80
    f = np.sin(2 * np.pi * t / period)  # events (- to +) at 0, 80, 160, ...
    f[200:206] = np.array([-0.02, 0.03, -0.02, -0.01, 0.02, 0.04]) + 0.0  # a tiny wiggle through zero
    events = [80.0, 160.0, 200.5, 203.5, 240.0, 320.0]
    amp = step_amplitudes(f, events)
    np.testing.assert_allclose(amp[[0, 1, 4]], 1.0, atol=1e-3)  # full swings both sides
    assert amp[2] < 0.05 and amp[3] < 0.05  # the wiggle's side is tiny
    assert amp[5] == pytest.approx(1.0, abs=1e-3)  # last event: only its (complete) trough side counts


def test_clip_steps_on_a_swinging_gait():
    """Hips swing the thighs +-30 degrees in antiphase: the knees are 2 * 40 sin(30) cm = 0.4 m apart at the
    extremes, so every knee crossing has amplitude 0.4 m and counts as a step."""
    n = 240
    m = _still(n)
    phase = 2 * np.pi * np.arange(n) / 60.0  # one cycle per 60 frames
    swing = 30.0 * np.sin(phase)
    _set(m, "LeftUpLeg", "Xrotation", slice(None), -swing)
    _set(m, "RightUpLeg", "Xrotation", slice(None), swing)
    events = [60.0, 120.0, 180.0]  # left knee passes the right going forward at sin = 0 rising
    r = clip_metrics(m, meters_per_unit=0.01, events=events)
    np.testing.assert_allclose(r["steps"]["amplitudes_m"], 0.4, atol=1e-3)
    assert r["steps"]["count"] == 3 and r["steps"]["sub_threshold_events"] == []
    json.dumps(r, allow_nan=False)


def test_drift_and_landmark_residuals_by_hand():
    sk = _legged_skeleton()
    a = _still(5)
    b = _still(7)
    out = _still(6)
    col = sk.channel_index(sk.index("Spine"), "Yrotation")
    a.values[-1, col], b.values[-1, col], out.values[-1, col] = 170.0, -170.0, -179.0
    # B lifted to 190; blend at 0.5 is 180; -179 is 1 degree past it across the wrap.
    d = end_pose_drift(out, a, b, 0.5)
    assert d["per_joint_deg"]["Spine"] == pytest.approx(1.0)
    assert d["max_abs_deg"] == pytest.approx(1.0) and d["worst_joint"] == "Spine"
    assert set(d["per_joint_deg"]) == {j.name for j in sk.joints if j.rotation_order}
    # B's last pose on the other Euler branch of the same rotation (x + 180, 180 - y, z + 180) is no drift,
    # where the per-channel difference read tau x 180 degrees.
    spine = sk.joints[sk.index("Spine")]
    cols = [sk.channel_index(sk.index("Spine"), c) for c in spine.channels if c.endswith("rotation")]
    a2, b2, b_same, out2 = _still(5), _still(7), _still(7), _still(6)
    b_same.values[-1, cols] = [10.0, 30.0, 20.0]
    b2.values[-1, cols] = [190.0, 150.0, 200.0]
    out2.values[-1, cols] = [5.0, 15.0, 10.0]
    assert end_pose_drift(out2, a2, b_same, 0.5)["max_abs_deg"] < 1e-9
    assert end_pose_drift(out2, a2, b2, 0.5)["max_abs_deg"] < 1e-9

    lm = landmark_residuals(np.linspace(0, 1, 11), [0.5, 0.25], [0.45, 0.25], n_frames_b=101,
                            frame_time_b_s=0.01)
    assert lm["frames"] == pytest.approx([5.0, 0.0]) and lm["ms"] == pytest.approx([50.0, 0.0])
    assert lm["max_abs_ms"] == pytest.approx(50.0)


def test_compare_metrics_reports_against_inputs():
    a, b, out = _still(30), _still(30), _still(30)
    _set(a, "Hips", "Xrotation", slice(None), 5.0)
    _set(b, "Hips", "Xrotation", slice(None), 10.0)
    _set(out, "Hips", "Xrotation", slice(None), 14.0)
    a_before = a.values.copy()
    r = compare_metrics(out, a, b, 0.5, meters_per_unit=0.01, phi=np.linspace(0, 1, 30), theta0=[0.5],
                        theta1=[0.5])
    assert r["lean"]["inputs_range_deg"] == pytest.approx([5.0, 10.0])
    assert r["lean"]["excess_deg"] == pytest.approx(4.0)
    assert r["drift"]["max_abs_deg"] == pytest.approx(14.0 - 7.5)
    assert r["landmarks"]["max_abs_frames"] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_array_equal(a.values, a_before)
    json.dumps(r, allow_nan=False)


def test_intervals():
    assert intervals(np.array([0, 1, 1, 0, 1], bool)) == [[1, 2], [4, 4]]
    assert intervals(np.zeros(3, bool)) == [] and intervals(np.ones(2, bool)) == [[0, 1]]


def test_guess_unit_from_height():
    def chain(h):
        sk = Skeleton((Joint("Root", -1, (0.0, 0.0, 0.0), ROT), Joint("Top", 0, (0.0, h, 0.0), ROT)))
        return Motion(sk, np.zeros((1, 6)), 1 / 30)

    assert guess_unit(chain(1.75)) == ("m", 1.0)
    assert guess_unit(chain(31.0)) == ("cmu", 0.056444)
    assert guess_unit(chain(68.0)) == ("in", 0.0254)
    assert guess_unit(chain(172.0)) == ("cm", 0.01)
    assert guess_unit(chain(1750.0)) == ("mm", 0.001)
    with pytest.raises(ValueError, match="unit"):
        guess_unit(chain(0.0))


def test_missing_joints_are_named():
    sk = Skeleton((Joint("Root", -1, (0.0, 0.0, 0.0), ROT), Joint("Neck", 0, (0.0, 1.0, 0.0), ROT)))
    with pytest.raises(ValueError, match="left_hip"):
        clip_metrics(Motion(sk, np.zeros((3, 6)), 1 / 30), meters_per_unit=1.0)


# ---------------------------------------------------------------------------------------------------------------
# Real clips


REAL = {
    "cmu/131_01.bvh": ("cmu", "LeftHip", "LeftKnee", "LeftAnkle", "LeftToe"),
    "bandai-namco/dataset-1_walk_normal_001.bvh": ("cm", "UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L"),
    "edge-cases/test_freebvh.bvh": ("cm", "mixamorig:LeftUpLeg", "mixamorig:LeftLeg", "mixamorig:LeftFoot",
                                    "mixamorig:LeftToeBase"),
    "edge-cases/test_mocapbank.bvh": ("cm", "LeftHip", "LeftKnee", "LeftAnkle", None),
}


@needs_data
@pytest.mark.parametrize("rel", sorted(REAL))
def test_real_clips_units_joints_and_plausible_walks(rel):
    from pipeline.io.bvh import read_bvh

    m = read_bvh(DATA / rel)
    unit, hip, knee, ankle, toe = REAL[rel]
    assert guess_unit(m)[0] == unit
    legs = find_leg_joints(m)
    names = m.skeleton.names
    assert (names[legs.hip["left"]], names[legs.knee["left"]], names[legs.ankle["left"]]) == (hip, knee, ankle)
    assert (None if legs.toe["left"] is None else names[legs.toe["left"]]) == toe
    r = clip_metrics(m)
    json.dumps(r, allow_nan=False)
    print(rel, {k: r[k] for k in ("leg_length_m", "ground_m", "foot_sliding_m_s")}, "hop", r["hop"]["frames"],
          "lean", round(r["lean_deg"]["max"], 1))
    # Human legs of 0.6-1.1 m mean the unit guess and the joints are right.
    assert 0.6 < r["leg_length_m"] < 1.1
    if rel.startswith("bandai"):
        # A normal walk: each foot on the ground about 60% of the time, never both off.
        assert 0.45 < r["contact"]["left"]["fraction"] < 0.8 and r["hop"]["fraction"] < 0.02
        assert r["foot_sliding_m_s"] < 0.5
        assert r["lean_deg"]["max"] < 15.0


# ---------------------------------------------------------------------------------------------------------------
# Synthetic gait with analytic truth (pipeline.synth.gait)


def _frame_mask(n: int, ivs) -> np.ndarray:
    mask = np.zeros(n, bool)
    for a, b in ivs:
        mask[int(math.ceil(a)):int(math.floor(b)) + 1] = True
    return mask


@pytest.mark.parametrize("kw", [{}, {"n_steps": 6}, {"limp": 0.5}, {"obstacle_step": 2}, {"fps": 30.0},
                                {"turn_rate_deg_per_step": 15.0, "scale": 0.01}],
                         ids=["walk", "6steps", "limp", "obstacle", "30fps", "turn_metres"])
def test_synthetic_contacts_overlap_truth_and_steps_match(kw):
    from pipeline.synth.gait import GaitParams, generate

    m, truth = generate(GaitParams(**kw))
    r = clip_metrics(m, events=truth["knee_crossings_frame"])
    assert r["unit"] == ("m" if kw.get("scale") == 0.01 else "cm")
    for side in ("left", "right"):
        want = _frame_mask(m.n_frames, truth["foot_contacts"][side])
        got = _frame_mask(m.n_frames, r["contact"][side]["intervals"])
        precision = (got & want).sum() / got.sum()
        recall = (got & want).sum() / want.sum()
        print(kw, side, f"precision {precision:.3f} recall {recall:.3f}")
        # Height-only contact (no speed criterion, docs/design.md section 6) also flags the first and last few
        # frames of a swing, when the foot is still low: precision below 1 is the definition, not a bug.
        assert precision > 0.75 and recall > 0.9
    print(kw, "sliding", r["foot_sliding_m_s"], "hop", r["hop"]["frames"], "lean", r["lean_deg"]["max"])
    assert r["hop"]["frames"] == 0  # a walk always has a foot down
    assert r["steps"]["count"] == len(truth["knee_crossings_frame"]) and r["steps"]["sub_threshold_events"] == []
    # Planted feet: the sliding that remains is the low start and end of each swing (about 0.03-0.11 m/s).
    assert r["foot_sliding_m_s"] < 0.15
