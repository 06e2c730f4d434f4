"""The kernels' decorator: numba's ``njit(cache=True, nogil=True)``, typed for mypy (issue #27).

numba ships no type hints, so mypy reads ``numba.njit`` as ``Any``, and ``--strict`` refuses a decorator of type
``Any`` on an annotated function (it would make the function untyped). :func:`kernel` is that same call with the
type ``F -> F``: mypy checks the kernels' calls against their own annotations (numba ignores annotations; it
compiles one specialisation per argument types at the first call and keeps it in its on-disk cache).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., Any])


def kernel(fn: F) -> F:
    """``numba.njit(cache=True, nogil=True)(fn)``, typed as ``fn`` itself."""
    return cast(F, numba.njit(cache=True, nogil=True)(fn))
