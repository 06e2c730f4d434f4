"""Stage 2: a :class:`~pipeline.body.motion.Motion` to a joint-space curve and back (docs/design.md section 5).

``unroll`` turns a clip into a :class:`JointCurve`: the rotation channels of the chosen joints in radians, made
continuous by the **Euler filter** (:mod:`pipeline.unroll.euler_filter`: per joint and frame, the equivalent triple
nearest the previous frame, among ``(a, b, c)`` and its other branch, plus multiples of 2 pi), or as exponential
maps ``log(R_mean^T R_k)`` per joint (:mod:`pipeline.unroll.expmap`). The root heading is split off
(``R_root = R_up(h) R_local``, the curve carries ``R_local``; ``h`` from the facing or travel direction of
:mod:`pipeline.body.semantics`), every moving position channel is carried as a translation track beside the curve (with
the locomotion joint marked), and the curve stores each frame's wrap counts and branch choices together with the input
numbers, so that :func:`roll` restores an unmodified curve's input **exactly**. A modified curve rolls to
continuous angles whose frame 0 lies in (-180, 180] (equal to the input in rotation, not in numbers).

A pair of clips (common channel set, B lifted onto A's branches) is :mod:`pipeline.unroll.pair_lift`'s job; the
diagnostics of ``inspect`` (energy shares, gimbal lock) are in :mod:`pipeline.unroll.diagnostics`.

Notes
-----
Channels enter the curve **per joint**: if any rotation channel of a joint moves (range above
``moving_tolerance_deg`` after filtering) in either clip, all of that joint's rotation channels are in the curve.
A constant channel then adds nothing to ||q||^2, but the Euler triple stays whole, so a branch flip
``(a + 180, 180 - b, c + 180)`` can always be expressed (a flip changes all three angles).
"""

from __future__ import annotations

import fnmatch
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np

from pipeline.body.kinematics import (
    ClipKinematics,
    clip_kinematics,
    euler_to_matrix,
    matrix_to_euler,
    rotation_angle_between,
)
from pipeline.body.motion import POSITION_CHANNELS, ROTATION_CHANNELS, Motion, Skeleton, same_layout
from pipeline.body.semantics import body_joints, detect_tpose, locomotion_joint, lower_body_joints
from pipeline.errors import InputError, MocapError
from pipeline.unroll.euler_filter import euler_filter, euler_flip, is_tait_bryan, to_first_turn, unwrap_deg
from pipeline.unroll.expmap import axis_angle_matrix, continuous_rotvec, exp_so3, log_so3, mean_rotation
from pipeline.unroll.root_heading import split_heading

__all__ = [
    "ChannelRef",
    "IncompatibleClips",
    "JointCurve",
    "PreparedClip",
    "UnrollOptions",
    "UnrollWarning",
    "assemble_curve",
    "moving_joints",
    "prepare_clip",
    "preset_joints",
    "roll",
    "rotation_columns",
    "smooth_matching",
    "unroll",
]


class IncompatibleClips(MocapError):
    """Two clips (or curves) that cannot be matched: different joints, hierarchy, channels or curve columns."""


class UnrollWarning(UserWarning):
    """Something the unroller changed or could not do (a dropped T-pose frame, no heading split)."""


class ChannelRef(NamedTuple):
    """What one column of a curve or translation track is: joint index, joint name, channel.

    ``channel`` is a BVH channel name (``"Zrotation"``, ``"Xposition"``) or an exp-map component
    (``"expmap_x"``, ``"expmap_y"``, ``"expmap_z"``).
    """

    joint: int
    name: str
    channel: str

    @property
    def label(self) -> str:
        return f"{self.name}.{self.channel}"


