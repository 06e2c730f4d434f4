"""Tests of pipeline/viz/: valid, deterministic, correctly sized PNGs written atomically; clear errors.

The motions are built by hand (tests/hand_walker.py: a 9-joint walker in metres, Y up), so the tests do not depend
on the generator.
"""

from __future__ import annotations

import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from hand_walker import walker
from matplotlib import _pylab_helpers
from matplotlib.image import imread

from pipeline import viz

REPO = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def png_size(data: bytes) -> tuple[int, int]:
    """Width and height from the IHDR chunk (which must come first), checking its CRC."""
    assert data[:8] == PNG_MAGIC
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and length == 13
    body = data[16:29]
    (crc,) = struct.unpack(">I", data[29:33])
    assert zlib.crc32(kind + body) == crc
    w, h = struct.unpack(">II", body[:8])
    assert data.endswith(b"IEND\xaeB`\x82")
    return w, h


def check_png(path: Path, size_px: tuple[int, int]) -> bytes:
    data = path.read_bytes()
    assert len(data) > 1000
    assert png_size(data) == size_px
    return data


def no_temporaries(folder: Path, expected: set[str]) -> None:
    assert {p.name for p in folder.iterdir()} == expected


def no_pyplot_figures() -> None:
    assert _pylab_helpers.Gcf.get_all_fig_managers() == []


def has_colour(path: Path, hex_colour: str, min_pixels: int = 20) -> bool:
    rgb = np.array([int(hex_colour[i:i + 2], 16) for i in (1, 3, 5)]) / 255.0
    img = imread(path)[..., :3]
    return int(np.sum(np.all(np.abs(img - rgb) < 0.02, axis=-1))) >= min_pixels


# ---------------------------------------------------------------------------------------------------------------
# Helpers


def test_forward_axis_follows_travel_direction_and_sign():
    np.testing.assert_allclose(viz.forward_axis_of(walker()), [0, 0, 1], atol=1e-9)
    d = viz.forward_axis_of(walker(heading_deg=45.0))
    np.testing.assert_allclose(d, [np.sqrt(0.5), 0, np.sqrt(0.5)], atol=1e-6)
    np.testing.assert_allclose(viz.forward_axis_of(walker(speed_m_s=-1.0)), [0, 0, -1], atol=1e-9)
    # A clip that never moves horizontally: the fallback +Z (BVH's usual facing), and +Y when Z is up.
    still = walker()
    still = still.with_values(np.zeros_like(still.values))
    np.testing.assert_array_equal(viz.forward_axis_of(still), [0, 0, 1])
    np.testing.assert_array_equal(viz.forward_axis_of(still, up_axis="Z"), [0, 1, 0])


def test_limb_side_and_find_feet():
    for name in ("LeftUpLeg", "mixamorig:LeftFoot", "Foot_L", "L_Knee", "Bip01 L Thigh", "UpperLeg_L"):
        assert viz.limb_side(name) == "left", name
    for name in ("RightLeg", "Toes_R", "R_Ankle", "Bip01 R Calf"):
        assert viz.limb_side(name) == "right", name
    for name in ("Hips", "Spine1", "Head", "LowerBack", "joint_Root"):
        assert viz.limb_side(name) == "centre", name

    m = walker()
    assert viz.find_feet(m) == {"left": 3, "right": 6}
    # The toe is preferred to the ankle/foot, whatever the prefix and spelling.
    toes = walker(names={"LeftFoot": "mixamorig:LeftToeBase", "RightFoot": "Toes_R"})
    assert viz.find_feet(toes) == {"left": 3, "right": 6}
    assert viz.find_feet(m, ("LeftLeg", "RightLeg")) == {"left": 2, "right": 5}
    with pytest.raises(ValueError, match="no left foot"):
        viz.find_feet(walker(names={"LeftFoot": "Thing"}))
    with pytest.raises(ValueError, match="Nope"):
        viz.find_feet(m, {"left": "Nope", "right": "RightFoot"})


