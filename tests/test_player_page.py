"""The player page without a browser (issue #18): the embedded positions are the package's forward kinematics to
float32 precision, a page of 12 clips of 2000 frames stays under 10 MB, the page names no network resource, and
the CLI refuses bad outputs and inputs."""

from __future__ import annotations

import base64
import gzip
import json
import re
from html.parser import HTMLParser

import numpy as np
import pytest
from click.testing import CliRunner
from shared_data import CMU as CMU_DIR
from shared_data import SAMPLES, missing

from pipeline.body.kinematics import end_site_positions, forward_kinematics
from pipeline.body.motion import Motion
from pipeline.cli.main import main
from pipeline.io.bvh import read_bvh
from pipeline.synth.gait import GaitParams, generate
from pipeline.viz.player.page import page_html
from pipeline.viz.player.scenes import view_scene

CMU = CMU_DIR / "131_01.bvh"
SVG_NAMESPACE = "http://www.w3.org/2000/svg"  # an XML namespace name: an identifier, never fetched


def scene_of(html: str) -> dict:
    m = re.search(r'<script id="player-data" type="application/json">(.*?)</script>', html, re.S)
    assert m, "no scene data in the page"
    return json.loads(m.group(1).replace("<\\/", "</"))


def decode(blob: dict) -> np.ndarray:
    """The page's decoding, written out again: base64, gunzip, four byte planes back into float32 LE."""
    assert blob["enc"] == "f32s-gz"
    planes = np.frombuffer(gzip.decompress(base64.b64decode(blob["data"])), dtype=np.uint8)
    return planes.reshape(4, blob["n"]).T.copy().view("<f4").ravel()


def expected_points(motion: Motion, clip: dict, mpu: float) -> np.ndarray:
    """FK of the points the page names, (P, 3, F) in metres (the clips here are Y up), as float32."""
    pose = forward_kinematics(motion)
    ends = end_site_positions(motion, pose)
    sk = motion.skeleton
    site, col = {}, 0
    for joint in sk.joints:
        if joint.end_sites:
            site[joint.name] = col  # each of these clips' joints has at most one End Site
        col += len(joint.end_sites)
    cols = []
    for name in clip["point_names"]:
        if name.endswith(" end"):
            cols.append(ends[:, site[name[:-4]]])
        else:
            cols.append(pose.positions[:, sk.index(name)])
    return np.moveaxis(np.stack(cols, axis=1) * mpu, 0, -1).astype(np.float32)


def test_embedded_positions_are_the_forward_kinematics_to_float32():
    paths = [SAMPLES / "walk_6steps.bvh", SAMPLES / "walk_30fps.bvh"]
    html = page_html(view_scene(paths))
    scene = scene_of(html)
    assert len(scene["clips"]) == 2
    for path, clip in zip(paths, scene["clips"], strict=True):
        m = read_bvh(path)
        got = decode(clip["positions"]).reshape(clip["n_points"], 3, clip["n_frames"])
        want = expected_points(m, clip, clip["meters_per_unit"])
        assert clip["meters_per_unit"] == 0.01  # the synthetic clips are in centimetres
        np.testing.assert_array_equal(got, want)  # bit for bit: float32 of the metres
        # drawn: hips, legs, spine, head, arms and the End Sites with a length; bones are parent pairs
        assert {"Hips", "LeftLeg", "RightFoot", "Head", "Head end", "LeftHand"} <= set(clip["point_names"])
        assert clip["parents"][clip["point_names"].index("LeftLeg")] == clip["point_names"].index("LeftUpLeg")
        assert 1.4 < float(np.ptp(got[:, 1, 0])) < 2.0  # a person's height in metres, Y up


