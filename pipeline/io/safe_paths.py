"""The one check every writer makes before any work: no output may be one of the job's inputs.

A motion-capture take is often the only copy of a day of stage time, so an output path that names an input (the
same path, a symlink to it, a path through ``..``, another spelling on a case-insensitive file system, a hard link)
is refused before anything is computed or written.

The same check refuses, before any work, an output that could not be written at the end (issue 26): a folder in
the way, a parent that is a file, a folder in which no file can be created. The last is tried, not inferred from
permission bits (as root they say nothing; ``/proc`` and read-only mounts refuse files whatever they say): a
probe file is created and removed in the nearest existing folder. Missing output folders are made by the writers,
with the files, and reported once the command has succeeded (:func:`report_created_folders`).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from pipeline.errors import MocapError

#: The folders the checks found missing, per :func:`report_created_folders` block (innermost last).
_missing: list[list[Path]] = []


class OverwriteError(MocapError):
    """An output path is (or would overwrite) one of the job's inputs."""


def same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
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


def refuse_overwrite(outputs: Iterable[str | os.PathLike[str] | None],
                     inputs: Iterable[str | os.PathLike[str] | None]) -> None:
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


@contextmanager
def report_created_folders(callback: Callable[[Path], None] | None) -> Iterator[None]:
    """Within the block, the output folders the checks found missing are noted; if the block ends without an
    error, ``callback(folder)`` hears of each that exists by then (the writers made it). A failed command
    reports nothing, and leaves no folder: the checks make none (:func:`check_outputs`)."""
    noted: list[Path] = []
    _missing.append(noted)
    try:
        yield
    finally:
        _missing.remove(noted)
    if callback is not None:
        for folder in dict.fromkeys(noted):
            if folder.is_dir():
                callback(folder)


def _note_missing(folder: Path) -> None:
    for noted in _missing:
        noted.append(folder)


def _probe_folder(folder: Path) -> str | None:
    """Why no file can be created in the existing ``folder`` (None if one can), to follow "is": a probe file
    made and removed."""
    if not os.access(folder, os.W_OK | os.X_OK):
        return "not writable"
    try:
        fd, probe = tempfile.mkstemp(prefix=".elastic-mocap-probe.", dir=folder)
    except OSError as exc:
        return f"not writable (creating a file there: {exc.strerror or type(exc).__name__})"
    os.close(fd)
    try:
        os.unlink(probe)
    except OSError:
        pass
    return None


def _check_nearest_folder(target: Path, candidates: Iterable[Path], what: str) -> None:
    """Raise :class:`OverwriteError` naming ``target`` if the first existing path of ``candidates`` (the target's
    folder and its parents, nearest first) is a file, or a folder that takes no new file (:func:`_probe_folder`)."""
    for cand in candidates:
        if not os.path.lexists(cand):
            continue
        if not cand.is_dir():
            raise OverwriteError(f"cannot write {what} {target}: {cand} is a file, not a folder")
        why = _probe_folder(cand)
        if why:
            raise OverwriteError(f"cannot write {what} {target}: the folder {cand} is {why}")
        return


def check_folder(folder: str | Path, what: str = "the output folder") -> None:
    """Raise :class:`OverwriteError` naming the folder if ``folder`` cannot be an output folder: it is a file, a
    parent is a file, or neither it (existing) nor its nearest existing parent takes a new file (a probe)."""
    f = Path(folder)
    _check_nearest_folder(f, (f.absolute(), *f.absolute().parents), what)


def make_folder(folder: str | Path, what: str = "the output folder") -> Path | None:
    """Create the missing ``folder`` (and its parents) after :func:`check_folder`, for a writer that needs it
    before its files (batch's OUT_DIR); return it if it was made here (and note it for
    :func:`report_created_folders`), None if it existed."""
    f = Path(folder)
    if f.is_dir():
        return None
    check_folder(f, what)
    try:
        f.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OverwriteError(f"cannot create the folder {f} for {what}: {exc.strerror or exc}") from None
    _note_missing(f)
    return f


def check_output(path: str | Path, suffixes: Iterable[str] | None = None, what: str = "output") -> None:
    """Raise :class:`OverwriteError` if ``path`` cannot be written, before any work is done.

    Refused: a path that is a folder; a parent that is a file (``some_file/x.bvh``); a nearest existing folder
    in which no file can be created (a probe file made and removed: as root, permission bits do not stop a
    write, and ``/proc`` or a read-only mount refuse one whatever they say); an extension not in ``suffixes``
    (lower case, with the dot), when given (``-o out.usda`` for BVH text). ``what`` names the output in the
    message (``--plot``, ``the BVH output``...).
    """
    p = Path(path)
    if suffixes is not None:
        allowed = tuple(suffixes)
        if p.suffix.lower() not in allowed:
            raise OverwriteError(f"cannot write {what} {p}: the name must end in {' or '.join(allowed)}")
    if p.is_dir():
        raise OverwriteError(f"cannot write {what} {p}: it is a folder")
    _check_nearest_folder(p, p.absolute().parents, what)


def check_outputs(outputs: Iterable[tuple[str | Path, Iterable[str] | None, str]],
                  inputs: Iterable[str | os.PathLike[str] | None]) -> None:
    """Every check a writer makes before its work: no output the same file as an input (:func:`refuse_overwrite`),
    no two outputs the same file, and :func:`check_output` for each ``(path, suffixes, what)`` (whose nearest
    existing folder must take a new file). Missing output folders are noted, not made: the atomic writers make
    them with the files, and :func:`report_created_folders` reports them once the command has succeeded."""
    outs = list(outputs)
    refuse_overwrite([p for p, _, _ in outs], inputs)  # first: the message a user must not miss
    for i, (a, _, _) in enumerate(outs):
        for b, _, _ in outs[i + 1:]:
            if same_file(a, b):
                raise OverwriteError(f"refusing to write {a} twice: it is also the output {b}")
    for path, suffixes, what in outs:
        check_output(path, suffixes, what)
    for path, _, _ in outs:
        parent = Path(path).parent
        if not parent.is_dir():
            _note_missing(parent)
