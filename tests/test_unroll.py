"""Stage 2 (pipeline/unroll.py, euler_filter.py, pair_lift.py, curve_diagnostics.py): Euler filter, round trip,
heading split, presets, pair handling (issue 4)."""

from __future__ import annotations

import re
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from shared_data import DATA, SAMPLES, needs_data

from pipeline.body.kinematics import euler_to_matrix, local_rotations, rotation_angle_between
from pipeline.body.motion import Joint, Motion, Skeleton
from pipeline.body.semantics import body_joints
from pipeline.io.bvh import read_bvh
from pipeline.unroll.curve import (
    IncompatibleClips,
    JointCurve,
    UnrollOptions,
    UnrollWarning,
    preset_joints,
    roll,
    unroll,
)
from pipeline.unroll.diagnostics import joint_energy_shares, near_gimbal_lock
from pipeline.unroll.euler_filter import euler_filter, euler_flip
from pipeline.unroll.pair_lift import check_compatible, lift, unroll_pair

TAIT_BRYAN = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")



def _real_paths() -> list[Path]:
    return sorted(DATA.glob("*/*.bvh")) if DATA.is_dir() else []


_CACHE: dict[str, Motion] = {}


def _read(path: Path) -> Motion:
    key = str(path)
    if key not in _CACHE:
        _CACHE[key] = read_bvh(path)
    return _CACHE[key]


def _synth(**kw):
    from pipeline.synth.gait import GaitParams, generate

    return generate(GaitParams(**kw))


def _synthetic_clips() -> list[tuple[str, Motion]]:
    """The committed samples plus a few generated clips (the samples may not cover every case)."""
    out = [(p.name, read_bvh(p)) for p in sorted(SAMPLES.glob("*.bvh"))]
    for name, kw in {
        "straight": dict(fps=30.0, n_steps=4),
        "turning": dict(fps=30.0, n_steps=6, turn_rate_deg_per_step=15.0, heading_deg=-60.0),
        "gimbal": dict(fps=30.0, n_steps=3, gimbal_joint="Spine", jitter_deg=0.5),
    }.items():
        out.append((name, _synth(**kw)[0]))
    return out


def _rotations_of(motion: Motion) -> np.ndarray:
    return local_rotations(motion)


def _max_rotation_error(a: Motion, b: Motion) -> float:
    return float(np.max(rotation_angle_between(_rotations_of(a), _rotations_of(b))))


# ---------------------------------------------------------------------------------------------------------------
# Euler branches


@pytest.mark.parametrize("order", TAIT_BRYAN + ("ZXZ", "XYX", "YZY"))
def test_flip_is_the_same_rotation(order):
    rng = np.random.default_rng(1)
    ang = rng.uniform(-180, 180, size=(200, 3))
    # scipy is independent of pipeline.body.kinematics; upper case = intrinsic = R_c1 R_c2 R_c3.
    R0 = Rotation.from_euler(order, ang, degrees=True).as_matrix()
    R1 = Rotation.from_euler(order, euler_flip(ang, order), degrees=True).as_matrix()
    assert np.max(np.abs(R0 - R1)) < 1e-12
    # The naive middle flip of the other family is *not* the same rotation (so the choice matters).
    wrong = ang.copy()
    wrong[:, 0] += 180
    wrong[:, 2] += 180
    wrong[:, 1] = -ang[:, 1] if len(set(order)) == 3 else 180 - ang[:, 1]
    R2 = Rotation.from_euler(order, wrong, degrees=True).as_matrix()
    assert np.max(np.abs(R0 - R2)) > 0.1


@pytest.mark.parametrize("order", TAIT_BRYAN)
def test_filter_recovers_a_continuous_path_through_both_branches(order):
    # A smooth path whose middle angle goes beyond 90 degrees: the principal decomposition jumps branch there
    # (and a/c wrap), the filter must give back the smooth angles exactly (up to rounding).
    t = np.linspace(0, 1, 400)
    true = np.stack([170 + 100 * t, 40 + 75 * np.sin(np.pi * t), -160 - 120 * t], axis=1)
    R = Rotation.from_euler(order, true, degrees=True).as_matrix()
    principal = Rotation.from_matrix(R).as_euler(order, degrees=True)
    assert np.max(np.abs(np.diff(principal, axis=0))) > 90  # the raw data really jumps
    filt, k, branch = euler_filter(principal[:, None, :], [order], reference_deg=true[:1])
    assert np.max(np.abs(filt[:, 0] - true)) < 1e-6
    assert branch[:, 0].any() and not branch[:, 0].all()
    # Wrap counts and branches describe the numbers: flip where branch is 1, then add 360 k.
    cand = np.where(branch[:, 0, None] == 1, euler_flip(principal, order), principal)
    assert np.max(np.abs(cand + 360 * k[:, 0] - filt[:, 0])) < 1e-9