# ---------------------------------------------------------------------------------------------------------------
# Figures


def warp_data(n: int = 101):
    g = np.linspace(0.0, 1.0, n)
    phi = g + 0.08 * np.sin(np.pi * g) ** 2 * np.sin(2 * np.pi * g)
    return g, phi


def test_plot_warp_png_deterministic_sized_atomic(tmp_path):
    g, phi = warp_data()
    dtw = np.clip(phi + 0.01 * np.sin(9 * g), 0, 1)
    dtw = np.maximum.accumulate(dtw)
    g0, phi0 = g.copy(), phi.copy()
    kw = dict(n_frames_a=120, n_frames_b=150, frame_time_a_s=1 / 30, frame_time_b_s=1 / 30, title="A -> B",
              other_warps={"DTW": (g, dtw)}, figsize_in=(6.0, 5.0), dpi=80)
    p1 = viz.plot_warp(tmp_path / "w1.png", g, phi, [0.2, 0.5, 0.8], [0.21, 0.52, 0.79], **kw)
    p2 = viz.plot_warp(tmp_path / "w2.png", g, phi, [0.2, 0.5, 0.8], [0.21, 0.52, 0.79], **kw)
    assert p1 == tmp_path / "w1.png"
    assert check_png(p1, (480, 400)) == check_png(p2, (480, 400))
    # The figure depends on the data: other landmarks, other bytes.
    viz.plot_warp(tmp_path / "w3.png", g, phi, [0.2, 0.5], [0.3, 0.5], **kw)
    assert (tmp_path / "w3.png").read_bytes() != p1.read_bytes()
    no_temporaries(tmp_path, {"w1.png", "w2.png", "w3.png"})
    np.testing.assert_array_equal(g, g0)
    np.testing.assert_array_equal(phi, phi0)
    no_pyplot_figures()


def test_plot_warp_bad_input(tmp_path):
    g, phi = warp_data()
    kw = dict(n_frames_a=100, n_frames_b=100, frame_time_a_s=0.01, frame_time_b_s=0.01)
    with pytest.raises(ValueError, match="same length"):
        viz.plot_warp(tmp_path / "x.png", g, phi[:-1], **kw)
    with pytest.raises(ValueError, match="landmarks"):
        viz.plot_warp(tmp_path / "x.png", g, phi, [0.2, 0.4], [0.2], **kw)
    with pytest.raises(ValueError, match="non-decreasing"):
        viz.plot_warp(tmp_path / "x.png", g, phi[::-1], **kw)
    with pytest.raises(ValueError, match="n_frames_b"):
        viz.plot_warp(tmp_path / "x.png", g, phi, **{**kw, "n_frames_b": 1})
    with pytest.raises(ValueError, match="DTW"):
        viz.plot_warp(tmp_path / "x.png", g, phi, other_warps={"DTW": (g, phi[:5])}, **kw)
    assert list(tmp_path.iterdir()) == []


def test_plot_stick_strip(tmp_path):
    a, b = walker(), walker(n_frames=80, speed_m_s=0.9, heading_deg=30.0)
    a0 = a.values.copy()
    kw = dict(n_poses=6, title="two walks", figsize_in=(10.0, 4.0), dpi=72)
    out = tmp_path / "sub" / "strip.png"  # parent folders are created
    viz.plot_stick_strip(out, {"A": a, "B": b}, **kw)
    viz.plot_stick_strip(tmp_path / "sub" / "again.png", {"A": a, "B": b}, **kw)
    assert check_png(out, (720, 288)) == (tmp_path / "sub" / "again.png").read_bytes()
    no_temporaries(tmp_path / "sub", {"strip.png", "again.png"})
    np.testing.assert_array_equal(a.values, a0)
    # Left and right limbs in their two colours; a skeleton without sides shows neither.
    assert has_colour(out, viz.SIDE_COLOURS["left"]) and has_colour(out, viz.SIDE_COLOURS["right"])
    plain = walker(names={"LeftUpLeg": "ThighA", "LeftLeg": "ShinA", "LeftFoot": "FootA",
                          "RightUpLeg": "ThighB", "RightLeg": "ShinB", "RightFoot": "FootB"})
    viz.plot_stick_strip(tmp_path / "plain.png", {"plain": plain}, **kw)
    assert not has_colour(tmp_path / "plain.png", viz.SIDE_COLOURS["left"], min_pixels=1)
    assert not has_colour(tmp_path / "plain.png", viz.SIDE_COLOURS["right"], min_pixels=1)
    # Default size: 12 inches wide at the given dpi.
    viz.plot_stick_strip(tmp_path / "default.png", {"A": a}, dpi=50)
    assert png_size((tmp_path / "default.png").read_bytes())[0] == 600
    no_pyplot_figures()


