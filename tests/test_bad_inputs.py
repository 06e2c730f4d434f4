"""Inputs that parse but make no sense get one line naming the file and what is wrong (issue 14); the T-pose crop;
and the small things: a closed pipe ends quietly, rates print as a person would, ``-q`` quiets warnings."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_run import run_cli

from pipeline.config import Config
from pipeline.io.bvh import format_bvh
from pipeline.jobs.clip_info import human_fps
from pipeline.jobs.retime_blend import retime_job
from pipeline.synth.gait import GaitParams, generate, write_clip

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def clips(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("bad")
    a, ta = generate(GaitParams(n_steps=4, fps=30.0, start_frames=8, stop_frames=8, seed=1))
    b, tb = generate(GaitParams(n_steps=4, fps=30.0, start_frames=8, stop_frames=8, cadence=95.0, seed=2))
    out = {"a": write_clip(d / "a.bvh", a, ta)[0], "b": write_clip(d / "b.bvh", b, tb)[0]}
    text = out["b"].read_text()
    # another skeleton, also at another scale (the unit guesses would differ too: the skeleton must be said first)
    other = text.replace("LeftToeBase", "LeftToe")
    other = re.sub(r"OFFSET (\S+) (\S+) (\S+)",
                   lambda m: "OFFSET " + " ".join(f"{float(v) / 100:.6f}" for v in m.groups()), other)
    (d / "other.bvh").write_text(other)
    v = b.values.copy()
    v[5, 4] = 1e300
    (d / "huge.bvh").write_text(format_bvh(b.with_values(v), 6))  # 1e300 written out in full: it parses
    flat = re.sub(r"OFFSET \S+ \S+ \S+", "OFFSET 0 0 0", text)
    (d / "flat.bvh").write_text(flat)
    (d / "still.bvh").write_text(format_bvh(b.with_values(np.repeat(b.values[:1], b.n_frames, axis=0)), 4))
    for k in ("other", "huge", "flat", "still"):
        out[k] = d / f"{k}.bvh"
    return out


SEMANTIC_ERRORS = [
    ("other", "the skeletons of {a} and {clip} differ: joint 5 is 'LeftToeBase' in one and 'LeftToe' in the other"),
    ("huge", "{clip}: frame 6, channel Hips.Xrotation: 1e+300 is beyond 1e+06 degrees"),
    ("flat", "{clip}: the skeleton has zero height"),
    ("still", "{clip}: no joint moves"),
]


# A retime takes a clip on another skeleton (issue #28): test_a_retime_takes_another_skeleton_and_a_blend_says_why_not
@pytest.mark.parametrize(("command", "clip", "needle"), [
    (command, clip, needle) for command in ("retime", "blend") for clip, needle in SEMANTIC_ERRORS
    if (command, clip) != ("retime", "other")])
def test_semantic_errors_name_the_file_and_the_problem(clips, tmp_path, clip, needle, command):
    out = tmp_path / "o.bvh"
    args = ["-r", clips["a"], clips[clip]] if command == "retime" else [clips["a"], clips[clip]]
    rc, stdout, err = run_cli(command, *args, "-o", out, "-q")
    assert rc == 1, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert needle.format(a=clips["a"], clip=clips[clip]) in err, err
    assert not list(tmp_path.iterdir())


def test_a_retime_takes_another_skeleton_and_a_blend_says_why_not(clips, tmp_path):
    out = tmp_path / "o.bvh"
    rc, _, err = run_cli("retime", "-r", clips["a"], clips["other"], "-o", out, "-q")
    assert rc == 0, err
    assert "LeftToe\n" in out.read_text() or "JOINT LeftToe" in out.read_text()  # B's own rig, its names
    rc, _, err = run_cli("blend", clips["a"], clips["other"], "-o", tmp_path / "m.bvh", "-q")
    assert rc == 1 and "needs one rig" in err and "retime" in err


def test_tpose_crop_starts_at_the_right_file_frame(tmp_path):
    """A's leading T-pose is dropped by unroll: ``--start 1 --end 2`` is still seconds 1..2 of A's file, frames
    60..120 at 60 fps (before the fix the crop started at 61)."""
    a = generate(GaitParams(n_steps=6, fps=60.0, tpose_frame=True))[0]
    b = generate(GaitParams(n_steps=6, fps=60.0, cadence=100.0, seed=3))[0]
    res = retime_job(a, b, Config(), start_s=1.0, end_s=2.0)
    assert res.record["first_frame"]["a"] == 1
    frames = res.warp_table["a_frame"]
    assert (frames[0], frames[-1], len(frames)) == (60, 120, 61)
    assert res.warp_table["a_time_s"][0] == pytest.approx(1.0)
    with pytest.warns(UserWarning, match=r"--end 99 s is outside"):
        res = retime_job(a, b, Config(), start_s=1.0, end_s=99.0)
    assert res.warp_table["a_frame"][-1] == a.n_frames - 1


def test_closed_pipe_ends_quietly(clips):
    cmd = f"{sys.executable} -m pipeline.cli.main inspect {clips['a']} {clips['b']} {clips['a']} | head -1"
    p = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert p.stdout.strip() == str(clips["a"])
    assert p.stderr == ""
    assert p.returncode in (0, 141)


def test_rates_print_as_a_person_would(clips):
    assert (human_fps(1 / 0.008333), human_fps(1 / 0.0333667), human_fps(24000 / 1001), human_fps(30.0)) == (
        "120", "29.97", "23.976", "30")
    rc, out, _ = run_cli("inspect", clips["a"])
    assert rc == 0 and " at 30 fps," in out


def test_quiet_silences_warnings(clips, tmp_path):
    """A T-pose frame in A makes unroll warn; ``-q`` keeps stderr empty, without ``-q`` the warning shows."""
    a, ta = generate(GaitParams(n_steps=4, fps=30.0, start_frames=8, stop_frames=8, tpose_frame=True))
    pa = write_clip(tmp_path / "t.bvh", a, ta)[0]
    rc, _, err = run_cli("blend", pa, clips["b"], "-o", tmp_path / "o.bvh")
    assert rc == 0 and "warning:" in err
    rc, _, err = run_cli("blend", pa, clips["b"], "-o", tmp_path / "o.bvh", "-q")
    assert rc == 0 and err == ""