def test_placement_dummies_fingers_and_zero_bones_are_not_drawn():
    # a joint on its parent (zero OFFSET) and a finger chain below the hand: neither is a point
    from dataclasses import replace

    m = read_bvh(SAMPLES / "walk_4steps.bvh")
    sk = m.skeleton
    hand = sk.index("LeftHand")
    joints = list(sk.joints)
    joints.append(replace(joints[hand], name="LeftHandIndex1", parent=hand, channels=(), offset=(5.0, 0.0, 0.0)))
    from pipeline.body.motion import Skeleton
    from pipeline.viz.player.clip_data import drawn_points

    pts = drawn_points(Motion(Skeleton(tuple(joints)), m.values, m.frame_time_s))
    assert "LeftHandIndex1" not in pts.names
    cmu = read_bvh(CMU) if CMU.is_file() else None
    if cmu is not None:
        names = drawn_points(cmu).names
        assert "LHipJoint" not in names and "lhand" not in names and "LThumb" not in names
        assert names[drawn_points(cmu).parents[names.index("LeftHip")]] == "Hips"


def _long_clip(seed: int, n: int = 2000) -> Motion:
    m, _ = generate(GaitParams(n_steps=36, fps=120.0, cadence=100.0 + 2 * seed, limp=0.05 * (seed % 4),
                               seed=seed, jitter_deg=0.5))
    assert m.n_frames >= n
    return m.with_values(m.values[:n])


def test_a_page_of_12_clips_of_2000_frames_is_under_10_mb(tmp_path):
    # three different walks, each four times (every clip is compressed on its own, so a repeat costs as much)
    distinct = [_long_clip(seed) for seed in range(3)]
    motions = [distinct[i % 3] for i in range(12)]
    paths = [tmp_path / f"clip{i}.bvh" for i in range(12)]
    html = page_html(view_scene(paths, motions=motions)).encode()
    size_mb = len(html) / 1e6
    print(f"12 synthetic clips x 2000 frames: {size_mb:.2f} MB")
    assert size_mb < 10.0
    assert all(c["n_frames"] == 2000 for c in scene_of(html.decode())["clips"])


