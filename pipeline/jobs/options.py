"""The stages' options, built once from the config at the edge of a job (docs/design.md section 2).

Light on purpose (no matcher, no numba), as :mod:`pipeline.io.load` is: ``inspect``, ``loop`` and ``mean`` take
the unroll stage's options from here too.
"""

from __future__ import annotations

from pipeline.config import Config
from pipeline.unroll.curve import UnrollOptions

__all__ = ["unroll_options"]


def unroll_options(cfg: Config) -> UnrollOptions:
    """The unroll stage's options from its config section (and the landmark section's axes and knees)."""
    u, lm = cfg.unroll, cfg.landmarks
    return UnrollOptions(
        rotation=u.rotation, channels=u.channels, weights=dict(u.weights), tpose=u.tpose, smooth_hz=u.smooth_hz,
        locomotion_joint=u.locomotion_joint, moving_tolerance_deg=u.moving_tolerance_deg, heading=lm.heading,
        up_axis=lm.up_axis, left_knee=lm.left_knee, right_knee=lm.right_knee,
    )
