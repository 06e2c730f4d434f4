"""USD stages read back with usd-core for the tests: a stage from exported bytes, its skeletons, and joint
positions computed by UsdSkel alone (to judge the export against the package's forward kinematics).

Import it after ``pytest.importorskip("pxr")``."""

from __future__ import annotations

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel

from pipeline.body.motion import Motion


def open_stage(data: bytes, fmt: str = "usda") -> Usd.Stage:
    layer = Sdf.Layer.CreateAnonymous("." + fmt)
    assert layer.ImportFromString(data.decode("utf-8"))
    return Usd.Stage.Open(layer)


def skeletons(stage: Usd.Stage) -> list[UsdSkel.Skeleton]:
    return [UsdSkel.Skeleton(p) for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)]


def usd_positions(stage: Usd.Stage, motion: Motion, frames) -> np.ndarray:
    """Joint positions (len(frames), J, 3) in our joint order, computed by UsdSkel from the stage alone.

    Joints are matched through the ``jointNames`` attribute; skeleton space equals world space here because
    neither the SkelRoot nor the Skeletons carry a transform (asserted).
    """
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetDefaultPrim())
    assert root and cache.Populate(root, Usd.PrimDefaultPredicate)
    xf = UsdGeom.XformCache()
    out = np.full((len(frames), len(motion.skeleton), 3), np.nan)
    for skel in skeletons(stage):
        query = cache.GetSkelQuery(skel)
        assert query, f"no skeleton query for {skel.GetPath()}"
        assert np.allclose(np.array(xf.GetLocalToWorldTransform(skel.GetPrim())), np.eye(4))
        cols = [motion.skeleton.index(n) for n in skel.GetJointNamesAttr().Get()]
        for k, f in enumerate(frames):
            mats = np.array(query.ComputeJointSkelTransforms(Usd.TimeCode(f)))
            out[k, cols] = mats[:, 3, :3]  # Gf matrices are row-vector: translation is the last row
    assert not np.isnan(out).any(), "some joints are missing from the exported skeletons"
    return out
