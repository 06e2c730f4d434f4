"""End to end (issue 5): retime recovers a known warp, tau = 0 / 1 give the inputs, every output re-parses as BVH
and re-opens in usd-core (UsdSkel joint positions = our forward kinematics, usd-core's validators silent), and a
real Bandai pair keeps its travel when retimed.

Expected values are computed independently of the code under test: the known warp gamma and its inverse by
Newton's method, the warped copy A∘gamma by scipy's CubicSpline, the tau = 1 reference by scipy's Slerp, joint
positions by UsdSkel.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, Slerp
from shared_data import BANDAI, needs_bandai

from pipeline.blend.curves import METHODS
from pipeline.blend.retime import retime
from pipeline.body.kinematics import forward_kinematics, skeleton_height
from pipeline.body.motion import Motion
from pipeline.config import Config, load_config
from pipeline.io.bvh import parse_bvh, read_bvh
from pipeline.jobs.retime_blend import blend_job, retime_job
from pipeline.synth.gait import GaitParams, generate
from pipeline.unroll.euler_filter import euler_filter

WARP_AMPLITUDE = 0.08  # gamma(t) = t + a sin(2 pi t) / (2 pi): slopes 1 -+ a, a smooth increasing warp
DENSITY = 4  # B = A∘gamma is sampled at 4x A's rate, so that sampling B back is not limited by interpolation


def gamma(t: np.ndarray, a: float = WARP_AMPLITUDE) -> np.ndarray:
    return t + a * np.sin(2 * np.pi * t) / (2 * np.pi)


def gamma_inverse(u: np.ndarray, a: float = WARP_AMPLITUDE) -> np.ndarray:
    """gamma^{-1} by Newton's method (gamma' >= 1 - a > 0, converges to rounding)."""
    s = np.array(u, dtype=np.float64)
    for _ in range(60):
        s = s - (gamma(s, a) - u) / (1.0 + a * np.cos(2 * np.pi * s))
    return s


def continuous_channels(a: Motion) -> np.ndarray:
    """A's channel values with every 3-axis joint's Euler triples on the branch nearest the previous frame.

    Real clips wrap (Bandai's UpperLeg Zrotation jumps by 359 degrees between frames) and flip branches; a spline
    through those numbers would swing through the wrap. The filtered angles are the same rotations, continuous.
    """
    values = a.values.copy()
    sk = a.skeleton
    for j, joint in enumerate(sk.joints):
        order = joint.rotation_order
        if len(order) != 3:
            continue
        cols = [sk.channel_index(j, f"{ax}rotation") for ax in order]
        filtered, _, _ = euler_filter(values[:, cols][:, None, :], [order])
        values[:, cols] = filtered[:, 0, :]
    return values


def warped_copy(a: Motion, density: int = DENSITY) -> Motion:
    """B = A∘gamma: B's frame j shows A at normalised time gamma(j / (m - 1)), B at ``density`` x A's rate.

    A∘gamma needs A between its frames. A clip is a smooth motion sampled at frames, and a DCC plays a BVH's
    channels through smooth per-channel curves, so A between frames is taken as scipy's C^2 cubic spline
    (not-a-knot) through A's frames, per channel, in continuous Euler angles (:func:`continuous_channels`; the
    joint-angle representation the matcher's curves use, docs/design.md section 5). Not slerp between A's frames
    (``pipeline.blend.retime.sample_motion``): that B is a polyline-like copy with corners at A's frames, which puts the
    exact-warp floor at 0.17% of the height (slerp between B's samples cuts A's corners) and makes the matcher
    line up corners, and it is the code under test. Another smooth interpolant gives another A∘gamma: B from
    scipy's RotationSpline (C^2 in rotation space) differs from this B by up to 0.3% (synthetic, hands) and
    0.15% (Bandai, feet) of the height between A's frames, and the retime error against it is 0.10% (synthetic)
    and 0.38% (Bandai) at the same settings.
    """
    m = density * (a.n_frames - 1) + 1
    frames = gamma(np.linspace(0.0, 1.0, m)) * (a.n_frames - 1)
    spline = CubicSpline(np.arange(a.n_frames, dtype=np.float64), continuous_channels(a), axis=0)
    return a.with_values(spline(frames), frame_time_s=a.frame_time_s / density)


def root_relative(m: Motion) -> np.ndarray:
    p = forward_kinematics(m).positions
    return p - p[:, :1]


def synthetic_clip(**kw) -> Motion:
    base = dict(n_steps=6, fps=60.0, start_frames=15, stop_frames=15, jitter_deg=0.2, seed=1)
    base.update(kw)
    return generate(GaitParams(**base))[0]


def _clips_for_retime():
    yield pytest.param("synthetic", id="synthetic")
    yield pytest.param("bandai", id="bandai", marks=needs_bandai)


# ---------------------------------------------------------------------------------------------------------------
# retime(A∘gamma, onto=A) gives back A


@pytest.mark.parametrize("which", list(_clips_for_retime()))
def test_retime_of_warped_copy_gives_back_the_reference(which):
    """Issue 5: retime(A∘gamma, onto=A) gives back A, joint positions within 0.2% of the skeleton height.

    B = A∘gamma is built by :func:`warped_copy` (scipy's cubic spline through A's frames, sampled at gamma at 4x
    A's rate); the retimed clip is compared with A at A's frames through forward kinematics. The floor (B
    sampled at the exact gamma^-1) says how much of the budget the construction itself uses.
    """
    a = synthetic_clip() if which == "synthetic" else read_bvh(BANDAI / "dataset-1_walk_normal_001.bvh")
    b = warped_copy(a)
    height = skeleton_height(a)
    want = forward_kinematics(a).positions
    t = np.linspace(0.0, 1.0, a.n_frames)

    # The floor of this test: B sampled at the exact gamma^{-1}. If this alone is off, B is not a close enough
    # copy of A between its samples for any warp to give A back (nothing the matcher could fix).
    exact = retime(b, gamma_inverse(t) * (b.n_frames - 1), a.frame_time_s)
    floor = float(np.abs(forward_kinematics(exact).positions - want).max() / height)

    out = retime_job(a, b, Config())
    assert out.motion.n_frames == a.n_frames
    assert out.motion.frame_time_s == pytest.approx(a.frame_time_s)
    got = forward_kinematics(out.motion).positions
    err = float(np.abs(got - want).max() / height)
    warp_a_frames = out.match.warp_frames(np.arange(a.n_frames)) / DENSITY
    warp_err = np.abs(warp_a_frames - gamma_inverse(t) * (a.n_frames - 1))
    print(f"\n{which}: retime error {err:.5f} of height (floor with the exact warp {floor:.5f}); "
          f"|phi - gamma^-1| max {warp_err.max():.4f}, mean {warp_err.mean():.4f} A frames; "
          f"winner {out.match.winner}")
    assert floor < 5e-4, f"the exact inverse warp alone misses A by {floor:.4f} of the height: B not a close copy"
    # 0.2% of the height needs the warp within a few hundredths of a frame where the feet move fast; a uniform
    # stretch misses by several frames (test_retime_recovers_more_than_a_uniform_stretch).
    assert warp_err.max() < 0.1, f"warp error {warp_err.max():.3f} A frames"
    assert err < 2e-3, f"retime(A∘gamma, onto=A) misses A by {err:.4f} of the skeleton height (limit 0.002)"
    # ... and the warp is smooth (issue #23): the speed ratio of the written warp table changes at most
    # match.max_speed_rate per second
    a_s, b_s = np.asarray(out.warp_table["a_time_s"]), np.asarray(out.warp_table["b_time_s"])
    speed = np.diff(b_s) / np.diff(a_s)
    assert np.max(np.abs(np.diff(speed)) / np.diff(a_s)[1:]) <= 3.0 * 1.02


@pytest.mark.parametrize("which", list(_clips_for_retime()))
def test_retime_recovers_more_than_a_uniform_stretch(which):
    a = synthetic_clip() if which == "synthetic" else read_bvh(BANDAI / "dataset-1_walk_normal_001.bvh")
    b = warped_copy(a)
    want = forward_kinematics(a).positions
    uniform = retime(b, np.linspace(0.0, b.n_frames - 1, a.n_frames), a.frame_time_s)
    err_uniform = float(np.abs(forward_kinematics(uniform).positions - want).max())
    err = float(np.abs(forward_kinematics(retime_job(a, b, Config()).motion).positions - want).max())
    print(f"\n{which}: max joint error, retimed {err:.3f} vs uniform stretch {err_uniform:.3f} (file units)")
    assert err < 0.25 * err_uniform


# ---------------------------------------------------------------------------------------------------------------
# tau = 0 gives A, tau = 1 gives B


@pytest.fixture(scope="module")
def pair() -> tuple[Motion, Motion]:
    """A at 60 fps; B at 30 fps with another cadence, stride and a limp (same skeleton)."""
    a = synthetic_clip(seed=1)
    b = synthetic_clip(fps=30.0, cadence=130.0, stride_length=145.0, limp=0.3, start_frames=8, stop_frames=8,
                       seed=2)
    return a, b


def _slerp_resample(m: Motion, times_s: np.ndarray) -> Motion:
    """``m`` sampled at ``times_s`` with scipy's Slerp for every 3-axis joint and np.interp for positions."""
    sk = m.skeleton
    src_t = np.arange(m.n_frames) * m.frame_time_s
    times_s = np.clip(times_s, 0.0, src_t[-1])
    out = np.empty((times_s.size, sk.n_channels))
    for c in range(sk.n_channels):
        out[:, c] = np.interp(times_s, src_t, m.values[:, c])
    for j, joint in enumerate(sk.joints):
        order = "".join(ch[0] for ch in joint.channels if ch.endswith("rotation"))
        if len(order) != 3:
            continue
        cols = [sk.channel_index(j, f"{ax}rotation") for ax in order]
        rots = Rotation.from_euler(order.upper(), m.values[:, cols], degrees=True)
        r = Slerp(src_t, rots)(times_s)
        out[:, cols] = r.as_euler(order.upper(), degrees=True)  # any branch: compared through positions
    return m.with_values(out, frame_time_s=m.frame_time_s)


@pytest.mark.parametrize("method", METHODS)
def test_tau_zero_gives_a_and_tau_one_gives_b(pair, method):
    a, b = pair
    height = skeleton_height(a)
    r0 = blend_job(a, b, Config(), tau=0.0, method=method)
    assert r0.motion.n_frames == a.n_frames
    e0 = float(np.abs(root_relative(r0.motion) - root_relative(a)).max() / height)

    r1 = blend_job(a, b, Config(), tau=1.0, method=method)
    duration_b = (b.n_frames - 1) * b.frame_time_s
    n_out = int(round(duration_b / a.frame_time_s)) + 1
    assert r1.motion.n_frames == n_out, "tau = 1 must last as long as B, at A's frame rate"
    assert r1.motion.frame_time_s == pytest.approx(a.frame_time_s)
    ref = _slerp_resample(b, np.arange(n_out) * a.frame_time_s)
    e1 = float(np.abs(root_relative(r1.motion) - root_relative(ref)).max() / height)
    print(f"\n{method}: tau=0 vs A {e0:.2e}, tau=1 vs B {e1:.2e} of the height")
    assert e0 < 1e-3 and e1 < 1e-3
    # B's world placement at tau = 1 starts at A's start (root motion integrated from A's start).
    np.testing.assert_allclose(forward_kinematics(r1.motion).positions[0, 0, [0, 2]],
                               forward_kinematics(a).positions[0, 0, [0, 2]], atol=1e-6 * height)


# ---------------------------------------------------------------------------------------------------------------
# Every output re-parses as BVH and re-opens in usd-core


def _usd_stage(data: bytes):
    from pxr import Sdf, Usd

    layer = Sdf.Layer.CreateAnonymous(".usda")
    assert layer.ImportFromString(data.decode("utf-8"))
    return Usd.Stage.Open(layer)


def _usdskel_positions(stage, motion: Motion, frames) -> np.ndarray:
    """Joint positions (len(frames), J, 3) as UsdSkel computes them from the stage (joints by jointNames)."""
    from pxr import Usd, UsdSkel

    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetDefaultPrim())
    assert root and cache.Populate(root, Usd.PrimDefaultPredicate)
    out = np.full((len(frames), len(motion.skeleton), 3), np.nan)
    skels = [UsdSkel.Skeleton(p) for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)]
    assert skels
    for skel in skels:
        query = cache.GetSkelQuery(skel)
        cols = [motion.skeleton.index(n) for n in skel.GetJointNamesAttr().Get()]
        for k, f in enumerate(frames):
            mats = np.array(query.ComputeJointSkelTransforms(Usd.TimeCode(f)))
            out[k, cols] = mats[:, 3, :3]  # row-vector matrices: translation in the last row
    assert not np.isnan(out).any()
    return out


