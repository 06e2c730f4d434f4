"""Free ends (``match.ends: free``, issue #24): which spans of two clips of unequal length are matched.

The free-end DP (:func:`pipeline.elastic.dp_free.dp_warp_free`) chooses the spans, and the rule for standing still
adjusts their ends (:func:`free_end_dp_span`); the match proper (:func:`pipeline.match.pair.match_curves`, fixed
ends) then runs on the cut curves. :func:`moving_seconds` says how much a curve moves.
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.config import MatchConfig
from pipeline.elastic.curves import resample
from pipeline.elastic.dp_free import dp_warp_free
from pipeline.elastic.energy import DEFAULT_LANDMARK_WEIGHT, landmark_lambda
from pipeline.elastic.srv import srv
from pipeline.errors import InputError
from pipeline.match.pair import working_grid_size

__all__ = ["FREE_END_MIN_CUT_S", "free_end_dp_span", "moving_seconds"]


#: Free ends make no cut that holds less than this much movement (seconds at the clip's median pose rate,
#: :func:`moving_seconds`): standing still, or a near miss, is left to the warp.
FREE_END_MIN_CUT_S = 0.1


def moving_seconds(values: np.ndarray, frame_time_s: float, smooth_s: float = 0.05) -> np.ndarray:
    """Cumulative movement of a curve ``(n, d)`` in seconds of its typical motion: ``out[k]`` is the arc length of
    frames 0..k (the pose rate, of the curve Gaussian-smoothed over ``smooth_s`` so that capture jitter does not
    count) divided by the median pose rate; ``out[0] = 0``. A still stretch adds about nothing, a stretch that
    moves as the clip usually does adds its duration."""
    v = np.asarray(values, dtype=np.float64)
    if v.shape[0] < 2:
        return np.zeros(v.shape[0])
    sigma = smooth_s / frame_time_s
    r = max(1, int(4.0 * sigma + 0.5))
    w = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    w /= w.sum()
    pad = np.pad(v, ((r, r), (0, 0)), mode="edge")
    sm = np.stack([np.convolve(pad[:, k], w, mode="valid") for k in range(v.shape[1])], axis=1)
    step = np.linalg.norm(np.diff(sm, axis=0), axis=1)
    med = float(np.median(step))
    if not med > 0.0:
        return np.zeros(v.shape[0])
    return np.concatenate([[0.0], np.cumsum(step)]) * frame_time_s / med


def _still_start(a0: int, b0: int, mov_a: np.ndarray, mov_b: np.ndarray, dt_a: float, dt_b: float, min_cut_s: float,
                 max_speed_ratio: float) -> tuple[int, int]:
    """The start cuts ``a0``, ``b0`` of :func:`free_end_dp_span` after the rule for standing still (its comment);
    ``mov_*`` are :func:`moving_seconds` from the clip's start (reversed for the end)."""
    cuts = [a0, b0]
    movs, dts = (mov_a, mov_b), (dt_a, dt_b)

    def still_s(k: int) -> float:  # time from the cut until min_cut_s of movement
        m = movs[k]
        return (int(np.searchsorted(m, m[cuts[k]] + min_cut_s)) - cuts[k]) * dts[k]

    for k, keep in ((0, max_speed_ratio), (1, 1.0)):
        if movs[k][cuts[k]] >= min_cut_s:
            continue  # the cut holds movement: extra material, the DP's cut stands
        excess = still_s(k) - keep * still_s(1 - k)
        if excess < 0.0:
            cuts[k] = max(0, cuts[k] - math.ceil(-excess / dts[k] - 1e-9))
        elif k == 1 and excess > min_cut_s:  # B stands longer than A there: its extra standing is cut
            cuts[k] += math.floor(excess / dts[k] + 1e-9)
    return cuts[0], cuts[1]


