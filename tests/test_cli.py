"""The ``elastic-mocap`` command line (issue 5): help with examples, every command on the sample clips, config
errors as one clear line, exit codes 0 / 1 / 2, and no partial output after a failure.

Most tests run the click commands in-process (``CliRunner``, stdout and stderr kept apart); one runs the real
console script in a subprocess to see what a user sees (no traceback).
"""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_run import cli, files_in
from shared_data import BANDAI, SAMPLES, needs_bandai

from pipeline.body.kinematics import forward_kinematics
from pipeline.cli.main import main
from pipeline.io.bvh import read_bvh

REPO = Path(__file__).resolve().parents[1]
A = SAMPLES / "walk_6steps.bvh"
B = SAMPLES / "walk_limp_left.bvh"
OBSTACLE = SAMPLES / "walk_obstacle.bvh"
PNG = b"\x89PNG\r\n\x1a\n"
METHODS = ("linear", "elastic", "elastic-reparam", "elastic-landmarks")


# ---------------------------------------------------------------------------------------------------------------
# help


@pytest.mark.parametrize("command", sorted(main.commands))
def test_help_of_every_command_shows_examples(command):
    out = cli(command, "--help").stdout
    assert "Examples" in out
    assert f"elastic-mocap {command}" in out, "the examples should show the command itself"


def test_group_help_lists_the_commands():
    out = cli("--help").stdout
    for command in ("inspect", "synth", "curves", "retime", "blend", "compare", "run", "landmarks"):
        assert command in out


# ---------------------------------------------------------------------------------------------------------------
# commands on the samples


def test_inspect_json_matches_the_file():
    out = cli("inspect", "--json", A, B).stdout.strip().splitlines()
    assert len(out) == 2, "one JSON object per clip"
    for line, path in zip(out, (A, B), strict=True):
        info = json.loads(line)
        # Independent: the header of the file itself.
        text = path.read_text().splitlines()
        frames = int(next(s for s in text if s.startswith("Frames:")).split()[1])
        frame_time = float(next(s for s in text if s.startswith("Frame Time:")).split()[2])
        rows = len(text) - text.index(next(s for s in text if s.startswith("Frame Time:"))) - 1
        assert info["frames"] == frames == rows
        assert info["fps"] == pytest.approx(1.0 / frame_time, rel=1e-6)


def test_synth_writes_a_clip_and_its_sidecar(tmp_path):
    out = tmp_path / "walk.bvh"
    cli("synth", out, "--steps", "4", "--fps", "30", "--start-frames", "5", "--stop-frames", "5")
    m = read_bvh(out)
    truth = json.loads((tmp_path / "walk.bvh.json").read_text())
    assert m.fps == pytest.approx(30.0, rel=1e-4)
    assert truth["n_frames"] == m.n_frames
    assert len(truth["knee_crossings_frame"]) == 2  # 4 steps, one left-over-right crossing per cycle
    assert all(0 < f < m.n_frames - 1 for f in truth["knee_crossings_frame"])


def test_landmarks_json_and_plot(tmp_path):
    png = tmp_path / "lm.png"
    res = json.loads(cli("landmarks", "--json", "--plot", png, A).stdout)
    truth = json.loads((SAMPLES / "walk_6steps.bvh.json").read_text())["knee_crossings_frame"]
    assert len(res["events_frame"]) == len(truth)
    assert max(abs(x - y) for x, y in zip(res["events_frame"], truth, strict=True)) < 0.5
    data = png.read_bytes()
    assert data.startswith(PNG) and len(data) > 5000


def test_retime_writes_bvh_usd_sidecar_and_csv_warp(tmp_path):
    pytest.importorskip("pxr")
    out, usd, warp = tmp_path / "r.bvh", tmp_path / "r.usda", tmp_path / "x.csv"
    cli("retime", "--reference", A, B, "-o", out, "--usd", usd, "--warp-out", warp, "-q")
    a, b, m = read_bvh(A), read_bvh(B), read_bvh(out)
    assert m.n_frames == a.n_frames and m.fps == pytest.approx(a.fps)
    assert usd.read_text().startswith("#usda 1.0")
    side = json.loads((tmp_path / "r.bvh.json").read_text())
    assert side["kind"] == "retime" and "timings" not in json.dumps(side)
    rows = list(csv.DictReader(warp.read_text().splitlines()))
    assert len(rows) == a.n_frames
    bf = [float(r["b_frame"]) for r in rows]
    assert bf[0] == pytest.approx(0.0, abs=1e-9) and bf[-1] == pytest.approx(b.n_frames - 1, abs=1e-6)
    assert all(y >= x - 1e-9 for x, y in zip(bf, bf[1:], strict=False))
    assert float(rows[-1]["a_time_s"]) == pytest.approx((a.n_frames - 1) / a.fps, abs=1e-6)


