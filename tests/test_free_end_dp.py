"""The free-end DP (pipeline.elastic.dp_free, issue #16): brute force on tiny grids, the fixed-ends DP unchanged, and
B = A plus extra steps before and after cut by the DP."""

from __future__ import annotations

import math
import warnings
from fractions import Fraction

import numpy as np
import pytest

from pipeline.config import load_config
from pipeline.elastic.dp import dp_warp
from pipeline.elastic.dp_free import dp_warp_free, free_cone
from pipeline.elastic.energy import landmark_lambda
from pipeline.elastic.stencil import coprime_stencil


def _edge_cost(q0, q1, k, l, i, j):
    """int |q0|^2 + int |q1|^2 - 2 sqrt(m) int <q0(t), q1(phi(t))> dt over the affine edge (k, l) -> (i, j),
    integrated piece by piece from the merged breakpoints (exact rational positions), independently of the
    DP's piece tables."""
    N0, N1 = q0.shape[0], q1.shape[0]
    a, b = i - k, j - l
    m = (b / N1) / (a / N0)
    # breakpoints along the edge, as fractions of it: q0's knots at p / a, q1's at r / b
    xs = sorted({Fraction(p, a) for p in range(a + 1)} | {Fraction(r, b) for r in range(b + 1)})
    cross = 0.0
    for x0, x1 in zip(xs[:-1], xs[1:], strict=True):
        xm = (x0 + x1) / 2
        u = k + math.floor(xm * a)
        v = l + math.floor(xm * b)
        cross += float(x1 - x0) * (a / N0) * float(q0[u] @ q1[v])
    sq0 = float(np.sum(q0[k:i] ** 2)) / N0
    sq1 = float(np.sum(q1[l:j] ** 2)) / N1
    return sq0 + sq1 - 2.0 * math.sqrt(m) * cross, sq0 + sq1


def _brute_force(q0, q1, th0, th1, lam, M, start, end):
    """min C / L over every monotone stencil path from a start cell to an end cell (enumerated)."""
    N0, N1 = q0.shape[0], q1.shape[0]
    st = [tuple(x) for x in coprime_stencil(M).tolist()]
    starts = [(i, 0) for i in range(start[0] + 1)] + [(0, j) for j in range(1, start[1] + 1)]
    ends = {(i, N1) for i in range(N0 - end[0], N0 + 1)} | {(N0, j) for j in range(N1 - end[1], N1 + 1)}
    best = (np.inf, None)

    def landmarks(path):
        total = 0.0
        for (k, l), (i, j) in zip(path[:-1], path[1:], strict=True):
            for a0, a1 in zip(th0, th1, strict=True):
                if k / N0 < a0 <= i / N0:
                    phi = l / N1 + (j - l) / N1 * (a0 - k / N0) / ((i - k) / N0)
                    total += lam * (phi - a1) ** 2
        return total

    def walk(path, cost, norms):
        nonlocal best
        node = path[-1]
        if node in ends and len(path) > 1:
            ratio = (cost + landmarks(path)) / (0.5 * norms)
            if ratio < best[0]:
                best = (ratio, list(path))
        for a, b in st:
            nxt = (node[0] + a, node[1] + b)
            if nxt[0] <= N0 and nxt[1] <= N1:
                c, n = _edge_cost(q0, q1, *node, *nxt)
                walk([*path, nxt], cost + c, norms + n)

    for s in starts:
        walk([s], 0.0, 0.0)
    return best


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_free_end_dp_equals_brute_force_on_tiny_grids(seed):
    rng = np.random.default_rng(seed)
    N0, N1, M = 7, 9, 3
    q0 = rng.normal(size=(N0, 2))
    q1 = rng.normal(size=(N1, 2))
    th0, th1 = np.array([0.5]), np.array([0.55])
    lam = 0.3
    start, end = (2, 3), (1, 2)
    ratio, path = _brute_force(q0, q1, th0, th1, lam, M, start, end)
    res = dp_warp_free(q0, q1, th0, th1, lam=lam, M=M, start=start, end=end)
    print(f"\nseed {seed}: brute force {ratio:.12f} path {path}; DP {res.ratio:.12f} {res.path.tolist()} "
          f"(Dinkelbach ratios {res.ratios})")
    assert res.ratio == pytest.approx(ratio, rel=1e-10, abs=1e-12)
    assert [tuple(p) for p in res.path.tolist()] == path
    assert res.energy / res.length == pytest.approx(res.ratio)