def free_end_dp_span(values_a: np.ndarray, values_b: np.ndarray, la: np.ndarray, lb: np.ndarray, cfg: MatchConfig,
                     frame_time_a_s: float = 1.0, frame_time_b_s: float = 1.0,
                     min_cut_s: float = FREE_END_MIN_CUT_S) -> tuple[tuple[int, int, int, int], dict]:
    """The matched spans ``(a0, a1, b0, b1)`` (inclusive frames) of ``match.ends: free`` by the free-end DP
    (:func:`pipeline.elastic.dp_free.dp_warp_free`), and a record of it.

    On the working grid (:func:`working_grid_size`), the DP may start on A's first node against any of B's nodes
    before B's first matched landmark, or on B's first node against any of A's before A's first landmark, and end
    likewise after the last; among those paths it takes the one of least energy (3.1) per unit of matched length
    (the mean squared SRV norm of the two matched pieces; Dinkelbach's iteration, see the module of the DP). So
    B's material before the first and after the last matched event is cut, not squeezed in, and a B that covers
    only part of A is matched onto that part. The bound (the first and last matched landmarks) keeps every matched
    landmark inside the span: the correspondence has already decided which events both clips have, and the record
    counts the landmarks the span dropped (0 by this bound). The span's ends are rounded outwards to frames.
    Standing still is not extra material: where a cut holds under ``min_cut_s`` of movement
    (:func:`moving_seconds`), B keeps as much still time at that end as A has there (B's extra standing is cut at
    real time, when it exceeds ``min_cut_s``) and A up to ``match.max_speed_ratio`` times as much as B (B's still
    pose is held over A's standing, so the output keeps A's timeline); the ratio alone would cut any standing end
    (capture jitter does not correlate), also A's. The match (:func:`match_curves`, fixed ends) then runs on the
    cut curves. Without landmarks nothing is cut.

    Landmark weight: ``match.landmark_weight`` (the penalty form also under ``match.exact_landmarks``: the DP only
    chooses the span here).
    """
    a = np.asarray(values_a, dtype=np.float64)
    b = np.asarray(values_b, dtype=np.float64)
    la = np.asarray(la, dtype=np.float64).reshape(-1)
    lb = np.asarray(lb, dtype=np.float64).reshape(-1)
    n_a, n_b = a.shape[0], b.shape[0]
    full = (0, n_a - 1, 0, n_b - 1)
    if la.size == 0:
        return full, {"method": "none (no landmarks)", "dropped_landmarks": 0}
    na_w, nb_w = working_grid_size(n_a, n_b, cfg)
    ca = resample(a, na_w, method=cfg.resample) if na_w != n_a else a
    cb = resample(b, nb_w, method=cfg.resample) if nb_w != n_b else b
    q_a, q_b = srv(ca), srv(cb)
    N0, N1 = na_w - 1, nb_w - 1
    th_a, th_b = la / (n_a - 1), lb / (n_b - 1)
    # start cells strictly before the first landmark's node, end cells strictly after the last's
    start = (max(0, math.ceil(th_a.min() * N0) - 1), max(0, math.ceil(th_b.min() * N1) - 1))
    end = (max(0, N0 - math.floor(th_a.max() * N0) - 1), max(0, N1 - math.floor(th_b.max() * N1) - 1))
    weight = DEFAULT_LANDMARK_WEIGHT if cfg.landmark_weight is None else cfg.landmark_weight
    lam = landmark_lambda(q_a, q_b, weight)
    try:
        res = dp_warp_free(q_a, q_b, th_a, th_b, lam=lam, M=cfg.dp.stencil, symmetric=cfg.symmetric,
                           start=start, end=end)
    except ValueError as exc:
        raise InputError(f"cannot match {n_b} frames onto {n_a} frames with free ends: {exc}") from None
    eps = 1e-9
    a0 = min(math.floor(res.span0[0] * (n_a - 1) + eps), int(np.floor(la.min())))
    a1 = max(math.ceil(res.span0[1] * (n_a - 1) - eps), int(np.ceil(la.max())))
    b0 = min(math.floor(res.span1[0] * (n_b - 1) + eps), int(np.floor(lb.min())))
    b1 = max(math.ceil(res.span1[1] * (n_b - 1) - eps), int(np.ceil(lb.max())))
    # The ratio favours cutting any end that matches worse than the rest, standing still too (its jitter does not
    # correlate), and among still frames the DP's choice is arbitrary. So where the cut holds under min_cut_s of
    # movement the still time is set by rule: B keeps as much still time at that end as A has there (B's extra
    # standing cut at real time), A up to max_speed_ratio times as much as B (B's still pose held over A's
    # standing: the output keeps A's timeline). Every matched landmark stays inside the span.
    mov_a, mov_b = moving_seconds(a, frame_time_a_s), moving_seconds(b, frame_time_b_s)
    a0, b0 = _still_start(a0, b0, mov_a, mov_b, frame_time_a_s, frame_time_b_s, min_cut_s, cfg.max_speed_ratio)
    n1, m1 = _still_start(n_a - 1 - a1, n_b - 1 - b1, mov_a[-1] - mov_a[::-1], mov_b[-1] - mov_b[::-1],
                          frame_time_a_s, frame_time_b_s, min_cut_s, cfg.max_speed_ratio)
    a1, b1 = n_a - 1 - n1, n_b - 1 - m1
    a0, b0 = min(a0, int(np.floor(la.min()))), min(b0, int(np.floor(lb.min())))
    a1, b1 = max(a1, int(np.ceil(la.max()))), max(b1, int(np.ceil(lb.max())))
    span = (max(a0, 0), min(a1, n_a - 1), max(b0, 0), min(b1, n_b - 1))
    dropped = int(np.sum((la < span[0]) | (la > span[1]) | (lb < span[2]) | (lb > span[3])))
    return span, {"method": "free-end DP", "ratio": float(res.ratio), "ratios": [float(x) for x in res.ratios],
                  "dp_span_a": [float(x * (n_a - 1)) for x in res.span0],
                  "dp_span_b": [float(x * (n_b - 1)) for x in res.span1],
                  "dropped_landmarks": dropped}
