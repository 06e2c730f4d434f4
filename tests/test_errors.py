"""One error type for users (issue 27): every error a user can cause is a :class:`pipeline.errors.MocapError` and
shows as one line and exit code 1; anything else is a bug and shows its traceback and a line asking to report it.
"""

from __future__ import annotations

import click
import pytest
from click.testing import CliRunner
from shared_data import SAMPLES

from pipeline.cli.common import user_errors
from pipeline.cli.main import main
from pipeline.errors import REPORT_LINE, InputError, MocapError


def test_every_user_error_class_is_a_mocap_error_and_still_a_value_error():
    from pipeline.batch.jobs import BatchError
    from pipeline.body.rig_landmarks import LandmarkJointsError
    from pipeline.body.semantics import LandmarkError, NoKneesError
    from pipeline.config import ConfigError
    from pipeline.io.bvh import BVHError
    from pipeline.io.safe_paths import OverwriteError
    from pipeline.jobs.beats import BeatsError
    from pipeline.jobs.validate import ClipError
    from pipeline.landmarks import ClipTooShort, LandmarkCountMismatch
    from pipeline.landmarks.steps import NoStepsError
    from pipeline.loop.cycle import NoCycleError
    from pipeline.mean.clipset import MeanError
    from pipeline.unroll.curve import IncompatibleClips

    classes = (BatchError, LandmarkJointsError, LandmarkError, NoKneesError, ConfigError, BVHError, OverwriteError,
               BeatsError, ClipError, ClipTooShort, LandmarkCountMismatch, NoStepsError, NoCycleError, MeanError,
               IncompatibleClips, InputError)
    for cls in classes:
        assert issubclass(cls, MocapError), cls
        assert issubclass(cls, ValueError), cls  # callers' `except ValueError` keeps working


def _stderr_lines(result) -> list[str]:
    return [s for s in result.stderr.splitlines() if s.strip() and not s.startswith("warning:")]


@pytest.mark.parametrize(("args", "needle"), [
    (["synth", "{tmp}/w.bvh", "--steps", "1"], "n_steps must be an integer >= 2, got 1"),
    (["synth", "{tmp}/w.bvh", "--limp", "2"], "limp must be in [0, 1]"),
    (["retime", "-r", str(SAMPLES / "walk_6steps.bvh"), str(SAMPLES / "walk_limp_left.bvh"), "-o", "{tmp}/o.bvh",
      "--start", "1.0", "--end", "1.001", "-q"], "--start/--end keep"),
])
def test_a_user_error_in_a_real_command_is_one_line_and_exit_1(tmp_path, args, needle):
    result = CliRunner().invoke(main, [a.format(tmp=tmp_path) for a in args])
    assert result.exit_code == 1, result.output
    lines = _stderr_lines(result)
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert needle in lines[0], lines[0]
    assert "Traceback" not in result.output and REPORT_LINE not in result.output
    assert not list(tmp_path.iterdir())  # nothing half-written


def _command_with(body):
    @click.command()
    @user_errors
    def cmd() -> None:
        body()

    return cmd


def test_a_programming_error_shows_its_traceback_and_asks_for_a_report():
    record: dict[str, dict] = {"retime": {}}

    def body() -> None:  # a real KeyError: the sidecar read by a key it does not have (the issue's `error: 'span'`)
        print(record["retime"]["span"])

    result = CliRunner().invoke(_command_with(body), [])
    assert result.exit_code == 1
    assert "Traceback (most recent call last)" in result.stderr
    assert "KeyError: 'span'" in result.stderr
    assert result.stderr.rstrip().splitlines()[-1] == REPORT_LINE
    assert "issue tracker" in REPORT_LINE
    assert "error: 'span'" not in result.stderr  # no longer dressed up as a user error


def test_a_plain_value_error_is_a_bug_and_a_mocap_error_is_not():
    def plain() -> None:
        int("not a number")  # a real ValueError from the standard library: not a user error any more

    def user() -> None:
        raise InputError("clip.bvh: something the user can fix")

    bug = CliRunner().invoke(_command_with(plain), [])
    assert bug.exit_code == 1 and "Traceback" in bug.stderr and REPORT_LINE in bug.stderr
    ok = CliRunner().invoke(_command_with(user), [])
    assert ok.exit_code == 1 and ok.stderr == "error: clip.bvh: something the user can fix\n"


def test_an_os_error_is_a_user_error(tmp_path):
    def body() -> None:
        (tmp_path / "missing.bvh").read_text()

    result = CliRunner().invoke(_command_with(body), [])
    assert result.exit_code == 1
    assert result.stderr == f"error: {tmp_path / 'missing.bvh'}: No such file or directory\n"
