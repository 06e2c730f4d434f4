"""Retime across skeletons (issue #28): B keeps its rig exactly, its knee crossings land on A's.

The crossings are found again in the written file, parsed back by bvhio (an independent reader, as a DCC would
re-import it) and measured by an FK of the tests' own (tests/fk_reference.py), not by the package's detector.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import bvhio
import numpy as np
import pytest
from click.testing import CliRunner
from fk_reference import knee_zero_crossings
from scipy.spatial.transform import Rotation
from shared_data import DATA, needs_data

from pipeline.body.motion import Joint, Motion, Skeleton
from pipeline.cli.main import main
from pipeline.config import Config
from pipeline.io.bvh import parse_bvh, write_bvh
from pipeline.jobs.retime_blend import blend_job, retime_job
from pipeline.synth.gait import GaitParams, generate

#: Each rig's knees and hips by name (the test's own knowledge of the files, not the package's semantics).
RIG_JOINTS = {
    "bandai": (("LowerLeg_L", "LowerLeg_R"), ("UpperLeg_L", "UpperLeg_R")),
    "cmu": (("LeftKnee", "RightKnee"), ("LeftHip", "RightHip")),
    "mixamo": (("mixamorig:LeftLeg", "mixamorig:RightLeg"), ("mixamorig:LeftUpLeg", "mixamorig:RightUpLeg")),
    "synth": (("LeftLeg", "RightLeg"), ("LeftUpLeg", "RightUpLeg")),
    "other": (("rig:L_Calf", "rig:R_Calf"), ("rig:L_Thigh", "rig:R_Thigh")),
}
BANDAI_WALK = "bandai-namco/dataset-1_walk_normal_001.bvh"


@dataclass
class Reimported:
    """A written BVH as bvhio reads it (an independent reader, as a DCC would re-import it): joint names and
    channels, and world positions (frames, joints, 3) from bvhio's own local poses."""

    names: list[str]
    channels: list[tuple[str, ...]]
    offsets: np.ndarray
    positions: np.ndarray
    frame_time_s: float


def reimported(data: bytes, tmp_path) -> Reimported:
    path = tmp_path / "reimport.bvh"
    path.write_bytes(data)
    container = bvhio.readAsBvh(str(path))
    names, channels, offsets, world = [], [], [], []

    def visit(node, parent_r, parent_p) -> None:
        names.append(node.Name)
        channels.append(tuple(str(c) for c in node.Channels))
        offsets.append([node.Offset.x, node.Offset.y, node.Offset.z])
        keys = node.Keyframes
        local_p = np.array([[k.Position.x, k.Position.y, k.Position.z] for k in keys])
        local_r = Rotation.from_quat([[k.Rotation.x, k.Rotation.y, k.Rotation.z, k.Rotation.w] for k in keys])
        r = local_r if parent_r is None else parent_r * local_r
        p = local_p if parent_p is None else parent_p + parent_r.apply(local_p)
        world.append(p)
        for child in node.Children:
            visit(child, r, p)

    visit(container.Root, None, None)
    return Reimported(names, channels, np.array(offsets), np.stack(world, axis=1), float(container.FrameTime))


def matched_knees_land(res, out: Reimported, rig_b: str) -> np.ndarray:
    """For each matched knee-crossing pair, the distance (A frames) from A's crossing to the nearest knee
    crossing of the written output (its own frames shifted to A's numbering)."""
    knees, hips = RIG_JOINTS[rig_b]
    z = knee_zero_crossings(out.positions, out.names, knees, hips) + res.record["span"]["a_frames"][0]
    pairs = [p for p in res.record["landmarks"]["correspondence"]["pairs"] if p["a"]["kind"] == "knee"]
    assert pairs, "the retime matched no knee crossings"
    return np.array([np.min(np.abs(z - p["a"]["frame"])) for p in pairs])


def assert_rig_kept(out: Reimported, b: Motion) -> None:
    assert out.names == [j.original_name for j in b.skeleton.joints]
    assert out.channels == [j.channels for j in b.skeleton.joints]
    np.testing.assert_allclose(out.offsets, [j.offset for j in b.skeleton.joints], atol=1e-5)


@needs_data
@pytest.mark.parametrize("ref,clip,rig_b", [
    ("cmu/131_02.bvh", BANDAI_WALK, "bandai"),
    (BANDAI_WALK, "cmu/131_02.bvh", "cmu"),
    (BANDAI_WALK, "edge-cases/test_freebvh.bvh", "mixamo"),
])
def test_real_clips_on_another_rig(tmp_path, ref, clip, rig_b):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # forced speeds are warned about; here the landing is what is judged
        res = retime_job(DATA / ref, DATA / clip, Config())
    assert len(res.record["across_skeletons"]["landmarks_used"]) >= 8
    out = reimported(res.files["bvh"], tmp_path)
    b = parse_bvh((DATA / clip).read_text(), "b")
    assert_rig_kept(out, b)
    assert matched_knees_land(res, out, rig_b).max() <= 2.0