def test_free_cone_is_exactly_the_cells_on_some_path():
    N0, N1, M, start, end = 9, 11, 2, (2, 3), (3, 1)
    lo, hi = free_cone(N0, N1, M, start, end)
    st = [tuple(x) for x in coprime_stencil(M).tolist()]
    fwd = {(i, 0) for i in range(start[0] + 1)} | {(0, j) for j in range(start[1] + 1)}
    for i in range(N0 + 1):  # forward closure, row by row
        for j in range(N1 + 1):
            if any((i - a, j - b) in fwd for a, b in st):
                fwd.add((i, j))
    bwd = {(i, N1) for i in range(N0 - end[0], N0 + 1)} | {(N0, j) for j in range(N1 - end[1], N1 + 1)}
    for i in range(N0, -1, -1):
        for j in range(N1, -1, -1):
            if any((i + a, j + b) in bwd for a, b in st):
                bwd.add((i, j))
    on = fwd & bwd
    for i in range(N0 + 1):
        assert {j for (r, j) in on if r == i} == set(range(lo[i], hi[i] + 1)), i


def test_zero_bounds_give_the_fixed_ends_path():
    rng = np.random.default_rng(5)
    q0 = rng.normal(size=(40, 3))
    q1 = rng.normal(size=(50, 3))
    fixed = dp_warp(q0, q1, [0.4], [0.5], lam=2.0, M=4, band=None)
    free = dp_warp_free(q0, q1, [0.4], [0.5], lam=2.0, M=4, start=(0, 0), end=(0, 0))
    assert np.array_equal(free.path, fixed.path)
    assert free.energy == pytest.approx(fixed.energy, rel=1e-12)


