"""Elastic shape analysis of curves in R^d (SRV framework); imports nothing from the rest of the package.

Small public API, re-exported here lazily (PEP 562: ``import pipeline.elastic.srv`` does not pay for numba):
:class:`AlignOptions`, :class:`Alignment` (``align.py``), :func:`srv_inverse` (``srv.py``), :func:`dp_warp`
(``dp.py``), :func:`refine_warp` (``refine.py``), :func:`landmark_energy`, :func:`symmetric_energy`,
:func:`landmark_lambda`, ``DEFAULT_LANDMARK_WEIGHT`` (``energy.py``).

The functions ``align`` and ``srv`` are *not* re-exported: they share their names with their submodules, and a
package attribute can be only one of the two (re-exporting the function would make
``import pipeline.elastic.srv as m`` return the function). Use ``from pipeline.elastic.align import align`` and
``from pipeline.elastic.srv import srv``.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "AlignOptions": "align",
    "Alignment": "align",
    "srv_inverse": "srv",
    "dp_warp": "dp",
    "refine_warp": "refine",
    "landmark_energy": "energy",
    "symmetric_energy": "energy",
    "landmark_lambda": "energy",
    "DEFAULT_LANDMARK_WEIGHT": "energy",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value  # later lookups bypass __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
