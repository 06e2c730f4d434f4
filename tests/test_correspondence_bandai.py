"""Whole real takes (the shared Bandai-Namco walks, no cut; issue #16): with select: matched and free ends, every
matched knee crossing of the retimed B lands within 1 frame (30 fps) of A's, found again on the output; the
median and max are printed against a uniform stretch and DTW on joint-angle velocities (measured at the same
pairs)."""

import warnings

import numpy as np
import pytest
from shared_data import BANDAI, needs_bandai

from pipeline.config import load_config
from pipeline.io.bvh import read_bvh
from pipeline.jobs.options import unroll_options
from pipeline.jobs.retime_blend import retime_job
from pipeline.landmarks.events import detect_events
from pipeline.match.dtw import dtw_warp
from pipeline.unroll.pair_lift import unroll_pair

PAIRS = [
    ("dataset-1_walk_normal_001", "dataset-1_walk_tired_001"),
    ("dataset-2_walk_normal_001", "dataset-2_walk_exhausted_001"),
    ("dataset-2_walk_normal_001", "dataset-2_walk_elderly_001"),
]


@needs_bandai
@pytest.mark.parametrize(("name_a", "name_b"), PAIRS)
def test_matched_knee_crossings_of_whole_bandai_takes_land_within_a_frame(name_a, name_b):
    a, b = read_bvh(BANDAI / f"{name_a}.bvh"), read_bvh(BANDAI / f"{name_b}.bvh")
    cfg = load_config(None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = retime_job(a, b, cfg)
    lm = res.record["landmarks"]
    pairs = [p for p in lm["correspondence"]["pairs"] if p["a"]["kind"] == "knee"]
    assert len(pairs) >= 8
    fa = np.array([p["a"]["frame"] for p in pairs])
    fb = np.array([p["b"]["frame"] for p in pairs])
    to30 = b.frame_time_s * 30.0  # B frames -> frames at 30 fps
    # Ours, found again on the output: the retimed B's crossing of the same side nearest each matched one of A.
    a0 = res.record["span"]["a_frames"][0]
    out = detect_events(res.motion).of_kind("knee")
    ours = np.array([min(abs(e.frame + a0 - p["a"]["frame"]) for e in out if e.side == p["a"]["side"])
                     for p in pairs]) * a.frame_time_s * 30.0
    # The baselines at the same pairs: where their warps put A's crossing in B, against B's partner.
    ca, cb = unroll_pair(a, b, unroll_options(cfg))
    uniform = np.abs(fa * (b.n_frames - 1) / (a.n_frames - 1) - fb) * to30
    d = dtw_warp(ca.matching_values, cb.matching_values, a.frame_time_s, b.frame_time_s)
    dtw = np.abs(np.interp(fa - ca.first_frame, np.arange(d.warp_frames.size), d.warp_frames)
                 + cb.first_frame - fb) * to30
    print(f"\n{name_b} onto {name_a}: {len(pairs)} matched knee crossings, {sum(lm['unmatched'])} events "
          f"unmatched; frames at 30 fps, median / max: ours {np.median(ours):.3f} / {ours.max():.3f}, uniform "
          f"{np.median(uniform):.2f} / {uniform.max():.2f}, DTW {np.median(dtw):.2f} / {dtw.max():.2f}")
    assert ours.max() < 1.0
    assert ours.max() < dtw.max() and ours.max() < uniform.max()