@dataclass(frozen=True)
class UnrollOptions:
    """Options of :func:`unroll` (the ``unroll`` config section, plus the heading settings).

    Attributes
    ----------
    rotation : "euler" or "expmap"
        Euler-filtered angles in radians (default, as in the paper) or per-joint exp maps ``log(R_mean^T R_k)``.
    channels : "body", "all" or "lower_body"
        Joint preset. ``body`` drops fingers, thumbs and hand/toe end joints (see
        :func:`~pipeline.body.semantics.body_joints`); ``lower_body`` keeps the pelvis and the legs (of ``body``).
    weights : dict
        Joint name (or fnmatch pattern) -> weight multiplying that joint's columns in ``matching_values``.
    tpose : "auto", "keep" or "drop"
        A leading T-pose frame: ``auto`` drops frame 0 (with an :class:`UnrollWarning`) when its pose step exceeds
        ``tpose_ratio`` times the median step (:func:`~pipeline.body.semantics.detect_tpose`).
    smooth_hz : float or None
        Zero-phase low-pass cut-off of ``matching_values`` (the blend uses the unsmoothed ``values``).
    locomotion_joint : str or None
        Override of :func:`~pipeline.body.semantics.locomotion_joint`.
    moving_tolerance_deg : float
        A joint whose rotation channels all vary by at most this much is not in the curve. The same number
        (in file units) decides which position channels are translation tracks.
    heading : "facing", "travel" or "off"
        How the heading ``h`` of ``R_root = R_up(h) R_local`` is found
        (:func:`~pipeline.body.semantics.facing_directions`).
    up_axis : "X", "Y" or "Z"
    left_knee, right_knee : str or None
        Knee joints (their parents are the hips of the facing direction); None finds them by name.
    facing_smooth_s : float
        Smoothing scale (Gaussian standard deviation, seconds) of the facing heading
        (:func:`~pipeline.body.semantics.smooth_angle`).
    """

    rotation: Literal["euler", "expmap"] = "euler"
    channels: Literal["body", "all", "lower_body"] = "body"
    weights: dict[str, float] = field(default_factory=dict)
    tpose: Literal["auto", "keep", "drop"] = "auto"
    smooth_hz: float | None = None
    locomotion_joint: str | None = None
    moving_tolerance_deg: float = 1e-6
    heading: Literal["facing", "travel", "off"] = "facing"
    up_axis: Literal["X", "Y", "Z"] = "Y"
    left_knee: str | None = None
    right_knee: str | None = None
    facing_smooth_s: float = 0.5
    tpose_ratio: float = 10.0

    def __post_init__(self) -> None:
        checks = {
            "rotation": ("euler", "expmap"),
            "channels": ("body", "all", "lower_body"),
            "tpose": ("auto", "keep", "drop"),
            "heading": ("facing", "travel", "off"),
            "up_axis": ("X", "Y", "Z"),
        }
        for name, allowed in checks.items():
            if getattr(self, name) not in allowed:
                raise InputError(f"unroll option {name}={getattr(self, name)!r}: expected one of {allowed}")
        if self.smooth_hz is not None and not self.smooth_hz > 0:
            raise InputError(f"unroll option smooth_hz must be positive or None, got {self.smooth_hz}")

    @classmethod
    def from_config(cls, cfg, **overrides) -> UnrollOptions:
        """Options from a pydantic ``UnrollConfig`` (or any object with the same attributes) plus overrides."""
        kw = {}
        for name in cls.__dataclass_fields__:
            if hasattr(cfg, name):
                kw[name] = getattr(cfg, name)
        kw.update(overrides)
        return cls(**kw)


