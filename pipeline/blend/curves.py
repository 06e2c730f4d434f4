"""Curve-level blending on the working grid: the four methods of the paper, anchoring, timing and root motion.

Everything here works on arrays sampled on A's working grid t_k = k/(N-1) (docs/design.md section 6, "Blend at tau"):
``c_a`` is A's curve, ``c_b_phi`` is B's curve shown through the warp, B(phi(t_k)) (for the warp-free methods
phi = id). The motion-level driver is :mod:`pipeline.blend.pair`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.elastic.curves import open_geodesic
from pipeline.errors import InputError

METHODS = ("linear", "elastic", "elastic-reparam", "elastic-landmarks")


@dataclass
class CurveBlend:
    """A blended curve on the working grid and the anchoring corrections that were applied.

    Attributes
    ----------
    values : ndarray (N, d)
    anchors : ndarray (m,)
        Grid times the blend was anchored at (always 0 and 1, plus matched landmarks).
    corrections : ndarray (m - 1,)
        Size (Euclidean norm, curve units) of the end-point correction on each anchored segment.
    zero_crossings : int
        Segments where the blended SRV vanishes (within rounding) although neither input's does: the inputs' SRVs
        are opposite there (:attr:`pipeline.elastic.curves.Geodesic.zero_crossings`).
    """

    values: np.ndarray
    anchors: np.ndarray
    corrections: np.ndarray
    zero_crossings: int


def blend_curve(
    method: str,
    tau: float,
    c_a: np.ndarray,
    c_b_phi: np.ndarray,
    anchor_times: Sequence[float] | np.ndarray = (),
    anchoring: bool = True,
    knots: np.ndarray | None = None,
) -> CurveBlend:
    """Blend two curves sampled at the same ``knots`` (default: uniform on [0, 1]) at weight ``tau``.

    ``linear`` is (1 - tau) c_a + tau c_b_phi (docs/design.md section 6). The elastic methods follow the SRV geodesic
    between c_a and c_b_phi. With ``anchoring`` the geodesic is taken per segment between consecutive anchors
    (0, the knots nearest the given times, 1), each started from the linearly blended pose at its first anchor
    and corrected by the linear-in-time term that makes it end at the linearly blended pose at the next anchor, so
    that drift cannot accumulate over gait cycles. Without anchoring the single geodesic starts from the blended
    start pose.
    """
    if method not in METHODS:
        raise InputError(f"unknown blend method {method!r}; expected one of {', '.join(METHODS)}")
    if not 0.0 <= tau <= 1.0:
        raise InputError(f"tau must lie in [0, 1], got {tau}")
    c_a = np.asarray(c_a, dtype=np.float64)
    c_b = np.asarray(c_b_phi, dtype=np.float64)
    if c_a.shape != c_b.shape or c_a.ndim != 2 or c_a.shape[0] < 2:
        raise ValueError(f"curves must share one grid (N >= 2, d), got {c_a.shape} and {c_b.shape}")
    n = c_a.shape[0]
    t = np.linspace(0.0, 1.0, n) if knots is None else np.asarray(knots, dtype=np.float64)
    if t.shape != (n,) or np.any(np.diff(t) <= 0):
        raise ValueError("knots must be strictly increasing, one per curve sample")
    linear = (1.0 - tau) * c_a + tau * c_b
    if method == "linear":
        return CurveBlend(linear, t[[0, -1]], np.zeros(1), 0)
    nodes = [0]
    if anchoring:
        times = np.asarray(anchor_times, dtype=np.float64)
        inner = np.clip(np.searchsorted(t, times), 1, n - 1)
        inner = np.where(np.abs(t[inner - 1] - times) < np.abs(t[inner] - times), inner - 1, inner)
        nodes += sorted({int(k) for k in inner if 0 < k < n - 1})
    nodes.append(n - 1)
    out = np.empty_like(c_a)
    corrections = []
    zero = 0
    for k0, k1 in zip(nodes[:-1], nodes[1:], strict=True):
        seg_t = t[k0 : k1 + 1]
        # the open SRV geodesic (Satz 1) from the blended pose linear[k0] = (1 - tau) c_a[k0] + tau c_b[k0]
        geo = open_geodesic(c_a[k0 : k1 + 1], c_b[k0 : k1 + 1], tau, seg_t, seg_t)
        seg = geo.curve
        zero += len(geo.zero_crossings)
        if anchoring:
            gap = linear[k1] - seg[-1]
            ramp = ((seg_t - seg_t[0]) / (seg_t[-1] - seg_t[0]))[:, None]
            seg = seg + ramp * gap
            corrections.append(float(np.linalg.norm(gap)))
        out[k0 : k1 + 1] = seg
    return CurveBlend(out, t[nodes], np.array(corrections), zero)


def blended_timing(grid: np.ndarray, phi: np.ndarray, tau: float, duration_a_s: float, duration_b_s: float,
                   frame_time_s: float, timing: str = "interpolated") -> np.ndarray:
    """A's normalised time shown at each output frame (docs/design.md section 6, timing through gamma_tau).

    gamma_tau = (1 - tau) id + tau phi; the output lasts T_tau = (1 - tau) T_a + tau T_b, is sampled at A's frame
    time, and output time u shows c_tau(gamma_tau^{-1}(u / T_tau)); landmarks then land at
    (1 - tau) theta_a + tau theta_b. ``timing="reference"`` keeps A's frames and timing.
    """
    if timing == "reference":
        n_out = int(round(duration_a_s / frame_time_s)) + 1
        return np.linspace(0.0, 1.0, n_out)
    if timing != "interpolated":
        raise ValueError(f"timing must be 'interpolated' or 'reference', got {timing!r}")
    total = (1.0 - tau) * duration_a_s + tau * duration_b_s
    n_out = max(int(round(total / frame_time_s)) + 1, 2)
    r = np.clip(np.arange(n_out) * frame_time_s / total, 0.0, 1.0)
    r[-1] = 1.0
    gamma = (1.0 - tau) * grid + tau * np.asarray(phi, dtype=np.float64)
    return np.interp(r, gamma, grid)


def blend_root_motion(
    tau: float,
    heading_a: np.ndarray,
    horiz_a: np.ndarray,
    height_a: np.ndarray,
    heading_b_phi: np.ndarray,
    horiz_b_phi: np.ndarray,
    height_b_phi: np.ndarray,
    scale_b: float = 1.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Blend root motion on the working grid (docs/design.md section 6, "Root motion").

    Per grid segment, the heading change and the horizontal displacement of the locomotion joint expressed in the
    heading frame (both per unit of normalised time) are blended (1 - tau) A + tau B∘phi, B's displacement scaled
    by ``scale_b`` (hip height of A over that of B), and integrated from A's start; height is blended directly.

    Parameters
    ----------
    heading_* : ndarray (N,)
        Heading angle about the up axis, radians, continuous (unwrapped).
    horiz_* : ndarray (N, 2)
        Horizontal position (the two non-up coordinates, in the order that makes heading a rotation from the
        first to the second).
    height_* : ndarray (N,)

    Returns
    -------
    heading (N,), horizontal (N, 2), height (N,)
    """
    def local_steps(h: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dh = np.diff(h)
        mid = h[:-1] + 0.5 * dh
        dp = np.diff(p, axis=0)
        c, s = np.cos(mid), np.sin(mid)
        # Rotate each step by -heading: the walk expressed in the walker's own frame.
        local = np.stack([c * dp[:, 0] + s * dp[:, 1], -s * dp[:, 0] + c * dp[:, 1]], axis=1)
        return dh, local

    dh_a, loc_a = local_steps(heading_a, horiz_a)
    dh_b, loc_b = local_steps(heading_b_phi, horiz_b_phi)
    dh = (1.0 - tau) * dh_a + tau * dh_b
    loc = (1.0 - tau) * loc_a + tau * scale_b * loc_b
    heading = np.concatenate([[heading_a[0]], heading_a[0] + np.cumsum(dh)])
    mid = heading[:-1] + 0.5 * dh
    c, s = np.cos(mid), np.sin(mid)
    world = np.stack([c * loc[:, 0] - s * loc[:, 1], s * loc[:, 0] + c * loc[:, 1]], axis=1)
    horiz = np.concatenate([horiz_a[:1], horiz_a[0] + np.cumsum(world, axis=0)])
    height = (1.0 - tau) * np.asarray(height_a) + tau * np.asarray(height_b_phi)
    return heading, horiz, height