def _filter_one_frame_at_a_time(a: np.ndarray, orders: list[str], ref: np.ndarray | None):
    """euler_filter's rule applied frame by frame in plain Python floats: candidate q at frame f is compared with
    the chosen candidate of frame f - 1 (angles modulo 360), the flip wins only if strictly nearer, whole turns
    follow the previous frame."""

    def wsq(x, y):
        return sum(((xi - yi) - 360.0 * round((xi - yi) / 360.0)) ** 2 for xi, yi in zip(x, y, strict=True))

    F, J = a.shape[:2]
    out = np.zeros_like(a)
    branch = np.zeros((F, J), dtype=np.int8)
    for j, order in enumerate(orders):
        flippable = len(order) == 3 and (len(set(order)) == 3 or (order[0] == order[2] != order[1]))
        cands = [[list(map(float, a[f, j])), list(map(float, euler_flip(a[f, j], order)))
                  if flippable else list(map(float, a[f, j]))] for f in range(F)]  # fmt: skip
        prev, turns = None, [0.0, 0.0, 0.0]
        for f in range(F):
            b = 0
            against = prev if f else (None if ref is None else list(map(float, ref[j])))
            if against is not None and flippable and wsq(cands[f][1], against) < wsq(cands[f][0], against):
                b = 1
            c = cands[f][b]
            if f == 0:
                r0 = c if ref is None else list(ref[j])  # without a reference frame 0 keeps its turns
                turns = [float(round((r - x) / 360.0)) for r, x in zip(r0, c, strict=True)]
            else:
                turns = [k + float(round((p - x) / 360.0)) for k, p, x in zip(turns, prev, c, strict=True)]
            out[f, j] = [x + 360.0 * k for x, k in zip(c, turns, strict=True)]
            branch[f, j], prev = b, c
    return out, branch


@pytest.mark.parametrize("seed", range(6))
def test_filter_equals_the_frame_by_frame_rule_bitwise(seed):
    rng = np.random.default_rng(seed)
    orders = ["ZXY", "XYZ", "ZYX", "ZXZ", "XYX", "YZX", "XZY", "YXZ", "XXY"]  # XXY: no second branch
    F = [1, 2, 60, 60, 60, 60][seed]
    a = np.cumsum(rng.normal(scale=[5.0, 40.0, 90.0, 150.0, 60.0, 20.0][seed], size=(F, len(orders), 3)), axis=0)
    if seed % 2:
        a = np.round(a / 45.0) * 45.0  # exact ties between the branches
    ref = None if seed in (0, 2) else rng.uniform(-400.0, 400.0, size=(len(orders), 3))
    filt, k, branch = euler_filter(a, orders, reference_deg=ref)
    want, want_branch = _filter_one_frame_at_a_time(a, orders, ref)
    assert np.array_equal(branch, want_branch)
    assert np.array_equal(filt, want)
    assert np.array_equal(k, np.round((filt - np.where(branch[..., None] == 1, _flips(a, orders), a)) / 360.0))


def _flips(a: np.ndarray, orders: list[str]) -> np.ndarray:
    return np.stack([a[:, j] if o == "XXY" else euler_flip(a[:, j], o) for j, o in enumerate(orders)], axis=1)


def test_filter_keeps_frame_zero_and_is_pure():
    x = np.array([[[10.0, 20.0, 30.0]], [[10.0 + 360, 20.0, 30.0 - 720]]])
    before = x.copy()
    filt, k, branch = euler_filter(x, ["ZXY"])
    assert np.array_equal(x, before)
    assert np.array_equal(filt[0, 0], [10.0, 20.0, 30.0])
    assert np.allclose(filt[1, 0], [10.0, 20.0, 30.0])
    assert k[1, 0].tolist() == [-1, 0, 2] and branch.sum() == 0


# ---------------------------------------------------------------------------------------------------------------
# Round trip


