"""Stage 2: a :class:`~pipeline.motion.Motion` to a joint-space curve and back (DESIGN.md section 5).

``unroll`` turns a clip into a :class:`JointCurve`: the rotation channels of the chosen joints in radians, made
continuous by an **Euler filter** (per joint and frame, the equivalent triple nearest the previous frame, among
``(a, b, c)`` and its other branch, plus multiples of 2 pi), or as exponential maps ``log(R_mean^T R_k)`` per
joint. The root heading is split off (``R_root = R_up(h) R_local``, the curve carries ``R_local``), every moving
position channel is carried as a translation track beside the curve (with the locomotion joint marked), and the
curve stores each frame's wrap counts and branch choices together with the input numbers, so that :func:`roll`
restores an unmodified curve's input **exactly**. A modified curve rolls to continuous angles whose frame 0 lies in
(-180, 180] (equal to the input in rotation, not in numbers).

For a pair of clips: :func:`check_compatible` (same joints, hierarchy and channels, else
:class:`IncompatibleClips` naming the first difference), the common channel set (:func:`common_joints`: moving in
either clip), :func:`lift` (B's channels shifted by 2 pi k and put on the Euler branch nearest A's first frame) and
:func:`unroll_pair`, which does all of it.

Diagnostics for ``inspect``: :func:`joint_energy_shares` (each joint's share of ||q||^2 of the SRV, DESIGN.md
eq. 2.2) and :func:`near_gimbal_lock`.

Notes
-----
Channels enter the curve **per joint**: if any rotation channel of a joint moves (range above
``moving_tolerance_deg`` after filtering) in either clip, all of that joint's rotation channels are in the curve.
A constant channel then adds nothing to ||q||^2, but the Euler triple stays whole, so a branch flip
``(a + 180, 180 - b, c + 180)`` can always be expressed (a flip changes all three angles).
"""

from __future__ import annotations

import fnmatch
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Literal, NamedTuple

import numpy as np

from pipeline.kinematics import (
    euler_to_matrix,
    forward_kinematics,
    local_rotations,
    matrix_to_euler,
    pose_steps_deg,
    rotation_angle_between,
)
from pipeline.median import median
from pipeline.motion import POSITION_CHANNELS, ROTATION_CHANNELS, Motion, Skeleton, same_layout

__all__ = [
    "ChannelRef",
    "GimbalLock",
    "IncompatibleClips",
    "JointCurve",
    "UnrollOptions",
    "UnrollWarning",
    "axis_angle_matrix",
    "body_joints",
    "check_compatible",
    "common_joints",
    "detect_tpose",
    "euler_filter",
    "euler_flip",
    "facing_directions",
    "heading_angles",
    "joint_energy_shares",
    "lift",
    "locomotion_joint",
    "near_gimbal_lock",
    "preset_joints",
    "roll",
    "smooth_angle",
    "travel_directions",
    "unroll",
    "unroll_pair",
]

_AXIS = {"X": 0, "Y": 1, "Z": 2}


