"""Warm numba's on-disk cache of the elastic core's kernels (``make install`` runs ``python -m pipeline.elastic.warm``).

Runs a tiny :func:`pipeline.elastic.align.align` per stencil the configs use (M = 6, 7, 10), with and without
landmarks and with the refinement (DP sweep, traceback, path energy: eqs. 5.1-5.3; the refinement's smoothed sums
and L-BFGS kernels: Lemmas 4 and 5 of docs/design.md section 4), one in E_sym, and one banded DP (banded Gram matrix,
coarse SRVs). Every kernel is then compiled and stored under NUMBA_CACHE_DIR, so the first real command loads
machine code instead of compiling it.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

import numpy as np

from pipeline.timing import Stopwatch

from .align import AlignOptions, align
from .dp import dp_warp
from .srv import srv

__all__ = ["WARM_STENCILS", "warm"]

#: The stencils warmed: the configs' default (6) and the two the README and the benchmarks use.
WARM_STENCILS = (6, 7, 10)


def _pair(n: int) -> tuple[np.ndarray, np.ndarray]:
    """SRVs of two smooth curves in R^3 with n samples (the second a warped copy of the first)."""
    t = np.linspace(0.0, 1.0, n)
    s = t + 0.1 * np.sin(2.0 * np.pi * t) / (2.0 * np.pi)

    def curve(x: np.ndarray) -> np.ndarray:
        return np.stack([np.sin(2 * np.pi * x), np.cos(3 * np.pi * x), x], axis=1)

    return srv(curve(t)), srv(curve(s))


def warm(stencils: Sequence[int] = WARM_STENCILS) -> float:
    """Call every kernel once per stencil in ``stencils`` (compiling or loading it); returns the seconds taken."""
    clock = Stopwatch()
    q0, q1 = _pair(60)
    th0, th1 = [0.3, 0.7], [0.32, 0.68]
    for M in stencils:
        align(q0, q1, th0, th1, options=AlignOptions(M=M))
        align(q0, q1, options=AlignOptions(M=M))
    align(q0, q1, th0, th1, options=AlignOptions(M=stencils[0], symmetric=True))
    q0b, q1b = _pair(300)
    dp_warp(q0b, q1b, th0, th1, lam=1.0, M=stencils[0], band=4)
    return clock.seconds


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pipeline.elastic.warm [M ...]``: warm the given stencils (default :data:`WARM_STENCILS`)."""
    args = list(sys.argv[1:] if argv is None else argv)
    stencils = tuple(int(a) for a in args) if args else WARM_STENCILS
    seconds = warm(stencils)
    print(f"numba cache warm for M = {', '.join(map(str, stencils))} ({seconds:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
