"""Tests of pipeline.viz.curves2d: the 2-D experiments of issue 7 at low resolution, and the figure files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.viz import curves2d as c2


@pytest.fixture(scope="module")
def ex() -> c2.Experiments:
    return c2.run_experiments("low")


def _local_extrema(y: np.ndarray, t: np.ndarray, kind: str) -> np.ndarray:
    """Interior strict local maxima/minima of sampled values (independent of the module's own search)."""
    s = y if kind == "max" else -y
    i = np.arange(1, y.size - 1)
    return t[i[(s[i] > s[i - 1]) & (s[i] > s[i + 1])]]


def _dense_extrema() -> dict[str, np.ndarray]:
    c0, c1, _ = c2.open_curves(20001)
    t = np.linspace(0.0, 1.0, 20001)
    return {
        "max0": _local_extrema(c0[:, 1], t, "max"),
        "min0": _local_extrema(c0[:, 1], t, "min"),
        "max1": _local_extrema(c1[:, 1], t, "max"),
        "min1": _local_extrema(c1[:, 1], t, "min"),
    }


def test_open_curves_have_three_and_two_maxima() -> None:
    e = _dense_extrema()
    assert e["max0"].size == 3 and e["min0"].size == 2
    assert e["max1"].size == 2 and e["min1"].size == 1


def test_without_landmarks_first_and_last_maxima_match(ex: c2.Experiments) -> None:
    e = ex.open["free"]
    ext = _dense_extrema()
    t = np.linspace(0.0, 1.0, e.phi.size)
    mapped = np.interp(ext["max0"][[0, -1]], t, e.phi)
    np.testing.assert_allclose(mapped, ext["max1"][[0, -1]], atol=0.02)
    # the middle maximum of c0 has no partner: it is squeezed between c1's maxima
    middle = np.interp(ext["max0"][1], t, e.phi)
    assert ext["max1"][0] + 0.05 < middle < ext["max1"][1] - 0.05
    assert np.all(np.diff(e.phi) > 0) and e.phi[0] == 0.0 and e.phi[-1] == 1.0


@pytest.mark.parametrize("key", ["merge_first", "merge_last", "min_to_min"])
def test_open_landmark_choices_are_met(ex: c2.Experiments, key: str) -> None:
    e = ex.open[key]
    ext = _dense_extrema()
    t = np.linspace(0.0, 1.0, e.phi.size)
    residuals = np.interp(e.theta0, t, e.phi) - e.theta1  # recomputed from the warp's node values
    np.testing.assert_allclose(residuals, e.residuals, atol=1e-12)
    assert np.max(np.abs(residuals)) < 1e-2
    # the landmarks are the extrema the figure's caption names (checked against the dense extrema)
    every0 = np.concatenate([ext["max0"], ext["min0"]])
    every1 = np.concatenate([ext["max1"], ext["min1"]])
    for a, b in zip(e.theta0, e.theta1, strict=True):
        assert np.min(np.abs(every0 - a)) < 1e-3 and np.min(np.abs(every1 - b)) < 1e-3
    # a landmark choice costs energy over the free optimum
    assert e.energy > ex.open["free"].energy


def test_merge_first_folds_two_maxima_into_one(ex: c2.Experiments) -> None:
    e = ex.open["merge_first"]
    ext = _dense_extrema()
    t = np.linspace(0.0, 1.0, e.phi.size)
    mapped = np.interp(ext["max0"], t, e.phi)
    # c0's first two maxima both land within the first bump of c1 (around its maximum), the third on the last
    assert abs(mapped[0] - ext["max1"][0]) < 0.05 and abs(mapped[1] - ext["max1"][0]) < 0.05
    assert abs(mapped[2] - ext["max1"][1]) < 0.02


def _circ(x: np.ndarray) -> np.ndarray:
    return np.mod(x + 0.5, 1.0) - 0.5


def test_hand_outlines_and_fingertips() -> None:
    for spec, start in ((c2.HAND_SPREAD, 0.0), (c2.HAND_CLOSED, c2.HAND_CLOSED_START)):
        pts, tips = c2.hand_outline(spec, 200, start_fraction=start)
        assert pts.shape == (200, 2)
        # counter-clockwise (positive signed area) and the fingertips are the farthest points of their fingers
        x, y = pts[:, 0], pts[:, 1]
        assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0
        r = np.linalg.norm(pts, axis=1)
        for name, length in zip(c2.FINGERS, spec.lengths, strict=True):
            k = int(round(tips[name] * 200)) % 200
            assert r[k] == pytest.approx(spec.palm_radius + length, abs=0.05)


@pytest.mark.parametrize("key", ["hands_landmarks", "hands_unsuitable"])
def test_hand_landmarks_are_met(ex: c2.Experiments, key: str) -> None:
    e = ex.closed[key]
    n = e.match.phi.size - 1
    direct = _circ(np.interp(e.theta0, np.arange(n + 1) / n, e.match.phi) - e.theta1)
    np.testing.assert_allclose(direct, e.match.residuals, atol=1e-12)
    assert np.max(np.abs(direct)) < 1e-2


def test_hands_without_landmarks_find_the_start_point_and_fingers(ex: c2.Experiments) -> None:
    e = ex.closed["hands_free"]
    n = e.c0.shape[0]
    _, tips0 = c2.hand_outline(c2.HAND_SPREAD, n)
    _, tips1 = c2.hand_outline(c2.HAND_CLOSED, n, start_fraction=c2.HAND_CLOSED_START)
    phi = e.match.phi
    for finger in ("ring", "middle", "index"):
        mapped = np.interp(tips0[finger], np.arange(n + 1) / n, phi)
        assert abs(_circ(mapped - tips1[finger])) < 0.03, finger
    # the unsuitable correspondence (off by one finger) is far more expensive than the natural one
    assert ex.closed["hands_unsuitable"].match.energy > 1.5 * ex.closed["hands_landmarks"].match.energy
    # the geodesic starts at c0 and ends at c1 o phi (up to translation)
    first, last = e.curves[0], e.curves[-1]
    np.testing.assert_allclose(first - first.mean(0), e.c0 - e.c0.mean(0), atol=1e-9)
    target = c2.closed_curve(e.match.q1_matched)
    np.testing.assert_allclose(last - last.mean(0), target - target.mean(0), atol=1e-6)


def test_figures_are_written(ex: c2.Experiments, tmp_path: Path) -> None:
    paths = c2.make_figures(tmp_path / "figs", resolution="low", experiments=ex)
    assert len(paths) == 4
    for p in paths:
        assert p.exists() and p.stat().st_size > 10_000
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # atomic writes leave no temporary files behind
    assert sorted(x.name for x in (tmp_path / "figs").iterdir()) == sorted(p.name for p in paths)


def test_unknown_resolution_is_rejected() -> None:
    with pytest.raises(ValueError, match="resolution"):
        c2.run_experiments("medium")
