"""The data model: skeletons and motions as numpy arrays (no I/O here).

A :class:`Motion` holds the channel values of a clip exactly as a BVH file lists them: one row per frame, one
column per channel, in file units (lengths) and degrees (angles). Joints are stored depth first, parents before
children, which is the order of a BVH HIERARCHY section.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

#: Channel names a BVH file may use, in their canonical capitalisation.
POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
CHANNEL_NAMES = POSITION_CHANNELS + ROTATION_CHANNELS


@dataclass(frozen=True)
class EndSite:
    """A named or unnamed ``End Site`` leaf: an offset from its joint, no channels."""

    offset: tuple[float, float, float]
    name: str | None = None


@dataclass(frozen=True)
class Joint:
    """One joint of a skeleton.

    Attributes
    ----------
    name : str
        Unique name within the skeleton (duplicates in a file get a ``~2``, ``~3`` suffix).
    parent : int
        Index of the parent joint, ``-1`` for a root.
    offset : tuple of 3 floats
        Local translation from the parent, in file units (replaced by position channels where present).
    channels : tuple of str
        Channel names in file order, e.g. ``("Zrotation", "Xrotation", "Yrotation")``.
    original_name : str
        The name exactly as the file spelled it.
    end_sites : tuple of EndSite
        End Site leaves below this joint, in file order.
    """

    name: str
    parent: int
    offset: tuple[float, float, float]
    channels: tuple[str, ...] = ()
    original_name: str = ""
    end_sites: tuple[EndSite, ...] = ()

    def __post_init__(self) -> None:
        if not self.original_name:
            object.__setattr__(self, "original_name", self.name)
        bad = [c for c in self.channels if c not in CHANNEL_NAMES]
        if bad:
            raise ValueError(f"joint {self.name!r}: unknown channel(s) {bad}; expected {CHANNEL_NAMES}")

    @property
    def rotation_order(self) -> str:
        """Upper-case axis order of the rotation channels as listed, e.g. ``"ZXY"`` ('' if none)."""
        return "".join(c[0] for c in self.channels if c in ROTATION_CHANNELS)

    @property
    def position_channels(self) -> tuple[str, ...]:
        return tuple(c for c in self.channels if c in POSITION_CHANNELS)


@dataclass(frozen=True)
class Skeleton:
    """A forest of joints in depth-first order (parents before children)."""

    joints: tuple[Joint, ...]

    def __post_init__(self) -> None:
        names = [j.name for j in self.joints]
        if len(set(names)) != len(names):
            raise ValueError("joint names must be unique within a skeleton")
        for i, j in enumerate(self.joints):
            if not -1 <= j.parent < i:
                raise ValueError(f"joint {j.name!r}: parent index {j.parent} must precede it")
        starts = np.cumsum([0] + [len(j.channels) for j in self.joints])
        object.__setattr__(self, "_channel_starts", starts)
        object.__setattr__(self, "_index", {n: i for i, n in enumerate(names)})

    def __len__(self) -> int:
        return len(self.joints)

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def n_channels(self) -> int:
        return int(self._channel_starts[-1])  # type: ignore[attr-defined]

    @property
    def parents(self) -> np.ndarray:
        return np.array([j.parent for j in self.joints], dtype=np.int64)

    @property
    def roots(self) -> list[int]:
        return [i for i, j in enumerate(self.joints) if j.parent < 0]

    def index(self, name: str) -> int:
        """Index of the joint called ``name`` (unique or original name)."""
        idx = self._index.get(name)  # type: ignore[attr-defined]
        if idx is not None:
            return idx
        for i, j in enumerate(self.joints):
            if j.original_name == name:
                return i
        raise KeyError(f"no joint named {name!r}")

    def channel_slice(self, joint: int) -> slice:
        """Columns of ``Motion.values`` that belong to joint number ``joint``."""
        s = self._channel_starts  # type: ignore[attr-defined]
        return slice(int(s[joint]), int(s[joint + 1]))

    def channel_index(self, joint: int, channel: str) -> int:
        """Column of one channel of one joint; ``KeyError`` if the joint lacks it."""
        j = self.joints[joint]
        if channel not in j.channels:
            raise KeyError(f"joint {j.name!r} has no channel {channel!r}")
        return self.channel_slice(joint).start + j.channels.index(channel)

    def channel_labels(self) -> list[str]:
        """``"joint.channel"`` for every column, in column order."""
        return [f"{j.name}.{c}" for j in self.joints for c in j.channels]

    def children(self, joint: int) -> list[int]:
        return [i for i, j in enumerate(self.joints) if j.parent == joint]

    def layout(self) -> list[tuple[str, int, tuple[str, ...]]]:
        """(name, parent, channels) per joint: what two clips must share to be matched."""
        return [(j.name, j.parent, j.channels) for j in self.joints]


@dataclass
class Motion:
    """A clip: a skeleton, its frame time, and channel values ``(frames, channels)`` in file units/degrees.

    Attributes
    ----------
    skeleton : Skeleton
    values : ndarray, shape (frames, skeleton.n_channels), float64
    frame_time_s : float
        Seconds between frames. The duration of the clip is ``(frames - 1) * frame_time_s``.
    frame_time_literal : str or None
        The ``Frame Time`` exactly as read, so that an unchanged clip writes back the same text.
    source : str or None
        Where the clip came from (a path), for messages.
    """

    skeleton: Skeleton
    values: np.ndarray
    frame_time_s: float
    frame_time_literal: str | None = None
    source: str | None = None
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.values = np.asarray(self.values, dtype=np.float64)
        if self.values.ndim != 2 or self.values.shape[1] != self.skeleton.n_channels:
            raise ValueError(
                f"values must have shape (frames, {self.skeleton.n_channels}), got {self.values.shape}"
            )
        if not (np.isfinite(self.frame_time_s) and self.frame_time_s > 0):
            raise ValueError(f"frame_time_s must be positive and finite, got {self.frame_time_s}")

    @property
    def n_frames(self) -> int:
        return int(self.values.shape[0])

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time_s

    @property
    def duration_s(self) -> float:
        return max(self.n_frames - 1, 0) * self.frame_time_s

    def joint_values(self, joint: int) -> np.ndarray:
        """Channel values of one joint, ``(frames, len(channels))``."""
        return self.values[:, self.skeleton.channel_slice(joint)]

    def with_values(self, values: np.ndarray, frame_time_s: float | None = None) -> Motion:
        """A new motion on the same skeleton; the frame-time literal is kept only if the time is unchanged."""
        ft = self.frame_time_s if frame_time_s is None else float(frame_time_s)
        literal = self.frame_time_literal if ft == self.frame_time_s else None
        return Motion(self.skeleton, np.array(values, dtype=np.float64), ft, literal, self.source,
                      dict(self.metadata))


def same_layout(a: Skeleton, b: Skeleton) -> str | None:
    """``None`` if both skeletons have the same joints, hierarchy and channels, else the first difference."""
    if len(a) != len(b):
        return f"joint count differs: {len(a)} vs {len(b)}"
    for i, (ja, jb) in enumerate(zip(a.joints, b.joints, strict=True)):
        if ja.name != jb.name:
            return f"joint {i}: name {ja.name!r} vs {jb.name!r}"
        if ja.parent != jb.parent:
            return f"joint {ja.name!r}: parent {ja.parent} vs {jb.parent}"
        if ja.channels != jb.channels:
            return f"joint {ja.name!r}: channels {ja.channels} vs {jb.channels}"
    return None


def channel_columns(skeleton: Skeleton, names: Sequence[str]) -> list[int]:
    """Columns of the ``"joint.channel"`` labels in ``names``."""
    labels = {lab: i for i, lab in enumerate(skeleton.channel_labels())}
    return [labels[n] for n in names]