def test_plot_stick_strip_bad_input(tmp_path):
    with pytest.raises(ValueError, match="non-empty"):
        viz.plot_stick_strip(tmp_path / "x.png", {})
    with pytest.raises(ValueError, match="n_poses"):
        viz.plot_stick_strip(tmp_path / "x.png", {"A": walker()}, n_poses=0)
    with pytest.raises(ValueError, match="up_axis"):
        viz.plot_stick_strip(tmp_path / "x.png", {"A": walker()}, up_axis="W")
    with pytest.raises(ValueError, match="not a Motion"):
        viz.plot_stick_strip(tmp_path / "x.png", {"A": np.zeros((3, 3))})
    assert list(tmp_path.iterdir()) == []


def test_plot_foot_trajectories(tmp_path):
    a, b = walker(), walker(n_frames=45, heading_deg=-20.0)
    kw = dict(contact_threshold=0.03, figsize_in=(8.0, 5.0), dpi=60)
    viz.plot_foot_trajectories(tmp_path / "f1.png", {"A": a, "B": b}, **kw)
    viz.plot_foot_trajectories(tmp_path / "f2.png", {"A": a, "B": b}, **kw)
    assert check_png(tmp_path / "f1.png", (480, 300)) == (tmp_path / "f2.png").read_bytes()
    viz.plot_foot_trajectories(tmp_path / "f3.png", {"A": a}, foot_names={"left": "LeftLeg", "right": "RightLeg"},
                               **kw)
    assert (tmp_path / "f3.png").read_bytes() != (tmp_path / "f1.png").read_bytes()
    no_temporaries(tmp_path, {"f1.png", "f2.png", "f3.png"})
    with pytest.raises(ValueError, match="non-empty"):
        viz.plot_foot_trajectories(tmp_path / "x.png", {})
    with pytest.raises(ValueError, match="foot"):
        viz.plot_foot_trajectories(tmp_path / "x.png", {"A": walker(names={"RightFoot": "Paw"})})
    assert not (tmp_path / "x.png").exists()
    no_pyplot_figures()


def comparison_metrics():
    methods = ("linear", "elastic", "elastic-reparam", "elastic-landmarks")
    return {m: {tau: {"foot_sliding_m_s": 0.02 + 0.05 * k * tau, "hop_frames": float(3 - k), "steps": 8.0,
                      "lean_excess_deg": None if (k, tau) == (0, 0.5) else 0.5 * k}
                for tau in (0.25, 0.5, 0.75)}
            for k, m in enumerate(methods)}