class IncompatibleClips(ValueError):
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
        Joint preset. ``body`` drops fingers, thumbs and hand/toe end joints (see :func:`body_joints`);
        ``lower_body`` keeps the pelvis and the legs (of ``body``).
    weights : dict
        Joint name (or fnmatch pattern) -> weight multiplying that joint's columns in ``matching_values``.
    tpose : "auto", "keep" or "drop"
        A leading T-pose frame: ``auto`` drops frame 0 (with an :class:`UnrollWarning`) when its pose step exceeds
        ``tpose_ratio`` times the median step (:func:`detect_tpose`).
    smooth_hz : float or None
        Zero-phase low-pass cut-off of ``matching_values`` (the blend uses the unsmoothed ``values``).
    locomotion_joint : str or None
        Override of :func:`locomotion_joint`.
    moving_tolerance_deg : float
        A joint whose rotation channels all vary by at most this much is not in the curve. The same number
        (in file units) decides which position channels are translation tracks.
    heading : "facing", "travel" or "off"
        How the heading ``h`` of ``R_root = R_up(h) R_local`` is found (:func:`facing_directions`).
    up_axis : "X", "Y" or "Z"
    left_knee, right_knee : str or None
        Knee joints (their parents are the hips of the facing direction); None finds them by name.
    facing_smooth_s : float
        Smoothing scale (Gaussian standard deviation, seconds) of the facing heading (:func:`smooth_angle`).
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
                raise ValueError(f"unroll option {name}={getattr(self, name)!r}: expected one of {allowed}")
        if self.smooth_hz is not None and not self.smooth_hz > 0:
            raise ValueError(f"unroll option smooth_hz must be positive or None, got {self.smooth_hz}")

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
    """A clip as a curve in joint space (DESIGN.md section 5), with what :func:`roll` needs to go back.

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
        """Joint name of every column (what :func:`pipeline.match.match_curves` calls ``column_joints``)."""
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


# ---------------------------------------------------------------------------------------------------------------
# Euler branches


def _is_tait_bryan(order: str) -> bool:
    return len(order) == 3 and len(set(order)) == 3


def euler_flip(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """The other Euler branch of the same rotations: ``(a + 180, 180 - b, c + 180)`` (degrees, ``(..., 3)``).

    For a Tait-Bryan order ``ijk`` (three distinct axes), ``R_i(pi) R_j(x) = R_j(-x) R_i(pi)`` and
    ``R_i(pi) R_k(pi) = R_j(pm pi)``, so ``R_i(a + pi) R_j(pi - b) R_k(c + pi) = R_i(a) R_j(b) R_k(c)``; for a
    proper Euler order ``iji`` the middle angle is negated instead: ``(a + 180, -b, c + 180)``.
    """
    a = np.asarray(angles_deg, dtype=np.float64)
    order = order.upper()
    if len(order) != 3:
        raise ValueError(f"euler_flip needs a three-axis order, got {order!r}")
    if _is_tait_bryan(order):
        mid = 180.0 - a[..., 1]
    elif order[0] == order[2] and order[0] != order[1]:
        mid = -a[..., 1]
    else:
        raise ValueError(f"order {order!r} has no second Euler branch")
    return np.stack([a[..., 0] + 180.0, mid, a[..., 2] + 180.0], axis=-1)


def euler_filter(
    angles_deg: np.ndarray,
    orders: Sequence[str],
    reference_deg: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Euler filter (DESIGN.md section 5): each frame's triple on the branch nearest the previous frame.

    For every joint and frame, the candidates are the input triple and its flip (:func:`euler_flip`), each with
    every angle moved by the multiple of 360 degrees nearest the previous filtered frame; the candidate with the
    smaller squared distance wins (ties keep the input branch). Frame 0 is kept as it is, or, with
    ``reference_deg``, chosen the same way relative to that reference.

    Parameters
    ----------
    angles_deg : ndarray (frames, joints, 3)
    orders : sequence of str, one per joint
        Axis orders; a joint whose order has no second branch is only unwrapped by 360 degrees.
    reference_deg : ndarray (joints, 3), optional

    Returns
    -------
    filtered_deg : ndarray (frames, joints, 3)
        ``candidate + 360 k``.
    k : ndarray (frames, joints, 3) of int64
    branch : ndarray (frames, joints) of int8
    """
    a = np.asarray(angles_deg, dtype=np.float64)
    F, J = a.shape[0], a.shape[1]
    flippable = np.array([len(o) == 3 and (_is_tait_bryan(o) or (o[0] == o[2] and o[0] != o[1])) for o in orders])
    proper = np.array([len(o) == 3 and not _is_tait_bryan(o) for o in orders])
    # Flipped candidates for every frame at once; joints without a second branch get their own triple (never
    # strictly nearer, so never chosen).
    flip = a.copy()
    flip[..., 0] += 180.0
    flip[..., 2] += 180.0
    flip[..., 1] = np.where(proper[None, :], -a[..., 1], 180.0 - a[..., 1])
    flip[:, ~flippable] = a[:, ~flippable]
    k = np.zeros(a.shape, dtype=np.int64)
    branch = np.zeros((F, J), dtype=np.int8)
    if F == 0:
        return a.copy(), k, branch

    # Component-major copies (3, F, J): the distances below then sum three contiguous planes, the same
    # additions in the same order as a sum over the last axis of (F, J, 3), about twice as fast.
    cands = (np.moveaxis(a, -1, 0).copy(), np.moveaxis(flip, -1, 0).copy())

    def wrapped_sq(d: np.ndarray) -> np.ndarray:
        # Squared distance after the best whole-turn shift of every angle: the shift that brings a candidate
        # nearest the previous frame only depends on the angles modulo 360. (d is a temporary: updated in place.)
        d -= 360.0 * np.round(d / 360.0)
        d *= d
        return d[0] + d[1] + d[2]

    def dist(p: int, q: int) -> np.ndarray:
        """(F - 1, J): candidate q at frame f against candidate p at frame f - 1."""
        return wrapped_sq(cands[q][:, 1:] - cands[p][:, :-1])

    if reference_deg is not None:
        ref = np.asarray(reference_deg, dtype=np.float64)
        d0 = [wrapped_sq(cands[q][:, 0] - np.broadcast_to(ref, (J, 3)).T) for q in (0, 1)]
        branch[0] = (d0[1] < d0[0]) & flippable
    # The branch is a two-state recurrence over frames (ties keep the input branch): branch[f] = after1[f] if
    # branch[f - 1] else after0[f]. Per frame and joint that map is a constant (after0 == after1: the chain
    # restarts there), the identity or a negation, so branch[f] = (value at the last restart r <= f) XOR (parity
    # of the negations in (r, f]): solved for all frames at once with cumulative sums (booleans only, exact).
    if F > 1:
        after0 = (dist(0, 1) < dist(0, 0)) & flippable  # (F - 1, J): the next branch when the previous is 0
        after1 = (dist(1, 1) < dist(1, 0)) & flippable  # ... when it is 1
        restart = np.ones((F, J), dtype=bool)
        restart[1:] = after0 == after1
        start_val = branch.astype(bool)  # frame 0's branch
        start_val[1:] = after0
        negate = np.zeros((F, J), dtype=np.int64)
        negate[1:] = after0 & ~after1
        n_neg = np.cumsum(negate, axis=0)
        last = np.maximum.accumulate(np.where(restart, np.arange(F)[:, None], 0), axis=0)
        cols = np.arange(J)[None, :]
        odd = ((n_neg - n_neg[last, cols]) % 2).astype(bool)
        branch = (start_val[last, cols] ^ odd).astype(np.int8)
    chosen = np.where(branch[..., None] == 1, flip, a)
    # Whole turns: frame 0 is kept (or put nearest the reference), then each frame takes the multiple of 360 per
    # angle nearest the previous filtered frame, k_f = k_{f-1} + round((c_{f-1} - c_f) / 360).
    k0 = np.zeros((J, 3)) if reference_deg is None else np.round((ref - chosen[0]) / 360.0)
    steps = np.round((chosen[:-1] - chosen[1:]) / 360.0)
    kf = np.empty(a.shape)
    kf[0] = k0
    np.cumsum(steps, axis=0, out=kf[1:])
    kf[1:] += k0
    k = kf.astype(np.int64)
    return chosen + 360.0 * kf, k, branch