@needs_data
@pytest.mark.parametrize("path", _real_paths(), ids=lambda p: p.name)
def test_unmodified_roll_is_exact_on_real_clips(path):
    m = _read(path)
    before = m.values.copy()
    for opts in (UnrollOptions(), UnrollOptions(channels="all"), UnrollOptions(rotation="expmap", channels="all")):
        c = unroll(m, opts)
        assert not c.is_modified()
        back = roll(c, m)
        assert np.array_equal(back.values, m.values[c.first_frame:]), opts
        assert back.frame_time_literal == m.frame_time_literal
    assert np.array_equal(m.values, before)  # inputs are never modified


def test_unmodified_roll_is_exact_on_synthetic_clips():
    for name, m in _synthetic_clips():
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", ".*frame 0 looks like a T-pose", UnrollWarning)  # walk_30fps has one
            c = unroll(m, UnrollOptions(channels="all"))
        assert np.array_equal(roll(c, m).values, m.values[c.first_frame:]), name


@needs_data
def test_wrap_counts_and_branches_reconstruct_the_input():
    for path in _real_paths():
        m = _read(path)
        c = unroll(m, UnrollOptions(channels="all"))
        raw = c.raw_degrees_from_wraps()
        for j in c.joints:
            if j == c.heading_joint:
                continue  # its curve holds R_local, whose angles are not the file's
            cols = c.joint_columns(j)
            sl = m.skeleton.channel_slice(j)
            file_deg = m.values[c.first_frame:, sl][:, -len(cols):]
            assert np.max(np.abs(raw[:, cols] - file_deg)) < 1e-9, (path.name, m.skeleton.joints[j].name)


@needs_data
@pytest.mark.parametrize("rotation", ["euler", "expmap"])
def test_modified_curves_roll_to_equal_rotations(rotation):
    for path in _real_paths():
        m = _read(path)
        c = unroll(m, UnrollOptions(channels="all", rotation=rotation))
        # Re-branch every joint by a whole turn: a modification that keeps the rotations.
        vals = c.values + (2 * np.pi if rotation == "euler" else 0.0)
        if rotation == "expmap":
            th = np.linalg.norm(c.values.reshape(c.n_frames, -1, 3), axis=2, keepdims=True)
            v3 = c.values.reshape(c.n_frames, -1, 3)
            vals = (v3 - 2 * np.pi * v3 / np.where(th > 0, th, 1.0)).reshape(c.values.shape)
        c2 = replace(c, values=vals, heading_rad=c.heading_rad + 2 * np.pi)
        assert c2.is_modified()
        back = roll(c2, m)
        ref = m.with_values(m.values[c.first_frame:])
        assert _max_rotation_error(back, ref) < 1e-9, path.name
        # Modified curves come back continuous, frame 0 in (-180, 180].
        rot_cols = [i for i, lab in enumerate(m.skeleton.channel_labels()) if "rotation" in lab]
        first = back.values[0, rot_cols]
        assert np.all(first > -180) and np.all(first <= 180)


# ---------------------------------------------------------------------------------------------------------------
# Euler step against geodesic step


def _step_violations(deg: np.ndarray, order: str) -> np.ndarray:
    R = euler_to_matrix(deg, order)
    geo = np.rad2deg(rotation_angle_between(R[:-1], R[1:]))
    eul = np.linalg.norm(np.diff(deg, axis=0), axis=1)
    return eul - (3 * geo + 1.0)


@needs_data
def test_euler_step_is_bounded_by_the_geodesic_step_after_unroll():
    raw_failures = []
    for path in _real_paths():
        m = _read(path)
        c = unroll(m, UnrollOptions(channels="all"))
        locked = {g.joint for g in near_gimbal_lock(c)}
        locked_raw = {g.joint for g in near_gimbal_lock(m)}
        sk = m.skeleton
        for j in c.joints:
            cols = c.joint_columns(j)
            order = sk.joints[j].rotation_order
            if len(cols) != 3 or sk.joints[j].name in locked:
                continue
            v = _step_violations(np.rad2deg(c.values[:, cols]), order)
            assert v.max() <= 0, (path.name, sk.joints[j].name, float(v.max()), int(v.argmax()))
        for j, joint in enumerate(sk.joints):
            rc = [sk.channel_slice(j).start + i for i, ch in enumerate(joint.channels) if "rotation" in ch]
            if len(rc) == 3 and joint.name not in locked_raw:
                if _step_violations(m.values[:, rc], joint.rotation_order).max() > 0:
                    raw_failures.append((path.name, joint.name))
    # The test can fail: the unfiltered file channels violate the bound (Bandai thighs wrap through 180).
    assert raw_failures, "expected the raw clips to violate the Euler step bound somewhere"
    assert any(name.startswith("UpperLeg") for _, name in raw_failures)


