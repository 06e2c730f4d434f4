"""Grids of piecewise-constant functions (docs/design.md section 4, "SRV (eq. 2.2)" and the merged pieces of every
integral): validation of curves, values and knots, uniform knots, the merged partition of several grids, and
overflow-safe row norms. The bottom of :mod:`pipeline.elastic`: :mod:`pipeline.elastic.srv` and
:mod:`pipeline.elastic.curves` import from here, this imports nothing of the package.

A piecewise-constant function is a pair ``(knots (m+1,), values (m, d))`` (value ``values[j]`` on
``[knots[j], knots[j+1])``), and every integral is a finite sum over **pieces**, the intervals of the merged
partition of the grids involved, each with its length ``l_p``. Grids that are combined must span the same
interval; endpoints that differ by at most 1e-12 (relative to the span) are taken as equal.

Public API
----------
uniform_knots(m) -> (m+1,)                     ``k / m``, correctly rounded (the grid of every uniform SRV)
merged_knots(*knots) -> (P+1,)                 sorted union of the grids
pieces(*knots) -> (merged, lengths, [idx...])  merged knots, piece lengths, and per grid the index of the
                                               grid's piece that contains each merged piece
"""

from __future__ import annotations

import numpy as np

__all__ = ["merged_knots", "pieces", "uniform_knots"]

_END_RTOL = 1e-12  # grids whose endpoints differ by at most this (relative to the span) are the same interval


