"""Batch never writes onto its inputs (issue #14): an OUT_DIR that is IN_DIR (directly, through a symlink, through
``..``) and any output that lands on a clip, the reference or the manifest are refused before any clip runs, with
exit 1 and one line naming both paths, and nothing is written; and the resume state keys on the package's code, so
a rerun after a change of the code redoes the clips."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner
from shared_data import synth_clip

from pipeline.batch import STATE_NAME, run_batch
from pipeline.cli.main import main
from pipeline.config import Config
from pipeline.io.safe_paths import OverwriteError

ROOT = Path(__file__).resolve().parents[1]


def _tree(root: Path) -> tuple[Path, Path]:
    """IN_DIR with two clips (one in a subfolder) and the reference inside it."""
    synth_clip(root / "clip00.bvh", cadence=100.0, seed=1)
    synth_clip(root / "walks" / "clip01.bvh", cadence=120.0, seed=2)
    return root, synth_clip(root / "ref.bvh", cadence=110.0)


def _snapshot(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` (links not followed) with the bytes of each regular file."""
    return {p.relative_to(root).as_posix(): (p.read_bytes() if p.is_file() and not p.is_symlink() else None)
            for p in sorted(root.rglob("*"))}


def _refused(tmp_path: Path, args: list[str], out: Path, inp: Path) -> str:
    """Run the batch command; assert exit 1, one line on stderr naming ``out`` and ``inp``, and that nothing
    under ``tmp_path`` changed. Returns the line."""
    before = _snapshot(tmp_path)
    res = CliRunner().invoke(main, ["batch", *args, "--serial"])
    assert res.exit_code == 1, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: refusing to write "), res.stderr
    assert str(out) in lines[0] and f"it is the input {inp}" in lines[0], lines[0]
    assert res.stdout == ""
    assert _snapshot(tmp_path) == before  # nothing written, every input byte for byte
    return lines[0]


@pytest.mark.parametrize("spelling", ["same", "symlink", "dotdot", "dotdot-new"])
def test_batch_into_its_own_input_folder_is_refused(tmp_path, spelling):
    src, ref = _tree(tmp_path / "in")
    out = {"same": src, "symlink": tmp_path / "link", "dotdot": src / "walks" / "..",
           "dotdot-new": src / "new" / ".."}[spelling]
    if spelling == "symlink":
        out.symlink_to(src, target_is_directory=True)
    # "in/new/.." names no existing folder (safe_paths.same_file cannot compare it), but it is IN_DIR once
    # "in/new" is made: refused by its resolved path, which the message names.
    named = out.resolve() if spelling == "dotdot-new" else out
    line = _refused(tmp_path, ["-r", str(ref), str(src), str(out)], named, src)
    assert str(src) in line
    assert not (src / "new").exists()
    with pytest.raises(OverwriteError):
        run_batch(ref, src, out, Config(), executor="serial")
    assert not (src / "summary.csv").exists() and not (src / STATE_NAME).exists()


def test_out_dir_equal_to_in_dir_is_refused_even_where_no_output_lands_on_asynth_clip(tmp_path):
    src, ref = _tree(tmp_path / "in")
    man = tmp_path / "jobs.csv"
    man.write_text("clip,output\nclip00.bvh,retimed/clip00.bvh\n")
    line = _refused(tmp_path, ["-r", str(ref), str(src), str(src), "--manifest", str(man)], src, src)
    assert line == f"error: refusing to write {src}: it is the input {src} (inputs are never modified)"


def test_manifest_row_whose_output_is_another_rows_input_is_refused(tmp_path):
    data = tmp_path / "data"
    src = data / "clips"
    synth_clip(src / "a.bvh", cadence=100.0, seed=1)
    synth_clip(src / "b.bvh", cadence=120.0, seed=2)
    ref = synth_clip(tmp_path / "ref.bvh", cadence=110.0)
    man = tmp_path / "jobs.csv"
    man.write_text("clip,output\na.bvh,clips/b.bvh\nb.bvh,\n")  # OUT_DIR = data: a's output is data/clips/b.bvh
    _refused(tmp_path, ["-r", str(ref), str(src), str(data), "--manifest", str(man)], data / "clips" / "b.bvh",
             src / "b.bvh")


def test_outputs_onto_the_reference_or_the_manifest_are_refused(tmp_path):
    src = tmp_path / "in"
    synth_clip(src / "clip00.bvh", cadence=100.0, seed=1)
    out = tmp_path / "out"
    ref = synth_clip(out / "clip00.bvh", cadence=110.0)  # the reference lies where clip00's output would go
    _refused(tmp_path, ["-r", str(ref), str(src), str(out)], out / "clip00.bvh", ref)
    ref.unlink()
    ref = synth_clip(tmp_path / "ref.bvh", cadence=110.0)
    man = out / "summary.csv"  # a manifest where the batch writes its summary
    man.write_text("clip,output\nclip00.bvh,clip00.bvh\n")
    _refused(tmp_path, ["-r", str(ref), str(src), str(out), "--manifest", str(man)], man, man)


def test_out_dir_inside_in_dir_is_allowed_and_not_scanned(tmp_path):
    src, ref = _tree(tmp_path / "in")
    out = src / "retimed"
    res = CliRunner().invoke(main, ["batch", "-r", str(ref), str(src), str(out), "--serial", "-q"])
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(main, ["batch", "-r", str(ref), str(src), str(out), "--serial", "-q"])
    assert res.exit_code == 0, res.output
    rows = json.loads((out / "summary.json").read_text())["clips"]
    # done, with or without warnings (a generator walk retimed may be judged jerkier than its input): reused
    assert {r["clip"]: (r["status"].split("-")[0], r["reused"]) for r in rows} == {
        "clip00.bvh": ("done", True), "walks/clip01.bvh": ("done", True)}
    assert "OUT_DIR may lie inside IN_DIR" in CliRunner().invoke(main, ["batch", "--help"]).output


def test_a_change_of_the_code_invalidates_the_resume_state(tmp_path):
    """The package copied under tmp_path and run from there: a rerun skips the clip; after a comment is appended
    to one of the copy's modules (same version), the rerun redoes it."""
    pkg = tmp_path / "pkg"
    shutil.copytree(ROOT / "pipeline", pkg / "pipeline", ignore=shutil.ignore_patterns("__pycache__"))
    src = tmp_path / "in"
    synth_clip(src / "clip00.bvh", cadence=100.0, seed=1)
    ref = synth_clip(tmp_path / "ref.bvh", cadence=110.0)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(pkg), "NUMBA_CACHE_DIR": str(tmp_path / "numba_cache")}

    def batch() -> dict[str, str]:
        proc = subprocess.run([sys.executable, "-m", "pipeline.cli.main", "batch", "-r", str(ref), str(src), str(out),
                               "--serial", "-q"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
        rows = json.loads((out / "summary.json").read_text())["clips"]
        return {r["clip"]: "unchanged" if r["reused"] else r["status"].split("-")[0] for r in rows}

    where = subprocess.run([sys.executable, "-c", "import pipeline; print(pipeline.__file__)"], cwd=tmp_path,
                           env=env, capture_output=True, text=True, check=True).stdout.strip()
    assert Path(where) == pkg / "pipeline" / "__init__.py"  # the copy is what runs
    assert batch() == {"clip00.bvh": "done"}
    assert batch() == {"clip00.bvh": "unchanged"}
    with open(pkg / "pipeline" / "batch_summary.py", "a") as fh:
        fh.write("# a change of the code\n")
    assert batch() == {"clip00.bvh": "done"}
    assert batch() == {"clip00.bvh": "unchanged"}