@dataclass
class JointCurve:
    """A clip as a curve in joint space (docs/design.md section 5), with what :func:`roll` needs to go back.

    Attributes
    ----------
    values : ndarray (frames, d)
        Euler-filtered angles in radians (``rotation="euler"``) or exp-map components (``"expmap"``).
    columns : tuple of ChannelRef
        What each column of ``values`` is.
    frame_time_s : float
    rotation : "euler" or "expmap"
    weights : ndarray (d,)
        Channel weights (the ``weights`` option).
    matching_values : ndarray (frames, d)
        ``values`` low-passed (``smooth_hz``) and multiplied by ``weights``: what the matcher compares.
    wrap_counts : ndarray (frames, d) of int64
        Euler: ``values_deg = candidate_deg + 360 k``, where the candidate is the principal input triple or its
        flip; exp maps: ``v = v_principal + 2 pi k v_hat`` (the same ``k`` on a joint's three columns).
    branch : ndarray (frames, joints) of int8
        1 where the flipped triple ``(a + 180, 180 - b, c + 180)`` (Tait-Bryan; ``(a + 180, -b, c + 180)`` for
        proper Euler orders) was chosen, else 0; 0 for joints not in the curve.
    translations : ndarray (frames, k)
        Every moving position channel, file units.
    translation_columns : tuple of ChannelRef
    locomotion_joint : int
        Joint that carries the travel (-1: none moves horizontally).
    locomotion_positions : ndarray (frames, 3)
        World position of the locomotion joint (file units), ancestors' translations included.
    heading_rad : ndarray (frames,)
        Continuous heading ``h`` about the up axis (0 where there is no heading split), measured from the
        heading joint's rest facing (``R_local = I`` faces where the clip's average pose faces at ``h = 0``);
        frame 0 lies in (-pi, pi].
    heading_joint : int
        Joint whose rotation was split as ``R = R_up(h) R_local`` (-1: none).
    heading_axis : ndarray (3,)
        The up axis in the heading joint's parent frame.
    up_axis : str
    expmap_means : dict
        Joint index -> ``R_mean`` (3, 3) of the exp-map joints.
    source_values : ndarray (frames, channels)
        The input channel values (after T-pose handling), file units and degrees, for the exact round trip.
    first_frame : int
        Number of input frames dropped at the start (1 after a dropped T-pose): curve frame ``k`` is input frame
        ``k + first_frame``.
    skeleton : Skeleton
    source : str or None
    smooth_hz : float or None
    """

    values: np.ndarray
    columns: tuple[ChannelRef, ...]
    frame_time_s: float
    rotation: str
    weights: np.ndarray
    matching_values: np.ndarray
    wrap_counts: np.ndarray
    branch: np.ndarray
    translations: np.ndarray
    translation_columns: tuple[ChannelRef, ...]
    locomotion_joint: int
    locomotion_positions: np.ndarray
    heading_rad: np.ndarray
    heading_joint: int
    heading_axis: np.ndarray
    up_axis: str
    expmap_means: dict[int, np.ndarray]
    source_values: np.ndarray
    first_frame: int
    skeleton: Skeleton
    source: str | None = None
    smooth_hz: float | None = None
    _unrolled_values: np.ndarray | None = field(default=None, repr=False)
    _unrolled_heading: np.ndarray | None = field(default=None, repr=False)
    _unrolled_translations: np.ndarray | None = field(default=None, repr=False)

    @property
    def n_frames(self) -> int:
        return int(self.values.shape[0])

    @property
    def d(self) -> int:
        return int(self.values.shape[1])

    @property
    def labels(self) -> list[str]:
        return [c.label for c in self.columns]

    @property
    def joints(self) -> list[int]:
        """Joints in the curve, in skeleton order."""
        return sorted({c.joint for c in self.columns})

    @property
    def column_joint_names(self) -> list[str]:
        """Joint name of every column (what :func:`pipeline.match.pair.match_curves` calls ``column_joints``)."""
        return [c.name for c in self.columns]

    def joint_columns(self, joint: int) -> list[int]:
        """Columns of ``values`` that belong to ``joint`` (in the joint's channel order)."""
        return [i for i, c in enumerate(self.columns) if c.joint == joint]

    def is_modified(self) -> bool:
        """True if ``values``, ``heading_rad`` or ``translations`` differ from what :func:`unroll` produced."""
        return not (
            _same(self.values, self._unrolled_values)
            and _same(self.heading_rad, self._unrolled_heading)
            and _same(self.translations, self._unrolled_translations)
        )

    def raw_degrees_from_wraps(self) -> np.ndarray:
        """Reconstruct the Euler input angles of the curve columns from ``wrap_counts`` and ``branch``.

        ``raw = unflip(degrees(values) - 360 k)``; for Euler columns of joints without a heading split this
        equals the input degrees up to rounding (about 1e-12 degrees). :func:`roll` does not use it: it restores
        the stored input numbers, which is exact.
        """
        if self.rotation != "euler":
            raise ValueError("raw_degrees_from_wraps needs an Euler curve")
        deg = np.rad2deg(self.values) - 360.0 * self.wrap_counts
        out = deg.copy()
        for j in self.joints:
            cols = self.joint_columns(j)
            if len(cols) != 3:
                continue
            order = self.skeleton.joints[j].rotation_order
            flip = self.branch[:, j] == 1
            if np.any(flip):
                # The flip is its own inverse up to whole turns: (a, b, c) -> (a + 180, 180 - b, c + 180) twice
                # gives (a + 360, b, c + 360), so undoing it subtracts 180 from the outer angles instead.
                back = euler_flip(deg[np.ix_(flip, cols)], order)
                back[:, [0, 2]] -= 360.0
                out[np.ix_(flip, cols)] = back
        return out


