"""Stage 2's exp-map chart of rotations (docs/design.md section 5, ``rotation: expmap``), and rotations about an axis.

A joint's rotations ``R_k`` are carried as rotation vectors ``v_k = log(R_mean^T R_k)`` (angle in [0, pi] times
the unit axis), relative to the chordal mean ``R_mean`` of the clip (:func:`mean_rotation`), so the chart has no
gimbal lock; :func:`continuous_rotvec` keeps each joint's track continuous across the angle-pi boundary
(``v + 2 pi n v_hat`` is the same rotation). ``R = R_mean exp(v)`` goes back (:func:`exp_so3`).
:func:`axis_angle_matrix` (Rodrigues' formula, ``exp`` of ``angle [u]_x``) gives the heading rotations
``R_up(h)`` of the root heading split.
"""

from __future__ import annotations

import numpy as np

__all__ = ["axis_angle_matrix", "continuous_rotvec", "exp_so3", "log_so3", "mean_rotation"]


def axis_angle_matrix(axis: np.ndarray, angle_rad: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` about a unit ``axis`` (3,) by ``angle_rad`` (...) (Rodrigues)."""
    u = np.asarray(axis, dtype=np.float64)
    u = u / np.linalg.norm(u)
    t = np.asarray(angle_rad, dtype=np.float64)
    K = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    s = np.sin(t)[..., None, None]
    c = np.cos(t)[..., None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) of rotation matrices, angle in [0, pi] (scipy's ``as_rotvec``)."""
    from scipy.spatial.transform import Rotation

    shape = R.shape[:-2]
    v = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec()
    return v.reshape(shape + (3,))


def exp_so3(v: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of rotation vectors (..., 3) (scipy's ``from_rotvec``)."""
    from scipy.spatial.transform import Rotation

    shape = v.shape[:-1]
    return Rotation.from_rotvec(v.reshape(-1, 3)).as_matrix().reshape(shape + (3, 3))


def mean_rotation(R: np.ndarray) -> np.ndarray:
    """Chordal L2 mean of rotations ``(F, 3, 3)``: the rotation nearest the arithmetic mean matrix (SVD)."""
    U, _, Vt = np.linalg.svd(R.mean(axis=0))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def continuous_rotvec(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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

