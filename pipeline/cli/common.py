"""What every ``elastic-mocap`` command shares: the user-error wrapper, the ``--config`` option, progress and
USD-path helpers. Commands live in :mod:`pipeline.cli.main` and in the modules beside it in ``pipeline/cli/`` (each
registered on the group in :mod:`pipeline.cli.main`), so that no command module imports another.
"""

from __future__ import annotations

import functools
import os
import sys
import traceback
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from pipeline.errors import REPORT_LINE, MocapError

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 110}

class UserFacingError(click.ClickException):
    exit_code = 1

    def show(self, file: Any = None) -> None:
        click.echo(f"error: {self.message}", err=True)


def user_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn the errors a user can cause (:class:`pipeline.errors.MocapError`: bad files, bad config, bad data; and
    ``OSError``) into exit code 1 and one line, ``error: MESSAGE``. Any other exception is a bug: its traceback is
    shown, then one line asking to report it (:data:`pipeline.errors.REPORT_LINE`), and the exit code is 1.
    ``ELASTIC_MOCAP_DEBUG=1`` shows a user error's traceback too."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from pipeline.io.safe_paths import report_created_folders

        note = None if kwargs.get("quiet") else (lambda f: click.echo(f"created folder {f}", err=True))
        try:
            with warnings.catch_warnings(), report_created_folders(note):
                warnings.simplefilter("ignore" if kwargs.get("quiet") else "default")
                warnings.showwarning = _warning_printer()
                return fn(*args, **kwargs)
        except BrokenPipeError:
            _quiet_broken_pipe()
        except (MocapError, OSError) as exc:
            if os.environ.get("ELASTIC_MOCAP_DEBUG"):
                raise
            msg = str(exc)
            if isinstance(exc, OSError) and exc.filename and exc.strerror:
                msg = f"{exc.filename}: {exc.strerror}"
            raise UserFacingError(msg.splitlines()[0] if msg else type(exc).__name__) from None
        except (click.ClickException, click.exceptions.Exit, click.Abort, KeyboardInterrupt, SystemExit):
            raise
        except Exception:
            # Not a user error: a bug. Its traceback, then one line saying where to report it (issue 27).
            traceback.print_exc()
            click.echo(REPORT_LINE, err=True)
            sys.exit(1)

    return wrapper


def _quiet_broken_pipe() -> None:
    """End quietly (exit 141, 128 + SIGPIPE) when stdout's reader has gone (``inspect ... | head -1``): point
    stdout at /dev/null so that the interpreter's last flush does not complain either."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no real stdout (an in-process runner): nothing to silence
        pass
    sys.exit(141)


def _warning_printer() -> Callable[..., None]:
    """A ``warnings.showwarning`` that prints ``warning: MESSAGE`` once per message in a command (two stages
    may check the same thing, e.g. the landmark detection run for the match and for the summary; issue 26)."""
    seen: set[str] = set()

    def show(message: Any, category: Any, filename: str, lineno: int, file: Any = None, line: Any = None) -> None:
        text = str(message)
        if text in seen:
            return
        seen.add(text)
        click.echo(f"warning: {text}", err=True)

    return show


def config_option(fn: Callable[..., Any]) -> Callable[..., Any]:
    return click.option(
        "--config", "config_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
        help="YAML config (see configs/default.yaml); defaults apply to every key it leaves out.",
    )(fn)


def load_settings(config_path: Path | None, overrides: dict[str, Any] | None = None, command: str | None = None):
    """The config (defaults without a file); with ``command``, a warning for each key the file sets that the
    command does not read (:mod:`pipeline.config_use`)."""
    from pipeline.config import load_config

    cfg = load_config(config_path, overrides)
    if command is not None and config_path is not None:
        from pipeline.config_use import warn_unused_keys

        warn_unused_keys(cfg, command, config_path)
    return cfg


def progress_printer(quiet: bool):
    if quiet:
        return None
    return lambda msg: click.echo(f"[elastic-mocap] {msg}", err=True)


def checked_usd_path(value: Path | None) -> Path | None:
    if value is not None and value.suffix.lower() not in (".usda", ".usdc", ".usd"):
        raise click.BadParameter("must end in .usda, .usdc or .usd", param_hint="--usd")
    return value


def usd_format_of(usd_out: Path | None) -> str:
    """The USD format a job should make: the one ``--usd``'s extension means, else text (``OUT.usda``)."""
    from pipeline.io.usd import USD_FORMATS

    return "usda" if usd_out is None else USD_FORMATS[usd_out.suffix.lower()]


def page_options(cfg):
    """A ``--view`` page's (and ``view``'s) :class:`~pipeline.viz.player.scenes.SceneOptions`, built once here at
    the command's edge from the config and its stages' landmark options (issue #27)."""
    from pipeline.jobs.options import stage_options
    from pipeline.viz.player.scenes import scene_options

    options = stage_options(cfg)
    return scene_options(cfg, options.landmarks, options.events, options.contacts)
