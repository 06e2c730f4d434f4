"""Smooth warps (issue #23): the warp's speed changes at most match.max_speed_rate per second, the landmarks land,
and the written motion is as smooth as its input, judged from the file's joint positions.

Every figure is recomputed here from the outputs (the warp table, the written BVH parsed back, an FK of our own
written with scipy), not taken from the code's own records.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from fk_reference import world_positions
from shared_data import BANDAI, DATA, needs_bandai, needs_data

from pipeline.config import Config, load_config
from pipeline.elastic.warp_smooth import _basis, _constrained_solve, smooth_warp
from pipeline.io.bvh import parse_bvh, read_bvh
from pipeline.jobs.retime_blend import retime_job
from pipeline.metrics.smoothness import acceleration_jerk, joint_positions_m, retime_quality

RATE = 3.0  # match.max_speed_rate's default


def stuttering_warp(n: int = 601, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """An increasing warp whose slope jumps at random every few nodes (what a DP path looks like)."""
    rng = np.random.default_rng(seed)
    slopes = np.repeat(rng.uniform(0.4, 2.2, size=(n - 1) // 5 + 1), 5)[: n - 1]
    phi = np.concatenate([[0.0], np.cumsum(slopes)])
    return np.linspace(0.0, 1.0, n), phi / phi[-1]


def rates_per_s(phi: np.ndarray, duration_a_s: float, duration_b_s: float) -> np.ndarray:
    """|d speed / dt| by finite differences of the warp's node values (per second of A)."""
    x = np.linspace(0.0, duration_a_s, phi.size)
    s = np.diff(phi * duration_b_s) / np.diff(x)
    return np.abs(np.diff(s)) / (x[1] - x[0])


def test_a_stuttering_warp_becomes_smooth_through_its_landmarks_and_ends():
    grid, phi = stuttering_warp()
    th_a = np.array([0.2, 0.45, 0.8])
    th_b = np.interp(th_a, grid, phi)
    raw = rates_per_s(phi, 5.0, 5.0)
    assert raw.max() > 20 * RATE  # the input stutters
    sw = smooth_warp(grid, phi, th_a, th_b, 5.0, 5.0, max_rate_per_s=RATE)
    assert sw.phi[0] == 0.0 and sw.phi[-1] == 1.0
    assert np.all(np.diff(sw.phi) > 0)
    assert rates_per_s(sw.phi, 5.0, 5.0).max() <= RATE * 1.01
    # the landmarks land: A's landmark time, read off the smooth warp, is B's, within a hundredth of a frame
    # at 120 fps (5 s: 600 frames)
    assert np.abs(np.interp(th_a, grid, sw.phi) - th_b).max() * 600 < 0.01
    assert not sw.forced
    # near the optimum: within 2 % of B's time everywhere (the stutter averaged out, not a new timing)
    assert np.abs(sw.phi - phi).max() < 0.02


def test_a_smooth_warp_is_left_as_it_is():
    grid = np.linspace(0.0, 1.0, 401)
    phi = grid + 0.08 * np.sin(2 * np.pi * grid) / (2 * np.pi)  # speed 1 -+ 0.08 over 4 s: rate <= 0.13/s
    sw = smooth_warp(grid, phi, np.array([0.5]), np.array([0.5]), 4.0, 4.0, max_rate_per_s=RATE)
    assert np.abs(sw.phi - phi).max() < 1e-4  # 0.4 ms of B's 4 s


def test_landmarks_that_force_a_fast_change_win_and_are_reported():
    grid = np.linspace(0.0, 1.0, 301)
    # B must cover 60 % of its time in the first 20 % of A's, then slow down: mean speeds 3x then 0.5x
    th_a, th_b = np.array([0.2]), np.array([0.6])
    phi = np.interp(grid, [0.0, 0.2, 1.0], [0.0, 0.6, 1.0])
    sw = smooth_warp(grid, phi, th_a, th_b, 1.0, 1.0, max_rate_per_s=RATE, max_speed_ratio=2.5)
    assert abs(np.interp(0.2, grid, sw.phi) - 0.6) < 1e-6
    assert sw.forced and sw.forced[0]["max_rate_per_s"] > RATE
    assert sw.speed_forced and max(f["max"] for f in sw.speed_forced) > 2.5


