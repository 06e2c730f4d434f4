"""The real clips under ../shared/data/bvh/ parse to the figures stated in the folder READMEs, and round-trip.

The expected figures below are copied from /work/shared/data/bvh/*/README.md (independent of the parser). The
per-joint channel lists are also checked against a plain regex scan of each file's CHANNELS lines.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from shared_data import DATA, needs_data

from pipeline.io.bvh import format_bvh, parse_bvh, read_bvh, write_bvh

pytestmark = needs_data

SIX = ("Xposition", "Yposition", "Zposition")

# file: (frames, fps, joints) from the READMEs' tables.
CLIPS = {
    "cmu/131_01.bvh": (994, 120, 31),
    "cmu/131_02.bvh": (1247, 120, 31),
    "bandai-namco/dataset-1_walk_giant_001.bvh": (194, 30, 22),
    "bandai-namco/dataset-1_walk_normal_001.bvh": (195, 30, 22),
    "bandai-namco/dataset-1_walk_normal_002.bvh": (31, 30, 22),
    "bandai-namco/dataset-1_walk_old_001.bvh": (285, 30, 22),
    "bandai-namco/dataset-1_walk_tired_001.bvh": (247, 30, 22),
    "bandai-namco/dataset-2_walk-turn-left_normal_001.bvh": (102, 30, 22),
    "bandai-namco/dataset-2_walk_elderly_001.bvh": (414, 30, 22),
    "bandai-namco/dataset-2_walk_exhausted_001.bvh": (289, 30, 22),
    "bandai-namco/dataset-2_walk_normal_001.bvh": (273, 30, 22),
    "bandai-namco/dataset-2_walk_youthful_001.bvh": (210, 30, 22),
    "edge-cases/test_freebvh.bvh": (69, 30, 55),
    "edge-cases/test_mocapbank.bvh": (455, 30, 19),
}
# (folder README) frame time literal as written in the file
FRAME_TIME_LITERAL = {"cmu": ".0083333", "bandai-namco": "0.0333333"}


def _channel_lines(path: Path) -> list[tuple[str, ...]]:
    """Independent scan: the channel names of every CHANNELS line, in file order."""
    text = path.read_text(encoding="utf-8")
    return [tuple(m.group(2).split()) for m in re.finditer(r"CHANNELS\s+(\d+)([^\n]*)", text)]


def test_every_clip_is_listed():
    found = {str(p.relative_to(DATA)) for p in DATA.glob("*/*.bvh")}
    assert found == set(CLIPS), "a clip was added or removed: update the figures from its README"


@pytest.mark.parametrize("name", sorted(CLIPS))
def test_clip_matches_readme(name):
    frames, fps, n_joints = CLIPS[name]
    m = read_bvh(DATA / name)
    assert m.n_frames == frames
    assert m.fps == pytest.approx(fps, rel=1e-4)
    assert len(m.skeleton) == n_joints
    assert m.values.shape == (frames, m.skeleton.n_channels)
    assert np.isfinite(m.values).all()
    assert m.source == str(DATA / name)
    assert [j.channels for j in m.skeleton.joints] == _channel_lines(DATA / name)
    folder = name.split("/")[0]
    if folder in FRAME_TIME_LITERAL:
        assert m.frame_time_literal == FRAME_TIME_LITERAL[folder]


def test_cmu_mixed_orders():
    for name in ("cmu/131_01.bvh", "cmu/131_02.bvh"):
        sk = read_bvh(DATA / name).skeleton
        root = sk.joints[0]
        assert root.name == "Hips"
        assert root.channels == SIX + ("Zrotation", "Yrotation", "Xrotation")
        orders = {j.rotation_order for j in sk.joints[1:]}
        assert orders == {"ZXY", "ZYX"}  # mixed in one file
        assert all(len(j.channels) == 3 for j in sk.joints[1:])
        for joint in ("LHipJoint", "LeftHip", "LeftKnee", "LeftAnkle", "LeftToe", "lowerback", "Chest", "Chest2",
                      "lowerneck", "Neck", "Head", "LeftCollar", "LeftShoulder", "LeftElbow", "LeftWrist",
                      "lhand", "LFingers", "LThumb"):
            sk.index(joint)


def test_bandai_six_channels_everywhere():
    for name in CLIPS:
        if not name.startswith("bandai"):
            continue
        sk = read_bvh(DATA / name).skeleton
        assert sk.names[:2] == ["joint_Root", "Hips"]
        for joint in ("Spine", "Chest", "Neck", "Head", "UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L", "LowerLeg_R"):
            sk.index(joint)
        for j in sk.joints:
            assert j.channels == SIX + ("Zrotation", "Xrotation", "Yrotation")
        assert sk.n_channels == 22 * 6


def test_edge_case_clips():
    free = read_bvh(DATA / "edge-cases/test_freebvh.bvh").skeleton
    assert free.names[0] == "mixamorig:Hips"
    free.index("mixamorig:LeftHandIndex1")
    assert {j.rotation_order for j in free.joints} == {"ZYX"}
    bank = read_bvh(DATA / "edge-cases/test_mocapbank.bvh").skeleton
    assert {j.rotation_order for j in bank.joints} == {"ZXY"}
    for joint in ("Hips", "Chest", "Chest2", "LeftCollar", "LeftShoulder", "LeftElbow", "LeftWrist", "LeftHip",
                  "LeftKnee", "LeftAnkle"):
        bank.index(joint)


def _first_data_row(path: Path) -> np.ndarray:
    """Independent: the numbers on the line after 'Frame Time' (all these files write one row per line)."""
    lines = path.read_text(encoding="utf-8").splitlines()
    k = next(i for i, line in enumerate(lines) if line.strip().lower().startswith("frame time"))
    return np.array([float(x) for x in lines[k + 1].split()])


@pytest.mark.parametrize("name", sorted(CLIPS))
def test_first_row_matches_text(name):
    m = read_bvh(DATA / name)
    np.testing.assert_array_equal(m.values[0], _first_data_row(DATA / name))


@pytest.mark.parametrize("name", sorted(CLIPS))
def test_round_trip(name, tmp_path):
    m = read_bvh(DATA / name)
    out = tmp_path / "out.bvh"
    write_bvh(m, out, precision=6)
    first = out.read_bytes()
    back = read_bvh(out)
    assert back.skeleton.layout() == m.skeleton.layout()
    assert [j.original_name for j in back.skeleton.joints] == [j.original_name for j in m.skeleton.joints]
    assert [[es.name for es in j.end_sites] for j in back.skeleton.joints] == [
        [es.name for es in j.end_sites] for j in m.skeleton.joints
    ]
    np.testing.assert_allclose([es.offset for j in back.skeleton.joints for es in j.end_sites],
                               [es.offset for j in m.skeleton.joints for es in j.end_sites], rtol=0, atol=5e-7)
    np.testing.assert_allclose(back.values, m.values, rtol=0, atol=5e-7 * (1 + 1e-9))
    np.testing.assert_allclose([j.offset for j in back.skeleton.joints], [j.offset for j in m.skeleton.joints],
                               rtol=0, atol=5e-7 * (1 + 1e-9))
    assert back.frame_time_literal == m.frame_time_literal
    # writing twice is byte-identical, and writing what was read back reproduces the same bytes
    write_bvh(m, out, precision=6)
    assert out.read_bytes() == first
    assert format_bvh(back).encode() == first
    assert parse_bvh(first.decode()).n_frames == m.n_frames
