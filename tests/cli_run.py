"""The command line run in-process for the tests (click's ``CliRunner``, stdout and stderr kept apart)."""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner

from pipeline.cli.main import main


def cli(*args: str, ok: bool = True):
    result = CliRunner().invoke(main, [str(a) for a in args])
    # A crash inside a command shows up as result.exception (not SystemExit): never acceptable.
    assert result.exception is None or isinstance(result.exception, SystemExit), (
        f"{args}: uncaught {type(result.exception).__name__}: {result.exception}\n{result.output}"
    )
    if ok:
        assert result.exit_code == 0, f"{args}: exit {result.exit_code}\n{result.output}"
    return result


def run_cli(*args) -> tuple[int, str, str]:
    """Exit code, stdout and stderr of one command, whatever happened (for the tests of failures)."""
    res = CliRunner().invoke(main, [str(x) for x in args])
    return res.exit_code, res.stdout, res.stderr


def files_in(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob("*") if p.is_file()) if folder.exists() else []
