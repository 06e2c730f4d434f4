"""Contacts (pipeline.contacts): detection against the generator's analytic contacts, a blend of generator clips,
the contacts command's output check, and the Euler write-back."""

import json

import numpy as np
import pytest
from shared_data import SAMPLES

from pipeline.config import Config
from pipeline.contacts.detect import detect_contacts, mask_intervals
from pipeline.io.bvh import read_bvh
from pipeline.jobs.retime_blend import blend_job
from pipeline.metrics.clip import contact_quality


@pytest.mark.parametrize("name", ["walk_6steps", "walk_limp_left", "walk_obstacle", "walk_fast", "walk_30fps",
                                  "walk_4steps", "walk_limp_late", "walk_turning", "synth_120", "synth_30"])
def test_intervals_within_one_frame_of_the_generator(name):
    """At 30, 60 and 120 fps: the generator's stance intervals (fractional frames) against the detected ones."""
    if name.startswith("synth_"):
        from pipeline.synth.gait import GaitParams, generate

        m, meta = generate(GaitParams(n_steps=4, fps=float(name[6:]), start_frames=40, stop_frames=40))
        truth = meta["foot_contacts"]
    else:
        m = read_bvh(SAMPLES / f"{name}.bvh")
        truth = json.loads((SAMPLES / f"{name}.bvh.json").read_text())["foot_contacts"]
    c = detect_contacts(m)
    for side in ("left", "right"):
        got = np.array(c.intervals(side), dtype=float)
        want = np.array(truth[side])
        assert got.shape == want.shape
        assert np.abs(got - want).max() <= 1.0


@pytest.mark.parametrize("name", ["walk_6steps", "walk_limp_left", "walk_fast", "walk_30fps", "walk_4steps",
                                  "synth_120", "synth_30"])
def test_each_joint_down_against_the_generator(name):
    """Per joint (the masks the IK pins a foot by): the toe's down runs against the generator's ``foot_contacts``
    (the whole stance), the ankle's against ``ankle_contacts`` (until the heel rise begins); measured at most 1.2
    frames (120 fps), 1.0 elsewhere."""
    if name.startswith("synth_"):
        from pipeline.synth.gait import GaitParams, generate

        m, truth = generate(GaitParams(n_steps=4, fps=float(name[6:]), start_frames=40, stop_frames=40))
    else:
        m = read_bvh(SAMPLES / f"{name}.bvh")
        truth = json.loads((SAMPLES / f"{name}.bvh.json").read_text())
    c = detect_contacts(m)
    for side in ("left", "right"):
        for col, key in ((0, "foot_contacts"), (1, "ankle_contacts")):
            got = np.array(mask_intervals(c.down[side][:, col]), dtype=float)
            want = np.array(truth[key][side])
            assert got.shape == want.shape
            assert np.abs(got - want).max() <= 1.25


@pytest.mark.parametrize("name", ["walk_6steps", "walk_30fps", "walk_turning"])
def test_a_heel_rising_about_its_planted_toe_is_not_sliding(name):
    """contact_quality measures a planted foot by its joints down: an untouched generator walk, whose toe is still
    through the stance while the ankle rises on its arc about it, reads under 0.3 mm/s (measured 0.09-0.15; a soft
    minimum over both joints read about 2.3 mm/s, the ankle carrying half the weight over its first 1.7 cm)."""
    m = read_bvh(SAMPLES / f"{name}.bvh")
    assert contact_quality(m)["foot_sliding_m_s"] < 3e-4


