"""UsdSkel export: re-opened with real usd-core, compared with our forward kinematics, validated by usd-core."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from shared_data import DATA, missing

from pipeline.body.kinematics import forward_kinematics, skeleton_height
from pipeline.body.motion import EndSite, Joint, Motion, Skeleton
from pipeline.io.usd import export_usd, joint_paths, stage_fps, usd_bytes

pxr = pytest.importorskip("pxr", reason="usd-core is a runtime dependency; it must be installed")
from pxr import Sdf, Usd, UsdGeom, UsdSkel, UsdValidation  # noqa: E402
from usd_read import open_stage, skeletons, usd_positions  # noqa: E402

REAL_CLIPS = sorted(DATA.glob("*/*.bvh")) if DATA.is_dir() else []

ROT = ("Zrotation", "Xrotation", "Yrotation")
POS = ("Xposition", "Yposition", "Zposition")


def _hand_motion(n_frames: int = 12, seed: int = 0) -> Motion:
    """Two roots, names that are not USD identifiers (colon, spaces, leading digit, a clash after
    sanitising), mixed rotation orders, a 6-channel non-root joint, End Sites; random large angles."""
    joints = (
        Joint("Hips", -1, (0.0, 90.0, 0.0), POS + ROT),
        Joint("mixamorig:Spine", 0, (0.0, 10.0, 0.0), ("Zrotation", "Xrotation", "Yrotation")),
        Joint("Bip01 L Thigh", 0, (10.0, 0.0, 0.0), ("Xrotation", "Yrotation", "Zrotation")),
        Joint("Left Knee", 2, (0.0, -40.0, 0.0), ("Yrotation", "Zrotation", "Xrotation")),
        Joint("Left:Knee", 3, (0.0, -40.0, 0.0), POS + ("Zrotation", "Yrotation", "Xrotation"),
              end_sites=(EndSite((0.0, 0.0, 5.0)),)),
        Joint("Prop", -1, (50.0, 90.0, 0.0), POS + ROT),
        Joint("2nd", 5, (0.0, 20.0, 0.0), ROT, end_sites=(EndSite((0.0, 3.0, 0.0), "Tip"),)),
    )
    sk = Skeleton(joints)
    rng = np.random.default_rng(seed)
    values = rng.uniform(-175.0, 175.0, size=(n_frames, sk.n_channels))
    # Position channels: near the offsets plus a walk along +Z, so the clip travels like a real one.
    for jn, j in enumerate(sk.joints):
        for axis, ch in enumerate(POS):
            if ch in j.channels:
                col = sk.channel_index(jn, ch)
                values[:, col] = j.offset[axis] + rng.normal(0.0, 3.0, n_frames) + (axis == 2) * np.arange(n_frames)
    return Motion(sk, values, 1.0 / 30.0, "0.0333333", source="hand-made")


def _validation_errors(stage: Usd.Stage) -> list[str]:
    """Every validator usd-core's registry lists, run through one ValidationContext on the whole stage."""
    registry = UsdValidation.ValidationRegistry()
    validators = registry.GetOrLoadAllValidators()
    assert len(validators) >= 20, "usd-core's validator registry looks empty"
    errors = UsdValidation.ValidationContext(validators).Validate(stage)
    return [e.GetErrorAsString() for e in errors]


def _check_fk(stage: Usd.Stage, motion: Motion, frames) -> float:
    want = forward_kinematics(motion).positions[list(frames)]
    got = usd_positions(stage, motion, frames)
    err = float(np.abs(got - want).max())
    height = skeleton_height(motion)
    assert err <= 1e-4 * height, f"UsdSkel positions differ from forward kinematics by {err} (height {height})"
    return err


# ---------------------------------------------------------------------------------------------------------------


def test_hand_made_clip_positions_match_forward_kinematics():
    m = _hand_motion()
    stage = open_stage(usd_bytes(m, meters_per_unit=0.01))
    _check_fk(stage, m, range(m.n_frames))


def test_hand_made_clip_passes_every_usd_validator():
    stage = open_stage(usd_bytes(_hand_motion(), meters_per_unit=0.01, metadata={"method": "linear", "tau": 0.5}))
    errors = _validation_errors(stage)
    assert errors == [], "\n".join(errors)


