"""Export a :class:`~pipeline.body.motion.Motion` to UsdSkel (``.usda`` / ``.usdc`` / ``.usd``) with usd-core.

``pxr`` is imported lazily inside the functions, so importing this module (and the CLI) stays cheap and works
without usd-core until an export is actually asked for.

Layout of the written stage (docs/design.md section 2: I/O knows nothing about the elastic maths)::

    #usda 1.0  (upAxis = "Y", metersPerUnit = unit of the clip, timeCodesPerSecond = framesPerSecond = fps,
                startTimeCode = 0, endTimeCode = frames - 1, defaultPrim = "Motion",
                customLayerData = {elasticMocap = {...run metadata...}})
    def SkelRoot "Motion"
        def Skeleton "Skeleton"            (one per BVH ROOT; "Skeleton_<root>" when the file has several)
            uniform token[] joints          hierarchical joint paths "Hips", "Hips/LeftUpLeg", ...
            uniform token[] jointNames      the Motion's joint names (the file's spelling, unique)
            uniform matrix4d[] restTransforms   local, from the OFFSETs (BVH rest pose, no rotation)
            uniform matrix4d[] bindTransforms   world (skeleton space) of that rest pose
            rel skel:animationSource = <../Animation>
        def SkelAnimation "Animation"       ("Animation_<root>" with several roots)
            float3[] translations.timeSamples   local translation per frame (position channels replace OFFSET)
            quatf[] rotations.timeSamples       local rotation per frame
            half3[] scales = ones               constant: BVH has no scale channels

Design choices (and why)
------------------------
* **Joint paths.** UsdSkel's ``joints`` must be SdfPath tokens, so each joint name is sanitised to an ASCII
  identifier (``[A-Za-z_][A-Za-z0-9_]*``; every other character becomes ``_``; a leading digit gets a ``_``
  prefix; ``mixamorig:Hips`` -> ``mixamorig_Hips``, ``Bip01 L Thigh`` -> ``Bip01_L_Thigh``) and made unique over
  the whole skeleton with ``_2``, ``_3`` suffixes (unique leaf names also help DCCs that name bones by the leaf).
* **Original names.** The schema's own optional ``jointNames`` attribute (any token, one per joint, unique)
  holds the Motion's joint names, i.e. the file's spelling (with the parser's ``~2`` suffix only for duplicate
  names); the exact original spellings, duplicates included, are also kept in the Skeleton prim's
  ``customData["elasticMocap"]["originalJointNames"]``.
* **Rest and bind.** ``restTransforms`` are the BVH rest pose (OFFSET translation, identity rotation) in local
  space, not the first frame: that is the pose the file defines, independent of which frames were exported,
  and it is what Blender's BVH importer uses as the armature's rest. ``bindTransforms`` are the same pose in
  skeleton (world) space.
* **Several ROOTs.** One Skeleton + SkelAnimation pair per root under the one SkelRoot, rather than a synthetic
  common root joint: every exported joint is a real BVH joint, and each Skeleton is an ordinary single-root
  hierarchy that every DCC importer understands. A single-root clip gets the plain names above.
* **Units.** Lengths are written in the clip's own units and ``metersPerUnit`` says what they are (the USD way
  of carrying a unit); it defaults to :func:`pipeline.body.units.guess_unit` (with the body, below the export
  and the metrics, which both need it).
* **Frame rate.** ``timeCodesPerSecond = framesPerSecond = fps``, with truncated frame times snapped to an
  integer rate (:func:`stage_fps`: ``.0083333`` -> 120); time code k is frame k.
* **Quaternion signs** are chosen continuous over time (``q_k . q_{k-1} >= 0``) so that a player interpolating
  between samples does not take the long way round.
* **Reproducible bytes.** Nothing time- or machine-dependent is written; the same inputs give byte-identical
  ``.usda`` text. ``customLayerData`` is a dictionary (sorted by key by USD itself).
"""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.body.motion import Motion
from pipeline.errors import InputError
from pipeline.io.atomic import write_bytes_atomic

__all__ = ["export_usd", "usd_bytes", "joint_paths", "sanitize_identifier", "stage_fps", "USD_FORMATS", "USDC_MAGIC"]

#: File extensions we write, and the Sdf file format each one means (``.usd`` is binary crate by default).
USD_FORMATS = {".usda": "usda", ".usdc": "usdc", ".usd": "usdc"}
#: The first bytes of a binary (crate) file.
USDC_MAGIC = b"PXR-USDC"

#: Name of the SkelRoot prim (also the stage's defaultPrim).
ROOT_PRIM = "Motion"

