"""Euler channels <-> rotation matrices and quaternions, and forward kinematics (docs/design.md section 3).

Conventions (docs/design.md section 3, "Rotation of a joint"): the rotation of a joint is the product of its per-axis
rotations **in the order the channels are listed**, ``R = R_c1(a1) R_c2(a2) R_c3(a3)``, acting on column vectors.
This equals ``scipy.spatial.transform.Rotation.from_euler(order.upper(), angles, degrees=True)`` (intrinsic axes).
A joint's world transform is ``R_w = R_w(parent) R_local`` and ``p_w = p_w(parent) + R_w(parent) t_local``, where
``t_local`` is the OFFSET with any position channels replacing the matching components.

Every function is vectorised over frames (and any further leading axes); loops run over joints only. Inputs are
never modified.

Quaternions come in two clearly named layouts: scalar-first ``wxyz`` and scalar-last ``xyzw`` (scipy's). Both are
returned in a canonical sign: ``w >= 0`` and, where ``w == 0``, the first non-zero vector component positive, so
equal rotations give equal quaternions.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from pipeline.body.motion import POSITION_CHANNELS, ROTATION_CHANNELS, Motion, Skeleton

__all__ = [
    "ClipKinematics", "EULER_ORDERS", "Pose", "axis_rotation", "clip_kinematics", "end_site_positions",
    "euler_to_matrix", "euler_to_quat_wxyz", "forward_kinematics", "local_quats_wxyz", "local_rotations",
    "local_translations", "matrix_from_quat_wxyz", "matrix_from_quat_xyzw", "matrix_to_euler", "place_joint",
    "pose_steps_deg", "quat_wxyz_from_matrix", "quat_xyzw_from_matrix", "rotation_angle_between",
    "rotation_groups", "skeleton_height", "slerp_wxyz",
]

#: The six Tait-Bryan orders (three distinct axes) that ``matrix_to_euler`` inverts.
EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")

_AXIS = {"X": 0, "Y": 1, "Z": 2}
_UP = {"X": 0, "Y": 1, "Z": 2}


def axis_rotation(axis: str, angles_deg: np.ndarray) -> np.ndarray:
    """Rotation matrices about one coordinate axis, ``(..., 3, 3)`` for angles ``(...)`` in degrees.

    Right-handed: a positive angle turns the next axis towards the one after (X: y -> z, Y: z -> x, Z: x -> y).
    """
    a = np.deg2rad(np.asarray(angles_deg, dtype=np.float64))
    c, s = np.cos(a), np.sin(a)
    i = _AXIS[axis.upper()]
    j, k = (i + 1) % 3, (i + 2) % 3
    out = np.zeros(a.shape + (3, 3))
    out[..., i, i] = 1.0
    out[..., j, j] = c
    out[..., k, k] = c
    out[..., j, k] = -s
    out[..., k, j] = s
    return out


def euler_to_matrix(angles_deg: np.ndarray, order: str = "ZXY") -> np.ndarray:
    """Rotation matrices ``R = R_c1(a1) R_c2(a2) ... `` from Euler angles in the listed order (docs/design.md s. 3).

    Parameters
    ----------
    angles_deg : array, shape (..., k)
        Angles in degrees, column ``i`` about axis ``order[i]``.
    order : str of length k, 0 <= k <= 3
        Axis letters as the channels are listed, e.g. ``"ZXY"``; fewer than three axes (``""``, ``"Z"``,
        ``"XY"``) are allowed, and so are repeated axes.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        For three distinct axes this equals ``Rotation.from_euler(order.upper(), angles_deg, degrees=True)``.
    """
    a, order = _euler_args(angles_deg, order)
    # R R_axis(angle) mixes two columns of R: with (i, j, k) the axis and the next two, column j becomes
    # c col_j + s col_k and column k becomes c col_k - s col_j. The nine entries are kept as separate arrays
    # (or the exact constants 0 and 1 while they still are), so no (..., 3, 3) temporaries or stacked 3x3
    # matrix products are made: a third less time on 2000 frames x 30 joints than R @ axis_rotation(...).
    rad = np.deg2rad(np.moveaxis(a, -1, 0))
    cos, sin = np.cos(rad), np.sin(rad)
    r: list[list[np.ndarray | float]] = [[1.0 if p == q else 0.0 for q in range(3)] for p in range(3)]
    for n, axis in enumerate(order):
        i = _AXIS[axis]
        j, k = (i + 1) % 3, (i + 2) % 3
        c, s, ms = cos[n], sin[n], -sin[n]
        for p in range(3):
            rj, rk = r[p][j], r[p][k]
            r[p][j] = _mix(c, rj, s, rk)
            r[p][k] = _mix(c, rk, ms, rj)
    R = np.empty(a.shape[:-1] + (3, 3))
    for p in range(3):
        for q in range(3):
            R[..., p, q] = r[p][q]
    return R


def _euler_args(angles_deg: np.ndarray, order: str) -> tuple[np.ndarray, str]:
    """(angles as float64, upper-case order), checked: one angle per axis letter, letters X, Y, Z only."""
    order = order.upper()
    a = np.asarray(angles_deg, dtype=np.float64)
    if a.shape[-1:] != (len(order),):
        raise ValueError(f"angles_deg has shape {a.shape}, expected (..., {len(order)}) for order {order!r}")
    bad = [c for c in order if c not in _AXIS]
    if bad:
        raise ValueError(f"order {order!r}: unknown axis letter(s) {bad}")
    return a, order


def _mix(c: np.ndarray, x: np.ndarray | float, s: np.ndarray, y: np.ndarray | float) -> np.ndarray | float:
    """c x + s y, where x and y may be the exact constants 0.0 and 1.0 (those products are not computed).

    The constants are Python floats (``type(x) is float``; numpy scalars, a subclass of float, are values)."""
    tx = (0.0 if x == 0.0 else c) if type(x) is float else c * x
    ty = (0.0 if y == 0.0 else s) if type(y) is float else s * y
    if type(tx) is float:  # the constant 0.0
        return ty
    if type(ty) is float:
        return tx
    return tx + ty


def euler_to_quat_wxyz(angles_deg: np.ndarray, order: str = "ZXY") -> np.ndarray:
    """Unit quaternions ``(..., 4)`` scalar-first ``(w, x, y, z)``, canonical sign, of :func:`euler_to_matrix`'s
    rotations: ``q = q_c1(a1) q_c2(a2) ...`` (Hamilton product, so that ``R(q) = R_c1(a1) R_c2(a2) ...``) with
    ``q_axis(a) = (cos a/2, sin a/2 e_axis)``.

    The same ``angles_deg`` and ``order`` conventions as :func:`euler_to_matrix`; where a quaternion is what is
    wanted (slerp, USD) this is two to three times faster than converting the matrices.
    """
    a, order = _euler_args(angles_deg, order)
    half = 0.5 * np.deg2rad(np.moveaxis(a, -1, 0))
    cos, sin = np.cos(half), np.sin(half)
    # (w, v) (c, s e_i) = (c w - s v_i, c v + s w e_i + s v x e_i); with (i, j, k) the axis and the next two,
    # v x e_i has v_k in place j and -v_j in place k. Components are kept as separate arrays, or as the exact
    # constants 0 and 1 while they still are (see _mix).
    w: np.ndarray | float = 1.0
    v: list[np.ndarray | float] = [0.0, 0.0, 0.0]
    for n, axis in enumerate(order):
        i = _AXIS[axis]
        j, k = (i + 1) % 3, (i + 2) % 3
        c, s, ms = cos[n], sin[n], -sin[n]
        w, v[i], v[j], v[k] = (_mix(c, w, ms, v[i]), _mix(c, v[i], s, w),
                               _mix(c, v[j], s, v[k]), _mix(c, v[k], ms, v[j]))  # fmt: skip
    q = np.empty(a.shape[:-1] + (4,))
    for n, comp in enumerate((w, *v)):
        q[..., n] = comp
    return _canonical_sign(q)


def matrix_to_euler(R: np.ndarray, order: str = "ZXY") -> np.ndarray:
    """Euler angles (degrees) of rotation matrices for a three-distinct-axis ``order`` (principal branch).

    Inverts :func:`euler_to_matrix`: ``R = R_i(a) R_j(b) R_k(c)`` with axes ``(i, j, k) = order``. With
    ``e = +1`` for the cyclic orders (XYZ, YZX, ZXY) and ``-1`` otherwise, ``R[i, k] = e sin b``, so
    ``b = asin(e R[i, k])`` in [-90, 90], ``a = atan2(-e R[j, k], R[k, k])`` and ``c = atan2(-e R[i, j], R[i, i])``
    in (-180, 180]. At gimbal lock (``cos b`` below 1e-12) the split of the remaining rotation between ``a`` and
    ``c`` is arbitrary: ``c = 0`` and ``a = atan2(e R[k, j], R[j, j])``.

    Parameters
    ----------
    R : array, shape (..., 3, 3)
    order : one of :data:`EULER_ORDERS`

    Returns
    -------
    ndarray, shape (..., 3)
    """
    order = order.upper()
    if order not in EULER_ORDERS:
        raise ValueError(f"matrix_to_euler needs one of {EULER_ORDERS}, got {order!r}")
    R = np.asarray(R, dtype=np.float64)
    i, j, k = (_AXIS[c] for c in order)
    e = 1.0 if (j - i) % 3 == 1 else -1.0
    sb = np.clip(e * R[..., i, k], -1.0, 1.0)
    # cos b from the two other entries of row i: accurate near the lock, where asin loses digits.
    cb = np.hypot(R[..., i, i], R[..., i, j])
    b = np.arctan2(sb, cb)
    locked = cb < 1e-12
    a = np.where(locked, np.arctan2(e * R[..., k, j], R[..., j, j]), np.arctan2(-e * R[..., j, k], R[..., k, k]))
    c = np.where(locked, 0.0, np.arctan2(-e * R[..., i, j], R[..., i, i]))
    out = np.rad2deg(np.stack([a, b, c], axis=-1))
    # atan2 may return -180 (from a -0.0); the principal branch is (-180, 180].
    out[..., 0] = np.where(out[..., 0] <= -180.0, out[..., 0] + 360.0, out[..., 0])
    out[..., 2] = np.where(out[..., 2] <= -180.0, out[..., 2] + 360.0, out[..., 2])
    return out


def local_rotations(motion: Motion) -> np.ndarray:
    """Local rotation of every joint in every frame, ``(F, J, 3, 3)``, from its rotation channels in file order.

    A joint without rotation channels gets the identity; one with one or two gets the product of those.
    """
    return _per_rotation_order(motion, euler_to_matrix, (3, 3))


def pose_steps_deg(motion: Motion, rotations: np.ndarray | None = None) -> np.ndarray:
    """Pose step from each frame to the next, ``(F - 1,)`` degrees: the sum over joints of the geodesic angle
    (:func:`rotation_angle_between`) between the two frames' local rotations.

    Branch-free (an Euler flip or a whole turn is no step): unroll and the landmark detector both test frame 0
    for a T-pose with it. ``rotations``: the motion's :func:`local_rotations` if the caller has them.
    """
    R = local_rotations(motion) if rotations is None else rotations
    return np.rad2deg(rotation_angle_between(R[:-1], R[1:]).sum(axis=1))


def local_quats_wxyz(motion: Motion) -> np.ndarray:
    """Local rotation of every joint in every frame as a unit quaternion ``(F, J, 4)`` ``(w, x, y, z)``, canonical
    sign: the rotations of :func:`local_rotations` (:func:`euler_to_quat_wxyz`)."""
    return _per_rotation_order(motion, euler_to_quat_wxyz, (4,))


def rotation_groups(skeleton: Skeleton) -> dict[str, tuple[list[int], np.ndarray]]:
    """The joints of each rotation order: ``{order: (joint indices, (joints, len(order)) motion columns)}``, the
    columns of a joint's rotation channels in file order (``order``'s axes).

    Why: converting all joints of one order in one call over ``(F, joints, 3)`` angles costs about what one
    joint's call did (the per-call overhead dominates at F = 2000), and a clip has one or two orders.
    """
    by_order: dict[str, tuple[list[int], list[list[int]]]] = {}
    for jn, joint in enumerate(skeleton.joints):
        joints, col_lists = by_order.setdefault(joint.rotation_order, ([], []))
        joints.append(jn)
        col_lists.append([skeleton.channel_index(jn, ch) for ch in joint.channels if ch in ROTATION_CHANNELS])
    return {order: (joints, np.array(cols, dtype=np.int64).reshape(len(joints), len(order)))
            for order, (joints, cols) in by_order.items()}


def _per_rotation_order(motion: Motion, convert: Callable[[np.ndarray, str], np.ndarray],
                        shape: tuple[int, ...]) -> np.ndarray:
    """``(F, J) + shape``: ``convert(angles_deg, order)`` of every joint's rotation channels in file order."""
    out = np.empty((motion.n_frames, len(motion.skeleton)) + shape)
    for order, (joints, cols) in rotation_groups(motion.skeleton).items():
        out[:, joints] = convert(motion.values[:, cols], order)
    return out