def _same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return a.shape == b.shape and bool(np.array_equal(a, b))


def rotation_columns(skeleton: Skeleton, joint: int) -> list[int]:
    """Motion columns of a joint's rotation channels in file order (by position: axes may repeat)."""
    start = skeleton.channel_slice(joint).start
    return [start + i for i, c in enumerate(skeleton.joints[joint].channels) if c in ROTATION_CHANNELS]


# ---------------------------------------------------------------------------------------------------------------
# Unroll


@dataclass
class PreparedClip:
    """Everything about one clip, for all joints, before the joint set is chosen (:func:`prepare_clip`)."""

    motion: Motion
    first_frame: int
    orders: list[str]
    rot_cols: list[list[int]]  # per joint, the motion columns of its rotation channels (file order)
    kind: list[str]  # per joint: "none", "euler3", "euler", "expmap"
    values: list[np.ndarray | None]  # per joint, (F, n) radians or exp maps
    wraps: list[np.ndarray | None]
    branch: np.ndarray  # (F, J)
    moving: np.ndarray  # (J,) bool
    means: dict[int, np.ndarray]
    heading: np.ndarray
    heading_joint: int
    heading_axis: np.ndarray
    loc: int
    loc_positions: np.ndarray
    trans_cols: list[int]  # motion columns of the moving position channels


def _first_frame(motion: Motion, options: UnrollOptions, kinematics: ClipKinematics) -> int:
    """The clip's first frame on the curve: 1 where ``tpose`` drops frame 0 (``drop``; ``auto`` when it looks
    like a T-pose, :func:`detect_tpose`, with a warning), else 0."""
    src = motion.source or "clip"
    first = 0
    if options.tpose == "drop":
        first = 1
    elif options.tpose == "auto":
        is_t, r = detect_tpose(motion, options.tpose_ratio, kinematics.steps_deg)
        if is_t:
            first = 1
            warnings.warn(
                f"{src}: frame 0 looks like a T-pose (its pose step is {r:.0f}x the median step); "
                "dropped it (unroll tpose: keep retains it)",
                UnrollWarning,
                stacklevel=4,
            )
    if first and motion.n_frames < 2:
        raise InputError(f"{src}: cannot drop frame 0 of a one-frame clip")
    return first