def test_blend_writes_a_bvh_on_a_skeleton(tmp_path):
    out = tmp_path / "mid.bvh"
    cli("blend", A, OBSTACLE, "--tau", "0.5", "--method", "elastic-landmarks", "-o", out, "-q")
    m, a, b = read_bvh(out), read_bvh(A), read_bvh(OBSTACLE)
    assert m.skeleton.names == a.skeleton.names
    dur = 0.5 * (a.n_frames - 1) / a.fps + 0.5 * (b.n_frames - 1) / b.fps
    assert m.n_frames == round(dur * a.fps) + 1
    assert json.loads((tmp_path / "mid.bvh.json").read_text())["method"] == "elastic-landmarks"


def header(path: Path) -> tuple[int, float]:
    """(frames, frame time in s) read off a BVH file's MOTION header, independently of the parser."""
    text = path.read_text().splitlines()
    frames = int(next(s for s in text if s.startswith("Frames:")).split()[1])
    return frames, float(next(s for s in text if s.startswith("Frame Time:")).split()[2])


def motion_numbers(path: Path) -> np.ndarray:
    """The MOTION rows of a BVH file as written, one row per frame, independently of the parser."""
    text = path.read_text().splitlines()
    start = text.index(next(s for s in text if s.startswith("Frame Time:"))) + 1
    return np.array([[float(x) for x in row.split()] for row in text[start:] if row.strip()])


def sliding_m_s(path: Path, meters_per_unit: float) -> float:
    """Foot sliding of a clip by docs/design.md section 6, in plain numpy on forward-kinematics positions.

    Feet = toe and ankle (``*ToeBase``, ``*Foot``); ground = 5th percentile of each frame's lowest point of
    each foot; contact = toe or ankle below 3% of the leg length (hip-knee-ankle, median over frames) above the
    ground; sliding = mean horizontal speed over frame intervals with that joint in contact at both ends.
    """
    m = read_bvh(path)
    pos = forward_kinematics(m).positions * meters_per_unit  # Y up
    j = {name: m.skeleton.index(name) for name in m.skeleton.names}
    leg = np.mean([np.median(np.linalg.norm(pos[:, j[f"{s}UpLeg"]] - pos[:, j[f"{s}Leg"]], axis=-1)
                             + np.linalg.norm(pos[:, j[f"{s}Leg"]] - pos[:, j[f"{s}Foot"]], axis=-1))
                   for s in ("Left", "Right")])
    feet = [[j[f"{s}ToeBase"], j[f"{s}Foot"]] for s in ("Left", "Right")]
    ground = np.percentile(np.stack([pos[:, f, 1].min(axis=1) for f in feet], axis=1), 5.0)
    dist, count = 0.0, 0
    for joint in (k for f in feet for k in f):
        low = pos[:, joint, 1] - ground < 0.03 * leg
        both = low[1:] & low[:-1]
        step = np.linalg.norm(np.diff(pos[:, joint][:, [0, 2]], axis=0), axis=-1)
        dist += float(step[both].sum())
        count += int(both.sum())
    return dist / (count * m.frame_time_s)


def test_compare_writes_twelve_bvh_and_metrics(tmp_path):
    out = tmp_path / "cmp"
    # The paper's methods as they are (blend.contacts off): the sliding bound below is the raw method's.
    raw = tmp_path / "raw.yaml"
    raw.write_text("blend:\n  contacts: off\n")
    cli("compare", A, B, "-o", out, "--no-figures", "-q", "--config", raw)
    want = {f"{m}_tau{t}.bvh" for m in METHODS for t in ("0.25", "0.5", "0.75")}
    assert {p.name for p in out.glob("*.bvh")} == want
    assert not list(out.glob("*.png")), "--no-figures"
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["methods"]) == set(METHODS)
    mpu = {"cm": 0.01, "m": 1.0}[json.loads((SAMPLES / "walk_6steps.bvh.json").read_text())["units"]]
    inputs = {"a": sliding_m_s(A, mpu), "b": sliding_m_s(B, mpu)}
    (n_a, dt_a), (n_b, dt_b) = header(A), header(B)
    for m in METHODS:
        assert set(metrics["methods"][m]) == {"0.25", "0.5", "0.75"}
        for tau in ("0.25", "0.5", "0.75"):
            # The figure compare reports is the one measured independently on the file it wrote (which is
            # rounded to the written precision, hence the tolerance).
            got = metrics["methods"][m][tau]["out"]["foot_sliding_m_s"]
            assert got == pytest.approx(sliding_m_s(out / f"{m}_tau{tau}.bvh", mpu), rel=2e-3), (m, tau)
        for who in ("a", "b"):
            assert metrics["methods"][m]["0.5"]["foot_sliding"][f"{who}_m_s"] == pytest.approx(inputs[who], rel=2e-3)
        # Its own tau = 0 / 1 checks, against the files: tau 0 has A's frames, tau 1 lasts as long as B at A's rate.
        assert metrics["checks"][m]["0"]["frames"] == n_a
        assert metrics["checks"][m]["1"]["frames"] == round((n_b - 1) * dt_b / dt_a) + 1
        for tau in ("0", "1"):
            assert metrics["checks"][m][tau]["max_joint_deviation_of_height"] < 1e-3
    # The landmark-guided blend plants its feet about as well as the inputs do (synthetic walks, planted feet).
    el = sliding_m_s(out / "elastic-landmarks_tau0.5.bvh", mpu)
    assert el <= 1.5 * max(inputs.values()), (el, inputs)
    for name in want:
        assert read_bvh(out / name).n_frames == header(out / name)[0]