def test_stage_metadata_and_layout():
    m = _hand_motion(n_frames=7).with_values(_hand_motion(n_frames=7).values, frame_time_s=1.0 / 120.0)
    meta = {"method": "elastic-landmarks", "tau": 0.25, "landmarks": [3.5, 10.0], "clips": ["a.bvh", "b.bvh"],
            "options": {"M": 7, "refine": True}}
    stage = open_stage(usd_bytes(m, meters_per_unit=0.0254, metadata=meta))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.0254)
    assert stage.GetTimeCodesPerSecond() == pytest.approx(120.0)
    assert stage.GetFramesPerSecond() == pytest.approx(120.0)
    assert stage.GetStartTimeCode() == 0.0 and stage.GetEndTimeCode() == 6.0
    assert stage.GetDefaultPrim().IsA(UsdSkel.Root)

    run = stage.GetRootLayer().customLayerData["elasticMocap"]["run"]
    assert run["method"] == "elastic-landmarks" and run["tau"] == 0.25
    assert list(run["landmarks"]) == [3.5, 10.0] and list(run["clips"]) == ["a.bvh", "b.bvh"]
    assert run["options"]["M"] == 7 and run["options"]["refine"] is True

    # Two roots -> two Skeletons, each bound to its own animation with time samples on every frame.
    skels = skeletons(stage)
    assert len(skels) == 2
    all_paths, all_names = [], []
    for skel in skels:
        anim_path = UsdSkel.BindingAPI(skel.GetPrim()).GetAnimationSourceRel().GetTargets()
        assert len(anim_path) == 1
        anim = UsdSkel.Animation(stage.GetPrimAtPath(anim_path[0]))
        assert anim and list(anim.GetJointsAttr().Get()) == list(skel.GetJointsAttr().Get())
        assert anim.GetTranslationsAttr().GetTimeSamples() == [float(k) for k in range(7)]
        assert anim.GetRotationsAttr().GetTimeSamples() == [float(k) for k in range(7)]
        assert anim.GetTranslationsAttr().GetTypeName() == Sdf.ValueTypeNames.Float3Array
        assert anim.GetRotationsAttr().GetTypeName() == Sdf.ValueTypeNames.QuatfArray
        assert anim.GetScalesAttr().GetTypeName() == Sdf.ValueTypeNames.Half3Array
        assert np.array(anim.GetScalesAttr().Get(3.0)).tolist() == [[1.0, 1.0, 1.0]] * len(skel.GetJointsAttr().Get())
        all_paths += list(skel.GetJointsAttr().Get())
        all_names += list(skel.GetJointNamesAttr().Get())
        originals = skel.GetPrim().GetCustomDataByKey("elasticMocap:originalJointNames")
        assert list(originals) == [m.skeleton.joints[m.skeleton.index(n)].original_name
                                   for n in skel.GetJointNamesAttr().Get()]

    assert sorted(all_names) == sorted(m.skeleton.names)
    assert len(set(all_paths)) == len(all_paths)
    for p in all_paths:
        for element in p.split("/"):
            assert Sdf.Path.IsValidIdentifier(element), p
    assert "Hips/Bip01_L_Thigh/Left_Knee/Left_Knee_2" in all_paths  # hierarchical, clash resolved
    assert "Prop/_2nd" in all_paths  # leading digit


def test_rest_and_bind_transforms_are_the_offset_pose():
    m = _hand_motion(n_frames=3)
    stage = open_stage(usd_bytes(m, meters_per_unit=0.01))
    rest_pose = m.with_values(np.zeros((1, m.skeleton.n_channels)))
    # Position channels at zero would move the joints: the rest pose is the OFFSETs, so write those instead.
    vals = np.zeros((1, m.skeleton.n_channels))
    for jn, j in enumerate(m.skeleton.joints):
        for axis, ch in enumerate(POS):
            if ch in j.channels:
                vals[0, m.skeleton.channel_index(jn, ch)] = j.offset[axis]
    world = forward_kinematics(rest_pose.with_values(vals)).positions[0]
    for skel in skeletons(stage):
        cols = [m.skeleton.index(n) for n in skel.GetJointNamesAttr().Get()]
        rest = np.array(skel.GetRestTransformsAttr().Get())
        bind = np.array(skel.GetBindTransformsAttr().Get())
        np.testing.assert_allclose(rest[:, :3, :3], np.tile(np.eye(3), (len(cols), 1, 1)))
        np.testing.assert_allclose(rest[:, 3, :3], [m.skeleton.joints[c].offset for c in cols])
        np.testing.assert_allclose(bind[:, 3, :3], world[cols], atol=1e-12)


