"""Semantic input checks: clips that parse but make no sense are refused before any stage, naming the file.

Parsing (:mod:`pipeline.io.bvh`) guarantees a well-formed file; these checks say what is wrong with a clip that is
well-formed but cannot be retimed or blended (docs/design.md section 3):

- two clips of different skeletons: the first difference of joint names, hierarchy or channels
  (:func:`check_same_skeleton`, before any unit guess would report a misleading unit mismatch);
- rotation values that are not physical: non-finite, or beyond :data:`MAX_ROTATION_DEG` (file, frame, channel);
- a frame time no capture has: outside [:data:`MIN_FRAME_TIME_S`, :data:`MAX_FRAME_TIME_S`] (issue 26: ``Frame
  Time: 1e9`` reached the stages and ended as ``Singular matrix``; ``1e-9`` would ask for windows of 10^8 frames);
- a skeleton of zero height, or a clip in which no channel moves (:func:`check_clip`).
"""

from __future__ import annotations

import numpy as np

from pipeline.body.kinematics import skeleton_height
from pipeline.body.motion import ROTATION_CHANNELS, Motion, same_layout
from pipeline.errors import MocapError
from pipeline.unroll.curve import IncompatibleClips

#: Largest rotation (degrees) taken as physical: a million degrees is ~2800 turns, far beyond any unwrapped
#: capture; larger values are corrupt data (and lose all precision in the angle arithmetic).
MAX_ROTATION_DEG = 1e6


#: Frame times (seconds) taken as a capture's: 10 kHz to 1 fps. Guards only (no real take is near either), so that
#: a corrupt header is named as such instead of failing deep in a stage whose windows are seconds / frame time.
MIN_FRAME_TIME_S = 1e-4
MAX_FRAME_TIME_S = 1.0


class ClipError(MocapError):
    """A clip that parses but cannot be used: unphysical values, no height, nothing moving."""


def _name(m: Motion, fallback: str) -> str:
    return m.source or fallback


def skeleton_difference(a: Motion, b: Motion) -> str | None:
    """The first difference of the two clips' skeletons in words (joint names, then parents, then channels), or
    None if they agree."""
    ja, jb = a.skeleton.joints, b.skeleton.joints
    for i, (x, y) in enumerate(zip(ja, jb, strict=False)):
        if x.name != y.name:
            return f"joint {i + 1} is {x.name!r} in one and {y.name!r} in the other"
    if len(ja) != len(jb):
        longer, n = (a, len(jb)) if len(ja) > len(jb) else (b, len(ja))
        extra = longer.skeleton.joints[n].name
        return f"{len(ja)} vs {len(jb)} joints ({_name(longer, 'one clip')} also has {extra!r})"
    for x, y in zip(ja, jb, strict=True):
        if x.parent != y.parent:
            pa = repr(ja[x.parent].name) if x.parent >= 0 else "nothing (a root)"
            pb = repr(jb[y.parent].name) if y.parent >= 0 else "nothing (a root)"
            return f"joint {x.name!r} hangs under {pa} in one and under {pb} in the other"
    return same_layout(a.skeleton, b.skeleton)


def check_same_skeleton(a: Motion, b: Motion) -> None:
    """Raise :class:`pipeline.unroll.curve.IncompatibleClips` if the clips' skeletons differ, naming the first
    difference (joint names, hierarchy or channel layout)."""
    diff = skeleton_difference(a, b)
    if diff is not None:
        raise IncompatibleClips(f"the skeletons of {_name(a, 'clip A')} and {_name(b, 'clip B')} differ: {diff}")


def check_values(m: Motion, name: str = "the clip") -> None:
    """Raise :class:`ClipError` at the first non-finite channel value or rotation beyond
    :data:`MAX_ROTATION_DEG`, naming the file, the frame (1-based, as the parser counts) and the channel."""
    v = m.values
    if v.size == 0:
        return
    channels = [(j.name, c) for j in m.skeleton.joints for c in j.channels]
    rot = np.array([c in ROTATION_CHANNELS for _, c in channels], dtype=bool)
    bad = ~np.isfinite(v)
    bad[:, rot] |= np.abs(np.where(bad[:, rot], 0.0, v[:, rot])) > MAX_ROTATION_DEG
    if not bad.any():
        return
    frame, col = (int(x) for x in np.argwhere(bad)[0])
    joint, channel = channels[col]
    value = v[frame, col]
    why = "is not a finite number" if not np.isfinite(value) else f"is beyond {MAX_ROTATION_DEG:g} degrees"
    raise ClipError(f"{_name(m, name)}: frame {frame + 1}, channel {joint}.{channel}: {value:g} {why}")


def check_frame_time(m: Motion, name: str = "the clip") -> None:
    """Raise :class:`ClipError` naming the file if its frame time is outside [:data:`MIN_FRAME_TIME_S`,
    :data:`MAX_FRAME_TIME_S`] (the parser has already refused zero, negative and non-finite ones)."""
    ft = float(m.frame_time_s)
    if not MIN_FRAME_TIME_S <= ft <= MAX_FRAME_TIME_S:
        raise ClipError(f"{_name(m, name)}: 'Frame Time: {ft:g}' ({1.0 / ft:.3g} fps) is not a capture's frame time "
                        f"(expected {MIN_FRAME_TIME_S:g} to {MAX_FRAME_TIME_S:g} s); fix the file's Frame Time line")


def check_clip(m: Motion, up_axis: str = "Y", name: str = "the clip") -> None:
    """All single-clip checks: :func:`check_frame_time`, :func:`check_values`, then a skeleton with height (frame
    0's pose, as the unit guess measures it), then some channel that moves (clips of one frame are left to the
    stages, whose message says how many frames they need)."""
    check_frame_time(m, name)
    check_values(m, name)
    if m.n_frames == 0:
        return
    h = skeleton_height(m, up_axis)
    if not h > 0:
        raise ClipError(f"{_name(m, name)}: the skeleton has zero height (every joint at one {up_axis} level "
                        "in frame 1); nothing to measure steps against")
    if m.n_frames >= 2 and m.values.size and not np.any(m.values != m.values[:1]):
        raise ClipError(f"{_name(m, name)}: no joint moves (all {m.n_frames} frames are the same pose)")