def _joint_kinds(sk: Skeleton, rotation: str) -> tuple[list[str], list[list[int]], list[str]]:
    """Per joint its rotation order, rotation columns and how its angles are carried: ``none`` (no rotation
    channels), ``expmap`` (``rotation: expmap``, Tait-Bryan orders), ``euler3`` (three angles, Euler-filtered
    together) or ``euler`` (fewer angles or other orders: unwrapped per channel)."""
    orders: list[str] = []
    rot_cols: list[list[int]] = []
    kind: list[str] = []
    for j, joint in enumerate(sk.joints):
        order = joint.rotation_order
        cols = rotation_columns(sk, j)
        orders.append(order)
        rot_cols.append(cols)
        if not cols:
            kind.append("none")
        elif rotation == "expmap" and is_tait_bryan(order):
            kind.append("expmap")
        elif len(cols) == 3 and len(order) == 3 and (is_tait_bryan(order) or order[0] == order[2]):
            kind.append("euler3")
        else:
            kind.append("euler")
    return orders, rot_cols, kind


def prepare_clip(motion: Motion, options: UnrollOptions, means: dict[int, np.ndarray] | None = None,
                 kinematics: ClipKinematics | None = None) -> PreparedClip:
    """The first half of :func:`unroll`, for all joints: T-pose handling, locomotion joint, heading split, each
    joint's filtered angles or exp maps and whether it moves, the moving position channels.

    ``means``: exp-map ``R_mean`` per joint to use (clip A's, for B). ``kinematics``: the motion's
    :func:`~pipeline.body.kinematics.clip_kinematics` if the caller has them (else they are computed here).
    """
    sk = motion.skeleton
    src = motion.source
    if motion.n_frames < 1:
        raise InputError(f"{src or 'clip'}: no frames to unroll")
    if kinematics is None:
        kinematics = clip_kinematics(motion)
    else:
        kinematics.check(motion)
    R_all = kinematics.rotations
    first = _first_frame(motion, options, kinematics)
    m = motion.with_values(motion.values[first:]) if first else motion
    F, J = m.n_frames, len(sk)
    up = options.up_axis
    tol = options.moving_tolerance_deg

    loc = locomotion_joint(m, options.locomotion_joint, up, tol)
    pose = kinematics.pose_from(first)
    loc_positions = pose.positions[:, loc].copy() if loc >= 0 else np.zeros((F, 3))

    R_loc = R_all[first:]
    heading, h_joint, h_axis, reason = split_heading(
        m, R_loc, pose, loc, loc_positions, options.heading, up, options.left_knee, options.right_knee,
        options.facing_smooth_s)
    if reason is not None:
        warnings.warn(f"{src or 'clip'}: no root heading split: {reason}", UnrollWarning, stacklevel=3)

    orders, rot_cols, kind = _joint_kinds(sk, options.rotation)
    euler3 = [j for j in range(J) if kind[j] == "euler3"]
    values: list[np.ndarray | None] = [None] * J
    wraps: list[np.ndarray | None] = [None] * J
    branch = np.zeros((F, J), dtype=np.int8)
    moving = np.zeros(J, dtype=bool)
    means_out: dict[int, np.ndarray] = {}

    def local_for(j: int) -> np.ndarray:
        R = R_loc[:, j]
        if j == h_joint:
            R = axis_angle_matrix(h_axis, -heading) @ R
        return R

    if euler3:
        ang = np.stack([m.values[:, rot_cols[j]] for j in euler3], axis=1)
        if h_joint in euler3:
            i = euler3.index(h_joint)
            ang[:, i] = matrix_to_euler(local_for(h_joint), orders[h_joint])
        filt, kk, br = euler_filter(ang, [orders[j] for j in euler3])
        for i, j in enumerate(euler3):
            values[j] = np.deg2rad(filt[:, i])
            wraps[j] = kk[:, i]
            branch[:, j] = br[:, i]
            moving[j] = bool(np.any(np.ptp(filt[:, i], axis=0) > tol))
    for j in range(J):
        if kind[j] == "euler":
            deg, kk = unwrap_deg(m.values[:, rot_cols[j]])
            values[j] = np.deg2rad(deg)
            wraps[j] = kk
            moving[j] = bool(np.any(np.ptp(deg, axis=0) > tol))
    ex = [j for j in range(J) if kind[j] == "expmap"]
    if ex:
        Rs = np.stack([local_for(j) for j in ex], axis=1)  # (F, E, 3, 3)
        for i, j in enumerate(ex):
            means_out[j] = means[j] if means is not None and j in means else mean_rotation(Rs[:, i])
        M = np.stack([means_out[j] for j in ex], axis=0)  # (E, 3, 3)
        v, n = continuous_rotvec(log_so3(np.swapaxes(M, -1, -2)[None] @ Rs))
        # Moving: the rotation itself varies by more than the tolerance (as a geodesic angle).
        spread = np.rad2deg(np.max(rotation_angle_between(Rs[:1], Rs), axis=0))
        for i, j in enumerate(ex):
            values[j] = v[:, i]
            wraps[j] = np.repeat(n[:, i, None], 3, axis=1)
            moving[j] = bool(spread[i] > tol)

    pos_cols = [sk.channel_index(j, c) for j, jt in enumerate(sk.joints) for c in jt.channels
                if c in POSITION_CHANNELS]
    trans_cols = [c for c in pos_cols if np.ptp(m.values[:, c]) > tol]
    return PreparedClip(m, first, orders, rot_cols, kind, values, wraps, branch, moving, means_out, heading,
                     h_joint, h_axis, loc, loc_positions, trans_cols)


