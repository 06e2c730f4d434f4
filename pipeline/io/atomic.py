"""Atomic file output: write to a temporary file in the target's folder, then rename over the target.

A reader never sees a half-written file, and a failure (or Ctrl-C) leaves no partial output behind.
:func:`write_files_atomic` does the same for a set of files (one job's outputs): either all of them are the new
ones or all are the old ones.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path


def _write_temp(target: Path, data: bytes) -> str:
    """Write ``data`` to a new temporary file beside ``target`` (fsynced, with the mode ``target`` has or will
    have); return its path. Nothing is left behind if this fails."""
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        # mkstemp makes 0600, which would hide outputs from the rest of a studio: keep the mode of the file being
        # replaced, else an ordinary 0644.
        try:
            mode = os.stat(target).st_mode & 0o777
        except FileNotFoundError:
            mode = 0o644
        os.fchmod(fd, mode)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException:
        # BaseException: a KeyboardInterrupt mid-write must not leave the temporary file either.
        _unlink(tmp)
        raise
    return tmp


def _unlink(path: str | Path) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (parent folders are created, the mode of a replaced file is kept)."""
    target = Path(path)
    tmp = _write_temp(target, data)
    try:
        os.replace(tmp, target)
    except BaseException:
        _unlink(tmp)
        raise
    return target


def _backup(target: Path) -> str | None:
    """A hard link to ``target`` beside it (None if there is no ``target``), so that it survives a replace."""
    if not os.path.lexists(target):
        return None
    fd, bak = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".bak", dir=target.parent)
    os.close(fd)
    try:
        os.unlink(bak)
        os.link(target, bak, follow_symlinks=False)
    except OSError:
        # No hard links here (some network and FAT file systems): a copy keeps the old bytes just as well.
        _unlink(bak)
        shutil.copy2(target, bak, follow_symlinks=False)
    except BaseException:
        _unlink(bak)
        raise
    return bak


def write_files_atomic(plan: Iterable[tuple[str | Path, bytes]]) -> list[Path]:
    """Write every ``(path, data)`` of ``plan``: all new files, or (on any failure) all the old ones.

    1. every file is written to a temporary file beside its target and fsynced (a failure here touches no
       target);
    2. every existing target is kept as a backup (a hard link, or a copy where links are not supported);
    3. the temporaries replace their targets one by one; if one replace fails, the targets already replaced are
       restored from their backups (or removed, where there was no file before);
    4. once every replace succeeded, the backups are dropped.

    Returns the targets, in the order of ``plan``. The caller checks the paths first
    (:func:`pipeline.io.safe_paths.check_outputs`); the same target twice in a plan is an error.
    """
    items = [(Path(p), data) for p, data in plan]
    temps: list[str] = []
    backups: list[str | None] = []
    replaced = 0
    try:
        for target, data in items:
            temps.append(_write_temp(target, data))
        for target, _ in items:
            backups.append(_backup(target))
        for (target, _), tmp in zip(items, temps, strict=True):
            os.replace(tmp, target)
            replaced += 1
    except BaseException:
        for i in range(replaced):
            target, bak = items[i][0], backups[i]
            if bak is None:
                _unlink(target)
            else:
                os.replace(bak, target)
                backups[i] = None
        for tmp in temps[replaced:]:
            _unlink(tmp)
        for bak in backups:
            if bak is not None:
                _unlink(bak)
        raise
    for bak in backups:
        if bak is not None:
            _unlink(bak)
    return [target for target, _ in items]
