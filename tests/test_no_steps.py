"""No steps, no retime (pipeline.landmarks.steps, issue #24): a standing take (a generator frame held, with a
slight sway of the upper body) is refused by retime, blend, compare's pair and mean with a message that says so
and names ``match.no_steps: uniform`` / ``--uniform``; batch reports it skipped with that reason; the uniform
retime stretches B evenly over A."""

import dataclasses
import json
import warnings

import numpy as np
import pytest
from click.testing import CliRunner
from shared_data import synth_clip

from pipeline.cli.main import main
from pipeline.config import load_config
from pipeline.io.bvh import format_bvh, read_bvh
from pipeline.jobs.retime_blend import blend_job, retime_job
from pipeline.landmarks.events import detect_events
from pipeline.landmarks.steps import NoStepsError, step_count
from pipeline.synth.gait import GaitParams, generate


def standing_take(n_frames: int = 120, name: str = "standing.bvh"):
    """A generator walk's first (standing) frame held, the spine and head swaying 1.5 degrees."""
    walk, _ = generate(GaitParams(n_steps=4, fps=30.0))
    v = np.repeat(walk.values[:1], n_frames, axis=0)
    t = np.arange(n_frames) * walk.frame_time_s
    for k, label in enumerate(walk.skeleton.channel_labels()):
        if label.startswith(("Spine", "Neck", "Head")) and "rotation" in label:
            v[:, k] += 1.5 * np.sin(2 * np.pi * t / 3.0 + k)
    return dataclasses.replace(walk.with_values(v), source=name), walk


def test_a_standing_take_has_no_steps():
    standing, walk = standing_take()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert step_count(detect_events(standing).counts()) == 0
    assert step_count(detect_events(walk).counts()) >= 3


@pytest.mark.parametrize("job", [retime_job, blend_job])
def test_retime_and_blend_refuse_a_standing_take_and_say_how_to_ask_for_uniform(job):
    standing, walk = standing_take()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(NoStepsError) as err:
            job(walk, standing, load_config(None))
    msg = str(err.value)
    assert "standing.bvh" in msg and "no steps" in msg
    assert "no_steps: uniform" in msg and "--uniform" in msg


def test_the_uniform_retime_stretches_b_evenly_over_a(tmp_path):
    standing, walk = standing_take(90)
    ref, clip, out = tmp_path / "walk.bvh", tmp_path / "standing.bvh", tmp_path / "out.bvh"
    ref.write_text(format_bvh(walk, 6))
    clip.write_text(format_bvh(standing, 6))
    res = CliRunner().invoke(main, ["retime", "-r", str(ref), str(clip), "-o", str(out), "--warp-out",
                                    str(tmp_path / "w.json")])
    assert res.exit_code == 1 and "no steps" in res.output and "--uniform" in res.output
    res = CliRunner().invoke(main, ["retime", "-r", str(ref), str(clip), "-o", str(out), "--warp-out",
                                    str(tmp_path / "w.json"), "--uniform"])
    assert res.exit_code == 0, res.output
    assert read_bvh(out).n_frames == walk.n_frames
    table = json.loads((tmp_path / "w.json").read_text())
    b_frames = np.array(table["b_frame"])
    expect = np.arange(walk.n_frames) * (standing.n_frames - 1) / (walk.n_frames - 1)
    np.testing.assert_allclose(b_frames, expect, atol=1e-6)
    assert '"no_steps": "uniform"' in out.with_name("out.bvh.json").read_text()


def test_mean_leaves_a_standing_take_out_and_says_why(tmp_path):
    from pipeline.mean.job import mean_clips

    standing, _ = standing_take()
    (tmp_path / "standing.bvh").write_text(format_bvh(standing, 6))
    synth_clip(tmp_path / "w1.bvh", n_steps=4, seed=1)
    synth_clip(tmp_path / "w2.bvh", n_steps=4, seed=2, cadence=100.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = mean_clips(tmp_path, load_config(None), executor="serial", reference="w1.bvh", max_iter=1)
    assert "standing.bvh" not in res.names
    (out,) = [e for e in res.left_out if e.name == "standing.bvh"]
    assert "no steps" in out.reason and "no_steps: uniform" in out.reason


def test_batch_skips_a_standing_take_with_the_reason(tmp_path):
    standing, _ = standing_take()
    src = tmp_path / "in"
    src.mkdir()
    ref = synth_clip(tmp_path / "ref.bvh", n_steps=4, seed=1)
    synth_clip(src / "walk.bvh", n_steps=4, seed=2, cadence=100.0)
    (src / "standing.bvh").write_text(format_bvh(standing, 6))
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["batch", "-r", str(ref), str(src), str(out), "--serial"])
    rows = {r["clip"]: r for r in json.loads((out / "summary.json").read_text())["clips"]}
    # done (a generator walk retimed may be warned about as jerkier than its input: its gait model is C1)
    assert rows["walk.bvh"]["status"] in ("done", "done-with-warnings"), res.output
    assert rows["standing.bvh"]["status"] == "skipped"
    assert "no steps" in rows["standing.bvh"]["reason"] and "no_steps: uniform" in rows["standing.bvh"]["reason"]
    assert not (out / "standing.bvh").exists()
