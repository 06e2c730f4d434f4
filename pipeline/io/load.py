"""Stage 1 at the edge of every job: one clip read from its file, with the ``parse`` section's options, and the
loaded clip (:class:`LoadedClip`) that the later stages share.

Light on purpose (no matcher, no numba): commands that only read clips (``inspect``, ``view``, ``loop``) import this,
not :mod:`pipeline.jobs.retime_blend`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

from pipeline.body.kinematics import ClipKinematics, clip_kinematics
from pipeline.body.motion import Motion
from pipeline.body.units import guess_unit
from pipeline.config import Config
from pipeline.errors import InputError
from pipeline.io.bvh import BVHWarning, read_bvh

__all__ = ["LoadedClip", "load_clip", "loaded"]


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


@dataclass(frozen=True, eq=False)
class LoadedClip:
    """A clip as stage 1 hands it on (issue #27): the motion, with its up axis set once at load, and its forward
    kinematics and length unit computed once, on first use, for every stage that needs them.

    The unit is a lazy property because an unusable clip (no height) must first meet the pair's checks
    (:func:`pipeline.jobs.validate.check_clip`), which name the problem better than the unit guess would.
    """

    motion: Motion
    up_axis: str = "Y"

    @cached_property
    def kinematics(self) -> ClipKinematics:
        """Local rotations, pose steps and forward kinematics (:func:`pipeline.body.kinematics.clip_kinematics`)."""
        return clip_kinematics(self.motion)

    @cached_property
    def unit(self) -> tuple[str, float]:
        """The guessed length unit, ``(name, metres per unit)`` (:func:`pipeline.body.units.guess_unit`)."""
        return guess_unit(self.motion, self.up_axis)

    @property
    def source(self) -> str | None:
        return self.motion.source


def loaded(clip: str | Path | Motion | LoadedClip, cfg: Config) -> LoadedClip:
    """``clip`` as a :class:`LoadedClip`: read (:func:`load_clip`) if a path, wrapped if a motion."""
    if isinstance(clip, LoadedClip):
        return clip
    motion = clip if isinstance(clip, Motion) else load_clip(clip, cfg)
    return LoadedClip(motion, cfg.landmarks.up_axis)