def _as_curve(c: np.ndarray, name: str = "c", min_rows: int = 2) -> np.ndarray:
    """Return ``c`` as a new finite C-contiguous float64 array of shape (n, d), n >= min_rows, or raise ValueError.

    C order because the compiled kernels take C-contiguous rows (a Fortran-ordered input would otherwise need
    another specialisation)."""
    arr = np.array(c, dtype=np.float64, copy=True, order="C")
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array (samples, dims); got shape {arr.shape}")
    if arr.shape[0] < min_rows:
        raise ValueError(f"{name} needs at least {min_rows} rows; got {arr.shape[0]}")
    if arr.shape[1] < 1:
        raise ValueError(f"{name} must have at least one column (dimension); got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def _as_values(q: np.ndarray, name: str = "q") -> np.ndarray:
    """Return piecewise-constant values as a new finite float64 (m, d) array, m >= 1, or raise ValueError."""
    return _as_curve(q, name=name, min_rows=1)


def _as_knots(knots: np.ndarray | None, n_segments: int, name: str = "knots") -> np.ndarray:
    """Return knots (n_segments + 1,) as a new float64 array: finite, strictly increasing.

    ``None`` gives the uniform knots ``k / n_segments`` (computed as a division, so they are correctly rounded
    and identical to those of :func:`uniform_knots`).
    """
    if knots is None:
        return np.arange(n_segments + 1, dtype=np.float64) / n_segments
    arr = np.array(knots, dtype=np.float64, copy=True)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D; got shape {arr.shape}")
    if arr.shape[0] != n_segments + 1:
        raise ValueError(f"{name} must have {n_segments + 1} entries (segments + 1); got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    if np.any(np.diff(arr) <= 0.0):
        raise ValueError(f"{name} must be strictly increasing")
    return arr


def _as_start(start: np.ndarray, d: int) -> np.ndarray:
    arr = np.array(start, dtype=np.float64, copy=True).reshape(-1)
    if arr.shape[0] != d:
        raise ValueError(f"start must have {d} entries (one per dimension); got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("start contains NaN or inf")
    return arr


def _row_norms(v: np.ndarray) -> np.ndarray:
    """Euclidean norm of each row, scaled so that tiny or huge rows neither underflow nor overflow.

    A row has norm exactly 0 iff every entry is 0 (plain ``sqrt(sum v^2)`` would return 0 for rows of
    size 1e-170, and the SRV would then set a nonzero segment to 0).
    """
    scale = np.max(np.abs(v), axis=1) if v.shape[1] else np.zeros(v.shape[0])
    safe = np.where(scale > 0.0, scale, 1.0)
    result: np.ndarray = scale * np.sqrt(np.sum((v / safe[:, None]) ** 2, axis=1))
    return result


def uniform_knots(m: int) -> np.ndarray:
    """Uniform knots ``k / m`` for ``k = 0..m`` (m segments), each correctly rounded; ``[0] = 0``, ``[-1] = 1``."""
    m_i = int(m)
    if m_i != m or m_i < 1:
        raise ValueError(f"the number of segments must be a positive integer; got {m!r}")
    return np.arange(m_i + 1, dtype=np.float64) / m_i


def _check_grid(k: np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(k, dtype=np.float64)
    if arr.ndim != 1 or arr.shape[0] < 2:
        raise ValueError(f"{name} must be a 1-D array of at least 2 knots; got shape {arr.shape}")
    return _as_knots(arr, arr.shape[0] - 1, name=name)


def _snap_grids(grids: list[np.ndarray]) -> list[np.ndarray]:
    """Check that all grids span the same interval; return copies with endpoints set to the first grid's."""
    lo, hi = grids[0][0], grids[0][-1]
    span = hi - lo
    out = []
    for i, g in enumerate(grids):
        if abs(g[0] - lo) > _END_RTOL * span or abs(g[-1] - hi) > _END_RTOL * span:
            raise ValueError(
                f"grids must span the same interval: grid 0 spans [{lo!r}, {hi!r}], grid {i} spans "
                f"[{g[0]!r}, {g[-1]!r}]"
            )
        g = g.copy()
        g[0], g[-1] = lo, hi
        if np.any(np.diff(g) <= 0.0):
            raise ValueError(f"grid {i} is not strictly increasing after aligning its endpoints")
        out.append(g)
    return out


def merged_knots(*knots: np.ndarray) -> np.ndarray:
    """Sorted union of the knot vectors (all spanning the same interval): the knots of the merged pieces."""
    if not knots:
        raise ValueError("merged_knots needs at least one knot vector")
    grids = _snap_grids([_check_grid(k, f"knots[{i}]") for i, k in enumerate(knots)])
    return _sorted_union(np.concatenate(grids))[0]


def _sorted_union(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(values, return_index=True)`` for finite floats: the sorted distinct values, and where each
    first occurs.

    Why not ``np.unique``: it tests for a masked array through ``np.ma``, which imports ``numpy.ma`` at the first
    call (10-70 ms of a retime process). A stable sort and the same equality test: the same values and indices as
    ``np.unique(..., return_index=True)`` (without ``return_index`` numpy may keep the other of 0.0 and -0.0).
    """
    order = np.argsort(values, kind="stable")
    s = values[order]
    keep = np.ones(s.shape[0], dtype=bool)
    keep[1:] = s[1:] != s[:-1]
    return s[keep], order[keep]


def _pieces(*grids: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """Lengths of the merged pieces and, per grid, the index of its piece containing each merged piece.

    The index is found from the merged piece's **left endpoint** (the last grid knot <= it), which is exact:
    every grid knot is a merged knot, so no merged piece straddles a grid knot.
    """
    merged, lengths, idx = pieces(*grids)
    del merged
    return lengths, idx


def pieces(*knots: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Merged partition of several grids.

    Returns
    -------
    merged : (P+1,) knots; lengths : (P,) ``l_p``; idx : list of (P,) int arrays, ``idx[g][p]`` the piece of
    grid ``g`` that contains merged piece ``p``.
    """
    grids = _snap_grids([_check_grid(k, f"knots[{i}]") for i, k in enumerate(knots)])
    merged = _sorted_union(np.concatenate(grids))[0]
    left = merged[:-1]
    idx = [np.clip(np.searchsorted(g, left, side="right") - 1, 0, g.shape[0] - 2) for g in grids]
    return merged, np.diff(merged), idx