def local_translations(motion: Motion) -> np.ndarray:
    """Local translation of every joint in every frame, ``(F, J, 3)``, in file units.

    The OFFSET, with each listed position channel replacing its component (docs/design.md section 3: position channels
    replace OFFSET, they do not add to it).
    """
    sk = motion.skeleton
    F = motion.n_frames
    out = np.empty((F, len(sk), 3))
    for jn, joint in enumerate(sk.joints):
        out[:, jn] = np.asarray(joint.offset, dtype=np.float64)
        for ch in joint.position_channels:
            out[:, jn, POSITION_CHANNELS.index(ch)] = motion.values[:, sk.channel_index(jn, ch)]
    return out


@dataclass(frozen=True)
class Pose:
    """World pose of every joint in every frame.

    Attributes
    ----------
    positions : ndarray, shape (F, J, 3)
        Joint origins in world coordinates, file units.
    rotations : ndarray, shape (F, J, 3, 3)
        World orientation of each joint's frame (column vectors: ``world = R @ local``).
    """

    positions: np.ndarray
    rotations: np.ndarray


def forward_kinematics(motion: Motion, rotations: np.ndarray | None = None) -> Pose:
    """World positions and rotations of all joints (docs/design.md section 3).

    ``R_w[j] = R_w[parent] R_local[j]`` and ``p_w[j] = p_w[parent] + R_w[parent] t_local[j]``; roots use the
    identity and the origin as parent. Joints are in depth-first order, so parents are done first.
    ``rotations``: the motion's :func:`local_rotations` if the caller has them.
    """
    sk = motion.skeleton
    if rotations is None:
        rotations = local_rotations(motion)
    # Joint-major copies, (J, 3, 3, F) and (J, 3, F): every matrix entry of a joint is one contiguous row over the
    # frames, so each product below is a few long vector operations. numpy's stacked 3 x 3 products (one small
    # matrix product per frame) took half as long again on 2000 frames x 30 joints (19 against 13 ms).
    R_loc = np.ascontiguousarray(np.moveaxis(rotations, 0, -1))
    t_loc = np.ascontiguousarray(np.moveaxis(local_translations(motion), 0, -1))
    R_w = np.empty_like(R_loc)
    p_w = np.empty_like(t_loc)
    for jn, joint in enumerate(sk.joints):
        p = joint.parent
        if p < 0:
            R_w[jn] = R_loc[jn]
            p_w[jn] = t_loc[jn]
            continue
        A, B, t = R_w[p], R_loc[jn], t_loc[jn]
        for i in range(3):
            for k in range(3):
                R_w[jn, i, k] = A[i, 0] * B[0, k] + A[i, 1] * B[1, k] + A[i, 2] * B[2, k]
            p_w[jn, i] = p_w[p, i] + (A[i, 0] * t[0] + A[i, 1] * t[1] + A[i, 2] * t[2])
    return Pose(positions=np.ascontiguousarray(np.moveaxis(p_w, -1, 0)),
                rotations=np.ascontiguousarray(np.moveaxis(R_w, -1, 0)))


