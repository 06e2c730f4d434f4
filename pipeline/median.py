"""The median of a float array, as ``np.median`` computes it, without importing ``numpy.ma``.

``np.median`` checks its input for a masked array through ``np.ma``, which imports ``numpy.ma`` at the first
call: 10-70 ms of a retime process on the bench VM, for a check that the stages never need (they pass plain
arrays).
"""

from __future__ import annotations

import numpy as np

__all__ = ["median"]


def median(values: np.ndarray) -> float:
    """Median of all elements: the middle one of the sorted values, or the mean of the two middle ones.

    Equal to ``float(np.median(values))`` bit for bit (the same partition and the same ``(lo + hi) / 2``); NaN if
    any value is NaN (sorted last by the partition) and NaN for an empty array, without numpy's warnings.
    """
    x = np.asarray(values, dtype=np.float64).ravel()
    n = x.size
    if n == 0:
        return float("nan")
    lo, hi = (n - 1) // 2, n // 2
    part = np.partition(x, [lo, hi, n - 1] if n > 2 else [lo, hi])
    if np.isnan(part[-1]):
        return float("nan")
    if lo == hi:
        return float(part[lo])
    return float((part[lo] + part[hi]) / 2.0)
