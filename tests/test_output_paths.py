"""Output paths are checked before any work (issue 26): a parent in which no file can be created (``/proc``: root's
permission bits say yes, the file system says no) or that is a file is refused at once, naming the folder, by
every writing command; a missing output folder is made before the work, and the command says so."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from cli_run import run_cli
from shared_data import SAMPLES

from pipeline.io.safe_paths import OverwriteError, check_folder, check_output

LOOPABLE = SAMPLES / "walk_6steps.bvh"  # a walk with a cycle to cut
NO_FILES = Path("/proc")  # a folder that exists and takes no new file, whoever asks
needs_proc = pytest.mark.skipif(not sys.platform.startswith("linux") or not NO_FILES.is_dir(),
                                reason="needs Linux's /proc (a folder that takes no new file, even for root)")


@pytest.fixture(scope="module")
def clips(two_walks) -> dict[str, Path]:
    """The two walks and their folder (the input of ``mean`` and ``batch``)."""
    return {**two_walks, "dir": two_walks["a"].parent}


def _commands(clips: dict[str, Path], target: Path, folder: Path) -> dict[str, list]:
    """Every writing command, its output at ``target`` (a file) or ``folder`` (compare, batch)."""
    a, b = clips["a"], clips["b"]
    return {
        "retime": ["retime", "-r", a, b, "-o", target],
        "blend": ["blend", a, b, "-o", target],
        "loop": ["loop", LOOPABLE, "-o", target],
        "mean": ["mean", clips["dir"], "-o", target],
        "view": ["view", a, "-o", target.with_suffix(".html")],
        "synth": ["synth", target],
        "compare": ["compare", a, b, "-o", folder],
        "batch": ["batch", "-r", a, clips["dir"], folder, "--serial"],
    }


@needs_proc
@pytest.mark.parametrize("command", ["retime", "blend", "loop", "mean", "view", "synth", "compare", "batch"])
def test_a_folder_that_takes_no_file_is_refused_before_the_work(clips, command):
    args = _commands(clips, NO_FILES / "x.bvh", NO_FILES / "out")[command]
    code, out, err = run_cli(*args)
    assert code == 1, (out, err)
    line = err.strip().splitlines()[-1]
    assert line.startswith("error: cannot write") and f"the folder {NO_FILES} is not writable" in line
    assert ".tmp" not in line  # not a temporary file's name, found only at the end
    assert "[elastic-mocap]" not in err  # no stage ran


@pytest.mark.parametrize("command", ["retime", "loop", "compare", "batch"])
def test_a_parent_that_is_a_file_is_refused_naming_it(clips, tmp_path, command):
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("x")
    args = _commands(clips, blocker / "x.bvh", blocker / "out")[command]
    code, out, err = run_cli(*args)
    assert code == 1
    assert f"{blocker} is a file, not a folder" in err.strip().splitlines()[-1]
    assert "[elastic-mocap]" not in err


@pytest.mark.parametrize("command", ["retime", "loop", "compare", "batch"])
def test_a_missing_output_folder_is_made_and_reported(clips, tmp_path, command):
    new = tmp_path / "new" / "deeper"
    args = _commands(clips, new / "x.bvh", new)[command]
    code, out, err = run_cli(*args)
    assert code == 0, (out, err)
    assert new.is_dir() and any(new.iterdir())
    assert f"created folder {new}" in err


def test_quiet_makes_the_folder_without_a_word(clips, tmp_path):
    new = tmp_path / "quiet"
    code, out, err = run_cli("loop", LOOPABLE, "-o", new / "x.bvh", "-q")
    assert code == 0 and (new / "x.bvh").is_file()
    assert "created folder" not in err


@needs_proc
def test_the_checks_leave_no_probe_behind(tmp_path):
    check_output(tmp_path / "x.bvh", (".bvh",))
    check_folder(tmp_path / "sub")
    assert list(tmp_path.iterdir()) == []  # the probe file is gone and nothing was made
    with pytest.raises(OverwriteError, match="/proc is not writable"):
        check_folder(NO_FILES / "sub" / "deeper")


def test_a_command_that_fails_makes_no_folder_and_says_one_line(clips, tmp_path):
    garbage = tmp_path / "garbage.bvh"
    garbage.write_text("HIERARCHY\nROOT Hips\n{\n")
    new = tmp_path / "never"
    code, out, err = run_cli("retime", "-r", clips["a"], garbage, "-o", new / "x.bvh")
    assert code == 1
    assert [x for x in err.splitlines() if x.strip()] == [x for x in err.splitlines() if x.startswith("error:")]
    assert not new.exists()
