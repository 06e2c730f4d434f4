"""Progress of multi-item commands (``batch``, ``compare``, ``mean``): a bar on a terminal, plain lines
elsewhere.

:func:`progress_bar` is the one helper. When the stream (stderr by default) is a terminal it draws click's
progress bar (:func:`click.progressbar`, a maintained part of a dependency the package already has) with the
count of finished items, the current item and an estimate of the time left; when it is not (CI, logs, a pipe) it
prints exactly the plain lines the command printed before, one per item, and draws nothing.
"""

from __future__ import annotations

import sys
import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import IO, Any, TextIO

import click

__all__ = ["ProgressBar", "is_terminal", "progress_bar"]


def is_terminal(stream: IO[str] | None) -> bool:
    """Whether ``stream`` is an interactive terminal (False for files, pipes and in-process test runners)."""
    try:
        return bool(stream is not None and stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


def _clock(seconds: float) -> str:
    s = max(0, int(round(seconds)))
    return f"{s // 3600:d}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60:02d}:{s % 60:02d}"


class ProgressBar:
    """What :func:`progress_bar` yields: report items as they finish, and messages between them.

    Parameters
    ----------
    total : int or None
        How many items; None until known (give it to the first :meth:`update`).
    label : str
        Shown before the bar.
    stream : text stream
        Where to draw or print (stderr by default).
    terminal : bool
        Draw the bar (True) or print the plain lines (False).
    """

    def __init__(self, total: int | None, label: str, stream: TextIO, terminal: bool):
        self.total = total
        self.label = label
        self.stream = stream
        self.terminal = terminal
        self.done = 0
        self.current = ""
        self._t0 = time.monotonic()
        self._bar: Any = None

    def _info(self, _item: Any = None) -> str:
        bits = []
        if self.total and 0 < self.done < self.total:
            left = (time.monotonic() - self._t0) / self.done * (self.total - self.done)
            bits.append(f"ETA {_clock(left)}")
        if self.current:
            bits.append(self.current)
        return "  ".join(bits)

    def _ensure_bar(self) -> Any:
        if self._bar is None and self.terminal and self.total:
            self._bar = click.progressbar(length=self.total, label=self.label, file=self.stream, show_eta=False,
                                          show_percent=False, show_pos=True, item_show_func=self._info)
            self._bar.__enter__()
        return self._bar

    def update(self, item_label: str, line: str | None = None, total: int | None = None) -> None:
        """One item finished: advance the bar and show ``item_label`` (terminal), or print ``line`` (else).

        ``total`` sets the item count if it was not known when the bar was made.
        """
        if total is not None:
            self.total = int(total)
        self.done += 1
        self.current = item_label
        bar = self._ensure_bar()
        if bar is not None:
            bar.update(1)
        elif line is not None:
            click.echo(line, file=self.stream)

    def message(self, line: str, item_label: str | None = None) -> None:
        """A message between items: shown as the current item on the bar (``item_label``, else ``line``), or
        printed as it is."""
        bar = self._ensure_bar()
        if bar is not None:
            self.current = item_label if item_label is not None else line
            bar.render_progress()
        else:
            click.echo(line, file=self.stream)

    def close(self) -> None:
        """End the bar's line (terminal); nothing otherwise."""
        if self._bar is not None:
            self._bar.__exit__(None, None, None)
            self._bar = None


@contextmanager
def progress_bar(total: int | None, label: str, *, stream: TextIO | None = None,
                 terminal: bool | None = None) -> Iterator[ProgressBar]:
    """A progress display for ``total`` items (see the module docstring); closed when the block ends.

    Parameters
    ----------
    total : int or None
        The item count (None: given later to :meth:`ProgressBar.update`).
    label : str
        The bar's label, e.g. ``"batch"``.
    stream : text stream, optional
        Default: ``sys.stderr`` at the time of the call.
    terminal : bool, optional
        Force the bar on or off; default: whether ``stream`` is a terminal.

    Examples
    --------
    >>> with progress_bar(len(clips), "mean") as bar:      # doctest: +SKIP
    ...     for clip in clips:
    ...         align(clip)
    ...         bar.update(clip.name, line=f"aligned {clip.name}")
    """
    stream = sys.stderr if stream is None else stream
    bar = ProgressBar(total, label, stream, is_terminal(stream) if terminal is None else bool(terminal))
    shown = warnings.showwarning

    def show(*args: Any, **kw: Any) -> None:  # a warning starts on a line of its own, not after the bar
        if bar._bar is not None:
            stream.write("\n")
        shown(*args, **kw)

    if bar.terminal:
        warnings.showwarning = show
    try:
        yield bar
    finally:
        if bar.terminal:
            warnings.showwarning = shown
        bar.close()
