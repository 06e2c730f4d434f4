"""The one timing helper (issue 27): a :class:`Stopwatch` for the seconds every job, stage and kernel reports
(``timings_s`` of the results, ``seconds`` of the matcher's and the batch's rows).

It imports nothing of the package, so every room may use it, the maths (:mod:`pipeline.elastic`) included
(``tests/test_architecture.py``: it stands on the ground, with :mod:`pipeline.errors`).
"""

from __future__ import annotations

import time

__all__ = ["Stopwatch"]


class Stopwatch:
    """Wall-clock seconds (``time.perf_counter``) and the thread's CPU seconds (``time.thread_time``) since it
    was made, and the seconds between splits.

    Examples
    --------
    >>> clock = Stopwatch()
    >>> parse_s = clock.split()      # seconds since the start
    >>> match_s = clock.split()      # seconds since the last split
    >>> clock.seconds >= parse_s + match_s
    True
    """

    __slots__ = ("_start", "_cpu_start", "_last")

    def __init__(self) -> None:
        self._start = self._last = time.perf_counter()
        self._cpu_start = time.thread_time()

    @property
    def seconds(self) -> float:
        """Wall-clock seconds since the stopwatch was made."""
        return time.perf_counter() - self._start

    @property
    def cpu_seconds(self) -> float:
        """CPU seconds of the calling thread since the stopwatch was made (with :attr:`seconds`, it tells
        computing from waiting for a core)."""
        return time.thread_time() - self._cpu_start

    def split(self) -> float:
        """Wall-clock seconds since the last split (or the start); the next split counts from now."""
        now = time.perf_counter()
        out, self._last = now - self._last, now
        return out