def place_joint(out: Motion, joint: int, world: np.ndarray) -> Motion:
    """``out`` with ``joint``'s position channels set so that its world position is ``world`` (F, 3): the
    root's channels are world positions, a lower joint's are R_parent^T (world - p_parent) in its parent's frame."""
    if joint < 0:
        return out
    sk = out.skeleton
    node = sk.joints[joint]
    pos_cols = {c: sk.channel_index(joint, c) for c in node.position_channels}
    if not pos_cols:
        return out
    values = out.values.copy()
    parent = node.parent
    if parent < 0:
        local = world
    else:
        pose = forward_kinematics(out)
        local = np.einsum("fji,fj->fi", pose.rotations[:, parent], world - pose.positions[:, parent])
    for axis, name in enumerate(("Xposition", "Yposition", "Zposition")):
        if name in pos_cols:
            values[:, pos_cols[name]] = local[:, axis]
    return out.with_values(values)


@dataclass(frozen=True)
class ClipKinematics:
    """One clip's kinematics as stages 2 and 3 both use them, computed once per job (:func:`clip_kinematics`).

    ``pipeline.jobs.retime_blend`` computes them once per clip and passes them to the unroll stage and to the landmark
    detector (their ``kinematics`` argument); each computes them itself when they are not given.

    Attributes
    ----------
    rotations : ndarray, shape (F, J, 3, 3)
        :func:`local_rotations`.
    steps_deg : ndarray, shape (F - 1,)
        :func:`pose_steps_deg` (the T-pose test).
    pose : Pose
        :func:`forward_kinematics` of the whole clip.
    """

    rotations: np.ndarray
    steps_deg: np.ndarray
    pose: Pose

    def check(self, motion: Motion) -> None:
        """Raise ValueError unless these kinematics have ``motion``'s frame and joint counts (the same clip)."""
        want = (motion.n_frames, len(motion.skeleton))
        if self.rotations.shape[:2] != want or self.pose.positions.shape[:2] != want:
            raise ValueError(f"kinematics of {self.rotations.shape[0]} frames x {self.rotations.shape[1]} joints "
                             f"given for {motion.source or 'a clip'} of {want[0]} frames x {want[1]} joints")

    def pose_from(self, first: int) -> Pose:
        """The pose without the first ``first`` frames (a dropped T-pose), as views."""
        if first == 0:
            return self.pose
        return Pose(positions=self.pose.positions[first:], rotations=self.pose.rotations[first:])