def _validation_messages(stage) -> list[str]:
    from pxr import UsdValidation

    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    assert len(validators) >= 20, "usd-core's validator registry looks empty"
    return [e.GetErrorAsString() for e in UsdValidation.ValidationContext(validators).Validate(stage)]


def _jobs():
    yield pytest.param("retime", None, id="retime")
    for method in METHODS:
        yield pytest.param("blend", method, id=f"blend-{method}")


@pytest.mark.parametrize(("kind", "method"), list(_jobs()))
def test_every_output_reparses_as_bvh_and_opens_in_usd(pair, kind, method):
    pytest.importorskip("pxr", reason="usd-core is a runtime dependency; it must be installed")
    a, b = pair
    cfg = Config()
    res = retime_job(a, b, cfg, usd=True) if kind == "retime" else blend_job(a, b, cfg, tau=0.5, method=method,
                                                                            usd=True)
    assert {"bvh", "sidecar", "usd"} <= set(res.files)
    back = parse_bvh(res.files["bvh"].decode())
    assert back.n_frames == res.motion.n_frames
    assert back.skeleton.names == res.motion.skeleton.names
    assert back.frame_time_s == pytest.approx(res.motion.frame_time_s, rel=1e-5)
    height = skeleton_height(res.motion)
    # Printed with 6 decimals: positions agree to far better than 1e-4 of the height.
    assert np.abs(root_relative(back) - root_relative(res.motion)).max() < 1e-4 * height

    stage = _usd_stage(res.files["usd"])
    frames = sorted({0, 1, res.motion.n_frames // 3, res.motion.n_frames // 2, res.motion.n_frames - 1})
    want = forward_kinematics(back).positions[frames]
    got = _usdskel_positions(stage, back, frames)
    err = float(np.abs(got - want).max())
    assert err <= 1e-4 * height, f"UsdSkel joint positions differ from our FK by {err} (height {height})"
    assert stage.GetTimeCodesPerSecond() == pytest.approx(1.0 / res.motion.frame_time_s, rel=1e-4)
    messages = _validation_messages(stage)
    assert messages == [], "\n".join(messages)


# ---------------------------------------------------------------------------------------------------------------
# Bandai normal retimed onto tired keeps its travel


def _horizontal_travel(m: Motion, joint: str) -> float:
    p = forward_kinematics(m).positions[:, m.skeleton.index(joint)]
    return float(np.linalg.norm(p[-1, [0, 2]] - p[0, [0, 2]]))


@needs_bandai
def test_bandai_normal_retimed_onto_tired_keeps_its_travel():
    normal = read_bvh(BANDAI / "dataset-1_walk_normal_001.bvh")
    tired = read_bvh(BANDAI / "dataset-1_walk_tired_001.bvh")
    # Whole clips (fixed ends): free ends would cut the part of tired beyond normal's last matched step.
    out = retime_job(tired, normal, load_config(None, {"match": {"ends": "fixed"}}))
    assert out.motion.n_frames == tired.n_frames
    own = _horizontal_travel(normal, "Hips")
    got = _horizontal_travel(out.motion, "Hips")
    print(f"\nHips travel: normal {own:.2f} units, retimed onto tired {got:.2f} ({(got / own - 1) * 100:+.3f}%)")
    assert own > 100.0, "the normal walk should travel (locomotion on Hips, not joint_Root)"
    assert abs(got - own) < 0.01 * own