@needs_data
def test_gimbal_joints_listed():
    m = _read(DATA / "cmu" / "131_01.bvh")
    assert "RThumb" in {g.joint for g in near_gimbal_lock(m)}
    gl = {g.joint: g for g in near_gimbal_lock(_read(DATA / "edge-cases" / "test_mocapbank.bvh"))}
    assert {"LeftKnee", "RightKnee"} <= set(gl) and gl["LeftKnee"].min_margin_deg < 5
    synth = _synth(fps=30.0, n_steps=2, gimbal_joint="Spine")[0]
    g = {x.joint: x for x in near_gimbal_lock(synth)}
    assert "Spine" in g and g["Spine"].min_margin_deg < 2 and g["Spine"].order == "ZXY"


# ---------------------------------------------------------------------------------------------------------------
# Lift and pairs


def _shift_and_flip(m: Motion, rng) -> Motion:
    """A copy whose 3-axis joints are put on the other Euler branch and whose channels move by +-360."""
    v = m.values.copy()
    sk = m.skeleton
    for j, joint in enumerate(sk.joints):
        rc = [sk.channel_slice(j).start + i for i, ch in enumerate(joint.channels) if "rotation" in ch]
        if len(rc) == 3 and j % 2 == 0:
            v[:, rc] = euler_flip(v[:, rc], joint.rotation_order)
        for c in rc:
            v[:, c] += 360.0 * rng.choice([-1, 1])
    return m.with_values(v)


def _clip_and_variant():
    out = [("synth", _synth(fps=30.0, n_steps=3)[0])]
    if DATA.is_dir():
        names = ("cmu/131_01.bvh", "bandai-namco/dataset-2_walk-turn-left_normal_001.bvh")
        out += [(p, _read(DATA / p)) for p in names]
    return out


@pytest.mark.parametrize("name,m", _clip_and_variant(), ids=lambda x: x if isinstance(x, str) else "")
@pytest.mark.parametrize("rotation", ["euler", "expmap"])
def test_blend_with_a_shifted_flipped_copy_gives_the_clip_back(name, m, rotation):
    rng = np.random.default_rng(7)
    b = _shift_and_flip(m, rng)
    assert _max_rotation_error(m, b) < 1e-9  # same motion, other numbers
    opts = UnrollOptions(channels="all", rotation=rotation)
    ca, cb = unroll_pair(m, b, opts)
    assert ca.labels == cb.labels
    # Lifted B lies on A's branches: numbers equal A's.
    assert np.max(np.abs(cb.values - ca.values)) < 1e-9
    blend = replace(ca, values=0.5 * (ca.values + cb.values), heading_rad=0.5 * (ca.heading_rad + cb.heading_rad))
    out = roll(blend, m)
    assert _max_rotation_error(out, m.with_values(m.values[ca.first_frame:])) < 1e-9
    # Without the lift, the same blend is a different motion.
    if rotation == "euler":
        cb_raw = unroll(b, opts, joints=ca.joints)
        naive = replace(ca, values=0.5 * (ca.values + cb_raw.values))
        assert _max_rotation_error(roll(naive, m), m.with_values(m.values[ca.first_frame:])) > 0.5


def test_lift_rolls_to_b_rotations():
    a = _synth(fps=30.0, n_steps=3)[0]
    b = _synth(fps=30.0, n_steps=3, heading_deg=170.0, cadence=95.0)[0]
    ca, cb = unroll_pair(a, b)
    cb0 = unroll(b, joints=ca.joints)
    assert _max_rotation_error(roll(cb, b), b) < 1e-9
    assert _max_rotation_error(roll(cb0, b), b) == 0.0
    # A lift changes B's first frame only towards A: never farther than before, per joint.
    for j in ca.joints:
        cols = ca.joint_columns(j)
        assert np.linalg.norm(cb.values[0, cols] - ca.values[0, cols]) <= np.linalg.norm(
            cb0.values[0, cols] - ca.values[0, cols]) + 1e-12