def preset_joints(motion: Motion, options: UnrollOptions) -> list[int]:
    """Joints of the ``channels`` preset: all, :func:`~pipeline.body.semantics.body_joints`, or those of them in the
    pelvis and legs (:func:`~pipeline.body.semantics.lower_body_joints`)."""
    sk = motion.skeleton
    if options.channels == "all":
        return list(range(len(sk)))
    body = body_joints(sk)
    if options.channels == "body":
        return body
    lower = set(lower_body_joints(sk, options.left_knee, options.right_knee, motion.source))
    return [j for j in body if j in lower]


def _weights_for(names: Sequence[str], weights: dict[str, float]) -> np.ndarray:
    out = np.ones(len(names))
    for i, n in enumerate(names):
        for pat, w in weights.items():
            if n == pat or fnmatch.fnmatchcase(n, pat):
                out[i] = float(w)
    return out


def smooth_matching(values: np.ndarray, frame_time_s: float, smooth_hz: float | None, source) -> np.ndarray:
    """The ``smooth_hz`` low-pass of the matching values: zero-phase Butterworth (order 2, forward and backward:
    order 4 in effect, no phase lag); a copy when ``smooth_hz`` is None."""
    if smooth_hz is None or values.shape[0] < 2 or values.shape[1] == 0:
        return values.copy()
    from scipy.signal import butter, sosfiltfilt

    nyq = 0.5 / frame_time_s
    if smooth_hz >= nyq:
        raise InputError(f"{source or 'clip'}: smooth_hz={smooth_hz} is not below the Nyquist frequency {nyq:g} Hz")
    sos = butter(2, smooth_hz, fs=1.0 / frame_time_s, output="sos")
    padlen = min(3 * (2 * len(sos) + 1), values.shape[0] - 1)
    return sosfiltfilt(sos, values, axis=0, padlen=padlen)