def test_the_speed_stays_inside_max_speed_ratio_where_nothing_forces_it():
    grid = np.linspace(0.0, 1.0, 801)
    # an optimum that freezes B for a second in the middle (a stretch at speed 0), no landmark there
    phi = np.interp(grid, [0.0, 0.4, 0.6, 1.0], [0.0, 0.5, 0.5, 1.0])
    sw = smooth_warp(grid, phi, np.empty(0), np.empty(0), 5.0, 5.0, max_rate_per_s=RATE, max_speed_ratio=2.5)
    s = np.diff(sw.phi) / np.diff(grid)
    assert s.min() >= 1 / 2.5 * 0.98 and s.max() <= 2.5 * 1.02
    assert rates_per_s(sw.phi, 5.0, 5.0).max() <= RATE * 1.01


def test_smoothing_off_reads_as_the_word_in_yaml(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("match:\n  smoothing: off\n")
    assert load_config(p).match.smoothing == "off"
    assert Config().match.smoothing == "rate"


# --- the measure ----------------------------------------------------------------------------------------------


@needs_bandai
def test_the_jerk_measure_equals_finite_differences_of_an_independent_fk():
    clip = read_bvh(BANDAI / "dataset-1_walk_tired_001.bvh")
    frames = [40, 41, 42, 43, 44]
    p = world_positions(clip)[frames] * 0.01  # Bandai's unit is the centimetre
    dt = clip.frame_time_s
    acc_expected = np.linalg.norm(p[2] - 2 * p[1] + p[0], axis=-1) / dt**2
    jerk_expected = np.linalg.norm(p[3] - 3 * p[2] + 3 * p[1] - p[0], axis=-1) / dt**3
    acc, jerk = acceleration_jerk(joint_positions_m(clip, 0.01)[40:45], dt)
    np.testing.assert_allclose(acc[0], acc_expected, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(jerk[0], jerk_expected, rtol=1e-6, atol=1e-4)


@needs_bandai
def test_the_measure_sees_a_stutter_and_not_a_uniform_retime():
    """A uniform 1.25x retime of B scales jerk by 1.25^3 exactly where the motion is smooth: ratio near 1; the
    same span played through a warp whose speed jumps every 3 frames is far jerkier."""
    from pipeline.blend.retime import retime

    b = read_bvh(BANDAI / "dataset-1_walk_tired_001.bvh")
    n_out = 150
    uniform = np.linspace(0.0, 1.25 * (n_out - 1), n_out)
    steps = np.repeat(np.tile([0.6, 1.9], n_out // 6 + 1), 3)[: n_out - 1]
    jumpy = np.concatenate([[0.0], np.cumsum(steps / steps.mean() * 1.25)])
    figures = {}
    for name, warp in (("uniform", uniform), ("jumpy", jumpy)):
        out = retime(b, warp, b.frame_time_s)
        t_a = np.arange(n_out) * b.frame_time_s
        q = retime_quality(out, b, (0, int(np.ceil(warp[-1]))), meters_per_unit=0.01, a_time_s=t_a,
                           b_time_s=warp * b.frame_time_s, warn=False)
        figures[name] = q["jerk_ratio"]
    assert 0.7 < figures["uniform"] < 1.25
    assert figures["jumpy"] > 2 * figures["uniform"]


# --- real retimes ---------------------------------------------------------------------------------------------


def real_pairs() -> list[tuple[str, str]]:
    ref = "bandai-namco/dataset-1_walk_normal_001.bvh"
    others = sorted(p.name for p in BANDAI.glob("*.bvh")) if BANDAI.is_dir() else []
    pairs = [(ref, f"bandai-namco/{o}") for o in others if o != "dataset-1_walk_normal_001.bvh"]
    return pairs + [("cmu/131_01.bvh", "cmu/131_02.bvh"), ("cmu/131_02.bvh", "cmu/131_01.bvh")]


@needs_data
@pytest.mark.parametrize("ref,clip", real_pairs() or [("missing", "missing")])
def test_real_retimes_are_smooth_and_land_their_landmarks(tmp_path, ref, clip):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = retime_job(DATA / ref, DATA / clip, Config())
    said = " ".join(str(w.message) for w in caught)
    table = res.warp_table
    a_t, b_t = np.asarray(table["a_time_s"]), np.asarray(table["b_time_s"])
    s = np.diff(b_t) / np.diff(a_t)
    rate = np.abs(np.diff(s)) / np.diff(a_t)[1:]
    forced = res.record["match"]["smoothing"]["forced"]
    if not forced:
        assert np.percentile(rate, 99) <= RATE * 1.02
    else:
        assert "max_speed_rate" in said
    # the landmarks land: A's time where the written warp reaches B's landmark, against A's landmark (A frames)
    lm = res.record["match"]
    a_frames, b_frames = np.asarray(table["a_frame"]), np.asarray(table["b_frame"])
    reached = np.interp(lm["landmarks_b_frames"], b_frames, a_frames)
    assert np.abs(reached - np.asarray(lm["landmarks_a_frames"])).max() <= 1.0
    # no freeze or fast-forward unless a warning says why
    if s.min() < 0.25 or s.max() > 4.0:
        assert "match.max_speed_ratio" in said or "faster" in said or "slower" in said
    # the written file, parsed back, is no jerkier than its input (scaled by the mean speed ratio cubed): an FK of
    # the file read from its bytes, not the job's record
    out = parse_bvh(res.files["bvh"].decode(), "out")
    b = read_bvh(DATA / clip)
    b0, b1 = int(np.floor(b_frames.min())), int(np.ceil(b_frames.max()))
    acc_o, jerk_o = acceleration_jerk(joint_positions_m(out, 1.0), out.frame_time_s)
    acc_b, jerk_b = acceleration_jerk(joint_positions_m(b, 1.0)[b0:b1 + 1], b.frame_time_s)
    r = (b_t[-1] - b_t[0]) / (a_t[-1] - a_t[0])
    assert np.median(jerk_o) / (r**3 * np.median(jerk_b)) <= 1.25
    sidecar = json.loads(res.files["sidecar"])
    assert "jerk_ratio" in json.dumps(sidecar)


def test_landmarks_that_leave_b_almost_no_time_still_give_an_increasing_warp():
    """Whole clips of 6.5 s and 1 s whose last landmark leaves B 0.05 s for A's last 3.8 s (mean speed 0.013x):
    the speed bounds give way to the segment's mean, the warp stays increasing through the landmarks, and the
    stretch is reported as forced."""
    g = np.linspace(0.0, 1.0, 777)
    ta, tb = np.array([2.176, 2.71]) / 6.4667, np.array([0.454, 0.949])
    sw = smooth_warp(g, np.interp(g, [0, *ta, 1], [0, *tb, 1]), ta, tb, 6.4667, 1.0)
    assert np.all(np.diff(sw.phi) > 0)
    assert np.abs(sw.at(ta) - tb).max() < 1e-6
    assert sw.speed_forced and min(f["min"] for f in sw.speed_forced) < 0.05


def test_the_banded_kkt_solve_equals_a_dense_one_with_crowded_unsorted_constraints():
    """pipeline.elastic.warp_smooth._constrained_solve (issue #24, the smoothing linear in the take): the minimiser
    of c^T H c / 2 - g^T c under C c = rhs from the interleaved banded KKT system equals numpy's dense solve of the
    same KKT system, also where several constraints share a knot interval and they come unsorted."""
    rng = np.random.default_rng(5)
    n_int, spacing = 40, 0.05
    m = n_int + 3
    x = np.concatenate([[0.0, 2.0], rng.uniform(0.0, 2.0, 9), [1.01, 1.04, 1.07]])  # crowded near 1 s
    C = _basis(x, spacing, n_int)
    fit = _basis(np.linspace(0.0, 2.0, 301), spacing, n_int)
    H = fit.gram_banded(rng.uniform(0.5, 2.0, 301), m) + _basis(x, spacing, n_int, deriv=2).gram_banded(
        np.full(x.size, 1e-4), m)  # all four bands filled; the dense reference stays well conditioned
    g, rhs = rng.standard_normal(m), rng.standard_normal(x.size)
    dense_h = np.zeros((m, m))
    for d in range(4):
        idx = np.arange(m - d)
        dense_h[idx, idx + d] = dense_h[idx + d, idx] = H[3 - d, idx + d]
    dense_c = np.zeros((x.size, m))
    np.put_along_axis(dense_c, C.start[:, None] + np.arange(4), C.vals, axis=1)
    kkt = np.block([[dense_h, dense_c.T], [dense_c, np.zeros((x.size, x.size))]])
    want = np.linalg.solve(kkt, np.concatenate([g, rhs]))[:m]

    got = _constrained_solve(H, C, g, rhs)

    np.testing.assert_allclose(got, want, rtol=0, atol=1e-8 * np.abs(want).max())
    np.testing.assert_allclose(dense_c @ got, rhs, rtol=0, atol=1e-9 * np.abs(rhs).max())