def other_rig(m: Motion) -> Motion:
    """The generator's clip as another vendor would export it: other joint names (in a namespace), XYZ rotation
    orders instead of ZXY, metres instead of centimetres, 30 fps instead of 120."""
    rename = {"LeftUpLeg": "L_Thigh", "LeftLeg": "L_Calf", "LeftFoot": "L_Foot", "LeftToeBase": "L_Toe0",
              "RightUpLeg": "R_Thigh", "RightLeg": "R_Calf", "RightFoot": "R_Foot", "RightToeBase": "R_Toe0"}
    sk = m.skeleton
    joints, cols = [], []
    for j, joint in enumerate(sk.joints):
        pos = [c for c in joint.channels if c.endswith("position")]
        rot = "".join(c[0] for c in joint.channels if c.endswith("rotation"))
        new_channels = tuple(pos) + (("Xrotation", "Yrotation", "Zrotation") if len(rot) == 3 else ())
        joints.append(Joint(f"rig:{rename.get(joint.name, joint.name)}", joint.parent,
                            tuple(0.01 * np.asarray(joint.offset)), new_channels))
        for c in pos:
            cols.append(0.01 * m.values[:, sk.channel_index(j, c)])
        if len(rot) == 3:
            ang = m.values[:, [sk.channel_index(j, f"{a}rotation") for a in rot]]
            xyz = Rotation.from_euler(rot, ang, degrees=True).as_euler("XYZ", degrees=True)
            cols.extend(xyz.T)
    values = np.column_stack(cols)[::4]
    return Motion(Skeleton(tuple(joints)), values, m.frame_time_s * 4)


def test_generator_clip_of_another_rig_lands_its_knees_on_the_reference(tmp_path):
    a, _ = generate(GaitParams(n_steps=6, fps=120.0, cadence=110.0, seed=1))
    b_same, _ = generate(GaitParams(n_steps=6, fps=120.0, cadence=92.0, limp=0.2, seed=4))
    b = other_rig(b_same)
    write_bvh(b, tmp_path / "b.bvh")
    res = retime_job(a, tmp_path / "b.bvh", Config())
    out = reimported(res.files["bvh"], tmp_path)
    assert_rig_kept(out, b)
    assert out.frame_time_s == pytest.approx(a.frame_time_s)
    assert matched_knees_land(res, out, "other").max() <= 2.0
    used = res.record["across_skeletons"]["landmarks_used"]
    assert {"left_knee", "right_knee", "left_ankle", "right_ankle"} <= set(used)


def test_a_rig_without_legs_is_refused_naming_what_is_missing(tmp_path):
    a, _ = generate(GaitParams(n_steps=4, fps=60.0))
    sk = a.skeleton
    legless = Skeleton(tuple(Joint(f"bone{j}", jt.parent, jt.offset, jt.channels) for j, jt in enumerate(sk.joints)))
    write_bvh(Motion(legless, a.values, a.frame_time_s), tmp_path / "legless.bvh")
    write_bvh(a, tmp_path / "a.bvh")
    r = CliRunner().invoke(main, ["retime", "-r", str(tmp_path / "a.bvh"), str(tmp_path / "legless.bvh"),
                                  "-o", str(tmp_path / "out.bvh")])
    assert r.exit_code == 1
    assert "across skeletons" in r.output and "left_hip" in r.output
    assert not (tmp_path / "out.bvh").exists()


def test_the_message_names_the_landmarks_used(tmp_path):
    a, _ = generate(GaitParams(n_steps=6, fps=120.0, cadence=110.0, seed=1))
    b, _ = generate(GaitParams(n_steps=6, fps=120.0, cadence=92.0, seed=4))
    write_bvh(a, tmp_path / "a.bvh")
    write_bvh(other_rig(b), tmp_path / "b.bvh")
    r = CliRunner().invoke(main, ["retime", "-r", str(tmp_path / "a.bvh"), str(tmp_path / "b.bvh"), "-o",
                                  str(tmp_path / "out.bvh"), "-q"])
    assert r.exit_code == 0, r.output
    assert "across skeletons: matched on" in r.stderr and "left_knee" in r.stderr


def test_a_blend_across_skeletons_is_refused_and_points_to_retime(tmp_path):
    a, _ = generate(GaitParams(n_steps=4, fps=60.0))
    write_bvh(other_rig(a), tmp_path / "b.bvh")
    with pytest.raises(ValueError, match="one rig.*retime"):
        blend_job(a, tmp_path / "b.bvh", Config())


def test_batch_takes_a_reference_on_another_rig(tmp_path):
    a, _ = generate(GaitParams(n_steps=6, fps=120.0, cadence=110.0, seed=1))
    write_bvh(other_rig(a), tmp_path / "ref.bvh")
    (tmp_path / "in").mkdir()
    for seed, cadence in ((4, 92.0), (5, 120.0)):
        b, _ = generate(GaitParams(n_steps=6, fps=60.0, cadence=cadence, seed=seed))
        write_bvh(b, tmp_path / "in" / f"walk_{seed}.bvh")
    r = CliRunner().invoke(main, ["batch", "--reference", str(tmp_path / "ref.bvh"), str(tmp_path / "in"),
                                  str(tmp_path / "out"), "--serial", "-q"])
    assert r.exit_code == 0, r.output
    for seed in (4, 5):
        out = parse_bvh((tmp_path / "out" / f"walk_{seed}.bvh").read_text(), "out")
        assert [j.name for j in out.skeleton.joints] == [j.name for j in a.skeleton.joints]  # B's rig, not A's
        assert out.frame_time_s == pytest.approx(1 / 30)  # the reference's rate
