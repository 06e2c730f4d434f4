"""Tests of pipeline.body.kinematics against independent computations (scipy, hand-worked FK, bvhio)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from shared_data import DATA, needs_data

from pipeline.body.kinematics import (
    EULER_ORDERS,
    end_site_positions,
    euler_to_matrix,
    euler_to_quat_wxyz,
    forward_kinematics,
    local_quats_wxyz,
    local_rotations,
    local_translations,
    matrix_from_quat_wxyz,
    matrix_from_quat_xyzw,
    matrix_to_euler,
    quat_wxyz_from_matrix,
    quat_xyzw_from_matrix,
    rotation_angle_between,
    skeleton_height,
    slerp_wxyz,
)
from pipeline.body.motion import EndSite, Joint, Motion, Skeleton


def _angles(rng: np.random.Generator, n: int, k: int = 3) -> np.ndarray:
    return rng.uniform(-180.0, 180.0, size=(n, k))


# ---------------------------------------------------------------------------------------------------------------
# Euler <-> matrix


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_euler_to_matrix_matches_scipy(order: str) -> None:
    rng = np.random.default_rng(1)
    a = _angles(rng, 500)
    expected = Rotation.from_euler(order, a, degrees=True).as_matrix()
    got = euler_to_matrix(a, order)
    assert got.shape == (500, 3, 3)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("order", ["", "X", "Y", "Z", "XY", "ZX", "YZ", "ZY"])
def test_fewer_than_three_axes_match_scipy(order: str) -> None:
    rng = np.random.default_rng(2)
    a = _angles(rng, 50, len(order))
    got = euler_to_matrix(a, order)
    if order == "":
        expected = np.broadcast_to(np.eye(3), (50, 3, 3))
    else:
        expected = Rotation.from_euler(order, a, degrees=True).as_matrix()
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("order", ["ZXY", "XZ", "Y", "", "ZZX"])
def test_euler_to_matrix_of_one_rotation_and_of_nested_batches(order: str) -> None:
    """A single angle triple (shape (k,)) and a (frames, joints, k) batch give the per-rotation matrices."""
    rng = np.random.default_rng(3)
    a = _angles(rng, 24, len(order)).reshape(4, 6, len(order))
    batch = euler_to_matrix(a, order)
    assert batch.shape == (4, 6, 3, 3)
    for f, j in ((0, 0), (3, 5), (2, 1)):
        one = euler_to_matrix(a[f, j], order)
        assert one.shape == (3, 3)
        expected = np.eye(3)
        for n, axis in enumerate(order):  # the product R_c1(a1) R_c2(a2) ... of single-axis scipy rotations
            expected = expected @ Rotation.from_euler(axis, a[f, j, n], degrees=True).as_matrix()
        np.testing.assert_allclose(one, expected, rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch[f, j], expected, rtol=0, atol=1e-12)


def _canonical_wxyz_from_scipy(rot: Rotation) -> np.ndarray:
    q = np.roll(rot.as_quat(), 1, axis=-1)  # scipy: x, y, z, w
    return np.where(q[..., :1] < 0, -q, q)


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_euler_to_quat_matches_scipy(order: str) -> None:
    rng = np.random.default_rng(4)
    a = rng.uniform(-400.0, 400.0, size=(300, 3))  # beyond +-180: the half angles cross pi
    got = euler_to_quat_wxyz(a, order)
    assert got.shape == (300, 4)
    assert np.all(got[:, 0] >= 0.0)
    np.testing.assert_allclose(got, _canonical_wxyz_from_scipy(Rotation.from_euler(order, a, degrees=True)),
                               rtol=0, atol=1e-12)  # fmt: skip


@pytest.mark.parametrize("order", ["", "X", "ZY", "ZZX", "XYX"])
def test_euler_to_quat_of_partial_and_repeated_axes_is_the_product(order: str) -> None:
    """Fewer axes, repeated axes, a single triple and a nested batch: the product of single-axis rotations."""
    rng = np.random.default_rng(5)
    a = _angles(rng, 24, len(order)).reshape(4, 6, len(order))
    batch = euler_to_quat_wxyz(a, order)
    assert batch.shape == (4, 6, 4)
    for f, j in ((0, 0), (3, 5), (2, 1)):
        expected = Rotation.identity()
        for n, axis in enumerate(order):
            expected = expected * Rotation.from_euler(axis, a[f, j, n], degrees=True)
        np.testing.assert_allclose(euler_to_quat_wxyz(a[f, j], order), _canonical_wxyz_from_scipy(expected),
                                   rtol=0, atol=1e-12)  # fmt: skip
        np.testing.assert_allclose(batch[f, j], _canonical_wxyz_from_scipy(expected), rtol=0, atol=1e-12)


def test_local_quats_are_the_local_rotations() -> None:
    m = _chain()
    q = local_quats_wxyz(m)
    assert q.shape == (m.n_frames, len(m.skeleton), 4)
    np.testing.assert_allclose(matrix_from_quat_wxyz(q), local_rotations(m), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(q[:, 2], [[1.0, 0.0, 0.0, 0.0]] * 2)  # B has no rotation channels


def test_euler_to_matrix_lists_channels_left_to_right() -> None:
    # Hand check of the product order: Rz(90) Rx(90) sends e_y to Rz(90) e_z = e_z, and e_z to Rz(90)(-e_y) = e_x.
    R = euler_to_matrix(np.array([[90.0, 90.0]]), "ZX")[0]
    np.testing.assert_allclose(R @ [0, 1, 0], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(R @ [0, 0, 1], [1, 0, 0], atol=1e-15)


def test_euler_to_matrix_does_not_modify_input() -> None:
    a = np.array([[10.0, 20.0, 30.0]])
    before = a.copy()
    euler_to_matrix(a, "ZXY")
    np.testing.assert_array_equal(a, before)


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_matrix_to_euler_inverts_away_from_lock(order: str) -> None:
    rng = np.random.default_rng(3)
    a = _angles(rng, 500)
    a[:, 1] = rng.uniform(-85.0, 85.0, size=500)  # principal branch of the middle angle, away from lock
    back = matrix_to_euler(euler_to_matrix(a, order), order)
    np.testing.assert_allclose(back, a, rtol=0, atol=1e-9)
    # and agrees with scipy's own decomposition (an independent inverse)
    np.testing.assert_allclose(back, Rotation.from_euler(order, a, degrees=True).as_euler(order, degrees=True),
                               atol=1e-9)


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_matrix_to_euler_at_gimbal_lock_reproduces_rotation(order: str) -> None:
    rng = np.random.default_rng(4)
    a = _angles(rng, 20)
    a[:10, 1] = 90.0
    a[10:, 1] = -90.0
    R = euler_to_matrix(a, order)
    back = matrix_to_euler(R, order)
    assert np.all(np.abs(back) <= 180.0)
    np.testing.assert_allclose(euler_to_matrix(back, order), R, atol=1e-9)


def test_matrix_to_euler_principal_ranges() -> None:
    R = Rotation.random(1000, random_state=5).as_matrix()
    for order in EULER_ORDERS:
        e = matrix_to_euler(R, order)
        assert np.all(e[:, 1] >= -90.0) and np.all(e[:, 1] <= 90.0)
        assert np.all(e[:, [0, 2]] > -180.0) and np.all(e[:, [0, 2]] <= 180.0)
        np.testing.assert_allclose(euler_to_matrix(e, order), R, atol=1e-12)


# ---------------------------------------------------------------------------------------------------------------
# Quaternions, slerp, angles


def test_quaternion_round_trips_and_sign() -> None:
    rot = Rotation.random(2000, random_state=6)
    R = rot.as_matrix()
    q = quat_wxyz_from_matrix(R)
    assert q.shape == (2000, 4)
    assert np.all(q[:, 0] >= 0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(matrix_from_quat_wxyz(q), R, atol=1e-14)
    # scipy's scalar-last quaternion, with the same canonical sign, is an independent reference
    ref = rot.as_quat()
    ref *= np.where(ref[:, 3:] < 0, -1.0, 1.0)
    np.testing.assert_allclose(quat_xyzw_from_matrix(R), ref, atol=1e-14)
    np.testing.assert_allclose(q, np.roll(ref, 1, axis=1), atol=1e-14)
    np.testing.assert_allclose(matrix_from_quat_xyzw(ref), R, atol=1e-14)


def test_quaternion_of_half_turns_is_well_conditioned() -> None:
    # 180-degree rotations (w = 0) are where the trace formula fails; Shepperd's branch must handle them.
    axes = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [0, -1, 1], [1, 1, 1]], dtype=float)
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    R = Rotation.from_rotvec(np.pi * axes).as_matrix()
    q = quat_wxyz_from_matrix(R)
    np.testing.assert_allclose(matrix_from_quat_wxyz(q), R, atol=1e-14)
    np.testing.assert_allclose(np.abs(q[:, 1:]), np.abs(axes), atol=1e-14)


def test_slerp_matches_scipy_and_takes_shortest_path() -> None:
    from scipy.spatial.transform import Slerp

    rot = Rotation.random(2, random_state=7)
    t = np.linspace(0.0, 1.0, 11)
    expected = Slerp([0.0, 1.0], rot)(t).as_matrix()
    q = quat_wxyz_from_matrix(rot.as_matrix())
    # negate q1: the same rotation, so shortest-path slerp must give the same result
    got = slerp_wxyz(q[0][None], -q[1][None], t)
    np.testing.assert_allclose(matrix_from_quat_wxyz(got), expected, atol=1e-12)
    # vectorised over pairs
    qa = quat_wxyz_from_matrix(Rotation.random(30, random_state=8).as_matrix())
    qb = quat_wxyz_from_matrix(Rotation.random(30, random_state=9).as_matrix())
    mid = slerp_wxyz(qa, qb, 0.5)
    ang_a = rotation_angle_between(matrix_from_quat_wxyz(qa), matrix_from_quat_wxyz(mid))
    ang_b = rotation_angle_between(matrix_from_quat_wxyz(mid), matrix_from_quat_wxyz(qb))
    np.testing.assert_allclose(ang_a, ang_b, atol=1e-12)
    # identical inputs: no 0/0
    np.testing.assert_allclose(slerp_wxyz(qa, qa, 0.3), qa, atol=1e-15)


def test_rotation_angle_between_matches_scipy_magnitude() -> None:
    a = Rotation.random(500, random_state=10)
    b = Rotation.random(500, random_state=11)
    expected = (a.inv() * b).magnitude()
    np.testing.assert_allclose(rotation_angle_between(a.as_matrix(), b.as_matrix()), expected, atol=1e-12)
    # tiny angles keep relative precision (arccos of the trace would give ~1e-8 noise)
    small = Rotation.from_rotvec([[1e-9, 0, 0], [0, 3e-7, 4e-7]]).as_matrix()
    got = rotation_angle_between(np.eye(3), small)
    np.testing.assert_allclose(got, [1e-9, 5e-7], rtol=1e-6)


# ---------------------------------------------------------------------------------------------------------------
# Forward kinematics


def _chain() -> Motion:
    """Root (6 channels, ZXY) -> A (Yposition + Xrotation) -> B (no channels) -> End Site."""
    joints = (
        Joint("root", -1, (100.0, 100.0, 100.0),
              ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")),
        Joint("A", 0, (0.0, 10.0, 7.0), ("Yposition", "Xrotation")),
        Joint("B", 1, (0.0, 0.0, 5.0), (), end_sites=(EndSite((0.0, 2.0, 0.0), "tip"),)),
    )
    values = np.array([
        # root pos, root Z X Y, A Ypos, A Xrot
        [1.0, 2.0, 3.0, 90.0, 0.0, 0.0, 10.0, 90.0],
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 4.0, 0.0],
    ])
    return Motion(Skeleton(joints), values, 1 / 30)


def test_fk_hand_built_chain() -> None:
    m = _chain()
    pose = forward_kinematics(m)
    assert pose.positions.shape == (2, 3, 3) and pose.rotations.shape == (2, 3, 3, 3)
    # Frame 0, worked by hand. root: position channels replace the offset -> (1, 2, 3); R_root = Rz(90).
    # A: local (0, 10, 7) (Yposition 10 replaces Y only) -> (1,2,3) + Rz(90)(0,10,7) = (1,2,3) + (-10,0,7).
    # B: R_A = Rz(90) Rx(90); Rx(90)(0,0,5) = (0,-5,0); Rz(90)(0,-5,0) = (5,0,0) -> (-4, 2, 10).
    # tip: Rx(90)(0,2,0) = (0,0,2); Rz(90)(0,0,2) = (0,0,2) -> (-4, 2, 12).
    np.testing.assert_allclose(pose.positions[0], [[1, 2, 3], [-9, 2, 10], [-4, 2, 10]], atol=1e-12)
    np.testing.assert_allclose(end_site_positions(m, pose)[0], [[-4, 2, 12]], atol=1e-12)
    # Frame 1: no rotation, root at origin, A's Y = 4: A = (0, 4, 7), B = (0, 4, 12), tip = (0, 6, 12).
    np.testing.assert_allclose(pose.positions[1], [[0, 0, 0], [0, 4, 7], [0, 4, 12]], atol=1e-12)
    np.testing.assert_allclose(end_site_positions(m)[1], [[0, 6, 12]], atol=1e-12)
    np.testing.assert_allclose(pose.rotations[0, 2] @ [0, 1, 0], [0, 0, 1], atol=1e-15)


def test_local_translations_replace_only_listed_components() -> None:
    t = local_translations(_chain())
    np.testing.assert_array_equal(t[0, 1], [0.0, 10.0, 7.0])
    np.testing.assert_array_equal(t[:, 2], [[0.0, 0.0, 5.0]] * 2)


def test_fk_does_not_modify_motion() -> None:
    m = _chain()
    before = m.values.copy()
    forward_kinematics(m)
    skeleton_height(m)
    np.testing.assert_array_equal(m.values, before)


def test_skeleton_height_of_chain() -> None:
    # frame 0: Y of joints and tip are 2, 2, 2, 2 -> height 0; rest pose (OFFSETs only): Y 100, 110, 110, 112
    # -> 12; with up Z, frame 0 spans 3..12.
    m = _chain()
    assert skeleton_height(m) == pytest.approx(0.0, abs=1e-12)
    assert skeleton_height(m, pose="rest") == pytest.approx(12.0)
    assert skeleton_height(m, up_axis="Z") == pytest.approx(9.0)


# ---------------------------------------------------------------------------------------------------------------
# Real clips against bvhio (an independent implementation; float32 inside, hence 1e-4 of the height)

REAL_CLIPS = [
    "cmu/131_01.bvh",
    "bandai-namco/dataset-1_walk_normal_002.bvh",
    "edge-cases/test_freebvh.bvh",
    "edge-cases/test_mocapbank.bvh",
]


@needs_data
@pytest.mark.parametrize("rel", REAL_CLIPS)
def test_fk_matches_bvhio_on_real_clips(rel: str) -> None:
    bvhio = pytest.importorskip("bvhio")
    from pipeline.io.bvh import read_bvh

    path = DATA / rel
    motion = read_bvh(path)
    pose = forward_kinematics(motion)
    height = skeleton_height(motion)
    assert height > 0
    root = bvhio.readAsHierarchy(str(path))
    layout = root.layout()
    names = [j.Name for j, _, _ in layout]
    assert len(names) == len(motion.skeleton)
    frames = np.unique(np.linspace(0, motion.n_frames - 1, 7).round().astype(int))
    worst = 0.0
    for f in frames:
        root.loadPose(int(f))
        ref = np.array([list(j.PositionWorld) for j, _, _ in layout], dtype=np.float64)
        worst = max(worst, float(np.abs(pose.positions[f] - ref).max()))
    assert worst <= 1e-4 * height, f"max deviation {worst} vs height {height}"
