"""The benchmarks bench/quality.py and bench/pipeline.py run in --quick mode; the figures they print are checked.

Each printed figure is checked against a target, an independent recomputation (frame counts and channel counts
from the files, the knee crossings and the uniform-stretch column recomputed here from the clips) or the other
figures it is made of (a ratio against its numerator and denominator, stage shares against the stage times, a
maximum against the values it is the maximum of), to the precision it is printed with.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from shared_data import BANDAI, needs_bandai

from pipeline.io.bvh import read_bvh
from pipeline.landmarks.knee_crossings import LandmarkOptions, detect_knee_crossings

REPO = Path(__file__).resolve().parents[1]
FLOAT = r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?"
QUICK_FRAMES = 400  # bench/pipeline.py --quick: two 400-frame clips
QUICK_FPS = 120.0
K = 3  # bench/quality.py: the first 3 common crossings drive the match, the rest are held out


def _run(script: str) -> str:
    env = dict(os.environ)
    env.setdefault("NUMBA_CACHE_DIR", str(REPO / ".numba_cache"))
    res = subprocess.run([sys.executable, str(REPO / "bench" / script), "--quick"], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, f"{script} --quick exited {res.returncode}:\n{res.stdout}\n{res.stderr}"
    return res.stdout


def _floats(text: str) -> list[float]:
    return [float(x) for x in re.findall(FLOAT, text)]


def _line(out: str, pattern: str) -> re.Match:
    m = re.search(pattern, out, re.M)
    assert m, f"no line matching {pattern!r} in:\n{out}"
    return m


# ---------------------------------------------------------------------------------------------------------------
# bench/quality.py --quick


def _sections(out: str) -> dict[str, str]:
    """The output of each span (``== whole clips, ...``), keyed by span."""
    parts = re.split(r"^== (\w+) clips, .*==$", out, flags=re.M)
    return dict(zip(parts[1::2], parts[2::2], strict=True))


def _method_row(section: str) -> dict[str, float | str]:
    m = _line(section, rf"^dataset-1 normal->tired\s+(\d+)\s+((?:{FLOAT} /\s*{FLOAT}\s+){{4}})(yes|NO)\s+"
                       rf"({FLOAT})x\s+(<|>=)$")
    pairs = np.array(_floats(m.group(2))).reshape(4, 2)
    row: dict = {"held": int(m.group(1)), "best": m.group(3) == "yes", "ratio": float(m.group(4)),
                 "vs_er": m.group(5)}
    for name, (mean, mx) in zip(("uniform", "dtw", "elastic-reparam", "elastic-landmarks"), pairs, strict=True):
        row[name] = (float(mean), float(mx))
    return row


def _crossings(path: Path) -> tuple[np.ndarray, int, float]:
    """Knee crossings (frames), frame count and frame time of a clip, by the landmark stage's default options."""
    m = read_bvh(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = detect_knee_crossings(m, LandmarkOptions())
    return np.asarray(res.events_frame, dtype=np.float64), m.n_frames, m.frame_time_s


@needs_bandai
def test_quality_quick_figures():
    out = _run("quality.py")
    assert "pairs: dataset-1_walk_normal_001 onto dataset-1_walk_tired_001" in out
    sections = _sections(out)
    assert set(sections) == {"whole", "cropped", "partial"}

    # Independent: the files' frame counts and the knee crossings detected here, on the whole clips.
    la, n_a, dt_a = _crossings(BANDAI / "dataset-1_walk_tired_001.bvh")
    lb, n_b, _ = _crossings(BANDAI / "dataset-1_walk_normal_001.bvh")
    common = min(la.size, lb.size)
    assert common > K, "the pair must have held-out crossings"
    # The uniform stretch (phi = id in normalised time) shows B's crossing f at A frame f (n_a - 1) / (n_b - 1).
    uniform_ms = np.abs(lb[K:common] * (n_a - 1) / (n_b - 1) - la[K:common]) * dt_a * 1e3

    verdicts = {}
    for span, text in sections.items():
        row = _method_row(text)
        detail = _line(text, r"found A=(\d+) B=(\d+) common=(\d+) frames A=(\d+) B=(\d+) \| EL err \[([^\]]*)\] \| "
                             r"resid \[([^\]]*)\]")
        found_a, found_b, n_common, frames_a, frames_b = (int(detail.group(i)) for i in range(1, 6))
        assert (found_a, found_b, n_common) == (la.size, lb.size, common)
        assert row["held"] == common - K
        if span == "whole":
            assert (frames_a, frames_b) == (n_a, n_b)
            np.testing.assert_allclose(row["uniform"], (uniform_ms.mean(), uniform_ms.max()), atol=0.051)
        else:  # a crop keeps part of each clip
            assert 2 <= frames_a <= n_a and 2 <= frames_b <= n_b
        for method in ("uniform", "dtw", "elastic-reparam", "elastic-landmarks"):
            mean, mx = row[method]
            assert 0.0 <= mean <= mx, (span, method)
        # EL's mean / max are those of its signed held-out errors (printed to 1 ms), one per held-out crossing.
        errs = np.array(_floats(detail.group(6)))
        assert errs.size == row["held"]
        el_mean, el_max = row["elastic-landmarks"]
        assert abs(np.abs(errs).mean() - el_mean) <= 0.5 + 0.05 and abs(np.abs(errs).max() - el_max) <= 0.5 + 0.05
        # Residuals at the K landmarks that drive the match: well within a frame (docs/design.md section 4).
        resid = np.array(_floats(detail.group(7)))
        assert resid.size == K and np.all(np.abs(resid) <= 0.05)
        # The verdict columns follow from the means: EL best = below both baselines; EL/base over the better one.
        base = min(row["uniform"][0], row["dtw"][0])
        assert row["best"] == (el_mean < base)
        assert row["ratio"] == pytest.approx(el_mean / base, rel=0.06, abs=0.006)
        assert row["vs_er"] == ("<" if el_mean < row["elastic-reparam"][0] else ">=") or (
            abs(el_mean - row["elastic-reparam"][0]) <= 0.05)  # equal to the printed precision: either sign
        verdicts[span] = row["best"]

        # The landmark-weight sweep: max |res| is the largest printed residual; a larger weight pulls the
        # landmarks closer, and at 1e6 they are within 0.01 frames.
        sweep = re.findall(rf"^(1e\+0\d)\s+((?:{FLOAT}\s+){{3}})({FLOAT})\s+({FLOAT}) /\s*({FLOAT})\s+(dp|refined)",
                           text, re.M)
        assert [w for w, *_ in sweep] == ["1e+04", "1e+06"]
        max_res = []
        for _w, res, mres, hmean, hmax, _winner in sweep:
            r = np.array(_floats(res))
            assert float(mres) == pytest.approx(np.abs(r).max(), abs=0.0015)
            assert 0.0 <= float(hmean) <= float(hmax)
            max_res.append(float(mres))
        assert max_res[0] < 1.0 and max_res[1] <= 0.01 and max_res[1] <= max_res[0]

    summary = out[out.index("summary: elastic-landmarks closest on every pair?"):]
    for span, best in verdicts.items():
        got = _line(summary, rf"^\s+{span}, euler/body \(default\)\s+(YES|no)").group(1)
        assert got == ("YES" if best else "no"), span


# ---------------------------------------------------------------------------------------------------------------
# bench/pipeline.py --quick


def test_pipeline_quick_figures():
    out = _run("pipeline.py")
    clips = _line(out, rf"^clips: A (\d+) frames, B (\d+) frames, (\d+) joints, (\d+) channels, ({FLOAT}) \+ "
                       rf"({FLOAT}) MB of BVH")
    n_a, n_b, joints, channels = (int(clips.group(i)) for i in range(1, 5))
    size_a = float(clips.group(5))
    assert (n_a, n_b, joints) == (QUICK_FRAMES, QUICK_FRAMES, 30)
    assert channels == 6 + 3 * (joints - 1)  # a 6-channel root, three rotations on every other joint

    # The process table: each /target column is its figure over the target (2 s warm, 500 MB).
    wall, wall_ratio, rss, rss_ratio = (float(x) for x in _line(
        out, rf"^\s+warm, best of 1\s+({FLOAT})\s+({FLOAT})x\s+({FLOAT})\s+({FLOAT})x$").groups())
    assert 0.0 < wall < 120.0 and 10.0 < rss < 100000.0
    assert wall_ratio == pytest.approx(wall / 2.0, abs=0.006)
    assert rss_ratio == pytest.approx(rss / 500.0, abs=0.006)
    warm_runs = _floats(_line(out, r"^\s+warm runs, s: (.*)$").group(1))
    assert min(warm_runs) == pytest.approx(wall, abs=0.0006)
    # Outputs: the retimed BVH has A's frame count and B's channels, so about A's size; USD and sidecar written.
    outputs = dict(re.findall(rf"(out\.\w+(?:\.\w+)?) ({FLOAT}) MB", out))
    assert set(outputs) == {"out.bvh", "out.bvh.json", "out.usda"}
    assert abs(float(outputs["out.bvh"]) - size_a) <= 0.1 * size_a + 0.011
    assert float(outputs["out.usda"]) > 0.0

    imports = _line(out, rf"import pipeline\.cli\.main\"` ({FLOAT}) s wall; .*\) ({FLOAT}) s \(best of")
    imp_cli, imp_all = float(imports.group(1)), float(imports.group(2))
    assert 0.0 < imp_cli < imp_all  # the CLI module imports the heavy stages lazily

    # Stage table: the stages add up to most of the total (the rest is untimed glue: the unit check, the run
    # record), each share is its time over the total, and the sub-stages of the match fit inside it.
    rows = {name: (float(first), float(later), float(share)) for name, first, later, share in re.findall(
        rf"^  ([a-z_.]+)\s+({FLOAT})\s+({FLOAT})\s+({FLOAT})%$", out, re.M)}
    stages = ("parse", "unroll", "landmarks", "match", "retime", "export")
    assert set(stages) | {"total"} <= set(rows)
    for col in (0, 1):
        staged = sum(rows[s][col] for s in stages)
        assert 0.8 * rows["total"][col] <= staged <= rows["total"][col] + 0.0005 * 7
        assert rows["match.align"][col] <= rows["match"][col] + 0.001
        assert rows["match.dp"][col] + rows["match.refine"][col] <= rows["match.align"][col] + 0.002
    total = rows["total"][1]
    for name, (_first, later, share) in rows.items():
        # share = later / total from unrounded times, printed to 0.05 %; the printed later and total are rounded
        # to 0.5 ms each, so the ratio of the printed values is off by up to 100 (0.0005 / total) (1 + later / total).
        tol = 0.05 + 100.0 * 0.0005 / total * (1.0 + later / total)
        assert share == pytest.approx(100.0 * later / total, abs=1.01 * tol), name
    assert rows["total"][2] == 100.0

    # Landmarks: three crossings in each 400-frame walk, all used, residual under a frame; the working grid is
    # max of the matched spans' frame counts (docs/design.md section 4; free ends match the spans).
    lm = _line(out, rf"landmarks: found A/B \[(\d+), (\d+)\], used (\d+), worst residual ({FLOAT}) ms; grid (\d+) "
                    r"nodes, winner (dp|refined); matched span A \[(\d+), (\d+)\], B \[(\d+), (\d+)\]$")
    found_a, found_b, used = (int(lm.group(i)) for i in (1, 2, 3))
    # The default select: matched pairs events of every kind (knee crossings of both sides, starts, stops) and
    # leaves the unpaired ones out, so the landmarks used are at most the smaller count (the paper's first:K used
    # exactly min(found)).
    assert 2 <= used <= min(found_a, found_b)
    assert 0.0 <= float(lm.group(4)) < 1e3 / QUICK_FPS
    a0, a1, b0, b1 = (int(lm.group(i)) for i in (7, 8, 9, 10))
    assert 0 <= a0 < a1 < n_a and 0 <= b0 < b1 < n_b  # match.ends: free matches the spans (inclusive frames)
    assert int(lm.group(5)) == max(a1 - a0 + 1, b1 - b0 + 1)

    pays = _line(out, rf"imports \(({FLOAT}) s, pxr included\) and first-call stages \(({FLOAT}) s, .* later calls "
                      rf"take ({FLOAT}) s$")
    assert float(pays.group(1)) == imp_all
    assert float(pays.group(2)) == rows["total"][0] and float(pays.group(3)) == total

    verdict = _line(out, r"^targets (MET|NOT met): warm wall").group(1)
    assert verdict == ("MET" if wall < 2.0 and rss < 500.0 else "NOT met")