_INVALID = re.compile(r"[^A-Za-z0-9_]")


def sanitize_identifier(name: str) -> str:
    """A valid ASCII USD identifier made from ``name`` (invalid characters -> ``_``; never empty)."""
    ident = _INVALID.sub("_", name.strip())
    if not ident:
        ident = "joint"
    if ident[0].isdigit():
        ident = "_" + ident
    return ident


def _unique_identifiers(names: list[str]) -> list[str]:
    """Sanitised identifiers, unique over the list (``_2``, ``_3`` ... appended in order of appearance)."""
    taken: set[str] = set()
    out: list[str] = []
    for name in names:
        base = sanitize_identifier(name)
        ident, k = base, 2
        while ident in taken:
            ident, k = f"{base}_{k}", k + 1
        taken.add(ident)
        out.append(ident)
    return out


def joint_paths(motion: Motion) -> list[str]:
    """Hierarchical UsdSkel joint path of every joint, in skeleton order (``"Hips/LeftUpLeg/LeftLeg"``).

    Paths are relative to the joint's own root (each root starts a Skeleton of its own).
    """
    joints = motion.skeleton.joints
    idents = _unique_identifiers([j.name for j in joints])
    paths: list[str] = []
    for i, j in enumerate(joints):
        paths.append(idents[i] if j.parent < 0 else f"{paths[j.parent]}/{idents[i]}")
    return paths


def stage_fps(frame_time_s: float) -> float:
    """``timeCodesPerSecond`` for a clip: ``1 / frame_time_s``, snapped to the nearest integer within 1e-4.

    BVH frame times are often truncated decimals (CMU's ``.0083333`` is 120.0005 fps); a DCC shows and plays 120
    and the difference is 0.4 ms per 1000 s. The exact frame time stays in ``customLayerData``.
    """
    fps = 1.0 / float(frame_time_s)
    nearest = round(fps)
    return float(nearest) if nearest >= 1 and abs(fps - nearest) <= 1e-4 * fps else fps


def _root_groups(motion: Motion) -> list[list[int]]:
    """Joint indices of each root's subtree, in skeleton (depth-first) order, one list per root."""
    parents = motion.skeleton.parents
    root_of = np.empty(len(parents), dtype=np.int64)
    for i, p in enumerate(parents):
        root_of[i] = i if p < 0 else root_of[p]
    return [[int(i) for i in np.flatnonzero(root_of == r)] for r in motion.skeleton.roots]


def _continuous_quats_xyzw(quats: np.ndarray) -> np.ndarray:
    """Flip quaternion signs (F, J, 4) so that consecutive frames of a joint have a non-negative dot product."""
    q = np.array(quats, dtype=np.float64)
    if len(q) == 0:
        return q
    # Frame 0: a fixed hemisphere (w >= 0) so that the output does not depend on the converter's sign choice.
    # Frame k is flipped (s_k = -1) when <q_k, s_k-1 q_k-1> < 0. Negation is exact, so that dot is exactly
    # s_k-1 d_k with d_k = <q_k, q_k-1> of the inputs: s_k = s_k-1 where d_k > 0, -s_k-1 where d_k < 0, and +1
    # where d_k is 0 or NaN (no flip). Vectorised over frames: s_k = s_r (-1)^(number of d < 0 in (r, k]),
    # r the last reset at or before k (frame 0 with s_0 from w, or a frame with d = 0 / NaN, s_r = +1).
    n = len(q)
    dots = np.einsum("fjc,fjc->fj", q[1:], q[:-1])
    neg = dots < 0.0
    reset = np.ones((n,) + q.shape[1:2], dtype=bool)
    reset[1:] = ~(neg | (dots > 0.0))
    start_sign = np.ones(reset.shape)
    start_sign[0] = np.where(q[0, :, 3] < 0.0, -1.0, 1.0)
    n_neg = np.zeros(reset.shape, dtype=np.int64)
    np.cumsum(neg, axis=0, out=n_neg[1:])
    frames = np.arange(n)[:, None]
    last = np.maximum.accumulate(np.where(reset, frames, 0), axis=0)
    cols = np.arange(reset.shape[1])[None, :]
    parity = (n_neg - n_neg[last, cols]) % 2
    sign = np.where(parity == 1, -start_sign[last, cols], start_sign[last, cols])
    q *= sign[:, :, None]
    return q