def test_lift_refuses_different_columns():
    a = _synth(fps=30.0, n_steps=2)[0]
    ca = unroll(a, UnrollOptions(channels="all"))
    cb = unroll(a, UnrollOptions(channels="lower_body"))
    with pytest.raises(IncompatibleClips, match="column"):
        lift(cb, ca)


def test_common_channel_set_is_the_union_of_moving_joints():
    a = _synth(fps=30.0, n_steps=2, arm_swing=0.0)[0]
    b = _synth(fps=30.0, n_steps=2, arm_swing=25.0)[0]
    ja, jb = unroll(a).joints, unroll(b).joints
    ca, cb = unroll_pair(a, b)
    assert set(ja) < set(jb)  # B's arms swing, A's do not (so A alone leaves them out)
    assert ca.joints == cb.joints == sorted(set(ja) | set(jb))


@needs_data
def test_mismatched_skeletons_give_a_clear_error():
    a = _read(DATA / "cmu" / "131_01.bvh")
    b = _read(DATA / "bandai-namco" / "dataset-1_walk_normal_001.bvh")
    with pytest.raises(IncompatibleClips, match=r"131_01.bvh and .*walk_normal_001.bvh cannot be matched: joint count"):
        check_compatible(a, b)
    with pytest.raises(ValueError):
        unroll_pair(a, b)


def test_first_difference_is_named():
    m = _synth(fps=30.0, n_steps=2)[0]
    sk = m.skeleton
    joints = list(sk.joints)
    k = sk.index("LeftLeg")
    joints[k] = Joint("LeftKnee", joints[k].parent, joints[k].offset, joints[k].channels)
    other = Motion(Skeleton(tuple(joints)), m.values, m.frame_time_s)
    with pytest.raises(IncompatibleClips, match=re.escape("'LeftLeg' vs 'LeftKnee'")):
        check_compatible(m, other)
    joints[k] = Joint("LeftLeg", joints[k].parent, joints[k].offset, ("Xrotation", "Zrotation", "Yrotation"))
    other = Motion(Skeleton(tuple(joints)), m.values, m.frame_time_s)
    with pytest.raises(IncompatibleClips, match="joint 'LeftLeg': channels"):
        unroll_pair(m, other)
    with pytest.raises(IncompatibleClips):
        roll(unroll(m), other)


# ---------------------------------------------------------------------------------------------------------------
# Translation tracks, locomotion, heading


def _readme_travel() -> dict[str, float]:
    out = {}
    text = (DATA / "bandai-namco" / "README.md").read_text()
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 7 and cells[0].endswith(".bvh"):
            out[cells[0]] = float(cells[6])
    return out


@needs_data
def test_bandai_locomotion_joint_is_hips_and_carries_the_travel():
    travel = _readme_travel()
    assert len(travel) == 10
    for name, dist in travel.items():
        m = _read(DATA / "bandai-namco" / name)
        c = unroll(m)
        sk = m.skeleton
        assert sk.joints[c.locomotion_joint].name == "Hips", name
        loc = c.locomotion_positions
        assert abs(np.hypot(*(loc[-1] - loc[0])[[0, 2]]) - dist) < 0.1, name
        labels = [t.label for t in c.translation_columns]
        assert {"Hips.Xposition", "Hips.Zposition"} <= set(labels), name
        # The tracks are in file units, unchanged; static joints' position channels are not tracks.
        tx = c.translations[:, labels.index("Hips.Xposition")]
        assert np.array_equal(tx, m.values[:, sk.channel_index(sk.index("Hips"), "Xposition")])
        assert not any(t.name.startswith(("Spine", "UpperLeg")) for t in c.translation_columns)
        root_tracks = [t for t in c.translation_columns if t.name == "joint_Root"]
        if name == "dataset-1_walk_normal_002.bvh":
            # This short clip moves joint_Root along Z (157.6) and Hips only a little: Hips is still the
            # locomotion joint, its world path carries the travel, and joint_Root's track is kept.
            assert [t.channel for t in root_tracks] == ["Zposition"]
        else:
            assert not root_tracks
            h = c.translations[:, [labels.index("Hips.Xposition"), labels.index("Hips.Zposition")]]
            assert abs(np.linalg.norm(h[-1] - h[0]) - dist) < 0.1, name


