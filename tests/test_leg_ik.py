"""Two-bone leg IK (pipeline.body.leg_ik): reach, swivel plane, pelvis drop for unreachable goals."""

import numpy as np

from pipeline.body.leg_ik import knee_direction, pelvis_drop, two_bone_ik


def _leg(F=40, seed=0):
    rng = np.random.default_rng(seed)
    hip = rng.normal(0, 0.1, (F, 3))
    knee = hip + np.array([0.0, -0.45, 0.06])
    ankle = hip + np.array([0.0, -0.86, 0.0])
    goal = ankle + rng.normal(0, 0.02, (F, 3)) + np.array([0.0, 0.12, 0.0])
    return hip, knee, ankle, goal


def test_reaches_reachable_goals_and_keeps_lengths():
    hip, knee, ankle, goal = _leg()
    R1, R2, kn = two_bone_ik(hip, knee, ankle, goal)
    leg = np.linalg.norm(knee - hip, axis=1) + np.linalg.norm(ankle - knee, axis=1)
    reached = kn + np.einsum("fij,fj->fi", R2 @ R1, ankle - knee)
    assert np.all(np.linalg.norm(reached - goal, axis=1) < 1e-6 * leg)
    assert np.allclose(np.einsum("fij,fj->fi", R1, knee - hip) + hip, kn, atol=1e-12)


def test_keeps_the_swivel():
    hip, knee, ankle, goal = _leg(seed=1)
    _, _, kn = two_bone_ik(hip, knee, ankle, goal)

    def unit(v):
        return v / np.linalg.norm(v, axis=1)[:, None]

    ax0, ax1 = unit(ankle - hip), unit(goal - hip)
    p0 = (knee - hip) - np.sum((knee - hip) * ax0, 1)[:, None] * ax0
    p1 = (kn - hip) - np.sum((kn - hip) * ax1, 1)[:, None] * ax1
    # The knee points the same way around the leg axis (up to the axis' own turn: a few degrees here).
    assert np.min(np.sum(unit(p0) * unit(p1), 1)) > 0.99


def test_unreachable_goal_never_hyperextends_and_the_pelvis_drops():
    hip, knee, ankle, goal = _leg(F=5)
    goal = hip + np.array([0.0, -1.2, 0.0])  # beyond the 0.9 leg
    reach = np.linalg.norm(ankle - hip, axis=1)
    R1, R2, kn = two_bone_ik(hip, knee, ankle, goal, reach)
    reached = kn + np.einsum("fij,fj->fi", R2 @ R1, ankle - knee)
    assert np.all(np.linalg.norm(reached - hip, axis=1) <= reach + 1e-9)
    up = np.array([0.0, 1.0, 0.0])
    drop = pelvis_drop(hip[None], goal[None], reach[None], up)
    assert np.all(drop > 0.3)
    R1, R2, kn = two_bone_ik(hip - drop[:, None] * up, knee - drop[:, None] * up, ankle - drop[:, None] * up,
                             goal, reach)
    reached = kn + np.einsum("fij,fj->fi", R2 @ R1, ankle - knee)
    assert np.allclose(reached, goal, atol=1e-9)
    assert np.all(pelvis_drop(hip[None], (ankle + [0, 0.1, 0])[None], reach[None], up) == 0.0)


def _hinge_leg(bend_deg):
    """A leg whose knee is a hinge about the thigh's local z, bent forward (+x) by ``bend_deg`` per frame (negative:
    hyperextended); the thigh's world rotation is the identity, the thigh and shank 0.45 and 0.43 long."""
    F = len(bend_deg)
    hip = np.zeros((F, 3))
    knee = hip + [0.0, -0.45, 0.0]
    b = np.radians(bend_deg)
    ankle = knee + 0.43 * np.stack([-np.sin(b), -np.cos(b), np.zeros(F)], axis=1)  # a forward knee: ankle behind
    return hip, knee, ankle, np.broadcast_to(np.eye(3), (F, 3, 3))


def test_a_hyperextended_knee_lifted_bends_forward_without_a_flip():
    """A straight or hyperextended blended knee whose ankle is lifted bends the way the well-bent frames do, and
    the thigh does not turn about itself (the pop of issue 17 on Bandai normal_001 against dataset-2 normal_001)."""
    bend = np.array([40.0, 30.0, 20.0, 5.0, 0.3, -0.5, -3.0, -4.0, 0.5, 8.0, 20.0, 35.0])
    hip, knee, ankle, W = _hinge_leg(bend)
    goal = ankle + [0.0, 0.04, 0.0]
    swivel = knee_direction(hip, knee, ankle, W)
    R1, R2, kn = two_bone_ik(hip, knee, ankle, goal, swivel=swivel)
    reached = kn + np.einsum("fij,fj->fi", R2 @ R1, ankle - knee)
    assert np.allclose(reached, goal, atol=1e-9)
    assert np.all(kn[:, 0] > 1e-3)  # every knee ahead of the hip-ankle line: bent forward
    # The thigh's hinge axis (z) stays put: no half turn of the thigh about itself.
    assert np.all(R1[:, 2, 2] > 0.99)
    # Without the stable swivel the hyperextended frames bend backwards (the bug this guards against).
    _, _, kn_old = two_bone_ik(hip, knee, ankle, goal)
    assert np.any(kn_old[:, 0] < 0.0)


def test_knee_direction_keeps_the_blended_swivel_on_bent_frames():
    hip, knee, ankle, W = _hinge_leg(np.array([40.0, 30.0, 20.0, 5.0, -3.0]))
    sw = knee_direction(hip, knee, ankle, W)
    off = (knee - hip) - np.sum((knee - hip) * (ankle - hip), 1)[:, None] * (ankle - hip) / np.sum(
        (ankle - hip) ** 2, 1)[:, None]
    off /= np.linalg.norm(off, axis=1)[:, None]
    assert np.allclose(sw[:3], off[:3], atol=1e-12)
    assert np.allclose(sw[4], [1.0, 0.0, 0.0], atol=1e-9)  # hyperextended: the thigh's forward direction
    assert knee_direction(hip, knee, ankle, W, bent_deg=90.0) is None  # no well-bent frame: the blended offsets