@pytest.mark.parametrize("method", METHODS)
def test_blend_at_tau_0_writes_a_and_at_tau_1_takes_b_timing(tmp_path, method):
    """tau = 0 writes A's numbers exactly (to the written precision); tau = 1 lasts as long as B, at A's rate,
    with B's steps where B's ground truth (its synth sidecar) puts them. Checked on the files, not by compare."""
    late = SAMPLES / "walk_limp_late.bvh"  # another duration than A
    fixed = tmp_path / "fixed.yaml"  # whole clips (free ends, the default, blend the matched span: below)
    fixed.write_text("match:\n  ends: fixed\n")
    cli("blend", A, late, "--tau", "0", "--method", method, "-o", tmp_path / "t0.bvh", "-q", "--config", fixed)
    cli("blend", A, late, "--tau", "1", "--method", method, "-o", tmp_path / "t1.bvh", "-q", "--config", fixed)
    # Free ends: tau = 1 lasts as long as B's matched span (issue #24), which the sidecar records.
    cli("blend", A, late, "--tau", "1", "--method", method, "-o", tmp_path / "f1.bvh", "-q")
    span = json.loads((tmp_path / "f1.bvh.json").read_text())["matched_span"]["span"]["b_frames"]
    assert header(tmp_path / "f1.bvh")[0] == round((span[1] - span[0]) * header(late)[1] / header(A)[1]) + 1
    assert header(tmp_path / "t0.bvh") == header(A)
    np.testing.assert_array_equal(motion_numbers(tmp_path / "t0.bvh"), motion_numbers(A))
    (n_a, dt_a), (n_b, dt_b) = header(A), header(late)
    n1, dt1 = header(tmp_path / "t1.bvh")
    assert dt1 == dt_a and n1 == round((n_b - 1) * dt_b / dt_a) + 1 != n_a
    truth_s = json.loads((SAMPLES / "walk_limp_late.bvh.json").read_text())["knee_crossings_s"]
    found = json.loads(cli("landmarks", "--json", tmp_path / "t1.bvh").stdout)["events_frame"]
    assert len(found) == len(truth_s)
    np.testing.assert_allclose(np.array(found) * dt_a, truth_s, atol=dt_a)


def test_curves_low_resolution_writes_figures(tmp_path):
    out = cli("curves", "--resolution", "low", "-o", tmp_path).stdout.split()
    assert len(out) >= 4
    for p in out:
        assert Path(p).read_bytes().startswith(PNG)


# ---------------------------------------------------------------------------------------------------------------
# run CONFIG


def _copy_project(tmp_path: Path, config: str) -> Path:
    """The shipped config and the sample clips in a scratch tree, so that ../out/ lands in tmp."""
    (tmp_path / "configs").mkdir()
    shutil.copytree(SAMPLES, tmp_path / "sample_bvh")
    return Path(shutil.copy(REPO / "configs" / config, tmp_path / "configs" / config))


def test_run_shipped_retime_config(tmp_path):
    cfg = _copy_project(tmp_path, "retime.yaml")
    cli("run", cfg, "-q")
    out = tmp_path / "out" / "retime"
    assert {"limp_on_6steps.bvh", "limp_on_6steps.bvh.json"} <= set(files_in(out))
    m = read_bvh(out / "limp_on_6steps.bvh")
    assert m.n_frames == read_bvh(tmp_path / "sample_bvh" / "walk_6steps.bvh").n_frames
    assert m.skeleton.names == read_bvh(tmp_path / "sample_bvh" / "walk_limp_left.bvh").skeleton.names


def test_run_shipped_blend_config(tmp_path):
    cfg = _copy_project(tmp_path, "blend.yaml")
    cli("run", cfg, "-q")
    out = tmp_path / "out" / "blend"
    assert "obstacle_half.bvh" in files_in(out)
    side = json.loads((out / "obstacle_half.bvh.json").read_text())
    assert side["method"] == "elastic-landmarks" and side["tau"] == 0.5


