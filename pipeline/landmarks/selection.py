"""Stage 3 for a pair: which landmarks of clip A go with which of clip B (docs/design.md section 6, "Selection").

``first:K`` pairs the first ``min(K, nA, nB)`` events of each clip (the paper uses K = 3), ``all`` pairs every
event and requires equal counts, ``common-prefix`` pairs the first ``min(nA, nB)``. The pairs are the landmarks
``(theta0_i, theta1_i)`` of the landmark energy (eq. 3.1).
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.body.semantics import LandmarkError
from pipeline.landmarks import LandmarkCountMismatch, LandmarkResult, LandmarkWarning

__all__ = ["Selection", "parse_selection", "select_landmarks"]


@dataclass(frozen=True)
class Selection:
    """Matched landmarks of a pair: equal-length frame arrays (subframe) in each clip's own numbering."""

    frames_a: np.ndarray
    frames_b: np.ndarray
    mode: str
    available: tuple[int, int]

    @property
    def n(self) -> int:
        return int(self.frames_a.size)


def parse_selection(select: str) -> tuple[str, int | None]:
    """``"first:K"`` -> ``("first", K)``; ``"all"`` / ``"common-prefix"`` -> ``(mode, None)``."""
    s = str(select).strip()
    if s in ("all", "common-prefix"):
        return s, None
    m = re.fullmatch(r"first:(\d+)", s)
    if m and int(m.group(1)) >= 1:
        return "first", int(m.group(1))
    raise LandmarkError(f"landmark selection {select!r}: expected 'first:K' (K >= 1), 'all' or 'common-prefix'")


def _events(x: LandmarkResult | Sequence[float] | np.ndarray) -> np.ndarray:
    if isinstance(x, LandmarkResult):
        return np.asarray(x.events_frame, dtype=np.float64)
    return np.asarray(x, dtype=np.float64).reshape(-1)


def select_landmarks(a: LandmarkResult | Sequence[float], b: LandmarkResult | Sequence[float],
                     select: str = "first:3") -> Selection:
    """Pair the landmarks of two clips (docs/design.md section 6, "Selection").

    ``first:K`` takes the first ``min(K, nA, nB)`` of each (a :class:`LandmarkWarning` when that is fewer than
    K); ``all`` takes every event and raises :class:`LandmarkCountMismatch` if the counts differ;
    ``common-prefix`` takes the first ``min(nA, nB)`` (a warning when one clip has more).
    """
    mode, k = parse_selection(select)
    ea, eb = _events(a), _events(b)
    na, nb = ea.size, eb.size
    name_a = a.source if isinstance(a, LandmarkResult) and a.source else "clip A"
    name_b = b.source if isinstance(b, LandmarkResult) and b.source else "clip B"
    if mode == "all":
        if na != nb:
            raise LandmarkCountMismatch(
                f"select: all needs equal landmark counts, got {na} in {name_a} and {nb} in {name_b} "
                "(use first:K or common-prefix)"
            )
        n = na
    elif mode == "first":
        assert k is not None  # parse_selection gives first:K its K
        n = min(k, na, nb)
        if n < k:
            warnings.warn(f"select: first:{k} found only {n} landmark pair(s) ({na} in {name_a}, {nb} in {name_b})",
                          LandmarkWarning, stacklevel=2)
    else:
        n = min(na, nb)
        if na != nb:
            warnings.warn(f"select: common-prefix uses {n} landmark pair(s) ({na} in {name_a}, {nb} in {name_b})",
                          LandmarkWarning, stacklevel=2)
    return Selection(ea[:n].copy(), eb[:n].copy(), select, (na, nb))