def test_heading_split_follows_the_generator():
    # The generator's pelvis never yaws relative to its heading: h(t) = heading + turn_rate * X / step length.
    m, truth = _synth(fps=30.0, n_steps=6, turn_rate_deg_per_step=12.0, heading_deg=-100.0, arm_swing=0.0)
    c = unroll(m, UnrollOptions(channels="all"))
    assert m.skeleton.joints[c.heading_joint].name == "Hips"
    h = np.rad2deg(c.heading_rad)
    # The generator's own heading: where its root rotation takes the rest facing (+Z), from the raw channels.
    R_root = Rotation.from_euler("ZXY", m.values[:, 3:6], degrees=True).as_matrix()
    fwd = R_root[:, :, 2]
    true_h = np.rad2deg(np.unwrap(np.arctan2(fwd[:, 0], fwd[:, 2])))
    assert abs(h[0] - -100.0) < 0.5
    # The facing heading is smoothed over about half a second (local quadratic regression), so it lags a little
    # where the generator's turn rate changes fastest (the speed ramps); 1.5 degrees bounds that.
    assert np.max(np.abs(h - true_h)) < 1.5
    assert np.median(np.abs(h - true_h)) < 0.5
    assert h[-1] - h[0] > 45  # it really turns
    # R_local keeps the pelvic list but no heading: its yaw (Y, the last ZXY angle) stays small.
    cols = c.joint_columns(c.heading_joint)
    assert np.max(np.abs(np.rad2deg(c.values[:, cols[2]]))) < 3.0
    # Raw yaw does turn: the heading really was removed.
    raw_yaw = m.values[:, 5]
    assert np.ptp(raw_yaw) > 60


def test_heading_off_and_no_knees_warn():
    m = _synth(fps=30.0, n_steps=2)[0]
    c = unroll(m, UnrollOptions(heading="off"))
    assert c.heading_joint == -1 and not np.any(c.heading_rad)
    sk = m.skeleton
    renamed = Skeleton(tuple(replace(j, name=f"bone{i}", original_name=f"bone{i}") for i, j in enumerate(sk.joints)))
    other = Motion(renamed, m.values, m.frame_time_s, source="renamed")
    with pytest.warns(UnrollWarning, match="no root heading split"):
        c2 = unroll(other, UnrollOptions(channels="all"))
    assert np.array_equal(roll(c2, other).values, other.values)
    c3 = unroll(other, UnrollOptions(channels="all", heading="travel"))
    assert c3.heading_joint == 0
    moved = replace(c3, heading_rad=c3.heading_rad + 2 * np.pi)
    assert _max_rotation_error(roll(moved, other), other) < 1e-9


# ---------------------------------------------------------------------------------------------------------------
# Presets, T-pose, smoothing, weights, energy shares


@needs_data
def test_body_preset_drops_fingers_thumbs_hand_and_toe_ends():
    names = lambda m, js: {m.skeleton.joints[j].name for j in js}  # noqa: E731
    cmu = _read(DATA / "cmu" / "131_01.bvh")
    body = names(cmu, body_joints(cmu.skeleton))
    assert {"LFingers", "LThumb", "RThumb", "lhand", "rhand", "LeftToe", "RightToe"}.isdisjoint(body)
    assert {"Hips", "LeftKnee", "LeftAnkle", "LeftWrist", "Head"} <= body
    assert "RThumb" not in names(cmu, unroll(cmu).joints)
    mix = _read(DATA / "edge-cases" / "test_freebvh.bvh")
    mb = names(mix, body_joints(mix.skeleton))
    assert not any(re.search("Thumb|Index|Middle|Ring|Pinky", n) for n in mb)
    assert "mixamorig:LeftHand" not in mb and "mixamorig:LeftForeArm" in mb
    bandai = _read(DATA / "bandai-namco" / "dataset-1_walk_normal_001.bvh")
    bb = names(bandai, body_joints(bandai.skeleton))
    assert {"Hand_L", "Toes_L", "Hand_R", "Toes_R"}.isdisjoint(bb) and "Foot_L" in bb
    lower = names(cmu, preset_joints(cmu, UnrollOptions(channels="lower_body")))
    assert lower == {"Hips", "LHipJoint", "LeftHip", "LeftKnee", "LeftAnkle", "RHipJoint", "RightHip",
                     "RightKnee", "RightAnkle"}