@pytest.mark.skipif(not CMU.is_file(), reason=missing("the CMU clip", CMU))
def test_a_page_of_12_real_clips_of_2000_frames_is_under_10_mb():
    m = read_bvh(CMU)
    reps = -(-2000 // m.n_frames)
    long = m.with_values(np.concatenate([m.values] * reps)[:2000])
    one = page_html(view_scene([CMU], motions=[long])).encode()
    html = page_html(view_scene([CMU] * 12, motions=[long] * 12)).encode()
    print(f"CMU 131_01 x 12 at 2000 frames: {len(html) / 1e6:.2f} MB (one clip {len(one) / 1e6:.2f} MB)")
    assert len(html) < 10e6
    clip = scene_of(one.decode())["clips"][0]
    got = decode(clip["positions"]).reshape(clip["n_points"], 3, 2000)
    np.testing.assert_array_equal(got, expected_points(long, clip, clip["meters_per_unit"]))


class _Refs(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.attrs: list[tuple[str, str, str]] = []
        self.texts: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.attrs += [(tag, k, v or "") for k, v in attrs]

    def handle_data(self, data):
        self.texts.append(data)


def test_the_page_refers_to_no_network_resource():
    html = page_html(view_scene([SAMPLES / "walk_6steps.bvh"]))
    p = _Refs()
    p.feed(html)
    tags = {t for t, _, _ in p.attrs}
    assert "link" not in tags and "img" not in tags and "iframe" not in tags
    for tag, k, v in p.attrs:
        assert k not in ("src", "href", "srcset", "action", "data"), (tag, k, v)
        assert "//" not in v, (tag, k, v)
    text = "\n".join(p.texts).replace(SVG_NAMESPACE, "")
    assert not re.search(r"https?:|wss?:|ftp:|//[a-z0-9.-]+\.[a-z]{2,}/", text, re.I)
    assert "@import" not in text and "url(" not in text
    assert not re.search(r"\bfetch\s*\(|XMLHttpRequest|WebSocket|EventSource|importScripts|sendBeacon", text)
    assert text.count("<script") == 0  # no script written by the script
    assert html.count("<script") == 2  # the data block and the inlined player


def test_the_page_is_deterministic():
    a = page_html(view_scene([SAMPLES / "walk_4steps.bvh"]))
    b = page_html(view_scene([SAMPLES / "walk_4steps.bvh"]))
    assert a == b


def test_view_cli_writes_a_page_and_refuses_bad_outputs(tmp_path):
    clip = SAMPLES / "walk_4steps.bvh"
    out = tmp_path / "page.html"
    r = CliRunner().invoke(main, ["view", str(clip), str(SAMPLES / "walk_fast.bvh"), "-o", str(out)])
    assert r.exit_code == 0, r.output
    scene = scene_of(out.read_text())
    assert [c["name"] for c in scene["clips"]] == ["A", "B"]
    for args, msg in (
        (["view", str(clip), "-o", str(clip)], "refusing to write"),
        (["view", str(clip), "-o", str(tmp_path / "x.png")], "must end in .html"),
        (["view", str(clip), str(tmp_path / "missing.bvh"), "-o", str(tmp_path / "y.html")], "no such clip"),
    ):
        r = CliRunner().invoke(main, args)
        assert r.exit_code == 1 and msg in r.output, r.output
    assert not (tmp_path / "y.html").exists()
    link = tmp_path / "link.html"
    link.symlink_to(clip)
    r = CliRunner().invoke(main, ["view", str(clip), "-o", str(link)])
    assert r.exit_code == 1 and "refusing to write" in r.output
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n")
    r = CliRunner().invoke(main, ["view", str(bad), "-o", str(tmp_path / "z.html")])
    assert r.exit_code == 1 and "error:" in r.output and not (tmp_path / "z.html").exists()


def test_blend_view_refuses_a_page_that_is_another_output_before_any_work(tmp_path):
    a, b = SAMPLES / "walk_4steps.bvh", SAMPLES / "walk_fast.bvh"
    out = tmp_path / "mid.bvh"
    r = CliRunner().invoke(main, ["blend", str(a), str(b), "-o", str(out), "-q", "--view", str(a)])
    assert r.exit_code == 1 and "refusing to write" in r.output
    r = CliRunner().invoke(main, ["blend", str(a), str(b), "-o", str(out), "-q", "--view", str(tmp_path / "v.txt")])
    assert r.exit_code == 1 and "must end in .html" in r.output
    assert not out.exists()


def test_other_up_axes_are_turned_to_y_up_by_a_rotation():
    from pipeline.viz.player.clip_data import y_up_metres

    basis = np.eye(3)
    for up in ("X", "Y", "Z"):
        r = y_up_metres(basis, up, 1.0)  # rows: where x, y, z go
        np.testing.assert_allclose(r["XYZ".index(up)], [0.0, 1.0, 0.0])
        assert np.linalg.det(r) == pytest.approx(1.0)  # a rotation, not a mirror: left stays left
    np.testing.assert_allclose(y_up_metres(np.array([[0.0, 0.0, 250.0]]), "Z", 0.01), [[0.0, 2.5, 0.0]])


def test_a_blend_sidecar_labels_its_clip_with_or_without_tau(tmp_path):
    clip = tmp_path / "mid.bvh"
    clip.write_bytes((SAMPLES / "walk_4steps.bvh").read_bytes())
    for meta, label in (({"kind": "blend", "method": "elastic", "tau": 0.25}, "(elastic, tau 0.25)"),
                        ({"kind": "blend", "method": "linear"}, "(linear)")):
        (tmp_path / "mid.bvh.json").write_text(json.dumps(meta))
        assert view_scene([clip])["clips"][0]["label"] == f"A: mid.bvh {label}"


def test_a_retime_page_names_the_warp_it_drew(tmp_path):
    from pipeline.config import load_config
    from pipeline.jobs.retime_blend import retime_job
    from pipeline.viz.player.scenes import retime_scene, scene_options

    a, b = read_bvh(SAMPLES / "walk_4steps.bvh"), read_bvh(SAMPLES / "walk_fast.bvh")
    for source, method in (("knees", "elastic-landmarks"), ("none", "elastic-reparam")):
        cfg = load_config(None, {"landmarks": {"source": source}})
        scene = retime_scene(a, b, retime_job(a, b, cfg), scene_options(cfg))
        assert scene["warps"][0]["method"] == method
