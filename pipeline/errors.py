"""The one error type for what a user can cause (issue 27).

Every error a user can cause (a malformed or unusable input file, a bad config value or command-line option, a
clip the job cannot work with, an output path that would overwrite an input) is a :class:`MocapError`. The command
line (:func:`pipeline.cli.common.user_errors`) turns a ``MocapError`` or an ``OSError`` into one line,
``error: MESSAGE``, and exit code 1; any other exception is a bug in elastic-mocap and shows its traceback with a
line asking to report it.

``MocapError`` derives from ``ValueError``, so that callers (and tests) that caught the former ``ValueError``\\ s
keep working; the reverse does not hold: a plain ``ValueError`` is not a user error any more.

Each stage keeps its own subclass beside the code that raises it (``BVHError`` in :mod:`pipeline.io.bvh`,
``ConfigError`` in :mod:`pipeline.config`, ...); this module holds the base and the generic :class:`InputError`
for the places with no stage class of their own. It imports nothing, so every layer may raise it
(:mod:`pipeline.elastic`, the maths, raises none: its callers turn its failures into user errors).
"""

from __future__ import annotations

#: The line under a traceback that is not a user error (``user_errors``).
REPORT_LINE = ("this is a bug in elastic-mocap, not in your input: please report it on the elastic-mocap issue "
               "tracker, with the command you ran and the traceback above")


class MocapError(ValueError):
    """An error a user can cause and fix: the message names the file or option, what was wrong and what to do."""


class InputError(MocapError):
    """A bad input value with no stage error class of its own: an option out of range, a clip the job cannot use."""
