"""The sliding a viewer sees (pipeline.metrics.sliding, issue 25): a slide the output's own detector misses is counted,
the measure shares no code with what it judges, and generator blends with different step counts and styles keep their
contacts by it (the raw blends do not)."""

import ast
from pathlib import Path

import numpy as np
import pytest
from blend_bounds import measure_blends
from shared_data import SAMPLES

from pipeline.config import Config
from pipeline.contacts.detect import detect_contacts
from pipeline.io.bvh import read_bvh
from pipeline.jobs.retime_blend import retime_job
from pipeline.metrics.clip import contact_quality
from pipeline.metrics.sliding import viewer_sliding

ROOT = Path(__file__).resolve().parents[1]


def _slid(m, side: str, speed_m_s: float, mpu: float = 0.01):
    """``m`` with its root carried forward at ``speed_m_s`` through the middle of one stance of ``side`` (the
    planted foot slides with it; afterwards the root keeps the offset), and that stance's frames."""
    c = detect_contacts(m)
    a, b = max(c.intervals(side), key=lambda iv: iv[1] - iv[0])
    a, b = a + 2, b - 2
    k = np.arange(m.n_frames)
    offset = np.clip(k - a, 0, b - a) * m.frame_time_s * speed_m_s / mpu  # file units (cm)
    values = m.values.copy()
    col = m.skeleton.channel_index(0, "Zposition")
    values[:, col] += offset
    return m.with_values(values), (a, b)


def test_a_slide_the_detector_misses_is_counted():
    """A planted stance made to slide at 0.6 m/s: the clip's own detector no longer finds the foot planted there
    (so the contact quality on detected contacts does not see the slide), while the viewer's measure, on the
    input's stance through the (identity) warp and the low and slow frames, counts it."""
    m = read_bvh(SAMPLES / "walk_6steps.bvh")
    # 0.6 m/s: the detector's speed gate is relative to the clip's swing speed (issue 24) and keeps a landing that
    # still slides a little planted, so the slide it misses is a faster one
    slid, (a, b) = _slid(m, "left", 0.6)
    assert detect_contacts(slid).planted["left"][a + 1:b].mean() < 0.2  # the detector misses the slide
    frames = np.arange(m.n_frames, dtype=float)
    before = viewer_sliding(m, [m], [frames], [1.0], 0.01)
    after = viewer_sliding(slid, [m], [frames], [1.0], 0.01)
    assert before["ratio"] == pytest.approx(1.0)
    # The slide is counted: the sliding steps' share of 0.6 m/s, at least half of the frames' worth.
    counted = after["output_m_s"] - before["output_m_s"]
    share = (b - a) / sum(after["output"]["expected_frames"].values())
    assert counted > 0.5 * 0.6 * share
    assert after["ratio"] > 2.0
    # On the detected contacts the slide is all but invisible: under a fifth of what the viewer's measure adds.
    detected = contact_quality(slid, meters_per_unit=0.01)["foot_sliding_m_s"]
    assert detected - contact_quality(m, meters_per_unit=0.01)["foot_sliding_m_s"] < 0.2 * counted


