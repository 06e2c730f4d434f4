"""The generator's feet (pipeline/synth/gait.py, "Feet"): a heel rise is a rotation of the foot about its planted toe
joint, checked by forward kinematics of the generated channels; the truth's contacts say which joint is planted
when; an untouched generator walk needs no contact correction; the knee-crossing truth (closed form from the
model) agrees with the forward kinematics of a written file."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from fk_reference import joint_names, knee_difference

from pipeline.body.kinematics import forward_kinematics
from pipeline.contacts.apply import preserve_retime
from pipeline.io.bvh import read_bvh
from pipeline.synth.gait import HEEL_PITCH_DEG, GaitParams, generate, write_clip

CASES = {
    "plain_30": GaitParams(n_steps=6, fps=30.0),
    "plain_60": GaitParams(n_steps=6, fps=60.0),
    "plain_120": GaitParams(n_steps=6, fps=120.0),
    "limp_turn_scaled": GaitParams(n_steps=6, fps=60.0, limp=0.7, limp_side="right", turn_rate_deg_per_step=15.0,
                                   heading_deg=30.0, scale=1.1, tpose_frame=True),
    "obstacle_turn_step": GaitParams(n_steps=6, fps=60.0, obstacle_step=2, turn_step=3, turn_deg=60.0),
    "jump": GaitParams(n_steps=6, fps=60.0, jump_step=3),
    "spot_turn": GaitParams(n_steps=6, fps=60.0, spot_turn_step=3),
}
SIDES = (("left", "Left"), ("right", "Right"))


@pytest.fixture(scope="module")
def clips() -> dict:
    out = {}
    for name, prm in CASES.items():
        m, truth = generate(prm)
        out[name] = (m, truth, forward_kinematics(m).positions)
    return out


def _frames(iv: list[float], n: int) -> np.ndarray:
    return np.arange(max(int(np.ceil(iv[0])), 0), min(int(np.floor(iv[1])), n - 1) + 1)


@pytest.mark.parametrize("name", list(CASES))
def test_the_toe_joint_stays_where_it_was_planted_through_a_stance(clips, name) -> None:
    """FK of the generated motion: through every ``foot_contacts`` interval the toe joint moves < 0.1 mm and stands
    on the ground (the old level-foot heel rise lifted it 8.7 cm)."""
    m, truth, P = clips[name]
    sk = m.skeleton
    first = 1 if truth["tpose_frame"] else 0
    for side, pre in SIDES:
        toe = P[:, sk.index(f"{pre}ToeBase")]
        for iv in truth["foot_contacts"][side]:
            f = _frames(iv, m.n_frames)
            f = f[f >= first]
            if len(f) < 2:
                continue
            assert np.linalg.norm(toe[f] - toe[f[0]], axis=1).max() < 0.01, (side, iv)
            assert np.abs(toe[f, 1]).max() < 1e-9, (side, iv)


@pytest.mark.parametrize("name", list(CASES))
def test_the_ankle_rises_only_about_the_toe(clips, name) -> None:
    """The foot is rigid (the ankle's distance to the toe joint is constant on every frame); the ankle is planted
    over ``ankle_contacts`` (< 0.1 mm) and rises about the toe after it: by toe-off it stands
    ``ANKLE_H cos B + TOE_FWD sin B - ANKLE_H`` higher (B the heel-rise pitch), where there is a heel rise."""
    m, truth, P = clips[name]
    sk = m.skeleton
    s = m.metadata["synth"]["scale"]
    first = 1 if truth["tpose_frame"] else 0
    b = np.radians(HEEL_PITCH_DEG)
    rise = s * (7.0 * np.cos(b) + 13.0 * np.sin(b) - 7.0)
    n_rises = 0
    for side, pre in SIDES:
        ankle, toe = P[:, sk.index(f"{pre}Foot")], P[:, sk.index(f"{pre}ToeBase")]
        dist = np.linalg.norm(ankle[first:] - toe[first:], axis=1)
        assert np.ptp(dist) < 1e-9 and dist[0] == pytest.approx(s * np.hypot(7.0, 13.0), rel=1e-12)
        ivs, ankle_ivs = truth["foot_contacts"][side], truth["ankle_contacts"][side]
        assert len(ivs) == len(ankle_ivs)
        for iv, aiv in zip(ivs, ankle_ivs, strict=True):
            assert aiv[0] == iv[0] and iv[0] <= aiv[1] <= iv[1]
            f = _frames(aiv, m.n_frames)
            f = f[f >= first]
            if len(f) >= 2:
                assert np.linalg.norm(ankle[f] - ankle[f[0]], axis=1).max() < 0.01, (side, aiv)
            if aiv[1] < iv[1]:  # a heel rise: the ankle lifts steadily up to toe-off (the exact pitch: below)
                n_rises += 1
                f = np.arange(int(np.floor(aiv[1])), int(np.floor(iv[1])) + 1)
                assert np.all(np.diff(ankle[f, 1]) >= 0.0), (side, iv)
                assert ankle[f[-1], 1] - s * 7.0 > 0.5 * rise, (side, iv, ankle[f[-1], 1])
    assert n_rises >= 3


def test_the_heel_rise_reaches_its_pitch_at_toe_off() -> None:
    """The model at the exact toe-off phase: the foot's pitch is HEEL_PITCH_DEG, the ankle is on the circle about
    the planted toe, ``ANKLE_H cos B + TOE_FWD sin B`` above the ground and ``TOE_FWD cos B - ANKLE_H sin B``
    behind the toe."""
    from pipeline.synth.model import _Model

    m = _Model(GaitParams(n_steps=6, fps=60.0))
    b = np.radians(HEEL_PITCH_DEG)
    _, p0, _, _, heel = m.swings[1][1]  # the right foot's second swing, after a heel rise
    ankle, h, pitch = m.foot(1, np.array([p0 - 1e-12, p0]))
    assert heel == pytest.approx(b) and pitch[1] == pytest.approx(b, abs=1e-12)
    plant, hp = m.plants[1][1]
    fwd = np.array([np.sin(hp), np.cos(hp)])
    toe = plant + 13.0 * fwd
    assert ankle[1, 1] == pytest.approx(7.0 * np.cos(b) + 13.0 * np.sin(b), abs=1e-9)
    assert (toe - ankle[1, [0, 2]]) @ fwd == pytest.approx(13.0 * np.cos(b) - 7.0 * np.sin(b), abs=1e-9)


@pytest.mark.parametrize("fps", [30.0, 60.0, 120.0])
def test_an_untouched_generator_walk_needs_no_contact_correction(fps) -> None:
    """preserve_retime of a generator walk with its own contacts and the identity warp moves no joint more than
    5 mm and lowers the pelvis less than 5 mm (the level-foot heel rise made it pull the lifted toe back down:
    knees 12 cm, pelvis 7 cm)."""
    m, _ = generate(GaitParams(fps=fps, n_steps=6))
    out, _ = preserve_retime(copy.deepcopy(m), m, np.arange(m.n_frames, dtype=float))
    P0, P1 = forward_kinematics(m).positions, forward_kinematics(out).positions
    assert np.linalg.norm(P1 - P0, axis=-1).max() < 0.5
    hips = m.skeleton.index("Hips")
    assert (P0[:, hips, 1] - P1[:, hips, 1]).max() < 0.5


@pytest.mark.parametrize("kw", [dict(), dict(limp=0.7, limp_side="left"), dict(turn_rate_deg_per_step=15.0),
                                dict(obstacle_step=2)])
def test_knee_crossing_truth_matches_fk_of_a_written_file_to_a_microsecond(tmp_path, kw) -> None:
    """The closed form ``f = L_thigh (sin phi_L - sin phi_R)`` is the FK knee difference on every frame (the IK
    targets the heel-rise ankle; the derivation does not depend on it), and the truth's crossings (roots of the
    closed form) are the FK crossings of the written file to < 1e-6 s: written at 1920 fps (the standing time
    kept) with 8 decimals, the zero of ``f`` located by linear interpolation between two frames (error about
    ``dt^2 f'' / (8 f')`` ~ 1e-7 s)."""
    from pipeline.synth.model import _Model

    prm = GaitParams(n_steps=4, fps=1920.0, start_frames=480, stop_frames=240, **kw)
    m, truth = generate(prm)
    path, _ = write_clip(tmp_path / "walk.bvh", m, truth, precision=8)
    mf = read_bvh(path)
    P = forward_kinematics(mf).positions
    f = knee_difference(P, joint_names(mf))  # of the package's FK, cm
    model = _Model(prm)
    closed = model.L1 * model.knee_difference(np.arange(m.n_frames) * m.frame_time_s)
    assert np.abs(f - closed).max() < 1e-6  # 8 decimals of a degree on 44 cm: ~1e-8 cm per channel (7e-9 cm)
    assert np.abs(forward_kinematics(m).positions - P).max() < 1e-5
    i = np.nonzero((f[:-1] < 0) & (f[1:] >= 0))[0]
    i = i[(i > 10) & (i < len(f) - 10)]
    found = (i + f[i] / (f[i] - f[i + 1])) * m.frame_time_s
    expected = np.array(truth["knee_crossings_s"])
    assert len(expected) == 2 and len(found) == len(expected), (found, expected)
    np.testing.assert_allclose(found, expected, rtol=0, atol=1e-6)  # 1.3e-7 .. 2.0e-7 s


@pytest.mark.parametrize("kw", [dict(), dict(limp=0.7), dict(turn_rate_deg_per_step=15.0), dict(obstacle_step=2),
                                dict(jump_step=3), dict(spot_turn_step=2, spot_turn_deg=-150.0)])
def test_the_ankle_keeps_moving_forward_as_the_foot_comes_level_in_a_swing(kw) -> None:
    """Bringing the pitched foot level moves the ankle back relative to the toe; easing the pitch out over
    SWING_BLEND of the swing keeps that slower than the toe's own forward motion, so the ankle never moves
    backwards along the foot's heading (a trailing leg would be stretched and the hips pulled down)."""
    from pipeline.synth.model import _Model

    md = _Model(GaitParams(n_steps=6, **kw))
    n = 0
    for f in (0, 1):
        for i, (_, p0, p1, _, heel) in enumerate(md.swings[f]):
            if heel == 0.0 or i == 0:  # no heel rise before the clip's first swing
                continue
            n += 1
            q = np.linspace(p0, p1, 4001)
            ankle, h, pitch = md.foot(f, q)
            assert pitch[0] == pytest.approx(heel) and pitch[-1] == 0.0
            fwd = np.stack([np.sin(h[1:]), np.cos(h[1:])], axis=-1)
            assert np.einsum("ni,ni->n", np.diff(ankle[:, [0, 2]], axis=0), fwd).min() > -1e-9
    assert n >= 3