def test_the_schedule_carries_each_joint_down_through_the_warp():
    """merge_schedule's per-joint masks: on an identity warp the input's own on its detected stances (each stance
    extended through the input's low-foot phase, the lowest joint down on the frames added); through a warp that
    shows each output frame's input frame ``2k``, the identity's masks at those frames."""
    from pipeline.contacts.schedule import merge_schedule

    m = read_bvh(SAMPLES / "walk_6steps.bvh")
    c = detect_contacts(m)
    n = m.n_frames
    same = merge_schedule([c], [np.arange(n, dtype=float)], [1.0], m.frame_time_s)
    half = merge_schedule([c], [2.0 * np.arange(n // 2)], [1.0], m.frame_time_s)
    for side in ("left", "right"):
        det = c.planted[side] & c.down[side].any(axis=1)
        np.testing.assert_array_equal(same.down[side][det], c.down[side][det])
        assert (same.down[side][:, 0] & ~same.down[side][:, 1]).any()  # heel rises: the toe alone down
        assert np.all(same.planted[side] >= c.planted[side])
        added = same.planted[side] & ~c.planted[side]
        assert added.any() and np.all(same.down[side][added].sum(axis=1) == 1)
        lowest = np.argmin(c.heights[side], axis=1)
        np.testing.assert_array_equal(np.argmax(same.down[side][added], axis=1), lowest[added])
        want = same.down[side][::2][:n // 2] & half.planted[side][:, None]
        assert np.mean(half.down[side] != want) < 0.01  # the cleaning may close or drop a frame at a run's edge


@pytest.fixture(scope="module")
def synth_blends():
    a, b = SAMPLES / "walk_6steps.bvh", SAMPLES / "walk_limp_left.bvh"
    out = {}
    for mode in ("preserve", "off"):
        cfg = Config()
        cfg.blend.contacts = mode
        out[mode] = blend_job(a, b, cfg, tau=0.5)
    return out


def test_synth_blend_feet_stay_planted(synth_blends):
    q = contact_quality(synth_blends["preserve"].motion)
    assert q["foot_sliding_m_s"] < 1e-3
    assert abs(q["planted_height_cm"]) < 0.1
    assert synth_blends["preserve"].record["contacts"]["solved_legs"] == ["left", "right"]
    q_off = contact_quality(synth_blends["off"].motion)
    assert q_off["foot_sliding_m_s"] > q["foot_sliding_m_s"]


def test_write_back_stays_on_the_blended_branches(synth_blends):
    on, off = synth_blends["preserve"].motion, synth_blends["off"].motion
    d = np.abs(on.values - off.values)
    labels = on.skeleton.channel_labels()
    rot = np.array([lab.endswith("rotation") for lab in labels])
    assert d[:, rot].max() < 60.0  # corrections of a few degrees, never a branch (180) or a turn (360)
    steps = np.abs(np.diff(on.values[:, rot], axis=0))
    assert steps.max() < 30.0


def test_contacts_command_refuses_to_overwrite_its_clip(tmp_path):
    from click.testing import CliRunner

    from pipeline.cli.main import main

    clip = tmp_path / "walk.bvh"
    clip.write_bytes((SAMPLES / "walk_6steps.bvh").read_bytes())
    r = CliRunner().invoke(main, ["contacts", str(clip), "--plot", str(clip)])
    assert r.exit_code != 0 and "refusing" in r.output
    assert clip.read_bytes() == (SAMPLES / "walk_6steps.bvh").read_bytes()
    r = CliRunner().invoke(main, ["contacts", str(clip), "--json"])
    assert r.exit_code == 0
    feet = json.loads(r.output)["feet"]
    assert len(feet["left"]["intervals_frame"]) == 4


def test_merge_rule_follows_the_dominant_input_and_blends_a_steps_edges():
    """The schedule never consults its own result: where both inputs plant, the foot is planted; where only one
    does, the dominant input (the larger weight, A at tau = 1/2) decides; the same step's edges, where the
    inputs disagree on them, are weighted by the blend weights."""
    from dataclasses import replace

    from pipeline.contacts.schedule import merge_schedule

    m = read_bvh(SAMPLES / "walk_6steps.bvh")
    c = detect_contacts(m)
    n = m.n_frames
    frames = np.arange(n, dtype=float)
    ref = merge_schedule([c], [frames], [1.0], m.frame_time_s).planted["left"]
    lifted = {s: np.zeros(n, dtype=bool) for s in ("left", "right")}
    never = replace(c, planted=lifted, down={s: np.zeros_like(c.down[s]) for s in c.down})
    both = merge_schedule([c, c], [frames, frames], [0.5, 0.5], m.frame_time_s)
    np.testing.assert_array_equal(both.planted["left"], ref)
    # One input plants, the other never: the dominant input decides, whichever it is.
    for w, want in ((0.5, ref), (0.25, ref), (0.75, np.zeros(n, dtype=bool))):
        got = merge_schedule([c, never], [frames, frames], [1.0 - w, w], m.frame_time_s).planted["left"]
        np.testing.assert_array_equal(got, want)
    # B's stances shown 4 frames later: each step's edges 4 w frames later.
    late = merge_schedule([c, c], [frames, frames - 4.0], [0.5, 0.5], m.frame_time_s).planted["left"]
    iv, iv_late = mask_intervals(ref), mask_intervals(late)
    assert len(iv) == len(iv_late)
    inner = [(a, b) for (a, b), (x, y) in zip(iv, iv_late, strict=True) if a > 0 and b < n - 5]
    assert inner
    for (a, b), (x, y) in zip(iv, iv_late, strict=True):
        if (a, b) in inner:
            assert (x, y) == (a + 2, b + 2)


def test_yaml_off_reads_as_contacts_off(tmp_path):
    from pipeline.config import load_config

    p = tmp_path / "c.yaml"
    p.write_text("blend:\n  contacts: off\n")
    assert load_config(p).blend.contacts == "off"


def test_compare_table_has_the_inputs_and_the_contact_figures(tmp_path):
    from pipeline.jobs.compare import TABLE_METRICS, compare_job

    a, b = SAMPLES / "walk_6steps.bvh", SAMPLES / "walk_limp_left.bvh"
    out = tmp_path / "cmp"
    compare_job(a, b, out, Config(), taus=(0.5,), methods=("linear", "elastic-landmarks"), figures=False)
    lines = (out / "table.txt").read_text().splitlines()
    head = lines[0].split()
    assert {"sliding_m_s", "sliding_ratio", "detected_sliding_m_s", "planted_height_cm", "penetration_cm",
            "max_ang_speed_deg_s"} <= set(head)
    rows = {ln.split()[0]: ln.split()[2:] for ln in lines[2:]}
    assert set(rows) == {"A", "B", "linear", "elastic-landmarks"}
    metrics = json.loads((out / "metrics.json").read_text())
    col = list(TABLE_METRICS).index("detected_sliding_m_s")
    for row, clip in (("A", a), ("B", b)):
        # The inputs' rows: their own contact quality, measured as the blend's is.
        q = contact_quality(read_bvh(clip))
        assert float(rows[row][col]) == pytest.approx(q["foot_sliding_m_s"], rel=1e-3)
        assert metrics["inputs"][row]["contacts"]["foot_sliding_m_s"] == pytest.approx(q["foot_sliding_m_s"])
    # The blend's sidecar carries the same figures as compare's metrics.
    side = json.loads((out / "elastic-landmarks_tau0.5.bvh.json").read_text())["contact_quality"]["out"]
    got = metrics["methods"]["elastic-landmarks"]["0.5"]["contacts"]["out"]
    assert side["foot_sliding_m_s"] == pytest.approx(got["foot_sliding_m_s"], abs=1e-9)
    # Contacts kept: the corrected blend's planted feet slide less than the raw linear baseline's.
    assert float(rows["elastic-landmarks"][col]) < float(rows["linear"][col])
    # The viewer's measure (issue 25): the sidecar's record["sliding"] is compare's, and the table shows it.
    viewer = json.loads((out / "elastic-landmarks_tau0.5.bvh.json").read_text())["sliding"]
    assert viewer == metrics["methods"]["elastic-landmarks"]["0.5"]["sliding"]
    vcol, rcol = list(TABLE_METRICS).index("sliding_m_s"), list(TABLE_METRICS).index("sliding_ratio")
    assert float(rows["elastic-landmarks"][vcol]) == pytest.approx(viewer["output_m_s"], rel=1e-3)
    assert float(rows["elastic-landmarks"][rcol]) == pytest.approx(viewer["ratio"], rel=1e-3)
    assert float(rows["elastic-landmarks"][rcol]) < float(rows["linear"][rcol])


@pytest.mark.parametrize("name", ["walk_6steps.bvh", "walk_limp_left.bvh"])
def test_leg_pose_is_forward_kinematics_on_the_legs(name):
    from pipeline.body.kinematics import forward_kinematics
    from pipeline.body.semantics import find_leg_joints
    from pipeline.contacts.leg_pose import leg_joint_set, leg_pose

    m = read_bvh(SAMPLES / name)
    joints = leg_joint_set(m, find_leg_joints(m))
    assert 0 < len(joints) < len(m.skeleton.joints)
    full, legs = forward_kinematics(m), leg_pose(m, joints)
    np.testing.assert_allclose(legs.positions[:, joints], full.positions[:, joints], atol=1e-9)
    np.testing.assert_allclose(legs.rotations[:, joints], full.rotations[:, joints], atol=1e-12)


def test_an_identity_retime_leaves_a_t_pose_frame_alone():
    """walk_30fps starts with a T-pose frame, its legs exactly straight, inside the easing window of the first
    stance: the IK took its thigh's old plane from a zero normal there and turned the leg a quarter turn (toe 146
    cm off). Now the T-pose frame moves under 1 mm, and no frame's leg flips: the largest move is the toe-off
    held through the low-foot phase (issue 25), under the schedule's guard of 0.15 leg lengths. The T-pose's straight
    legs also make the straightest pose the full leg, where the IK's new leg plane had no normal (a degenerate
    thigh rotation, a 130 cm flip at a toe-off reaching full length) until it came from the swivel."""
    from pipeline.body.kinematics import forward_kinematics
    from pipeline.contacts.apply import preserve_retime

    m = read_bvh(SAMPLES / "walk_30fps.bvh")
    out, _ = preserve_retime(m, m, np.arange(m.n_frames, dtype=float))
    moved = np.linalg.norm(forward_kinematics(out).positions - forward_kinematics(m).positions, axis=-1)
    assert moved[0].max() < 0.1
    assert moved.max() < 0.15 * detect_contacts(m).leg_length