def test_the_measure_shares_no_code_with_contacts():
    """pipeline.metrics.sliding imports nothing of pipeline.contacts (or of the IK) it judges."""
    tree = ast.parse((ROOT / "pipeline" / "metrics" / "sliding.py").read_text())
    names = [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)] + \
        [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    assert names and not [n for n in names if n and ("contacts" in n or "leg_ik" in n)]


#: Generator pairs: different step counts (6 against 4), styles (a limp, a turn, an obstacle's high step).
PAIRS = {"6-4 steps": ("walk_6steps", "walk_4steps"), "limp": ("walk_6steps", "walk_limp_left"),
         "turning": ("walk_4steps", "walk_turning"), "obstacle": ("walk_6steps", "walk_obstacle")}
TAUS = (0.25, 0.5, 0.75)


@pytest.fixture(scope="module")
def generator_blends():
    return measure_blends(PAIRS, lambda name, _cfg: read_bvh(SAMPLES / f"{name}.bvh"), TAUS)


@pytest.mark.parametrize("tau", TAUS)
@pytest.mark.parametrize("name", list(PAIRS))
def test_generator_blends_keep_their_contacts(generator_blends, name, tau):
    ok, s = generator_blends[name, "preserve", tau]
    assert all(ok.values()), (ok, s["ratio"], s["output"])


@pytest.mark.parametrize("name", list(PAIRS))
def test_raw_generator_blends_fail_the_bounds(generator_blends, name):
    """The same bounds catch the uncorrected blend (so the test above can fail)."""
    ok, s = generator_blends[name, "off", 0.5]
    assert not ok["sliding"], s


def test_retime_and_loop_record_the_same_measure():
    """A retime with --contacts preserve and a loop record ``sliding`` (the blend's keys), and the retime's
    preserved output slides less than the plain retime by it."""
    from pipeline.loop import loop_job

    a, b = SAMPLES / "walk_6steps.bvh", SAMPLES / "walk_limp_left.bvh"
    got = {mode: retime_job(a, b, Config(), usd=False, contacts=mode).record["sliding"]
           for mode in ("preserve", "off")}
    for s in got.values():
        assert {"output_m_s", "worse_input_m_s", "ratio"} <= set(s)
    assert got["preserve"]["ratio"] <= 1.2
    assert got["preserve"]["output_m_s"] < got["off"]["output_m_s"]
    loop = loop_job(a, Config()).record["sliding"]
    assert loop["ratio"] is not None and loop["ratio"] <= 1.2


def test_contacts_bench_quick_prints_its_figures():
    """bench/contacts.py --quick: the contacts' cost and the viewer's measure, its ratio the quotient of the two
    speeds it prints (to their printed precision)."""
    import os
    import re
    import subprocess
    import sys

    env = dict(os.environ)
    env.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba_cache"))
    res = subprocess.run([sys.executable, str(ROOT / "bench" / "contacts.py"), "--quick"], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    ms = re.search(r"add (\d+\.\d) ms to a blend of two 400-frame clips", res.stdout)
    assert ms and float(ms.group(1)) > 0.0
    m = re.search(r"planted foot: (\d+\.\d{4}) m/s, worse input (\d+\.\d{4}) m/s, ratio (\d+\.\d{3})", res.stdout)
    assert m, res.stdout
    out_, worse, ratio = (float(x) for x in m.groups())
    assert worse > 0.0
    lo, hi = (out_ - 5e-5) / (worse + 5e-5), (out_ + 5e-5) / (worse - 5e-5)
    assert lo - 5e-4 <= ratio <= hi + 5e-4


def test_expected_frames_weigh_a_steps_edges_and_skip_out_of_step_stances():
    """expected_mask on made-up stances (identity warps): the same step planted 4 frames later in B ends 2 frames
    later at tau 1/2 and 1 at tau 1/4; a stance of A inside which B takes a whole step is not carried (the output's
    own low and slow frames still are)."""
    from pipeline.metrics.sliding import expected_mask

    n = 60
    f = np.arange(n, dtype=float)
    a = np.zeros(n, dtype=bool)
    a[10:21] = True
    b = np.roll(a, 4)
    own = np.zeros(n, dtype=bool)
    for w, shift in ((0.5, 2), (0.25, 1), (0.0, 0)):
        got = np.flatnonzero(expected_mask(own, [a, b], [f, f], [1.0 - w, w]))
        assert (got[0], got[-1]) == (10 + shift, 20 + shift)
    standing = np.zeros(n, dtype=bool)
    standing[5:50] = True
    walking = np.zeros(n, dtype=bool)
    walking[5:15] = walking[25:35] = walking[45:55] = True
    assert not expected_mask(own, [standing, walking], [f, f], [0.5, 0.5]).any()
    own[30:33] = True
    np.testing.assert_array_equal(expected_mask(own, [standing, walking], [f, f], [0.5, 0.5]), own)