def test_tpose_auto_drop_keep():
    m = _synth(fps=30.0, n_steps=2, tpose_frame=True)[0]
    with pytest.warns(UnrollWarning, match="T-pose"):
        c = unroll(m)
    assert c.first_frame == 1 and c.n_frames == m.n_frames - 1
    assert np.array_equal(roll(c, m).values, m.values[1:])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        kept = unroll(m, UnrollOptions(tpose="keep"))
        plain = unroll(_synth(fps=30.0, n_steps=2)[0])  # no T-pose: nothing dropped, no warning
    assert kept.first_frame == 0 and kept.n_frames == m.n_frames
    assert plain.first_frame == 0
    assert unroll(m, UnrollOptions(tpose="drop")).first_frame == 1


def test_smoothing_touches_the_matching_curve_only():
    m = _synth(fps=120.0, n_steps=3, jitter_deg=1.0)[0]
    plain = unroll(m)
    sm = unroll(m, UnrollOptions(smooth_hz=4.0))
    assert np.array_equal(plain.values, sm.values)
    assert np.array_equal(roll(sm, m).values, m.values)
    # High-frequency jitter is removed from the matching curve...
    rough = np.abs(np.diff(plain.matching_values, 2, axis=0)).mean()
    smooth = np.abs(np.diff(sm.matching_values, 2, axis=0)).mean()
    assert smooth < 0.2 * rough
    # ...with zero phase: a slow sinusoid comes through in place.
    t = np.arange(600) / 120.0
    fake = replace(plain, values=np.sin(2 * np.pi * 0.5 * t)[:, None])
    from pipeline.unroll.curve import smooth_matching

    out = smooth_matching(fake.values, 1 / 120.0, 4.0, None)[:, 0]
    assert np.argmax(out[:240]) == np.argmax(fake.values[:240, 0])
    with pytest.raises(ValueError, match="Nyquist"):
        unroll(m, UnrollOptions(smooth_hz=80.0))


def test_weights_scale_the_matching_columns():
    m = _synth(fps=30.0, n_steps=2)[0]
    c = unroll(m, UnrollOptions(weights={"Left*": 2.0}))
    for i, col in enumerate(c.columns):
        w = 2.0 if col.name.startswith("Left") else 1.0
        assert c.weights[i] == w
        assert np.array_equal(c.matching_values[:, i], c.values[:, i] * w)


def test_energy_shares_match_the_srv():
    from pipeline.elastic.srv import srv

    m = _synth(fps=30.0, n_steps=3)[0]
    c = unroll(m)
    shares = joint_energy_shares(c)
    assert abs(sum(shares.values()) - 1.0) < 1e-12
    q = srv(c.matching_values)
    h = 1.0 / (c.n_frames - 1)
    total = h * np.sum(q**2)
    for name, s in shares.items():
        cols = [i for i, col in enumerate(c.columns) if col.name == name]
        assert abs(h * np.sum(q[:, cols] ** 2) / total - s) < 1e-9
    # Legs dominate a walk with small upper-body motion.
    legs = sum(v for k, v in shares.items() if "Leg" in k or "UpLeg" in k)
    assert legs > 0.5


def test_still_curve_and_one_frame():
    m = _synth(fps=30.0, n_steps=2)[0]
    still = m.with_values(np.repeat(m.values[:1], 5, axis=0))
    c = unroll(still)
    assert c.d == 0 and joint_energy_shares(c) == {}
    assert np.array_equal(roll(c, still).values, still.values)
    one = unroll(m.with_values(m.values[:1]), UnrollOptions(channels="all", tpose="keep"))
    assert isinstance(one, JointCurve) and one.n_frames == 1


def test_locomotion_joint_override_errors_name_the_key_and_the_joints():
    from pipeline.body.semantics import locomotion_joint
    from pipeline.synth.gait import GaitParams, generate

    m = generate(GaitParams(n_steps=2, fps=30.0, start_frames=2, stop_frames=2))[0]
    with pytest.raises(ValueError, match=r"unroll.locomotion_joint 'Nope' is not a joint .*joints: Hips, "):
        locomotion_joint(m, "Nope")
    with pytest.raises(ValueError, match="has no position channels"):
        locomotion_joint(m, "LeftFoot")
    assert m.skeleton.joints[locomotion_joint(m, "Hips")].name == "Hips"