def clip_kinematics(motion: Motion) -> ClipKinematics:
    """Local rotations, pose steps and forward kinematics of a clip, each computed once."""
    rotations = local_rotations(motion)
    return ClipKinematics(rotations, pose_steps_deg(motion, rotations), forward_kinematics(motion, rotations))


def end_site_positions(motion: Motion, pose: Pose | None = None) -> np.ndarray:
    """World positions of all End Sites, ``(F, n_end_sites, 3)``, in skeleton order (joint order, then file order).

    An End Site is ``p_w[j] + R_w[j] offset`` of its joint ``j``. ``pose`` defaults to ``forward_kinematics``.
    """
    if pose is None:
        pose = forward_kinematics(motion)
    F = pose.positions.shape[0]
    cols = []
    for jn, joint in enumerate(motion.skeleton.joints):
        for site in joint.end_sites:
            off = np.asarray(site.offset, dtype=np.float64)
            cols.append(pose.positions[:, jn] + pose.rotations[:, jn] @ off)
    if not cols:
        return np.zeros((F, 0, 3))
    return np.stack(cols, axis=1)


def skeleton_height(motion: Motion, up_axis: str = "Y", pose: str = "first") -> float:
    """Vertical extent (file units) of a clip's pose, joints and End Sites included.

    Parameters
    ----------
    motion : Motion
    up_axis : "X", "Y" or "Z"
        World up axis (BVH convention: Y).
    pose : "first" or "rest"
        ``"first"`` (default) measures frame 0 as the channels give it; ``"rest"`` measures the OFFSET pose
        (channels ignored: every joint at its OFFSET, no rotation). The first frame is the default because
        some exporters' OFFSET pose is not upright (Bandai-Namco's spine OFFSETs point along X, and its
        6-channel joints get their real translations only from the channels). A clip with no frames falls back
        to the rest pose.

    Returns
    -------
    float
        ``max - min`` of the up coordinate over all joints and End Sites.
    """
    ax = _UP[up_axis.upper()]
    if pose not in ("first", "rest"):
        raise ValueError(f"pose must be 'first' or 'rest', got {pose!r}")
    if pose == "first" and motion.n_frames > 0:
        m = motion.with_values(motion.values[:1])
    else:
        # The OFFSET pose: drop every channel, so each joint sits at its OFFSET with no rotation.
        bare = Skeleton(tuple(replace(j, channels=()) for j in motion.skeleton.joints))
        m = Motion(bare, np.zeros((1, 0)), motion.frame_time_s)
    p = forward_kinematics(m)
    pts = np.concatenate([p.positions[0], end_site_positions(m, p)[0]], axis=0)
    return float(pts[:, ax].max() - pts[:, ax].min())


