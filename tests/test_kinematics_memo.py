"""kinematics_memo: inside the block each motion's kinematics are computed once, with results identical to (and
independent of) the unmemoised functions."""

from __future__ import annotations

import numpy as np

from pipeline.kinematics import forward_kinematics, kinematics_memo, local_rotations, pose_steps_deg
from pipeline.motion import Joint, Motion, Skeleton

_ZXY = ("Zrotation", "Xrotation", "Yrotation")


def _motion(seed: int = 0, frames: int = 50) -> Motion:
    joints = (
        Joint("Hips", -1, (0.0, 90.0, 0.0), ("Xposition", "Yposition", "Zposition", *_ZXY)),
        Joint("Knee", 0, (10.0, -40.0, 0.0), _ZXY),
        Joint("Foot", 1, (0.0, -40.0, 5.0), ("Xrotation",)),
    )
    sk = Skeleton(joints)
    rng = np.random.default_rng(seed)
    return Motion(sk, rng.uniform(-90.0, 90.0, size=(frames, sk.n_channels)), 1.0 / 120.0)


def test_memo_results_equal_plain_results_bitwise() -> None:
    m = _motion()
    plain_r, plain_p = local_rotations(m), forward_kinematics(m)
    with kinematics_memo():
        for _ in range(3):
            r, p = local_rotations(m), forward_kinematics(m)
            assert r.tobytes() == plain_r.tobytes()
            assert p.positions.tobytes() == plain_p.positions.tobytes()
            assert p.rotations.tobytes() == plain_p.rotations.tobytes()


def test_memo_hands_out_independent_copies() -> None:
    m = _motion()
    with kinematics_memo():
        first = forward_kinematics(m)
        expected = first.positions.copy()
        first.positions[:] = 0.0  # a caller editing its result must not change what the next caller gets
        first.rotations[:] = 0.0
        again = forward_kinematics(m)
        r = local_rotations(m)
        r[:] = 0.0
        assert np.array_equal(again.positions, expected)
        assert not np.all(local_rotations(m) == 0.0)


def test_memo_recomputes_after_in_place_edit_and_for_other_motions() -> None:
    m = _motion()
    other = _motion(seed=1)
    with kinematics_memo():
        before = forward_kinematics(m).positions
        m.values[:, 3] += 30.0  # in-place edit of the same array object
        after = forward_kinematics(m).positions
        assert not np.allclose(before, after)
        assert np.array_equal(after, forward_kinematics(_copy(m)).positions)
        assert np.allclose(forward_kinematics(other).positions, _plain_positions(other), atol=1e-9)


def test_memo_is_off_outside_the_block() -> None:
    m = _motion()
    with kinematics_memo():
        forward_kinematics(m)
    m.values[:, 4] -= 20.0
    assert np.allclose(forward_kinematics(m).positions, _plain_positions(m), atol=1e-9)


def _copy(m: Motion) -> Motion:
    return m.with_values(m.values.copy())


def _plain_positions(m: Motion) -> np.ndarray:
    """World positions by an independent chain product over the rows (no memo, no vectorisation over frames)."""
    from scipy.spatial.transform import Rotation

    sk = m.skeleton
    out = np.zeros((m.n_frames, len(sk), 3))
    for f in range(m.n_frames):
        Rw = [None] * len(sk)
        for jn, joint in enumerate(sk.joints):
            rot_cols = [sk.channel_index(jn, c) for c in joint.channels if c.endswith("rotation")]
            order = "".join(c[0] for c in joint.channels if c.endswith("rotation"))
            R = Rotation.from_euler(order, m.values[f, rot_cols], degrees=True).as_matrix()
            t = np.array(joint.offset, dtype=np.float64)
            for c in joint.channels:
                if c.endswith("position"):
                    t["XYZ".index(c[0])] = m.values[f, sk.channel_index(jn, c)]
            if joint.parent < 0:
                Rw[jn], out[f, jn] = R, t
            else:
                Rw[jn] = Rw[joint.parent] @ R
                out[f, jn] = out[f, joint.parent] + Rw[joint.parent] @ t
    return out


def test_pose_steps_are_memoised_copies_of_the_geodesic_step_sums(monkeypatch) -> None:
    from scipy.spatial.transform import Rotation

    import pipeline.kinematics as kin

    m = _motion(frames=20)
    plain = pose_steps_deg(m)
    # Independent: the angle of the relative rotation between consecutive frames, summed over joints.
    sk = m.skeleton
    expected = np.zeros(m.n_frames - 1)
    for jn, joint in enumerate(sk.joints):
        cols = [sk.channel_index(jn, c) for c in joint.channels if c.endswith("rotation")]
        order = "".join(c[0] for c in joint.channels if c.endswith("rotation"))
        r = Rotation.from_euler(order, m.values[:, cols], degrees=True)
        expected += np.rad2deg((r[:-1].inv() * r[1:]).magnitude())
    assert np.allclose(plain, expected, atol=1e-9)
    calls = []
    real = kin.rotation_angle_between
    monkeypatch.setattr(kin, "rotation_angle_between", lambda a, b: calls.append(1) or real(a, b))
    with kinematics_memo():
        first = pose_steps_deg(m)
        first[:] = -1.0  # a caller editing its result must not change what the next caller gets
        again = pose_steps_deg(m, local_rotations(m))
        assert again.tobytes() == plain.tobytes()
    assert len(calls) == 1  # computed once inside the block
    pose_steps_deg(m)
    assert len(calls) == 2  # and again outside it