def assemble_curve(p: PreparedClip, joints: Sequence[int], options: UnrollOptions,
                   trans_cols: Sequence[int] | None = None) -> JointCurve:
    """The second half of :func:`unroll`: the curve of ``joints`` (and the position channels ``trans_cols``,
    default the clip's moving ones) from a prepared clip."""
    m = p.motion
    sk = m.skeleton
    cols: list[ChannelRef] = []
    vals: list[np.ndarray] = []
    wraps: list[np.ndarray] = []
    for j in sorted(set(joints)):
        if p.kind[j] == "none":
            continue
        name = sk.joints[j].name
        if p.kind[j] == "expmap":
            cols += [ChannelRef(j, name, f"expmap_{a}") for a in "xyz"]
        else:
            cols += [ChannelRef(j, name, sk.joints[j].channels[c - sk.channel_slice(j).start])
                     for c in p.rot_cols[j]]
        vals.append(p.values[j])  # type: ignore[arg-type]  # a joint of the curve has its values
        wraps.append(p.wraps[j])  # type: ignore[arg-type]
    F = m.n_frames
    values = np.concatenate(vals, axis=1) if vals else np.zeros((F, 0))
    wrap = np.concatenate(wraps, axis=1).astype(np.int64) if wraps else np.zeros((F, 0), dtype=np.int64)
    in_curve = {c.joint for c in cols}
    branch = p.branch.copy()
    branch[:, [j for j in range(len(sk)) if j not in in_curve]] = 0
    tcols = list(p.trans_cols if trans_cols is None else trans_cols)
    labels = sk.channel_labels()
    tref = []
    for c in tcols:
        jn, ch = labels[c].rsplit(".", 1)
        tref.append(ChannelRef(sk.index(jn), jn, ch))
    trans = m.values[:, tcols].copy() if tcols else np.zeros((F, 0))
    weights = _weights_for([c.name for c in cols], options.weights)
    matching = smooth_matching(values, m.frame_time_s, options.smooth_hz, m.source) * weights[None, :]
    h_joint = p.heading_joint
    return JointCurve(
        values=values,
        columns=tuple(cols),
        frame_time_s=m.frame_time_s,
        rotation=options.rotation,
        weights=weights,
        matching_values=matching,
        wrap_counts=wrap,
        branch=branch,
        translations=trans,
        translation_columns=tuple(tref),
        locomotion_joint=p.loc,
        locomotion_positions=p.loc_positions.copy(),
        heading_rad=p.heading.copy(),
        heading_joint=h_joint,
        heading_axis=p.heading_axis.copy(),
        up_axis=options.up_axis,
        expmap_means={j: M.copy() for j, M in p.means.items() if j in in_curve},
        source_values=m.values.copy(),
        first_frame=p.first_frame,
        skeleton=sk,
        source=m.source,
        smooth_hz=options.smooth_hz,
        _unrolled_values=values.copy(),
        _unrolled_heading=p.heading.copy(),
        _unrolled_translations=trans.copy(),
    )


def moving_joints(p: PreparedClip, preset: Sequence[int]) -> list[int]:
    """The joints of ``preset`` with a rotation channel that moves in the prepared clip."""
    return [j for j in preset if p.kind[j] != "none" and p.moving[j]]


def unroll(motion: Motion, options: UnrollOptions | None = None, *, joints: Sequence[int] | None = None,
           reference: JointCurve | None = None, kinematics: ClipKinematics | None = None) -> JointCurve:
    """A clip as a joint-space curve (docs/design.md section 5).

    Parameters
    ----------
    motion : Motion
    options : UnrollOptions
    joints : sequence of int, optional
        Joints whose rotation channels form the curve (a pair's common set,
        :func:`~pipeline.unroll.pair_lift.common_joints`). Default: the joints of the ``channels`` preset with a moving
        rotation channel.
    reference : JointCurve, optional
        Exp-map mode: take ``R_mean`` of each joint from this curve (clip A of a pair), so both curves live in the
        same chart.
    kinematics : ClipKinematics, optional
        The motion's :func:`~pipeline.body.kinematics.clip_kinematics` if the caller has them (computed here if not).

    Returns
    -------
    JointCurve
        Never shares memory with ``motion``.

    Warns
    -----
    UnrollWarning
        When a leading T-pose frame is dropped (``tpose: auto``), or when no heading split is possible.
    """
    options = options or UnrollOptions()
    means = reference.expmap_means if reference is not None else None
    p = prepare_clip(motion, options, means, kinematics)
    if joints is None:
        joints = moving_joints(p, preset_joints(p.motion, options))
    return assemble_curve(p, joints, options)


# ---------------------------------------------------------------------------------------------------------------
# Roll