def _to_vt_value(value: Any) -> Any:
    """A value USD can store in a dictionary (customLayerData); JSON text for anything it cannot."""
    from pxr import Vt

    if isinstance(value, bool | str):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        v = int(value)
        return v if -(2**63) <= v < 2**63 else str(v)
    if isinstance(value, float | np.floating):
        return float(value)
    if isinstance(value, Mapping):
        return {str(k): _to_vt_value(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, list | tuple | np.ndarray):
        items = list(np.asarray(value).tolist()) if isinstance(value, np.ndarray) else list(value)
        if items and all(isinstance(x, str) for x in items):
            return Vt.StringArray(items)
        if items and all(isinstance(x, int | float) and not isinstance(x, bool) for x in items):
            return Vt.DoubleArray([float(x) for x in items])
    if isinstance(value, Path):
        return str(value)
    return json.dumps(value, sort_keys=True, default=str)


def _attribute(prim, name: str, type_name, value: Any = None, *, uniform: bool = False):
    """A schema attribute spec on ``prim`` (not ``custom``), with ``value`` as its default when given."""
    from pxr import Sdf

    attr = Sdf.AttributeSpec(prim, name, type_name, Sdf.VariabilityUniform if uniform else Sdf.VariabilityVarying)
    if value is not None:
        attr.default = value
    return attr


def _layer_unit(motion: Motion, meters_per_unit: float | None, up_axis: str) -> tuple[str, float]:
    """(unit name, metres per unit) of the stage: the given length, else :func:`pipeline.body.units.guess_unit`;
    InputError for a non-positive length or an up axis USD does not have."""
    from pipeline.body.units import KNOWN_UNITS, guess_unit

    if meters_per_unit is None:
        unit_name, meters_per_unit = guess_unit(motion, up_axis)
    else:
        meters_per_unit = float(meters_per_unit)
        unit_name = next((k for k, v in KNOWN_UNITS.items() if v == meters_per_unit), "given")
    if not (math.isfinite(meters_per_unit) and meters_per_unit > 0):
        raise InputError(f"meters_per_unit must be positive and finite, got {meters_per_unit}")
    if up_axis not in ("Y", "Z"):
        raise InputError(f"USD stages are Y-up or Z-up; got up axis {up_axis!r}")
    return unit_name, meters_per_unit


def _new_layer(motion: Motion, unit_name: str, meters_per_unit: float, metadata: Mapping[str, Any] | None,
               up_axis: str):
    """An anonymous layer with the stage metadata (up axis, unit, time codes, ``customLayerData``) and the
    SkelRoot prim ``ROOT_PRIM`` as its default prim; returns (layer, root prim spec)."""
    from pxr import Sdf

    from pipeline import __version__

    n_frames = motion.n_frames
    fps = stage_fps(motion.frame_time_s)
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.pseudoRoot.SetInfo("upAxis", up_axis)  # layer metadata that UsdGeom's plugInfo registers
    layer.pseudoRoot.SetInfo("metersPerUnit", meters_per_unit)
    layer.timeCodesPerSecond = fps
    layer.framesPerSecond = fps
    layer.startTimeCode = 0.0
    layer.endTimeCode = float(max(n_frames - 1, 0))

    info = {
        "generator": f"elastic-mocap {__version__}",
        "unit": unit_name,
        "metersPerUnit": meters_per_unit,
        "frames": n_frames,
        "framesPerSecond": fps,
        "frameTimeSeconds": float(motion.frame_time_s),
    }
    if motion.frame_time_literal is not None:
        info["frameTimeLiteral"] = motion.frame_time_literal
    if metadata:
        info["run"] = dict(metadata)
    layer.customLayerData = {"elasticMocap": _to_vt_value(info)}

    root = Sdf.PrimSpec(layer.pseudoRoot, ROOT_PRIM, Sdf.SpecifierDef, "SkelRoot")
    layer.defaultPrim = ROOT_PRIM
    return layer, root


def _rest_and_bind(motion: Motion, group: list[int], offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rest, bind) 4x4 matrices of the joints of ``group``: the file's rest pose (identity rotations, OFFSET
    translations) in local and in skeleton (world) space. Gf matrices are row-vector: the translation is the last
    row; world = the sum of the offsets along the chain."""
    joints = motion.skeleton.joints
    local_index = {g: k for k, g in enumerate(group)}
    world = np.zeros((len(group), 3))
    rest = np.tile(np.eye(4), (len(group), 1, 1))
    bind = np.tile(np.eye(4), (len(group), 1, 1))
    for k, g in enumerate(group):
        parent = joints[g].parent
        world[k] = offsets[g] + (world[local_index[parent]] if parent >= 0 else 0.0)
        rest[k, 3, :3] = offsets[g]
        bind[k, 3, :3] = world[k]
    return rest, bind


def _skeleton_prim(root, name: str, motion: Motion, group: list[int], joint_tokens, offsets: np.ndarray):
    """The Skeleton prim of one root's joints: joint paths and names, the original spellings, rest and bind."""
    from pxr import Sdf, Vt

    joints = motion.skeleton.joints
    types = Sdf.ValueTypeNames
    prim = Sdf.PrimSpec(root, name, Sdf.SpecifierDef, "Skeleton")
    _attribute(prim, "joints", types.TokenArray, joint_tokens, uniform=True)
    _attribute(prim, "jointNames", types.TokenArray, Vt.TokenArray([joints[i].name for i in group]), uniform=True)
    prim.customData = {"elasticMocap": {"originalJointNames": Vt.StringArray([joints[i].original_name for i in group])}}
    rest, bind = _rest_and_bind(motion, group, offsets)
    _attribute(prim, "restTransforms", types.Matrix4dArray, Vt.Matrix4dArray.FromNumpy(rest), uniform=True)
    _attribute(prim, "bindTransforms", types.Matrix4dArray, Vt.Matrix4dArray.FromNumpy(bind), uniform=True)
    return prim


