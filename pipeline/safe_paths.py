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
    links all count as the same file). Otherwise they are the same where they resolve to the same absolute path:
    ``in/new/..`` is ``in`` once a writer has made the missing folder ``in/new``.
    """
    try:
        return os.path.samefile(a, b)
    except OSError:
        pass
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


def check_output(path: str | Path, suffixes: Iterable[str] | None = None, what: str = "output") -> None:
    """Raise :class:`OverwriteError` if ``path`` cannot be written, before any work is done.

    Refused: a path that is a folder; a parent that is a file (``some_file/x.bvh``); a nearest existing folder
    that this process may not write into (``os.access``: as root, permission bits do not stop a write and are not
    reported); an extension not in ``suffixes`` (lower case, with the dot), when given (``-o out.usda`` for BVH
    text). ``what`` names the output in the message (``--plot``, ``the BVH output``...).
    """
    p = Path(path)
    if suffixes is not None:
        allowed = tuple(suffixes)
        if p.suffix.lower() not in allowed:
            raise OverwriteError(f"cannot write {what} {p}: the name must end in {' or '.join(allowed)}")
    if p.is_dir():
        raise OverwriteError(f"cannot write {what} {p}: it is a folder")
    for parent in p.absolute().parents:
        if not os.path.lexists(parent):
            continue
        if not parent.is_dir():
            raise OverwriteError(f"cannot write {what} {p}: {parent} is a file, not a folder")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise OverwriteError(f"cannot write {what} {p}: the folder {parent} is not writable")
        break


def check_outputs(outputs: Iterable[tuple[str | Path, Iterable[str] | None, str]],
                  inputs: Iterable[str | Path | None]) -> None:
    """Every check a writer makes before its work: no output the same file as an input (:func:`refuse_overwrite`),
    no two outputs the same file, and :func:`check_output` for each ``(path, suffixes, what)``."""
    outs = list(outputs)
    refuse_overwrite([p for p, _, _ in outs], inputs)  # first: the message a user must not miss
    for i, (a, _, _) in enumerate(outs):
        for b, _, _ in outs[i + 1:]:
            if same_file(a, b):
                raise OverwriteError(f"refusing to write {a} twice: it is also the output {b}")
    for path, suffixes, what in outs:
        check_output(path, suffixes, what)