def test_run_default_config_extended_with_a_job(tmp_path):
    text = (REPO / "configs" / "default.yaml").read_text()
    head = text[: text.index("\njob:")]  # every documented default, then our own job section
    cfg = tmp_path / "job.yaml"
    cfg.write_text(head + f"\njob:\n  kind: retime\n  reference: {A}\n  clip: {B}\n  output: out/r.bvh\n")
    printed = cli("run", cfg, "-q").stdout.split()
    assert str(tmp_path / "out" / "r.bvh") in printed
    assert read_bvh(tmp_path / "out" / "r.bvh").n_frames == read_bvh(A).n_frames


# ---------------------------------------------------------------------------------------------------------------
# errors: one line, exit codes, no partial output


def _one_clear_line(result, *needles: str) -> str:
    assert result.exit_code == 1, result.output
    lines = [s for s in result.stderr.splitlines() if s.strip() and not s.startswith("warning:")]
    assert len(lines) == 1, f"expected one line on stderr, got:\n{result.stderr}"
    assert "Traceback" not in result.output
    for n in needles:
        assert n in lines[0], f"{n!r} not in {lines[0]!r}"
    return lines[0]


def test_misspelt_config_key_is_one_line_naming_key_file_and_line(tmp_path):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("blend:\n  tau: 0.5\n  anchorng: true\n")
    res = cli("blend", A, B, "-o", tmp_path / "x.bvh", "--config", cfg, ok=False)
    _one_clear_line(res, "anchorng", str(cfg), ":3")
    assert files_in(tmp_path) == ["bad.yaml"]


def test_wrong_config_type_is_one_line(tmp_path):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("match:\n  dp:\n    stencil: many\n")
    res = cli("retime", "-r", A, B, "-o", tmp_path / "x.bvh", "--config", cfg, ok=False)
    _one_clear_line(res, "match.dp.stencil", str(cfg), ":3")


def test_missing_config_file_is_one_line(tmp_path):
    missing = tmp_path / "nope.yaml"
    _one_clear_line(cli("run", missing, ok=False), str(missing))
    _one_clear_line(cli("inspect", A, "--config", missing, ok=False), str(missing))


def test_user_errors_exit_1_without_partial_output(tmp_path):
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    garbage = tmp_path / "garbage.bvh"
    garbage.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    cases = {
        "missing input": ["retime", "-r", A, tmp_path / "missing.bvh", "-o", out_dir / "r.bvh"],
        "bad BVH": ["retime", "-r", A, garbage, "-o", out_dir / "r.bvh"],
        "bad BVH in blend": ["blend", garbage, A, "-o", out_dir / "b.bvh"],
        "bad BVH in compare": ["compare", A, garbage, "-o", out_dir / "cmp"],
    }
    for name, args in cases.items():
        res = cli(*args, ok=False)
        _one_clear_line(res)
        assert files_in(out_dir) == [], f"{name}: partial output {files_in(out_dir)}"


@needs_bandai
def test_mismatched_skeletons_exit_1_without_output(tmp_path):
    # a blend needs one rig (a retime takes another: tests/test_cross_rig.py)
    res = cli("blend", A, BANDAI / "dataset-1_walk_normal_001.bvh", "-o", tmp_path / "o" / "r.bvh", "-q",
              ok=False)
    _one_clear_line(res)
    assert files_in(tmp_path) == []


def test_usage_errors_exit_2(tmp_path):
    assert cli("retime", "--no-such-option", ok=False).exit_code == 2
    assert cli("retime", "-r", A, B, ok=False).exit_code == 2  # missing -o
    assert cli("blend", A, ok=False).exit_code == 2  # missing CLIP_B
    assert cli("blend", A, B, "-o", tmp_path / "x.bvh", "--tau", "2", ok=False).exit_code == 2
    assert cli("no-such-command", ok=False).exit_code == 2
    assert files_in(tmp_path) == []


def test_console_script_config_error_has_no_traceback(tmp_path):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("landmarks:\n  selcet: all\n")
    exe = Path(sys.executable).with_name("elastic-mocap")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "pipeline.cli.main"]
    done = subprocess.run([*cmd, "inspect", str(A), "--config", str(cfg)], capture_output=True, text=True,
                          timeout=120, cwd=tmp_path)
    assert done.returncode == 1
    assert "Traceback" not in done.stderr
    assert done.stderr.strip().count("\n") == 0 and "selcet" in done.stderr, done.stderr
    ok = subprocess.run([*cmd, "inspect", str(A)], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert ok.returncode == 0 and "walk_6steps" in ok.stdout
