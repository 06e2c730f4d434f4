"""Stage 1 at the edge of every job: one clip read from its file, with the ``parse`` section's options.

Light on purpose (no matcher, no numba): commands that only read clips (``inspect``, ``view``, ``loop``) import this,
not :mod:`pipeline.jobs.retime_blend`.
"""

from __future__ import annotations

import warnings
from pathlib import Path

from pipeline.body.motion import Motion
from pipeline.config import Config
from pipeline.errors import InputError
from pipeline.io.bvh import BVHWarning, read_bvh

__all__ = ["load_clip"]


def load_clip(path: str | Path, cfg: Config) -> Motion:
    """Parse one clip (stage 1); with ``parse.strict_frames`` a frame-count mismatch is an error."""
    with warnings.catch_warnings():
        if cfg.parse.strict_frames:
            warnings.simplefilter("error", BVHWarning)
        try:
            return read_bvh(path)
        except BVHWarning as w:
            # The warning says "file:line: 'Frames: N' but the file holds M complete rows ...; using M".
            raise InputError(f"{str(w).split(';')[0]} (parse.strict_frames is on)") from None
