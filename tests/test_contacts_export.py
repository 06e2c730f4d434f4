"""Contacts in the written outputs (issue 17): the USD of a contact-corrected blend carries the BVH's pose, and
``retime --contacts preserve`` pins B's planted feet."""

from __future__ import annotations

import json

import numpy as np
import pytest
from shared_data import SAMPLES

from pipeline.body.kinematics import forward_kinematics, skeleton_height
from pipeline.config import Config
from pipeline.io.bvh import read_bvh
from pipeline.jobs.retime_blend import blend_job
from pipeline.metrics.clip import contact_quality

pytest.importorskip("pxr", reason="usd-core is a runtime dependency; it must be installed")
from usd_read import open_stage, usd_positions  # noqa: E402

A, B = SAMPLES / "walk_6steps.bvh", SAMPLES / "walk_limp_left.bvh"


def test_usd_of_a_contact_corrected_blend_has_the_bvh_pose(tmp_path):
    jobs = {}
    for mode in ("preserve", "off"):
        cfg = Config()
        cfg.blend.contacts = mode
        jobs[mode] = blend_job(A, B, cfg, tau=0.5, usd=True)
    job = jobs["preserve"]
    assert job.record["contacts"]["frames_changed"] > 0
    path = tmp_path / "blend.bvh"
    path.write_bytes(job.files["bvh"])
    bvh = read_bvh(path)
    frames = range(bvh.n_frames)
    want = forward_kinematics(bvh).positions
    got = usd_positions(open_stage(job.files["usd"]), bvh, frames)
    height = skeleton_height(bvh)
    assert np.abs(got - want).max() <= 1e-4 * height
    # ... and that pose is the corrected one, not the raw blend's: the feet differ by millimetres somewhere, far
    # more than the USD's tolerance above (0.02 cm). (6.9 mm since the generator's heel rises about the toe; 8.4 cm
    # before, when the correction pulled the level foot's lifted toe back to the ground.)
    raw = usd_positions(open_stage(jobs["off"].files["usd"]), bvh, frames)
    feet = [bvh.skeleton.index(n) for n in ("LeftFoot", "RightFoot", "LeftToeBase", "RightToeBase")]
    assert np.abs(raw[:, feet] - got[:, feet]).max() > 0.3


def test_retime_contacts_preserve_pins_b_feet(tmp_path):
    from click.testing import CliRunner

    from pipeline.cli.main import main

    q = {}
    for mode in ("preserve", "off"):
        out = tmp_path / f"{mode}.bvh"
        r = CliRunner().invoke(main, ["retime", "-r", str(A), str(B), "-o", str(out), "-q", "--contacts", mode])
        assert r.exit_code == 0, r.output
        side = json.loads(out.with_name(out.name + ".json").read_text())
        assert ("contacts" in side) == (mode == "preserve")
        q[mode] = contact_quality(read_bvh(out), meters_per_unit=0.01)
    # the raw retime's feet barely slide since its warp is smooth and B is sampled by a C^2 spline (issue #23),
    # so the pins are judged against it: a tenth of its sliding at most
    assert q["preserve"]["foot_sliding_m_s"] < min(1e-3, 0.1 * q["off"]["foot_sliding_m_s"])
    assert abs(q["preserve"]["planted_height_cm"]) < 0.1
    assert q["preserve"]["penetration_cm"] < 0.1