@pytest.fixture(scope="module")
def extra_steps_match():
    """B: a 13-step walk; A: its steps 2 .. 9 (frame k of A is frame f0 + k of B, the analytic truth), so B has
    2 extra steps before A's and 3 after. The free-end DP's span, then the fixed match on it."""
    from pipeline.jobs.options import unroll_options
    from pipeline.jobs.pair import landmark_stage
    from pipeline.match.free_ends import free_end_dp_span
    from pipeline.match.pair import match_curves
    from pipeline.synth.gait import GaitParams, generate
    from pipeline.unroll.pair_lift import unroll_pair

    b, tb = generate(GaitParams(n_steps=13, fps=30.0, start_frames=8, stop_frames=8, seed=2, cadence=100.0))
    kb = tb["knee_crossings_frame"]
    f0 = int(0.5 * (kb[0] + kb[1])) + 3
    f1 = int(0.5 * (kb[4] + kb[5]))
    a = b.with_values(b.values[f0:f1 + 1])
    cfg = load_config(None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ca, cb = unroll_pair(a, b, unroll_options(cfg))
        s = landmark_stage(a, b, ca, cb, cfg)
        ca, cb, la, lb = s.curve_a, s.curve_b, s.frames_a, s.frames_b
        span, info = free_end_dp_span(ca.matching_values, cb.matching_values, la, lb, cfg.match)
        a0, a1, b0, b1 = span
        m = match_curves(ca.matching_values[a0:a1 + 1], cb.matching_values[b0:b1 + 1], la - a0, lb - b0,
                         cfg.match, frame_time_a_s=ca.frame_time_s, frame_time_b_s=cb.frame_time_s)
    return a, b, f0, f1, ca, cb, la, lb, span, info, m


def test_extra_steps_are_cut_by_the_free_end_dp(extra_steps_match):
    a, b, f0, f1, ca, cb, la, lb, span, info, m = extra_steps_match
    a0, a1, b0, b1 = span
    print(f"\nspan A {a0}-{a1}, B {b0}-{b1} (truth: A 0-{a.n_frames - 1} = B {f0 + ca.first_frame}-"
          f"{f1 + ca.first_frame}); Dinkelbach ratios {info['ratios']}")
    # the curves' frame 0 is the clip's first_frame (a T-pose is dropped): truth in the curves' frames
    assert (a0, a1) == (0, ca.n_frames - 1)
    assert abs(b0 - (f0 + ca.first_frame - cb.first_frame)) <= 1
    assert abs(b1 - (f1 + ca.first_frame - cb.first_frame)) <= 1
    assert info["dropped_landmarks"] == 0
    # every matched knee crossing within half a frame of the truth (B frame = A frame + f0)
    warped = m.warp_frames(la - a0) + b0
    err = np.abs(warped - lb)
    print(f"matched crossings: warp residual max {err.max():.3f} frames over {la.size} pairs")
    assert la.size >= 7 and err.max() < 0.5
    truth = (la + ca.first_frame + f0) - cb.first_frame
    assert np.max(np.abs(lb - truth)) < 0.5


def test_a_short_take_plays_at_a_plausible_speed_over_the_span_it_covers():
    from pipeline.jobs.options import unroll_options
    from pipeline.jobs.pair import landmark_stage
    from pipeline.match.free_ends import free_end_dp_span
    from pipeline.match.pair import SPEED_STRETCH_MIN_S, match_curves, speed_report
    from pipeline.synth.gait import GaitParams, generate
    from pipeline.unroll.pair_lift import unroll_pair

    a, _ = generate(GaitParams(n_steps=6, fps=30.0, start_frames=8, stop_frames=8))
    b, _ = generate(GaitParams(n_steps=2, fps=30.0, start_frames=0, stop_frames=0, cadence=130.0))
    cfg = load_config(None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ca, cb = unroll_pair(a, b, unroll_options(cfg))
        s = landmark_stage(a, b, ca, cb, cfg)
        ca, cb, la, lb = s.curve_a, s.curve_b, s.frames_a, s.frames_b
        (a0, a1, b0, b1), info = free_end_dp_span(ca.matching_values, cb.matching_values, la, lb, cfg.match)
        m = match_curves(ca.matching_values[a0:a1 + 1], cb.matching_values[b0:b1 + 1], la - a0, lb - b0,
                         cfg.match, frame_time_a_s=ca.frame_time_s, frame_time_b_s=cb.frame_time_s)
        sp = speed_report(m, cfg.match.max_speed_ratio, warn=False)
    print(f"\nshort take: span A {a0}-{a1} of {ca.n_frames}, B {b0}-{b1} of {cb.n_frames}; speed {sp['min']:.2f}-"
          f"{sp['max']:.2f}x")
    assert (a1 - a0 + 1) < 1.5 * cb.n_frames
    r = cfg.match.max_speed_ratio
    # over the span: the mean speed, and no stretch beyond the limits longer than the report's threshold (single
    # frame steps of the refined warp on this 30-node grid vary more)
    assert 1.0 / r <= (b1 - b0) / (a1 - a0) <= r
    assert sp["longest_fast_s"] <= SPEED_STRETCH_MIN_S and sp["longest_slow_s"] <= SPEED_STRETCH_MIN_S


def test_the_length_is_the_scale_that_lambda_is_normalised_by():
    # over whole curves (zero bounds) L = (||q0||^2 + ||q1||^2) / 2, the scale of lambda (landmark_lambda at weight 1)
    rng = np.random.default_rng(0)
    q0, q1 = rng.normal(size=(30, 2)), rng.normal(size=(36, 2))
    res = dp_warp_free(q0, q1, M=3)
    assert res.start == (0, 0) and res.end == (30, 36)
    assert res.length == pytest.approx(landmark_lambda(q0, q1, 1.0), rel=1e-12)
    # and the ratio is scale free: scaling both curves' SRVs leaves it (and the path) unchanged
    big = dp_warp_free(3.0 * q0, 3.0 * q1, M=3, start=(4, 5), end=(3, 2))
    small = dp_warp_free(q0, q1, M=3, start=(4, 5), end=(3, 2))
    assert np.array_equal(big.path, small.path) and big.ratio == pytest.approx(small.ratio, rel=1e-10)


def test_end_cells_off_the_cone_are_never_chosen():
    """End cells that no path reaches (here (9, 2) .. (9, 4): row 9 is reached from j = 5 on) lie outside the
    DP table's stored columns, which cover only the cone (pipeline.elastic.dp._h_layout): they must count as
    +inf, not as whatever the memory next to the row holds. Against the enumeration of every path."""
    rng = np.random.default_rng(0)  # data on which reading the row's neighbour ends the path off any cell
    N0, N1, M, start, end = 9, 10, 2, (0, 0), (5, 8)
    lo, _ = free_cone(N0, N1, M, start, end)
    assert lo[N0] > N1 - end[1] + M  # some end cells lie more than M columns left of the cone's row
    q0 = rng.normal(size=(N0, 2))
    q1 = rng.normal(size=(N1, 2))
    ratio, path = _brute_force(q0, q1, [], [], 0.0, M, start, end)
    res = dp_warp_free(q0, q1, M=M, start=start, end=end)
    assert res.ratio == pytest.approx(ratio, rel=1e-10, abs=1e-12)
    assert [tuple(p) for p in res.path.tolist()] == path