def test_same_input_gives_identical_bytes_and_inputs_are_untouched():
    m = _hand_motion()
    before = m.values.copy()
    meta = {"b": 1, "a": [1, 2], "z": {"y": "x"}}
    a = usd_bytes(m, metadata=meta)
    b = usd_bytes(_hand_motion(), metadata=dict(reversed(list(meta.items()))))
    assert a == b
    np.testing.assert_array_equal(m.values, before)
    assert meta == {"b": 1, "a": [1, 2], "z": {"y": "x"}}


def test_quaternions_are_sign_continuous():
    m = _hand_motion(n_frames=30, seed=3)
    stage = open_stage(usd_bytes(m, meters_per_unit=0.01))
    for skel in skeletons(stage):
        anim = UsdSkel.Animation(stage.GetPrimAtPath(
            UsdSkel.BindingAPI(skel.GetPrim()).GetAnimationSourceRel().GetTargets()[0]))
        attr = anim.GetRotationsAttr()
        q = np.array([[[*r.GetImaginary(), r.GetReal()] for r in attr.Get(float(k))] for k in range(30)])
        assert (np.einsum("fjc,fjc->fj", q[1:], q[:-1]) >= 0).all()


def test_export_files_usda_usdc_atomic(tmp_path):
    m = _hand_motion()
    export_usd(m, tmp_path / "out.usda", meters_per_unit=0.01)
    assert (tmp_path / "out.usda").read_bytes() == usd_bytes(m, meters_per_unit=0.01)
    for name in ("out.usdc", "out.usd"):
        export_usd(m, tmp_path / name, meters_per_unit=0.01)
        assert (tmp_path / name).read_bytes()[:8] == b"PXR-USDC"  # binary crate, also for .usd
        stage = Usd.Stage.Open(str(tmp_path / name))
        _check_fk(stage, m, [0, 5, 11])
    assert usd_bytes(m, fmt="usdc", meters_per_unit=0.01)[:8] == b"PXR-USDC"
    # Failures leave neither the target nor a temp file behind.
    with pytest.raises(ValueError, match="meters_per_unit"):
        export_usd(m, tmp_path / "bad.usda", meters_per_unit=-1.0)
    with pytest.raises(ValueError, match="extension"):
        export_usd(m, tmp_path / "bad.fbx")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.usd", "out.usda", "out.usdc"]


def test_zero_and_one_frame_clips_export_and_validate():
    m = _hand_motion(n_frames=1)
    for clip in (m, m.with_values(np.zeros((0, m.skeleton.n_channels)))):
        stage = open_stage(usd_bytes(clip, meters_per_unit=0.01))
        assert stage.GetEndTimeCode() == 0.0
        errors = _validation_errors(stage)
        assert errors == [], "\n".join(errors)
    _check_fk(open_stage(usd_bytes(m, meters_per_unit=0.01)), m, [0])


def test_joint_paths_are_hierarchical():
    m = _hand_motion(n_frames=1)
    paths = joint_paths(m)
    for j, p in zip(m.skeleton.joints, paths, strict=True):
        if j.parent >= 0:
            assert p.rsplit("/", 1)[0] == paths[j.parent]
        else:
            assert "/" not in p