def _animation_prim(layer, root, name: str, group: list[int], joint_tokens, poses: tuple[np.ndarray, np.ndarray] | None,
                    offsets: np.ndarray):
    """The SkelAnimation prim of one root's joints: per-frame local translations and rotations from ``poses``
    ((F, J, 3) translations, (F, J, 4) x, y, z, w quaternions), or the rest pose as default values without
    frames; constant unit scales."""
    from pxr import Gf, Sdf, Vt

    types = Sdf.ValueTypeNames
    anim = Sdf.PrimSpec(root, name, Sdf.SpecifierDef, "SkelAnimation")
    _attribute(anim, "joints", types.TokenArray, joint_tokens, uniform=True)
    _attribute(anim, "scales", types.Half3Array, Vt.Vec3hArray(len(group), Gf.Vec3h(1.0, 1.0, 1.0)))
    if poses is not None:
        trans, quats = poses
        t_path = _attribute(anim, "translations", types.Float3Array).path
        r_path = _attribute(anim, "rotations", types.QuatfArray).path
        t_g = np.ascontiguousarray(trans[:, group], dtype=np.float32)
        q_g = np.ascontiguousarray(quats[:, group], dtype=np.float32)  # Gf.Quatf memory order: x, y, z, w
        with Sdf.ChangeBlock():  # one change notification for all samples instead of one per sample
            for k in range(t_g.shape[0]):
                layer.SetTimeSample(t_path, float(k), Vt.Vec3fArray.FromNumpy(t_g[k]))
                layer.SetTimeSample(r_path, float(k), Vt.QuatfArray.FromNumpy(q_g[k]))
    else:
        # No frames: the animation holds the rest pose as its default value.
        _attribute(anim, "translations", types.Float3Array,
                   Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(offsets[group], dtype=np.float32)))  # fmt: skip
        _attribute(anim, "rotations", types.QuatfArray, Vt.QuatfArray(len(group), Gf.Quatf(1.0, 0.0, 0.0, 0.0)))
    return anim


def _bind_animation(skel_prim, anim) -> None:
    """What ``UsdSkel.BindingAPI.Apply`` + ``CreateAnimationSourceRel().SetTargets([anim])`` author."""
    from pxr import Sdf

    skel_prim.SetInfo("apiSchemas", Sdf.TokenListOp.Create(prependedItems=["SkelBindingAPI"]))
    source = Sdf.RelationshipSpec(skel_prim, "skel:animationSource", False)
    source.targetPathList.explicitItems = [anim.path]


