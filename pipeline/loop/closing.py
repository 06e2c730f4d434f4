"""Loop, stage 2: the cycle's curve made closed by the projection onto closed curves in SRV space
(docs/design.md section 4, "Closed curves"; :func:`pipeline.elastic.closed_manifold.project_closed`).

The cycle's samples ``c_0 .. c_L`` (frames ``start .. end``; ``c_L`` is where the motion has come round) are an
open curve on the grid ``t_k = k / L``, with SRV ``q`` of ``L`` segments (eq. 2.2). Its closure gap is
``F(q) = c_L - c_0``. The projection moves ``q`` onto ``{F = 0}`` by minimum-norm Newton steps, so the change is
as small as the L2 metric of the SRVs allows (to first order the orthogonal projection), and it lands on the
segments in proportion to the speed ``|q_k|``: the gap is taken up where the motion moves, not where it holds
still. The closed curve integrated from the projected SRV has ``L`` samples, ``c'_0 .. c'_{L-1}``, and its last
segment runs from ``c'_{L-1}`` back to ``c'_0`` with the velocity of the cycle's own last segment (``c_{L-1} ->
c_L``, changed only by the projection), so the last frame flows into the first. Its translation (free in SRV
space) is the least-squares one, ``mean(c' - c) = 0``. Any dimension: joint angles (radians) and translation
tracks (file units) are closed separately, each curve in its own units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.elastic.closed_manifold import closed_curve, l2_norm, project_closed
from pipeline.elastic.srv import srv
from pipeline.errors import InputError

__all__ = ["MAX_GAP_SHARE", "ClosedSpan", "close_span"]

#: A gap larger than this share of the curve's length is no cycle to close (a loop's is a few per cent).
MAX_GAP_SHARE = 0.5


@dataclass(frozen=True)
class ClosedSpan:
    """A closed cycle and what the closing changed.

    Attributes
    ----------
    values : ndarray (L, d)
        The closed curve's samples (frame ``end`` left out: it is ``values[0]`` again).
    gap : ndarray (d,)
        The raw closure gap ``c_L - c_0``.
    srv_change : float
        ``||q' - q||``, the projection's change in the SRV space (L2 on ``[0, 1]``).
    srv_norm : float
        ``||q||``, for scale (``||q||^2`` is the cycle's length in the curve's units).
    curve_change : float
        ``sqrt(mean_k |c'_k - c_k|^2)``, the change in the curve space (L2 over the cycle's normalised time; the
        curve's units).
    max_change : float
        The largest change of any sample of any column, ``max |c' - c|`` (the curve's units).
    """

    values: np.ndarray
    gap: np.ndarray
    srv_change: float
    srv_norm: float
    curve_change: float
    max_change: float


def close_span(c: np.ndarray) -> ClosedSpan:
    """Close the open cycle ``c`` (L + 1, d) (see the module docstring).

    A curve that does not move (every segment of length zero) is already closed: returned as it is.

    Raises
    ------
    ValueError
        If the gap is over :data:`MAX_GAP_SHARE` of the curve's length, or the projection stalls: no cycle.
    """
    c = np.asarray(c, dtype=np.float64)
    if c.ndim != 2 or c.shape[0] < 3:
        raise ValueError(f"a cycle needs at least 3 samples (2 frames and the return), got shape {c.shape}")
    gap = c[-1] - c[0]
    if c.shape[1] == 0 or not np.any(np.diff(c, axis=0)):
        return ClosedSpan(c[:-1].copy(), gap, 0.0, 0.0, 0.0, 0.0)
    q = srv(c)
    length = float(np.sum(np.linalg.norm(np.diff(c, axis=0), axis=1)))
    if np.linalg.norm(gap) > MAX_GAP_SHARE * length:
        raise InputError(f"cannot close the cycle: its end is {np.linalg.norm(gap):.3g} from its start, more than "
                         f"{MAX_GAP_SHARE:g} of its whole length {length:.3g} (not a cycle)")
    try:
        qc = project_closed(q)
    except RuntimeError as exc:
        raise InputError(f"cannot close the cycle: {exc}") from None
    closed = closed_curve(qc)
    closed += np.mean(c[:-1] - closed, axis=0)
    change = closed - c[:-1]
    return ClosedSpan(closed, gap, l2_norm(qc - q), l2_norm(q), float(np.sqrt(np.mean(np.sum(change**2, axis=1)))),
                      float(np.max(np.abs(change))))