@pytest.mark.skipif(not REAL_CLIPS, reason=missing("shared real clips", DATA))
@pytest.mark.parametrize("path", REAL_CLIPS, ids=lambda p: p.stem)
def test_real_clip_exports_match_forward_kinematics_and_validate(path):
    from pipeline.body.units import guess_unit
    from pipeline.io.bvh import read_bvh

    m = read_bvh(path)
    stage = open_stage(usd_bytes(m, metadata={"source": path.name}))
    unit, mpu = guess_unit(m)
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(mpu)
    assert stage.GetTimeCodesPerSecond() == pytest.approx(m.fps, rel=1e-4)
    assert stage.GetFramesPerSecond() == stage.GetTimeCodesPerSecond()
    if path.parent.name == "cmu":  # Frame Time .0083333 plays at 120 fps
        assert stage.GetTimeCodesPerSecond() == 120.0
    assert stage.GetEndTimeCode() == m.n_frames - 1
    frames = sorted({0, 1, m.n_frames // 3, m.n_frames // 2, m.n_frames - 1})
    _check_fk(stage, m, frames)
    errors = _validation_errors(stage)
    assert errors == [], "\n".join(errors)


def test_importing_the_module_does_not_import_pxr():
    import subprocess
    import sys

    code = "import sys, pipeline.io.usd; assert 'pxr' not in sys.modules, 'pxr imported at module import'"
    done = subprocess.run([sys.executable, "-c", code], cwd=Path(__file__).resolve().parents[1],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("kw", [{}, {"fps": 30.0, "turn_rate_deg_per_step": 20.0, "tpose_frame": True}])
def test_synthetic_gait_clip_matches_forward_kinematics_and_validates(kw):
    from pipeline.synth.gait import GaitParams, generate

    m, _ = generate(GaitParams(**kw))
    stage = open_stage(usd_bytes(m))
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.01)  # synth writes centimetres
    assert stage.GetTimeCodesPerSecond() == pytest.approx(kw.get("fps", 120.0))
    _check_fk(stage, m, sorted({0, 1, m.n_frames // 4, m.n_frames // 2, m.n_frames - 1}))
    errors = _validation_errors(stage)
    assert errors == [], "\n".join(errors)


def test_stage_fps_snaps_only_truncated_integer_rates():
    assert stage_fps(0.0083333) == 120.0 and stage_fps(1 / 30) == 30.0 and stage_fps(0.033333) == 30.0
    assert stage_fps(1 / 29.97) == pytest.approx(29.97) and stage_fps(0.0125) == 80.0
    assert stage_fps(1 / 23.976) == pytest.approx(23.976) and stage_fps(0.3) == pytest.approx(1 / 0.3)


def test_authored_properties_match_the_usdskel_schema():
    """The layer is authored spec by spec (Sdf), so check every property against UsdSkel's own prim definitions:
    same type, same variability, not custom; the prims carry the schema's type names and the binding API."""
    stage = open_stage(usd_bytes(_hand_motion(), meters_per_unit=0.01))
    layer = stage.GetRootLayer()
    registry = Usd.SchemaRegistry()
    seen = set()
    for prim in stage.Traverse():
        definition = registry.FindConcretePrimDefinition(prim.GetTypeName())
        assert definition is not None, f"{prim.GetPath()}: {prim.GetTypeName()!r} is not a concrete schema"
        if prim.IsA(UsdSkel.Skeleton):
            assert prim.HasAPI(UsdSkel.BindingAPI)
            definition = prim.GetPrimDefinition()  # with the applied binding API's properties
        for prop in prim.GetAuthoredProperties():
            spec = definition.GetPropertyDefinition(prop.GetName())
            assert spec, f"{prop.GetPath()} is not a property of the {prim.GetTypeName()} schema"
            # what the layer says (Usd resolves type and variability of schema properties from the definition)
            authored = layer.GetPropertyAtPath(prop.GetPath())
            assert not authored.custom, prop.GetPath()
            if isinstance(prop, Usd.Attribute):
                schema_attr = definition.GetAttributeDefinition(prop.GetName())
                assert authored.typeName == schema_attr.GetTypeName(), prop.GetPath()
                assert authored.variability == schema_attr.GetVariability(), prop.GetPath()
            else:
                assert isinstance(prop, Usd.Relationship) and spec.IsRelationship(), prop.GetPath()
            seen.add((prim.GetTypeName(), prop.GetName()))
    assert {("Skeleton", "skel:animationSource"), ("SkelAnimation", "rotations"), ("SkelAnimation", "scales"),
            ("Skeleton", "restTransforms"), ("Skeleton", "bindTransforms")} <= seen  # fmt: skip


def test_export_loads_only_usd_core_layer_libraries():
    """The export authors the layer directly, so a process that only exports never loads the stage and schema
    libraries (Usd, UsdGeom, UsdSkel: 40-70 ms of a retime process)."""
    import subprocess
    import sys

    code = (
        "import sys, numpy as np\n"
        "from pipeline.body.motion import Joint, Motion, Skeleton\n"
        "from pipeline.io.usd import usd_bytes\n"
        "sk = Skeleton((Joint('Hips', -1, (0.0, 90.0, 0.0), ('Xposition', 'Yposition', 'Zposition', 'Zrotation',"
        " 'Xrotation', 'Yrotation')), Joint('Leg', 0, (0.0, -40.0, 0.0), ('Zrotation', 'Xrotation', 'Yrotation'))))\n"
        "data = usd_bytes(Motion(sk, np.zeros((3, sk.n_channels)), 1 / 30), meters_per_unit=0.01)\n"
        "assert data.startswith(b'#usda 1.0')\n"
        "print(sorted(m for m in sys.modules if m.startswith('pxr.Usd')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parents[1])  # fmt: skip
    assert out.stdout.strip() == "[]", out.stdout