# ---------------------------------------------------------------------------------------------------------------
# Quaternions

def _canonical_sign(q_wxyz: np.ndarray) -> np.ndarray:
    """Flip quaternions (wxyz) so that w >= 0; where w == 0, the first non-zero of x, y, z is positive."""
    q = np.array(q_wxyz, dtype=np.float64, copy=True)
    key = q[..., 0].copy()
    for n in (1, 2, 3):
        key = np.where(key == 0.0, q[..., n], key)
    q[key < 0] *= -1.0
    return q


def quat_wxyz_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` scalar-first ``(w, x, y, z)`` of rotation matrices ``(..., 3, 3)``.

    Shepperd's method: compute from whichever of ``w, x, y, z`` is largest (the best-conditioned of the four
    formulae), then normalise and put in canonical sign (``w >= 0``).
    """
    R = np.asarray(R, dtype=np.float64)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    # 4 w^2, 4 x^2, 4 y^2, 4 z^2 (up to rounding) - pick the largest per matrix.
    cand = np.stack([1.0 + tr, 1.0 + m00 - m11 - m22, 1.0 - m00 + m11 - m22, 1.0 - m00 - m11 + m22], axis=-1)
    best = np.argmax(cand, axis=-1)
    s = np.sqrt(np.maximum(np.take_along_axis(cand, best[..., None], axis=-1)[..., 0], 1e-300))  # = 2|q_best|
    d21 = R[..., 2, 1] - R[..., 1, 2]
    d02 = R[..., 0, 2] - R[..., 2, 0]
    d10 = R[..., 1, 0] - R[..., 0, 1]
    s01 = R[..., 0, 1] + R[..., 1, 0]
    s02 = R[..., 0, 2] + R[..., 2, 0]
    s12 = R[..., 1, 2] + R[..., 2, 1]
    rows = [
        (s, d21 / s, d02 / s, d10 / s),
        (d21 / s, s, s01 / s, s02 / s),
        (d02 / s, s01 / s, s, s12 / s),
        (d10 / s, s02 / s, s12 / s, s),
    ]
    q = np.select([best[..., None] == b for b in range(4)], [np.stack(r, axis=-1) for r in rows])
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return _canonical_sign(q)


def matrix_from_quat_wxyz(q_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of quaternions ``(..., 4)`` scalar-first ``(w, x, y, z)``, normalised."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def quat_xyzw_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` scalar-last ``(x, y, z, w)`` (scipy's layout), canonical sign ``w >= 0``."""
    return np.roll(quat_wxyz_from_matrix(R), -1, axis=-1)


def matrix_from_quat_xyzw(q_xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of quaternions ``(..., 4)`` scalar-last ``(x, y, z, w)``."""
    return matrix_from_quat_wxyz(np.roll(np.asarray(q_xyzw, dtype=np.float64), 1, axis=-1))


def slerp_wxyz(q0: np.ndarray, q1: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Spherical linear interpolation of scalar-first quaternions along the shortest path.

    ``q(t) = sin((1-t) w) / sin(w) q0 + sin(t w) / sin(w) q1'`` with ``q1' = sign(<q0, q1>) q1`` (so the arc is at
    most 90 degrees on the 3-sphere, i.e. 180 degrees of rotation) and ``cos w = |<q0, q1>|``; where ``w`` is
    below 1e-8 the normalised linear blend is used (same limit, no 0/0). Broadcasts ``q0 (..., 4)``,
    ``q1 (..., 4)`` and ``t (...)``; the result is normalised and in canonical sign.
    """
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    q0 = q0 / np.linalg.norm(q0, axis=-1, keepdims=True)
    q1 = q1 / np.linalg.norm(q1, axis=-1, keepdims=True)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.clip(np.abs(dot), -1.0, 1.0)
    omega = np.arccos(dot)
    small = omega < 1e-8
    so = np.where(small, 1.0, np.sin(omega))
    w0 = np.where(small, 1.0 - t, np.sin((1.0 - t) * omega) / so)
    w1 = np.where(small, t, np.sin(t * omega) / so)
    q = w0 * q0 + w1 * q1
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return _canonical_sign(q)


def rotation_angle_between(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Geodesic angle (radians, in [0, pi]) between rotations ``Ra`` and ``Rb``, broadcast over ``(..., 3, 3)``.

    The angle of ``M = Ra^T Rb``: ``atan2(sin, cos)`` with ``cos = (tr M - 1) / 2`` and ``sin`` the norm of the
    axial vector of the skew part of ``M``; unlike ``arccos`` alone this keeps full precision for tiny angles.
    """
    Ra = np.asarray(Ra, dtype=np.float64)
    Rb = np.asarray(Rb, dtype=np.float64)
    # Without forming M (stacked 3x3 products are slow in numpy): tr M = sum_ij Ra_ij Rb_ij, and the axial
    # vector of M - M^T is minus the sum over rows k of Ra[k] x Rb[k].
    cos = (np.einsum("...ij,...ij->...", Ra, Rb) - 1.0) / 2.0
    a0, a1, a2 = Ra[..., 0], Ra[..., 1], Ra[..., 2]
    b0, b1, b2 = Rb[..., 0], Rb[..., 1], Rb[..., 2]
    x = (a1 * b2 - a2 * b1).sum(axis=-1)
    y = (a2 * b0 - a0 * b2).sum(axis=-1)
    z = (a0 * b1 - a1 * b0).sum(axis=-1)
    sin = 0.5 * np.sqrt(x * x + y * y + z * z)
    return np.arctan2(sin, cos)