def _resample_rows(x: np.ndarray, n: int) -> np.ndarray:
    """Rows of ``x`` linearly resampled to ``n`` rows in normalised time."""
    m = x.shape[0]
    if m == n:
        return x.copy()
    if m == 1 or n == 1:
        return np.repeat(x[:1], n, axis=0)
    t_old = np.linspace(0.0, 1.0, m)
    t_new = np.linspace(0.0, 1.0, n)
    return np.stack([np.interp(t_new, t_old, x[:, c]) for c in range(x.shape[1])], axis=1)


def _continuous_euler(R: np.ndarray, order: str) -> np.ndarray:
    """Euler angles of rotations ``(F, 3, 3)``: principal at frame 0, then the Euler filter."""
    ang = matrix_to_euler(R, order)
    filt, _, _ = euler_filter(ang[:, None, :], [order])
    return filt[:, 0]


def roll(curve: JointCurve, template: Motion) -> Motion:
    """A curve back to a :class:`Motion` on ``template``'s skeleton (docs/design.md section 5, "Round trip").

    Joints whose curve columns (and, for the heading joint, heading track) are unchanged since :func:`unroll`, on
    a curve of unchanged length, get the stored input numbers back exactly; so does every translation track left
    unchanged. Changed joints get continuous angles with frame 0 in (-180, 180] (equal rotations, other
    numbers): Euler columns in degrees shifted by a multiple of 360; the heading joint as
    ``R = R_up(h) R_local`` and exp-map joints as ``R = R_mean exp(v)``, converted to the joint's order and
    Euler-filtered. Channels not in the curve come from the stored input values, resampled linearly in
    normalised time when the frame count differs.

    Parameters
    ----------
    curve : JointCurve
    template : Motion
        Gives the skeleton (must have the curve's layout), frame-time literal, source and metadata.

    Raises
    ------
    IncompatibleClips
        If ``template``'s skeleton differs from the curve's.
    """
    diff = same_layout(curve.skeleton, template.skeleton)
    if diff is not None:
        raise IncompatibleClips(f"cannot roll a curve of {curve.source or 'a clip'} onto "
                                f"{template.source or 'the template'}: {diff}")
    sk = curve.skeleton
    F = curve.n_frames
    for what, arr in (("heading_rad", curve.heading_rad), ("translations", curve.translations)):
        if arr.shape[0] != F:
            raise ValueError(f"cannot roll a curve of {F} frames whose {what} has {arr.shape[0]} rows")
    same_len = curve.source_values.shape[0] == F
    out = _resample_rows(curve.source_values, F)
    heading_same = _same(curve.heading_rad, curve._unrolled_heading)
    for j in curve.joints:
        cols = curve.joint_columns(j)
        unchanged = same_len and curve._unrolled_values is not None and _same(
            curve.values[:, cols], curve._unrolled_values[:, cols]) and (j != curve.heading_joint or heading_same)
        if unchanged:
            continue
        joint = sk.joints[j]
        order = joint.rotation_order
        mcols = rotation_columns(sk, j)
        v = curve.values[:, cols]
        if curve.columns[cols[0]].channel.startswith("expmap"):
            R = curve.expmap_means[j] @ exp_so3(v)
            if j == curve.heading_joint:
                R = axis_angle_matrix(curve.heading_axis, curve.heading_rad) @ R
            deg = _continuous_euler(R, order)
        elif j == curve.heading_joint:
            R = axis_angle_matrix(curve.heading_axis, curve.heading_rad) @ euler_to_matrix(np.rad2deg(v), order)
            deg = _continuous_euler(R, order)
        else:
            deg = to_first_turn(np.rad2deg(v))
        out[:, mcols] = deg
    if curve.translation_columns and not (same_len and _same(curve.translations, curve._unrolled_translations)):
        tcols = [sk.channel_index(c.joint, c.channel) for c in curve.translation_columns]
        out[:, tcols] = curve.translations
    return template.with_values(out, frame_time_s=curve.frame_time_s)

