"""Blend quality (issue 5): end-pose drift over 12 gait cycles with anchoring, and the four methods compared on
synthetic pairs by the metrics of docs/design.md section 6 (sub-threshold steps, foot sliding).

Thresholds are stated here; the measured figures are printed (``pytest -s``), never stored as expectations.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from pipeline.blend.curves import METHODS
from pipeline.body.motion import Motion
from pipeline.config import load_config
from pipeline.jobs.pair import prepare_pair
from pipeline.jobs.retime_blend import blend_job
from pipeline.landmarks.knee_crossings import LandmarkOptions, detect_knee_crossings
from pipeline.metrics.clip import compare_metrics, end_pose_drift
from pipeline.synth.gait import GaitParams, generate

DRIFT_LIMIT_DEG = 1.0


def clip(**kw) -> Motion:
    base = dict(fps=60.0, start_frames=15, stop_frames=15, jitter_deg=0.2, seed=1)
    base.update(kw)
    return generate(GaitParams(**base))[0]


# ---------------------------------------------------------------------------------------------------------------
# 12 gait cycles at tau = 0.5: anchoring keeps the end pose


@pytest.fixture(scope="module")
def long_pair() -> tuple[Motion, Motion]:
    """24 steps (12 cycles) at 30 fps, two cadences and strides; no standing ends, so every frame is gait."""
    a = clip(n_steps=24, fps=30.0, cadence=105.0, stride_length=125.0, start_frames=0, stop_frames=0, seed=1)
    b = clip(n_steps=24, fps=30.0, cadence=125.0, stride_length=150.0, arm_swing=30.0, start_frames=0,
             stop_frames=0, seed=2)
    return a, b


def _drift_of_a_pure_lift(a: Motion, b: Motion) -> None:
    """Sanity of the metric (independent): a clip against itself has zero drift; +360 on B changes nothing."""
    assert end_pose_drift(a, a, a, 0.5)["max_abs_deg"] == 0.0
    b2 = b.with_values(b.values + 360.0 * np.array([lab.endswith("rotation") for lab in
                                                    b.skeleton.channel_labels()], dtype=float))
    assert end_pose_drift(b, b, b2, 1.0)["max_abs_deg"] < 1e-9


@pytest.mark.parametrize("select", ["all", "common-prefix"])
def test_twelve_cycle_blend_has_no_end_pose_drift_with_anchoring(long_pair, select):
    a, b = long_pair
    _drift_of_a_pure_lift(a, b)
    anchored = blend_job(a, b, load_config(None, {"landmarks": {"select": select}}), tau=0.5,
                         method="elastic-landmarks")
    free = blend_job(a, b, load_config(None, {"landmarks": {"select": select}, "blend": {"anchoring": False}}),
                     tau=0.5, method="elastic-landmarks")
    n_landmarks = len(anchored.record["landmarks"]["a_frames"])
    assert n_landmarks >= 11, f"expected the 12 knee crossings of a 12-cycle walk as landmarks, got {n_landmarks}"
    d_anchored = end_pose_drift(anchored.motion, a, b, 0.5)
    d_free = end_pose_drift(free.motion, a, b, 0.5)
    print(f"\n12 cycles, {n_landmarks} landmarks ({select}): end-pose drift anchored "
          f"{d_anchored['max_abs_deg']:.3g} deg, unanchored {d_free['max_abs_deg']:.3g} deg "
          f"({d_free['worst_joint']}); anchor corrections max {anchored.record['anchor_corrections_max']:.3g}")
    assert d_anchored["max_abs_deg"] < DRIFT_LIMIT_DEG
    assert d_free["max_abs_deg"] > d_anchored["max_abs_deg"], "anchoring should matter on 12 cycles"


# ---------------------------------------------------------------------------------------------------------------
# Four methods on synthetic pairs: steps and foot sliding

#: Same step counts in A and B; cadence, stride, limp, an obstacle step and the standing time before and after the
#: walk differ, so that under the identity warp (linear, elastic) the steps of A and B are out of phase: the case the
#: landmark-guided warp is for.
PAIRS = {
    "4steps": (dict(n_steps=4, cadence=100.0, stride_length=120.0, start_frames=10, stop_frames=50),
               dict(n_steps=4, cadence=130.0, stride_length=150.0, limp=0.4, start_frames=60, stop_frames=10,
                    seed=2)),
    "6steps": (dict(n_steps=6, cadence=105.0, stride_length=125.0, start_frames=10, stop_frames=50),
               dict(n_steps=6, cadence=125.0, stride_length=145.0, limp=0.5, start_frames=60, stop_frames=10,
                    seed=2)),
    "obstacle": (dict(n_steps=6, cadence=110.0, start_frames=10, stop_frames=50),
                 dict(n_steps=6, cadence=120.0, stride_length=140.0, obstacle_step=2, start_frames=60,
                      stop_frames=10, seed=2)),
}


def _events(m: Motion, options: LandmarkOptions) -> list[float]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return [float(x) for x in detect_knee_crossings(m, options).events_frame]


@pytest.mark.parametrize("name", list(PAIRS))
def test_elastic_landmarks_has_full_steps_and_less_sliding_than_linear_and_elastic(name):
    kw_a, kw_b = PAIRS[name]
    a, b = clip(**kw_a), clip(**kw_b)
    cfg = load_config(None, {"landmarks": {"select": "all"}})
    options = LandmarkOptions.from_config(cfg.landmarks, cfg.unroll, tpose="keep")
    ev_a, ev_b = _events(a, options), _events(b, options)
    assert len(ev_a) == len(ev_b) == kw_a["n_steps"] // 2, "one knee crossing per gait cycle in each input"
    pair = prepare_pair(a, b, cfg)
    sliding, sub = {}, {}
    for method in METHODS:
        res = blend_job(a, b, cfg, tau=0.5, method=method, pair=pair)
        m = compare_metrics(res.motion, a, b, 0.5, events={"out": _events(res.motion, options), "a": ev_a,
                                                           "b": ev_b})
        sliding[method] = m["foot_sliding"]["out_m_s"]
        sub[method] = m["steps"]["out_sub_threshold"]
        if method == "elastic-landmarks":
            steps_out = m["steps"]["out"]
            inputs = (m["foot_sliding"]["a_m_s"], m["foot_sliding"]["b_m_s"])
    print(f"\n{name}: foot sliding (m/s) " + ", ".join(f"{k} {v:.4f}" for k, v in sliding.items())
          + f"; inputs A {inputs[0]:.4f}, B {inputs[1]:.4f}; sub-threshold steps {sub}")
    # Steps: a knee crossing counts when its swing amplitude exceeds 30% of the clip's median (docs/design.md 6).
    assert sub["elastic-landmarks"] == [], f"elastic-landmarks has sub-threshold steps at {sub['elastic-landmarks']}"
    assert steps_out == len(ev_a)
    # Sliding: mean horizontal foot speed in contact (contact = toe or ankle below 3% of the leg length).
    for other in ("linear", "elastic"):
        assert sliding["elastic-landmarks"] < sliding[other], (
            f"{name}: elastic-landmarks slides {sliding['elastic-landmarks']:.4f} m/s, {other} {sliding[other]:.4f}"
        )