def _unwrap_deg(x: np.ndarray, reference: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per-column 360-degree unwrap of ``(frames, n)`` (for joints with one or two rotation channels)."""
    x = np.asarray(x, dtype=np.float64)
    if x.shape[0] == 0:
        return x.copy(), np.zeros(x.shape, dtype=np.int64)
    # Cumulative nearest multiple: k_f = k_{f-1} + round((x_{f-1} - x_f) / 360) keeps each step within 180.
    steps = np.round((x[:-1] - x[1:]) / 360.0)
    k0 = np.zeros((1, x.shape[1])) if reference is None else np.round((reference - x[0]) / 360.0)[None, :]
    k = np.concatenate([k0, k0 + np.cumsum(steps, axis=0)], axis=0)
    return x + 360.0 * k, k.astype(np.int64)


def _to_first_turn(deg: np.ndarray) -> np.ndarray:
    """Shift each column by a multiple of 360 so that its frame 0 lies in (-180, 180]."""
    if deg.shape[0] == 0:
        return deg
    k = np.ceil((deg[0] - 180.0) / 360.0)
    return deg - 360.0 * k[None, :]


# ---------------------------------------------------------------------------------------------------------------
# Rotations helpers


def axis_angle_matrix(axis: np.ndarray, angle_rad: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` about a unit ``axis`` (3,) by ``angle_rad`` (...) (Rodrigues)."""
    u = np.asarray(axis, dtype=np.float64)
    u = u / np.linalg.norm(u)
    t = np.asarray(angle_rad, dtype=np.float64)
    K = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    s = np.sin(t)[..., None, None]
    c = np.cos(t)[..., None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def _log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) of rotation matrices, angle in [0, pi] (scipy's ``as_rotvec``)."""
    from scipy.spatial.transform import Rotation

    shape = R.shape[:-2]
    v = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec()
    return v.reshape(shape + (3,))


def _exp_so3(v: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    shape = v.shape[:-1]
    return Rotation.from_rotvec(v.reshape(-1, 3)).as_matrix().reshape(shape + (3, 3))


def _mean_rotation(R: np.ndarray) -> np.ndarray:
    """Chordal L2 mean of rotations ``(F, 3, 3)``: the rotation nearest the arithmetic mean matrix (SVD)."""
    U, _, Vt = np.linalg.svd(R.mean(axis=0))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def _continuous_rotvec(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Make rotation vectors ``(F, J, 3)`` continuous across the pi boundary, per joint.

    Each frame takes, of ``v + 2 pi n v_hat`` (n in {0, -1, 1}: the same rotation), the one nearest the previous
    frame's choice; frame 0 keeps ``n = 0``. Returns the vectors and ``n`` ``(F, J)``.
    """
    F = v.shape[0]
    th = np.linalg.norm(v, axis=-1, keepdims=True)
    u = np.where(th > 1e-12, v / np.where(th > 1e-12, th, 1.0), 0.0)
    cands = np.stack([v, v - 2 * np.pi * u, v + 2 * np.pi * u], axis=0)  # (3, F, J, 3)
    n_of = np.array([0, -1, 1])
    out = np.empty_like(v)
    n_out = np.zeros(v.shape[:2], dtype=np.int64)
    if F == 0:
        return out, n_out
    out[0] = v[0]
    prev = v[0]
    for f in range(1, F):
        d = np.sum((cands[:, f] - prev[None]) ** 2, axis=-1)  # (3, J)
        best = np.argmin(d, axis=0)
        prev = np.take_along_axis(cands[:, f], best[None, :, None], axis=0)[0]
        out[f] = prev
        n_out[f] = n_of[best]
    return out, n_out


# ---------------------------------------------------------------------------------------------------------------
# Skeleton helpers


def _norm_name(name: str) -> str:
    """Lower-case name without namespace (``mixamorig:``, ``rig|``) and without separators."""
    base = re.split(r"[:|]", name)[-1]
    return re.sub(r"[^a-z0-9]", "", base.lower())


_FINGER = re.compile(r"finger|thumb|index|middle|ring|pinky|little|carpal")
_END_MARK = re.compile(r"(end|nub|site|tip)$")
_HAND_TOE = re.compile(r"hand|toe")


def body_joints(skeleton: Skeleton) -> list[int]:
    """Joints of the ``body`` preset: all but fingers, thumbs and hand/toe end joints.

    A joint is dropped if its name mentions a finger (``finger``, ``thumb``, ``index``, ``middle``, ``ring``,
    ``pinky``, ``little``) or it descends from such a joint, or it is an end marker (name ending in ``end``,
    ``nub``, ``site`` or ``tip``, without kept children), or it is an end joint (no kept child joints) whose name
    mentions ``hand`` or ``toe`` (CMU ``lhand`` once its fingers are gone, Bandai ``Hand_L`` and ``Toes_L``,
    Mixamo ``LeftHand``).
    """
    n = len(skeleton)
    names = [_norm_name(j.name) for j in skeleton.joints]
    keep = np.ones(n, dtype=bool)
    for i, j in enumerate(skeleton.joints):
        if _FINGER.search(names[i]) or (j.parent >= 0 and not keep[j.parent]):
            keep[i] = False
    # Children come after parents: a reverse sweep sees every joint's children before the joint itself.
    for i in range(n - 1, -1, -1):
        if not keep[i]:
            continue
        has_kept_child = any(keep[c] for c in skeleton.children(i))
        if not has_kept_child and (_END_MARK.search(names[i]) or _HAND_TOE.search(names[i])):
            keep[i] = False
    return [i for i in range(n) if keep[i]]


def _rotation_columns(skeleton: Skeleton, joint: int) -> list[int]:
    """Motion columns of a joint's rotation channels in file order (by position: axes may repeat)."""
    start = skeleton.channel_slice(joint).start
    return [start + i for i, c in enumerate(skeleton.joints[joint].channels) if c in ROTATION_CHANNELS]


def _ancestors(skeleton: Skeleton, joint: int) -> list[int]:
    out = []
    p = skeleton.joints[joint].parent
    while p >= 0:
        out.append(p)
        p = skeleton.joints[p].parent
    return out


def _lower_body_joints(skeleton: Skeleton, left_knee: str | None, right_knee: str | None, source) -> list[int]:
    """Pelvis (the nearest common ancestor of the knees) and the legs: everything from it down to the knees' chains."""
    from pipeline.landmarks import find_knees

    lk, rk = find_knees(skeleton, left_knee, right_knee, source=source)
    al = [lk] + _ancestors(skeleton, lk)
    ar = [rk] + _ancestors(skeleton, rk)
    common = [a for a in al if a in ar]
    if not common:
        raise ValueError(f"{source or 'clip'}: the knees have no common ancestor (no pelvis for lower_body)")
    pelvis = common[0]
    keep = {pelvis}
    # The chains from the pelvis down to each knee (hips, and e.g. CMU's LHipJoint), then the whole leg
    # subtrees below the hips (parents come before children, so one depth-first sweep collects them).
    for chain in (al, ar):
        keep.update(chain[: chain.index(pelvis)])
    legs = {skeleton.joints[lk].parent, skeleton.joints[rk].parent} - {pelvis}
    for i, j in enumerate(skeleton.joints):
        if j.parent in legs:
            legs.add(i)
    keep.update(legs)
    return sorted(keep)


def _horizontal_axes(up_axis: str) -> list[int]:
    u = _AXIS[up_axis.upper()]
    return [a for a in range(3) if a != u]


def locomotion_joint(motion: Motion, override: str | None = None, up_axis: str = "Y",
                     tolerance: float = 1e-6) -> int:
    """The joint that carries the travel (DESIGN.md section 5), -1 if no joint moves horizontally.

    The first joint, depth first, with non-constant horizontal position channels (range above ``tolerance``, file
    units): Bandai's ``Hips``, not the static ``joint_Root``. If a descendant of that joint also has moving
    horizontal position channels, the deepest such joint on that chain is taken: in Bandai's short
    ``dataset-1_walk_normal_002`` the travel sits on ``joint_Root`` and ``Hips`` moves as well; ``Hips`` (the
    pelvis) is the joint whose world motion is the walk. ``override`` names the joint explicitly.
    """
    sk = motion.skeleton
    if override is not None:
        try:
            joint = sk.index(override)
        except KeyError:
            raise ValueError(f"{motion.source or 'clip'}: unroll.locomotion_joint {override!r} is not a joint of this "
                             f"clip (joints: {', '.join(sk.names)})") from None
        if not sk.joints[joint].position_channels:
            raise ValueError(f"{motion.source or 'clip'}: unroll.locomotion_joint {override!r} has no position "
                             "channels, so it cannot carry the travel")
        return joint
    horiz = {POSITION_CHANNELS[a] for a in _horizontal_axes(up_axis)}
    moving = []
    for i, j in enumerate(sk.joints):
        cols = [sk.channel_index(i, c) for c in j.channels if c in horiz]
        if cols and motion.n_frames and np.any(np.ptp(motion.values[:, cols], axis=0) > tolerance):
            moving.append(i)
    if not moving:
        return -1
    cur = moving[0]
    while True:
        below = [m for m in moving if cur in _ancestors(sk, m)]
        if not below:
            return cur
        cur = below[0]


def facing_directions(
    positions: np.ndarray,
    left_hip: int,
    right_hip: int,
    frame_time_s: float,
    up_axis: str = "Y",
    smooth_s: float = 0.5,
) -> np.ndarray:
    """Unit horizontal facing directions ``(F, 3)`` from the hip joints (DESIGN.md section 6).

    ``forward = (p_left - p_right) x up`` made horizontal, its heading angle smoothed (``smooth_s``: see
    :func:`smooth_angle`). In a right-handed frame this points where the figure faces: Y up, left hip at +X gives
    +Z. (DESIGN.md writes ``up x (p_left - p_right)``, which is the opposite direction; checked on every shared
    real clip, where ``(p_left - p_right) x up`` agrees with the direction of travel.)
    """
    hip = positions[:, left_hip] - positions[:, right_hip]
    up = np.zeros(3)
    up[_AXIS[up_axis.upper()]] = 1.0
    return _directions_from(np.cross(hip, up), frame_time_s, up_axis, smooth_s)


def _directions_from(vectors: np.ndarray, frame_time_s: float, up_axis: str, smooth_s: float,
                     valid: np.ndarray | None = None) -> np.ndarray:
    """Horizontal unit directions of ``vectors (F, 3)`` with a smoothed heading angle."""
    F = vectors.shape[0]
    v = vectors.copy()
    u = _AXIS[up_axis.upper()]
    v[:, u] = 0.0
    norm = np.linalg.norm(v, axis=1)
    ok = norm > 0 if valid is None else valid & (norm > 0)
    if not np.any(ok):
        out = np.zeros((F, 3))
        out[:, (u + 1) % 3] = 1.0
        return out
    idx = np.flatnonzero(ok)
    # Frames without a direction (no hip separation, standing still for 'travel') take the nearest valid one.
    nearest = idx[np.clip(np.searchsorted(idx, np.arange(F)), 0, idx.size - 1)]
    prev = idx[np.clip(np.searchsorted(idx, np.arange(F)) - 1, 0, idx.size - 1)]
    pick = np.where(np.abs(prev - np.arange(F)) < np.abs(nearest - np.arange(F)), prev, nearest)
    h = heading_angles(v[pick] / norm[pick, None], up_axis)
    h = smooth_angle(h, smooth_s / frame_time_s)
    ref, side = _heading_frame(up_axis)
    return np.cos(h)[:, None] * ref[None, :] + np.sin(h)[:, None] * side[None, :]


def smooth_angle(h: np.ndarray, sigma_frames: float) -> np.ndarray:
    """Gaussian-weighted local quadratic regression of a (continuous) angle track ``(F,)``.

    At each frame ``i`` it fits ``a + b tau + c tau^2`` (``tau = j - i``) to the samples within 4 sigma, with
    weights ``exp(-tau^2 / (2 sigma^2))``, and returns ``a``. Unlike a plain Gaussian blur, this leaves linear and
    quadratic trends (a turn that speeds up or slows down) unbiased, while the gait's periodic pelvis yaw is
    damped: the equivalent kernel's gain at frequency ``w`` is ``(1 + (w sigma)^2 / 2) exp(-(w sigma)^2 / 2)``,
    4% at 1 Hz for sigma = 0.5 s. Near the ends the fit uses the samples that exist (no padding).
    """
    h = np.asarray(h, dtype=np.float64)
    F = h.size
    if sigma_frames <= 0 or F < 4:
        return h.copy()
    r = int(np.ceil(4 * sigma_frames))
    tau = np.arange(-r, r + 1, dtype=np.float64)
    w = np.exp(-0.5 * (tau / sigma_frames) ** 2)
    ones = np.ones(F)
    # Moment sums over the window: S_k(i) = sum_j w(j - i) (j - i)^k, T_k(i) = sum_j w(j - i) (j - i)^k h_j.
    # np.convolve flips its kernel, so the kernel is reversed to correlate; of the full convolution (length
    # F + 2r) the centred F samples are the windows around each frame, whatever F and r are.
    S = [np.convolve(ones, (w * tau**k)[::-1])[r : r + F] for k in range(5)]
    T = [np.convolve(h, (w * tau**k)[::-1])[r : r + F] for k in range(3)]
    A = np.empty((F, 3, 3))
    for i in range(3):
        for j in range(3):
            A[:, i, j] = S[i + j]
    b = np.stack(T, axis=1)
    sol = np.linalg.solve(A, b[..., None])[..., 0]
    return sol[:, 0]


def travel_directions(loc: np.ndarray, frame_time_s: float, up_axis: str, smooth_s: float) -> np.ndarray:
    """Unit horizontal direction of travel ``(F, 3)``; where the joint (almost) stands, the nearest valid one."""
    F = loc.shape[0]
    v = np.gradient(loc, axis=0) if F > 1 else np.zeros_like(loc)
    hv = v.copy()
    hv[:, _AXIS[up_axis.upper()]] = 0.0
    speed = np.linalg.norm(hv, axis=1)
    valid = speed > 0.05 * max(median(speed) if F else 0.0, 1e-300)
    return _directions_from(v, frame_time_s, up_axis, smooth_s, valid)


def _heading_frame(up_axis: str) -> tuple[np.ndarray, np.ndarray]:
    """Reference axis (heading 0) and side axis (heading 90 degrees) for an up axis."""
    u = _AXIS[up_axis.upper()]
    ref = np.eye(3)[(u + 1) % 3]
    return ref, np.cross(np.eye(3)[u], ref)


def heading_angles(forward: np.ndarray, up_axis: str = "Y") -> np.ndarray:
    """Continuous heading (radians) of horizontal directions ``(F, 3)``: the rotation about up taking the
    reference axis to ``forward`` (Y up: reference +Z, ``h = atan2(f_x, f_z)``; Z up: +X; X up: +Y), unwrapped."""
    ref, side = _heading_frame(up_axis)
    h = np.arctan2(forward @ side, forward @ ref)
    return np.unwrap(h) if h.size else h


def detect_tpose(motion: Motion, ratio: float = 10.0) -> tuple[bool, float]:
    """Whether frame 0 looks like an added T-pose: ``(is_tpose, step0 / median step)``.

    The pose step between frames is the sum over joints of the geodesic angle between consecutive local rotations
    (branch-free). Frame 0 is a T-pose when its step to frame 1 exceeds ``ratio`` times the median step of the
    other frames and one degree.
    """
    return _tpose_from_steps(pose_steps_deg(motion), ratio)


def _tpose_from_steps(steps: np.ndarray, ratio: float) -> tuple[bool, float]:
    if steps.shape[0] < 2:
        return False, 0.0
    med = median(steps[1:])
    r = float(steps[0] / med) if med > 0 else (np.inf if steps[0] > 0 else 0.0)
    return bool(steps[0] > ratio * med and steps[0] > 1.0), r


# ---------------------------------------------------------------------------------------------------------------
# Unroll


@dataclass
class _Prepared:
    """Everything about one clip, for all joints, before the joint set is chosen."""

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


def _prepare(motion: Motion, options: UnrollOptions, means: dict[int, np.ndarray] | None) -> _Prepared:
    sk = motion.skeleton
    src = motion.source
    if motion.n_frames < 1:
        raise ValueError(f"{src or 'clip'}: no frames to unroll")
    first = 0
    R_all = local_rotations(motion)
    if options.tpose == "drop":
        first = 1
    elif options.tpose == "auto":
        is_t, r = _tpose_from_steps(pose_steps_deg(motion, R_all), options.tpose_ratio)
        if is_t:
            first = 1
            warnings.warn(
                f"{src or 'clip'}: frame 0 looks like a T-pose (its pose step is {r:.0f}x the median step); "
                "dropped it (unroll tpose: keep retains it)",
                UnrollWarning,
                stacklevel=3,
            )
    if first and motion.n_frames < 2:
        raise ValueError(f"{src or 'clip'}: cannot drop frame 0 of a one-frame clip")
    m = motion.with_values(motion.values[first:]) if first else motion
    F, J = m.n_frames, len(sk)
    up = options.up_axis
    tol = options.moving_tolerance_deg

    loc = locomotion_joint(m, options.locomotion_joint, up, tol)
    pose = forward_kinematics(m)
    loc_positions = pose.positions[:, loc].copy() if loc >= 0 else np.zeros((F, 3))

    # Heading split on the locomotion joint (else the first root) if it has a Tait-Bryan triple and static
    # ancestors, so that R_up(h) about the world up axis is a rotation about a fixed axis of its parent frame.
    R_loc = R_all[first:]
    heading = np.zeros(F)
    h_joint = -1
    h_axis = np.zeros(3)
    if options.heading != "off":
        cand = loc if loc >= 0 else (sk.roots[0] if sk.roots else -1)
        reason = None
        if cand < 0:
            reason = "the skeleton has no joints"
        elif not _is_tait_bryan(sk.joints[cand].rotation_order):
            reason = f"joint {sk.joints[cand].name!r} has no three-axis rotation"
        else:
            anc = _ancestors(sk, cand)
            static = all(np.max(rotation_angle_between(R_loc[:1, a], R_loc[:, a])) < 1e-9 for a in anc)
            if not static:
                reason = f"an ancestor of {sk.joints[cand].name!r} rotates"
        forward = None
        if reason is None:
            if options.heading == "facing":
                try:
                    from pipeline.landmarks import find_knees

                    lk, rk = find_knees(sk, options.left_knee, options.right_knee, source=src)
                    lh, rh = sk.joints[lk].parent, sk.joints[rk].parent
                    if lh < 0 or rh < 0 or lh == rh:
                        raise ValueError("the knees have no separate hip joints")
                    forward = facing_directions(pose.positions, lh, rh, m.frame_time_s, up,
                                                options.facing_smooth_s)
                except ValueError as exc:
                    reason = f"no facing direction ({str(exc).splitlines()[0]})"
            else:
                if loc < 0:
                    reason = "no locomotion joint for heading: travel"
                else:
                    forward = travel_directions(loc_positions, m.frame_time_s, up, options.facing_smooth_s)
        if reason is not None:
            warnings.warn(f"{src or 'clip'}: no root heading split: {reason}", UnrollWarning, stacklevel=3)
        else:
            assert forward is not None
            h_joint = cand
            parent = sk.joints[cand].parent
            up_vec = np.eye(3)[_AXIS[up]]
            R_pw = np.eye(3) if parent < 0 else pose.rotations[0, parent]
            h_axis = R_pw.T @ up_vec
            # Heading is measured from the joint's own rest facing, so that R_local = R_up(-h) R keeps no
            # constant yaw (a skeleton facing +X at rest would otherwise carry 90 degrees of yaw in R_local,
            # gimbal lock for a ZYX root). The rest facing is the joint-frame direction that the world facing
            # maps to on average, made horizontal in the parent frame.
            f_joint = np.einsum("fba,fb->a", R_loc[:, cand], forward @ R_pw)
            f_rest = f_joint - (f_joint @ h_axis) * h_axis
            n = np.linalg.norm(f_rest)
            if n < 1e-9:
                f_rest = forward[0] @ R_pw
                f_rest = f_rest - (f_rest @ h_axis) * h_axis
                n = np.linalg.norm(f_rest)
            h_rest = heading_angles((R_pw @ (f_rest / n))[None, :], up)[0]
            heading = heading_angles(forward, up)
            heading = heading - 2 * np.pi * np.round((heading[0] - h_rest) / (2 * np.pi)) - h_rest

    orders, rot_cols, kind, values, wraps = [], [], [], [], []
    branch = np.zeros((F, J), dtype=np.int8)
    moving = np.zeros(J, dtype=bool)
    means_out: dict[int, np.ndarray] = {}
    euler3 = []
    for j, joint in enumerate(sk.joints):
        order = joint.rotation_order
        cols = _rotation_columns(sk, j)
        orders.append(order)
        rot_cols.append(cols)
        values.append(None)
        wraps.append(None)
        if not cols:
            kind.append("none")
        elif options.rotation == "expmap" and _is_tait_bryan(order):
            kind.append("expmap")
        elif len(cols) == 3 and len(order) == 3 and (_is_tait_bryan(order) or order[0] == order[2]):
            kind.append("euler3")
            euler3.append(j)
        else:
            kind.append("euler")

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
            deg, kk = _unwrap_deg(m.values[:, rot_cols[j]])
            values[j] = np.deg2rad(deg)
            wraps[j] = kk
            moving[j] = bool(np.any(np.ptp(deg, axis=0) > tol))
    ex = [j for j in range(J) if kind[j] == "expmap"]
    if ex:
        Rs = np.stack([local_for(j) for j in ex], axis=1)  # (F, E, 3, 3)
        for i, j in enumerate(ex):
            means_out[j] = means[j] if means is not None and j in means else _mean_rotation(Rs[:, i])
        M = np.stack([means_out[j] for j in ex], axis=0)  # (E, 3, 3)
        v, n = _continuous_rotvec(_log_so3(np.swapaxes(M, -1, -2)[None] @ Rs))
        # Moving: the rotation itself varies by more than the tolerance (as a geodesic angle).
        spread = np.rad2deg(np.max(rotation_angle_between(Rs[:1], Rs), axis=0))
        for i, j in enumerate(ex):
            values[j] = v[:, i]
            wraps[j] = np.repeat(n[:, i, None], 3, axis=1)
            moving[j] = bool(spread[i] > tol)

    pos_cols = [sk.channel_index(j, c) for j, jt in enumerate(sk.joints) for c in jt.channels
                if c in POSITION_CHANNELS]
    trans_cols = [c for c in pos_cols if np.ptp(m.values[:, c]) > tol]
    return _Prepared(m, first, orders, rot_cols, kind, values, wraps, branch, moving, means_out, heading,
                     h_joint, h_axis, loc, loc_positions, trans_cols)


def preset_joints(motion: Motion, options: UnrollOptions) -> list[int]:
    sk = motion.skeleton
    if options.channels == "all":
        return list(range(len(sk)))
    body = body_joints(sk)
    if options.channels == "body":
        return body
    lower = set(_lower_body_joints(sk, options.left_knee, options.right_knee, motion.source))
    return [j for j in body if j in lower]


def _weights_for(names: Sequence[str], weights: dict[str, float]) -> np.ndarray:
    out = np.ones(len(names))
    for i, n in enumerate(names):
        for pat, w in weights.items():
            if n == pat or fnmatch.fnmatchcase(n, pat):
                out[i] = float(w)
    return out


def _smooth(values: np.ndarray, frame_time_s: float, smooth_hz: float | None, source) -> np.ndarray:
    """Zero-phase Butterworth low-pass (order 2, forward and backward: order 4 in effect, no phase lag)."""
    if smooth_hz is None or values.shape[0] < 2 or values.shape[1] == 0:
        return values.copy()
    from scipy.signal import butter, sosfiltfilt

    nyq = 0.5 / frame_time_s
    if smooth_hz >= nyq:
        raise ValueError(f"{source or 'clip'}: smooth_hz={smooth_hz} is not below the Nyquist frequency {nyq:g} Hz")
    sos = butter(2, smooth_hz, fs=1.0 / frame_time_s, output="sos")
    padlen = min(3 * (2 * len(sos) + 1), values.shape[0] - 1)
    return sosfiltfilt(sos, values, axis=0, padlen=padlen)


def _assemble(p: _Prepared, joints: Sequence[int], options: UnrollOptions,
              trans_cols: Sequence[int] | None = None) -> JointCurve:
    m = p.motion
    sk = m.skeleton
    cols, vals, wraps = [], [], []
    for j in sorted(set(joints)):
        if p.kind[j] == "none":
            continue
        name = sk.joints[j].name
        if p.kind[j] == "expmap":
            cols += [ChannelRef(j, name, f"expmap_{a}") for a in "xyz"]
        else:
            cols += [ChannelRef(j, name, sk.joints[j].channels[c - sk.channel_slice(j).start])
                     for c in p.rot_cols[j]]
        vals.append(p.values[j])
        wraps.append(p.wraps[j])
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
    matching = _smooth(values, m.frame_time_s, options.smooth_hz, m.source) * weights[None, :]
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


def _selected_moving(p: _Prepared, preset: Sequence[int]) -> list[int]:
    return [j for j in preset if p.kind[j] != "none" and p.moving[j]]


def unroll(motion: Motion, options: UnrollOptions | None = None, *, joints: Sequence[int] | None = None,
           reference: JointCurve | None = None) -> JointCurve:
    """A clip as a joint-space curve (DESIGN.md section 5).

    Parameters
    ----------
    motion : Motion
    options : UnrollOptions
    joints : sequence of int, optional
        Joints whose rotation channels form the curve (a pair's common set, :func:`common_joints`). Default: the
        joints of the ``channels`` preset with a moving rotation channel.
    reference : JointCurve, optional
        Exp-map mode: take ``R_mean`` of each joint from this curve (clip A of a pair), so both curves live in the
        same chart.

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
    p = _prepare(motion, options, means)
    if joints is None:
        joints = _selected_moving(p, preset_joints(p.motion, options))
    return _assemble(p, joints, options)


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
    """A curve back to a :class:`Motion` on ``template``'s skeleton (DESIGN.md section 5, "Round trip").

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
        mcols = _rotation_columns(sk, j)
        v = curve.values[:, cols]
        if curve.columns[cols[0]].channel.startswith("expmap"):
            R = curve.expmap_means[j] @ _exp_so3(v)
            if j == curve.heading_joint:
                R = axis_angle_matrix(curve.heading_axis, curve.heading_rad) @ R
            deg = _continuous_euler(R, order)
        elif j == curve.heading_joint:
            R = axis_angle_matrix(curve.heading_axis, curve.heading_rad) @ euler_to_matrix(np.rad2deg(v), order)
            deg = _continuous_euler(R, order)
        else:
            deg = _to_first_turn(np.rad2deg(v))
        out[:, mcols] = deg
    if curve.translation_columns and not (same_len and _same(curve.translations, curve._unrolled_translations)):
        tcols = [sk.channel_index(c.joint, c.channel) for c in curve.translation_columns]
        out[:, tcols] = curve.translations
    return template.with_values(out, frame_time_s=curve.frame_time_s)


# ---------------------------------------------------------------------------------------------------------------
# Pairs


def check_compatible(a: Motion | Skeleton, b: Motion | Skeleton) -> None:
    """Raise :class:`IncompatibleClips` naming the first difference of joints, hierarchy or channel layout.

    Different frame counts, frame rates and bone lengths are fine (DESIGN.md section 5, "Matchable clips").
    """
    ska = a.skeleton if isinstance(a, Motion) else a
    skb = b.skeleton if isinstance(b, Motion) else b
    diff = same_layout(ska, skb)
    if diff is not None:
        na = (a.source if isinstance(a, Motion) else None) or "clip A"
        nb = (b.source if isinstance(b, Motion) else None) or "clip B"
        raise IncompatibleClips(f"{na} and {nb} cannot be matched: {diff}")


def common_joints(motion_a: Motion, motion_b: Motion, options: UnrollOptions | None = None) -> list[int]:
    """Joints of the pair's curve: in the preset and with a rotation channel moving in either clip."""
    options = options or UnrollOptions()
    check_compatible(motion_a, motion_b)
    pa = _prepare(motion_a, options, None)
    pb = _prepare(motion_b, options, None)
    return _common(pa, pb, options)


def _common(pa: _Prepared, pb: _Prepared, options: UnrollOptions) -> list[int]:
    preset = preset_joints(pa.motion, options)
    return sorted(set(_selected_moving(pa, preset)) | set(_selected_moving(pb, preset)))


def lift(curve_b: JointCurve, curve_a: JointCurve) -> JointCurve:
    """B's curve moved onto A's branches (DESIGN.md section 5, "Per-pair lift"); rotations unchanged.

    Joint space is a torus: per joint, B's whole track is put on the Euler branch (the triple or its flip,
    :func:`euler_flip`) and shifted by the multiples of 2 pi per channel that bring B's first frame nearest A's
    first frame. The heading track is shifted by the multiple of 2 pi nearest A's first heading. Exp-map curves
    must share their ``R_mean`` (use :func:`unroll_pair`); they are then shifted by ``2 pi n v_hat`` the same way.

    Returns
    -------
    JointCurve
        A new curve (B's rotations, A's branches); :func:`roll` rolls it through rotations, so the numbers may
        differ from B's input while the rotations agree to about 1e-12 rad.

    Raises
    ------
    IncompatibleClips
        If the curves have different columns or rotation modes.
    """
    if curve_a.labels != curve_b.labels or curve_a.rotation != curve_b.rotation:
        first = next((f"column {i}: {x!r} vs {y!r}" for i, (x, y) in enumerate(zip(curve_a.labels, curve_b.labels,
                      strict=False)) if x != y), f"{curve_a.d} vs {curve_b.d} columns")
        if curve_a.rotation != curve_b.rotation:
            first = f"rotation {curve_a.rotation!r} vs {curve_b.rotation!r}"
        raise IncompatibleClips(f"cannot lift {curve_b.source or 'curve B'} onto {curve_a.source or 'curve A'}: "
                                f"{first}")
    vals = curve_b.values.copy()
    wraps = curve_b.wrap_counts.copy()
    branch = curve_b.branch.copy()
    sk = curve_b.skeleton
    if curve_b.n_frames and curve_a.n_frames:
        for j in curve_b.joints:
            cols = curve_b.joint_columns(j)
            ref = curve_a.values[0, cols]
            x = vals[:, cols]
            if curve_b.rotation == "expmap" and curve_b.columns[cols[0]].channel.startswith("expmap"):
                if not np.allclose(curve_a.expmap_means[j], curve_b.expmap_means[j], atol=1e-12):
                    raise IncompatibleClips(f"joint {sk.joints[j].name!r}: exp maps relative to different R_mean; "
                                            "unroll B with reference=curve_a (unroll_pair does)")
                th = np.linalg.norm(x[0])
                if th > 1e-12:
                    u = x[0] / th
                    best = min((0, -1, 1), key=lambda n: float(np.sum((x[0] + 2 * np.pi * n * u - ref) ** 2)))
                    if best:
                        th_all = np.linalg.norm(x, axis=1, keepdims=True)
                        vals[:, cols] = x + 2 * np.pi * best * x / np.where(th_all > 0, th_all, 1.0)
                        wraps[:, cols] += best
                continue
            order = sk.joints[j].rotation_order
            deg = np.rad2deg(x)
            can_flip = len(cols) == 3 and len(order) == 3 and (_is_tait_bryan(order) or order[0] == order[2])
            cands = [(False, deg)]
            if can_flip:
                cands.append((True, euler_flip(deg, order)))
            best = None
            for flipped, c in cands:
                k = np.round((np.rad2deg(ref) - c[0]) / 360.0)
                dist = float(np.sum((c[0] + 360.0 * k - np.rad2deg(ref)) ** 2))
                if best is None or dist < best[0] - 1e-12:
                    best = (dist, flipped, c, k)
            _, flipped, c, k = best
            if not flipped and not np.any(k):
                continue
            vals[:, cols] = np.deg2rad(c + 360.0 * k[None, :])
            if flipped:
                # The flip maps (a, b, c) to (a + 180, 180 - b, c + 180): the wrap counts of the original
                # candidate no longer describe the new numbers, so they are recomputed from the input triple.
                branch[:, j] = 1 - branch[:, j]
                wraps[:, cols] = _wraps_from(np.rad2deg(vals[:, cols]), curve_b, j, cols, branch[:, j])
            else:
                wraps[:, cols] += k.astype(np.int64)[None, :]
    heading = curve_b.heading_rad.copy()
    if heading.size and curve_a.heading_rad.size and curve_b.heading_joint >= 0:
        heading += 2 * np.pi * np.round((curve_a.heading_rad[0] - heading[0]) / (2 * np.pi))
    weights = curve_b.weights
    matching = _smooth(vals, curve_b.frame_time_s, curve_b.smooth_hz, curve_b.source) * weights[None, :]
    return replace(curve_b, values=vals, wrap_counts=wraps, branch=branch, heading_rad=heading,
                   matching_values=matching)


def _wraps_from(new_deg: np.ndarray, curve: JointCurve, j: int, cols: list[int], branch: np.ndarray) -> np.ndarray:
    """Integer k with ``new_deg = candidate + 360 k``, the candidate being the input triple or its flip."""
    order = curve.skeleton.joints[j].rotation_order
    raw = curve.raw_degrees_from_wraps()[:, cols] if curve.rotation == "euler" else None
    if raw is None:
        return np.zeros(new_deg.shape, dtype=np.int64)
    cand = np.where(branch[:, None] == 1, euler_flip(raw, order), raw)
    return np.round((new_deg - cand) / 360.0).astype(np.int64)


def unroll_pair(motion_a: Motion, motion_b: Motion, options: UnrollOptions | None = None
                ) -> tuple[JointCurve, JointCurve]:
    """Curves of a pair on a common channel set, B lifted onto A's branches (DESIGN.md section 5).

    Checks compatibility (:class:`IncompatibleClips`), takes the joints moving in either clip (within the
    ``channels`` preset) and the position channels moving in either clip, unrolls both (B's exp maps in A's
    chart), and lifts B (:func:`lift`).
    """
    options = options or UnrollOptions()
    check_compatible(motion_a, motion_b)
    pa = _prepare(motion_a, options, None)
    pb = _prepare(motion_b, options, pa.means if options.rotation == "expmap" else None)
    joints = _common(pa, pb, options)
    tcols = sorted(set(pa.trans_cols) | set(pb.trans_cols))
    ca = _assemble(pa, joints, options, tcols)
    cb = _assemble(pb, joints, options, tcols)
    return ca, lift(cb, ca)


# ---------------------------------------------------------------------------------------------------------------
# Diagnostics


def joint_energy_shares(curve: JointCurve, which: Literal["matching", "values"] = "matching") -> dict[str, float]:
    """Each joint's share of ||q||^2, the squared SRV norm of the curve (DESIGN.md eq. 2.2).

    With ``t_k = k / (n - 1)``, ``h = 1 / (n - 1)``, ``v_k = (c_{k+1} - c_k) / h`` and ``q_k = v_k / sqrt|v_k|``,
    ``||q||^2 = sum_k h |v_k|`` splits over columns as ``h sum_k v_kc^2 / |v_k|``; a joint's share is the sum of
    its columns' parts over the total (shares add up to 1; all 0 for a still curve).
    """
    c = curve.matching_values if which == "matching" else curve.values
    out = {curve.skeleton.joints[j].name: 0.0 for j in curve.joints}
    if c.shape[0] < 2 or c.shape[1] == 0:
        return out
    h = 1.0 / (c.shape[0] - 1)
    v = np.diff(c, axis=0) / h
    speed = np.linalg.norm(v, axis=1)
    moving = speed > 0
    per_col = h * np.sum(v[moving] ** 2 / speed[moving, None], axis=0)
    total = float(per_col.sum())
    for i, col in enumerate(curve.columns):
        out[col.name] += float(per_col[i])
    if total > 0:
        out = {k: val / total for k, val in out.items()}
    return out


@dataclass(frozen=True)
class GimbalLock:
    """A joint whose middle Euler angle comes near gimbal lock.

    Attributes
    ----------
    joint : str
    order : str
    min_margin_deg : float
        Smallest distance of the middle angle from the lock (+-90 degrees for Tait-Bryan orders, 0 or 180 for
        proper Euler orders), over all frames.
    frames : int
        Number of frames within the margin.
    """

    joint: str
    order: str
    min_margin_deg: float
    frames: int


def _lock_margin(mid_deg: np.ndarray, order: str) -> np.ndarray:
    if _is_tait_bryan(order):
        return np.abs(np.mod(mid_deg, 180.0) - 90.0)
    return np.abs(np.mod(mid_deg + 90.0, 180.0) - 90.0)


def near_gimbal_lock(clip: Motion | JointCurve, margin_deg: float = 15.0) -> list[GimbalLock]:
    """Joints whose middle Euler angle comes within ``margin_deg`` of gimbal lock on some frame.

    For a :class:`Motion` the file's angles are checked; for an Euler :class:`JointCurve` the curve's own angles
    (the heading joint's ``R_local``). The distance to the lock does not depend on the branch: ``180 - b`` and
    ``b + 360 k`` are as far from +-90 as ``b``. Sorted by skeleton order.
    """
    out = []
    if isinstance(clip, JointCurve):
        if clip.rotation != "euler":
            return out
        sk = clip.skeleton
        for j in clip.joints:
            cols = clip.joint_columns(j)
            order = sk.joints[j].rotation_order
            if len(cols) != 3 or len(order) != 3:
                continue
            marg = _lock_margin(np.rad2deg(clip.values[:, cols[1]]), order)
            if marg.size and marg.min() < margin_deg:
                out.append(GimbalLock(sk.joints[j].name, order, float(marg.min()), int(np.sum(marg < margin_deg))))
        return out
    sk = clip.skeleton
    for j, joint in enumerate(sk.joints):
        order = joint.rotation_order
        if len(order) != 3 or not (_is_tait_bryan(order) or order[0] == order[2]):
            continue
        mid = clip.values[:, _rotation_columns(sk, j)[1]]
        marg = _lock_margin(mid, order)
        if marg.size and marg.min() < margin_deg:
            out.append(GimbalLock(joint.name, order, float(marg.min()), int(np.sum(marg < margin_deg))))
    return out