def test_plot_comparison_grid(tmp_path):
    metrics = comparison_metrics()
    names = ["foot_sliding_m_s", "hop_frames", "steps", "lean_excess_deg"]
    kw = dict(figsize_in=(9.0, 6.0), dpi=50)
    viz.plot_comparison_grid(tmp_path / "g1.png", metrics, names, **kw)
    viz.plot_comparison_grid(tmp_path / "g2.png", metrics, names, **kw)
    assert check_png(tmp_path / "g1.png", (450, 300)) == (tmp_path / "g2.png").read_bytes()
    no_temporaries(tmp_path, {"g1.png", "g2.png"})
    with pytest.raises(ValueError, match="non-empty"):
        viz.plot_comparison_grid(tmp_path / "x.png", {}, names)
    with pytest.raises(ValueError, match="metric_names is empty"):
        viz.plot_comparison_grid(tmp_path / "x.png", metrics, [])
    with pytest.raises(ValueError, match="drift_deg"):
        viz.plot_comparison_grid(tmp_path / "x.png", metrics, ["drift_deg"])
    assert not (tmp_path / "x.png").exists()
    no_pyplot_figures()


def test_plot_signal(tmp_path):
    t = np.arange(240) / 120.0
    f = 0.3 * np.sin(2 * np.pi * t)
    f0 = f.copy()
    kw = dict(title="knee signal", ylabel="knee separation (m)", hlines={"hysteresis": 0.02},
              figsize_in=(7.0, 3.0), dpi=90)
    viz.plot_signal(tmp_path / "s1.png", t, {"f": f}, {"crossings": [0.0, 1.0], "rejected": []}, **kw)
    viz.plot_signal(tmp_path / "s2.png", t, {"f": f}, {"crossings": [0.0, 1.0], "rejected": []}, **kw)
    assert check_png(tmp_path / "s1.png", (630, 270)) == (tmp_path / "s2.png").read_bytes()
    np.testing.assert_array_equal(f, f0)
    no_temporaries(tmp_path, {"s1.png", "s2.png"})
    with pytest.raises(ValueError, match="shape"):
        viz.plot_signal(tmp_path / "x.png", t, {"f": f[:-1]})
    with pytest.raises(ValueError, match="non-empty"):
        viz.plot_signal(tmp_path / "x.png", t, {})
    with pytest.raises(ValueError, match="non-decreasing"):
        viz.plot_signal(tmp_path / "x.png", t[::-1], {"f": f})
    with pytest.raises(ValueError, match="finite"):
        viz.plot_signal(tmp_path / "x.png", t, {"f": f}, {"bad": [np.nan]})
    assert not (tmp_path / "x.png").exists()
    no_pyplot_figures()


def test_size_arguments_validated(tmp_path):
    with pytest.raises(ValueError, match="figsize_in"):
        viz.plot_signal(tmp_path / "x.png", [0.0, 1.0], {"f": [0.0, 1.0]}, figsize_in=(0.0, 3.0))
    with pytest.raises(ValueError, match="dpi"):
        viz.plot_signal(tmp_path / "x.png", [0.0, 1.0], {"f": [0.0, 1.0]}, dpi=-1)


def test_matplotlib_is_loaded_by_the_first_figure_not_by_imports_or_a_retime(tmp_path):
    """Importing the figures (and the commands that draw them) and running a retime that draws nothing must not
    load matplotlib; drawing a figure does. In a fresh process: this one has matplotlib loaded already."""
    a, b = REPO / "sample_bvh" / "walk_6steps.bvh", REPO / "sample_bvh" / "walk_limp_left.bvh"
    code = f"""
import sys
import pipeline.viz, pipeline.jobs.compare, pipeline.cli.main, pipeline.jobs.retime_blend
from pipeline.jobs.retime_blend import retime_job, write_outputs
print("after imports", "matplotlib" in sys.modules)
write_outputs(retime_job({str(a)!r}, {str(b)!r}), {str(tmp_path / "r.bvh")!r})
print("after retime", "matplotlib" in sys.modules)
pipeline.viz.plot_signal({str(tmp_path / "s.png")!r}, [0.0, 1.0], {{"f": [0.0, 1.0]}})
print("after a figure", "matplotlib" in sys.modules)
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == ["after imports False", "after retime False", "after a figure True"]
    assert (tmp_path / "r.bvh").stat().st_size > 0
    check_png(tmp_path / "s.png", (1000, 360))