def _build_layer(motion: Motion, meters_per_unit: float | None, metadata: Mapping[str, Any] | None,
                 up_axis: str = "Y"):
    """The UsdSkel stage of ``motion`` as an anonymous in-memory layer (nothing is written to disk).

    Authored with usd-core's layer API (``Sdf``) rather than through a ``Usd.Stage`` and the ``UsdSkel`` schema
    classes: the specs are the ones ``UsdSkel.Skeleton.Define``, ``Create*Attr``, ``BindingAPI.Apply`` and
    ``UsdGeom.SetStageUpAxis`` author (same text, byte for byte), but the process never loads the Usd, Pcp,
    UsdGeom and UsdSkel libraries nor builds the schema registry, 40-70 ms of a retime process. The attribute
    types and variabilities are UsdSkel's schema (``uniform token[] joints``, ``quatf[] rotations``, ...);
    the tests read the result back through ``UsdSkel`` and run every usd-core validator on it. One Skeleton and
    SkelAnimation pair per root (the module docstring).
    """
    from pxr import Vt

    from pipeline.body.kinematics import local_quats_wxyz, local_translations

    unit_name, meters_per_unit = _layer_unit(motion, meters_per_unit, up_axis)
    skel = motion.skeleton
    paths = joint_paths(motion)
    offsets = np.array([j.offset for j in skel.joints], dtype=np.float64).reshape(len(skel), 3)
    layer, root = _new_layer(motion, unit_name, meters_per_unit, metadata, up_axis)
    poses = None
    if motion.n_frames:
        trans = local_translations(motion)  # (F, J, 3)
        quats = _continuous_quats_xyzw(np.roll(local_quats_wxyz(motion), -1, axis=-1))  # (F, J, 4) x, y, z, w
        poses = (trans, quats)
    groups = _root_groups(motion)
    for group in groups:
        suffix = f"_{paths[group[0]]}" if len(groups) > 1 else ""
        joint_tokens = Vt.TokenArray([paths[i] for i in group])
        skel_prim = _skeleton_prim(root, f"Skeleton{suffix}", motion, group, joint_tokens, offsets)
        anim = _animation_prim(layer, root, f"Animation{suffix}", group, joint_tokens, poses, offsets)
        _bind_animation(skel_prim, anim)
    return layer


def _format_of(path: str | os.PathLike[str], fmt: str | None) -> str:
    if fmt is not None:
        if fmt not in ("usda", "usdc"):
            raise InputError(f"unknown USD format {fmt!r}; expected 'usda' or 'usdc'")
        return fmt
    ext = Path(path).suffix.lower()
    if ext not in USD_FORMATS:
        raise InputError(f"{os.fspath(path)}: unknown USD extension {ext!r}; expected one of {sorted(USD_FORMATS)}")
    return USD_FORMATS[ext]


def _crate_bytes(layer) -> bytes:
    """Binary (usdc) bytes of ``layer``: Sdf can write crate files only to a path, so go through a temp file."""
    fd, tmp = tempfile.mkstemp(suffix=".usdc", prefix="elastic-mocap-")
    os.close(fd)
    try:
        if not layer.Export(tmp):
            raise OSError(f"usd-core could not write {tmp}")
        return Path(tmp).read_bytes()
    finally:
        os.unlink(tmp)


def usd_bytes(
    motion: Motion,
    *,
    fmt: str = "usda",
    meters_per_unit: float | None = None,
    metadata: Mapping[str, Any] | None = None,
    up_axis: str = "Y",
) -> bytes:
    """The bytes of the UsdSkel export of ``motion`` (what :func:`export_usd` would write), without a file.

    Parameters
    ----------
    motion : Motion
    fmt : {"usda", "usdc"}
        Text (via ``SdfLayer.ExportToString``) or binary crate (via a temporary file).
    meters_per_unit : float, optional
        Length of one file unit in metres; default :func:`pipeline.body.units.guess_unit`.
    metadata : dict, optional
        Run metadata, stored under ``customLayerData["elasticMocap"]["run"]`` (JSON-like values; anything USD
        cannot hold natively is stored as JSON text).
    up_axis : {"Y", "Z"}
        The clip's up axis, written as the stage's ``upAxis`` (and used by the unit guess).

    Returns
    -------
    bytes
        Identical for identical inputs (``usda``).
    """
    fmt = _format_of("x." + fmt, fmt)
    layer = _build_layer(motion, meters_per_unit, metadata, up_axis)
    if fmt == "usda":
        return layer.ExportToString().encode("utf-8")
    return _crate_bytes(layer)


def export_usd(
    motion: Motion,
    path: str | os.PathLike[str],
    *,
    meters_per_unit: float | None = None,
    metadata: Mapping[str, Any] | None = None,
    up_axis: str = "Y",
) -> None:
    """Write ``motion`` as a UsdSkel stage to ``path`` (format from the extension: .usda, .usdc, .usd).

    The write is atomic (:func:`pipeline.io.atomic.write_bytes_atomic`: a temporary file in the target folder,
    then renamed over ``path``), so a failure never leaves a partial file. The module docstring describes the
    stage.
    """
    data = usd_bytes(motion, fmt=_format_of(path, None), meters_per_unit=meters_per_unit, metadata=metadata,
                     up_axis=up_axis)
    write_bytes_atomic(path, data)
