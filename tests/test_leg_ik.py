"""Two-bone leg IK (pipeline.leg_ik): reach, swivel plane, pelvis drop for unreachable goals."""

import numpy as np

from pipeline.leg_ik import pelvis_drop, two_bone_ik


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
