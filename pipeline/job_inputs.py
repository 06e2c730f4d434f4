"""Stage 1 at the edge of every job: one clip read from its file, and the unroll stage's options from the config.

Light on purpose (no matcher, no numba): commands that only read clips (``inspect``, ``view``, ``loop``) import this,
not :mod:`pipeline.run`.
"""

from __future__ import annotations

import warnings
from pathlib import Path

from pipeline.bvh import BVHWarning, read_bvh
from pipeline.config import Config
from pipeline.motion import Motion
from pipeline.unroll.curve import UnrollOptions

__all__ = ["load_clip", "unroll_options"]


def unroll_options(cfg: Config) -> UnrollOptions:
    """The unroll stage's options from its config section (and the landmark section's axes and knees)."""
    u, lm = cfg.unroll, cfg.landmarks
    return UnrollOptions(
        rotation=u.rotation, channels=u.channels, weights=dict(u.weights), tpose=u.tpose, smooth_hz=u.smooth_hz,
        locomotion_joint=u.locomotion_joint, moving_tolerance_deg=u.moving_tolerance_deg, heading=lm.heading,
        up_axis=lm.up_axis, left_knee=lm.left_knee, right_knee=lm.right_knee,
    )


def load_clip(path: str | Path, cfg: Config) -> Motion:
    """Parse one clip (stage 1); with ``parse.strict_frames`` a frame-count mismatch is an error."""
    with warnings.catch_warnings():
        if cfg.parse.strict_frames:
            warnings.simplefilter("error", BVHWarning)
        try:
            return read_bvh(path)
        except BVHWarning as w:
            # The warning says "file:line: 'Frames: N' but the file holds M complete rows ...; using M".
            raise ValueError(f"{str(w).split(';')[0]} (parse.strict_frames is on)") from None
