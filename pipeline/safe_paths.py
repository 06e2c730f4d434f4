"""The one check every writer makes before any work: no output may be one of the job's inputs.

A motion-capture take is often the only copy of a day of stage time, so an output path that names an input (the
same path, a symlink to it, a path through ``..``, another spelling on a case-insensitive file system, a hard link)
is refused before anything is computed or written.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path


class OverwriteError(ValueError):
    """An output path is (or would overwrite) one of the job's inputs."""


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether paths ``a`` and ``b`` name the same file.

    Where both exist, the file system decides (device and inode: links, ``..``, case-insensitive names and hard
    links all count as the same file). A path that does not exist cannot be an existing file; two paths that do
    not exist are the same where they resolve to the same absolute path.
    """
    try:
        return os.path.samefile(a, b)
    except OSError:
        pass
    if os.path.lexists(a) != os.path.lexists(b):
        return False
    return os.path.normcase(os.path.realpath(a)) == os.path.normcase(os.path.realpath(b))


def refuse_overwrite(outputs: Iterable[str | Path | None], inputs: Iterable[str | Path | None]) -> None:
    """Raise :class:`OverwriteError` naming both paths if any output is the same file as any input.

    ``None`` entries (an optional output that was not asked for) are ignored.
    """
    ins = [Path(p) for p in inputs if p is not None]
    for out in outputs:
        if out is None:
            continue
        for inp in ins:
            if same_file(out, inp):
                raise OverwriteError(f"refusing to write {out}: it is the input {inp} (inputs are never modified)")
