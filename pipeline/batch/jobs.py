"""Batch stage, the job list: which clips a batch retimes, where their outputs go, and the checks on every path.

The jobs come from a folder scan (:func:`folder_jobs`: every ``*.bvh`` under IN_DIR) or from a manifest
(:func:`manifest_jobs`: CSV or YAML rows of ``clip`` / ``output`` / ``reference``). Output names are clean relative
paths (:func:`safe_relative`) resolved under OUT_DIR (:func:`output_target`): no ``..``, no absolute path and no
link can lead a write outside OUT_DIR. :func:`refuse_input_overwrites` is the batch's use of the project's one
overwrite check (:mod:`pipeline.io.safe_paths`): no output of any job may land on an input of the batch.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from pipeline.errors import MocapError
from pipeline.io.safe_paths import refuse_overwrite


class BatchError(MocapError):
    """A batch that cannot start: an unsafe path, a bad manifest, an unusable reference."""


@dataclass(frozen=True)
class Job:
    """One clip to retime: its path, its name (posix path relative to IN_DIR, the source in the sidecar), the
    reference it goes onto and the output BVH path relative to OUT_DIR. ``refused`` says why a job found by the
    scan is not run (it is reported as failed; nothing is read or written)."""

    name: str
    clip_path: Path
    output: str
    reference_path: Path
    refused: str | None = None


def is_within(path: Path, root: Path) -> bool:
    """Whether ``path`` is ``root`` or lies under it (both taken as they are: resolve them first)."""
    try:
        path.relative_to(root)
    except ValueError:
        return False
    return True


def safe_relative(entry: str, what: str) -> str:
    """``entry`` as a clean relative posix path, or :class:`BatchError` for an absolute path or a ``..``."""
    text = str(entry).strip().replace("\\", "/")
    if not text:
        raise BatchError(f"{what}: empty path")
    p = PurePosixPath(text)
    if p.is_absolute() or (len(text) > 1 and text[1] == ":"):
        raise BatchError(f"{what} {entry!r}: absolute paths are refused (give a path relative to the folder)")
    if any(part == ".." for part in p.parts):
        raise BatchError(f"{what} {entry!r}: '..' is refused (outputs stay inside OUT_DIR)")
    parts = [q for q in p.parts if q not in (".", "")]
    if not parts:
        raise BatchError(f"{what} {entry!r}: not a file path")
    return "/".join(parts)


def output_target(out_root: Path, rel: str) -> Path:
    """The absolute path of output ``rel`` under ``out_root``; refused if an existing link leads it outside."""
    rel = safe_relative(rel, "output")
    root = out_root.resolve()
    target = root.joinpath(*rel.split("/"))
    # Folders that exist already may be links: the resolved parent must still be inside OUT_DIR.
    if not is_within(target.parent.resolve(), root):
        raise BatchError(f"output {rel!r}: a symlink leads outside OUT_DIR ({target.parent.resolve()})")
    return target


def output_names(rel: str, usd: bool) -> dict[str, str]:
    """Relative output paths per role: the BVH, its sidecar ``.bvh.json`` and the optional ``.usda``."""
    names = {"bvh": rel, "sidecar": f"{rel}.json"}
    if usd:
        names["usd"] = str(PurePosixPath(rel).with_suffix(".usda"))
    return names


def folder_jobs(in_dir: Path, reference: Path, exclude: Path | None = None) -> list[Job]:
    """Every ``*.bvh`` under ``in_dir`` (recursive, sorted by relative path), the reference itself and the folder
    ``exclude`` (OUT_DIR, when it lies inside IN_DIR) left out.

    Links to folders are not followed (the tree would not be a tree); a file link that resolves outside
    ``in_dir`` becomes a refused job (reported as failed, nothing read or written).
    """
    root = in_dir.resolve()
    ref = reference.resolve()
    jobs = []
    skip = exclude.resolve() if exclude is not None else None
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        dirnames[:] = sorted(d for d in dirnames if (Path(dirpath) / d).resolve() != skip)
        for fn in sorted(filenames):
            if not fn.lower().endswith(".bvh"):
                continue
            path = Path(dirpath) / fn
            rel = path.relative_to(root).as_posix()
            real = path.resolve()
            if real == ref:
                continue
            refused = None
            if path.is_symlink() and not is_within(real, root):
                refused = f"refused: {rel} is a symlink to {real}, outside IN_DIR"
            jobs.append(Job(rel, path, rel, reference, refused))
    jobs.sort(key=lambda j: j.name)
    return jobs


def _manifest_rows(path: Path) -> list[dict[str, Any]]:
    text = path.read_text(encoding="utf-8")
    if path.suffix.lower() == ".csv":
        reader = csv.DictReader(io.StringIO(text))
        if reader.fieldnames is None or "clip" not in [f.strip() for f in reader.fieldnames]:
            raise BatchError(f"{path}: a CSV manifest needs a header with a 'clip' column (and optional "
                             "'output', 'reference')")
        return [{k.strip(): (v or "").strip() for k, v in row.items() if k is not None} for row in reader]
    import yaml

    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise BatchError(f"{path}: invalid YAML: {getattr(exc, 'problem', None) or exc}") from None
    if isinstance(data, dict):
        data = data.get("jobs")
    if not isinstance(data, list) or not all(isinstance(r, dict) for r in data):
        raise BatchError(f"{path}: a YAML manifest is a list of {{clip, output, reference}} mappings "
                         "(or a mapping with such a list under 'jobs')")
    return data


def manifest_jobs(manifest: Path, in_dir: Path, reference: Path) -> list[Job]:
    """Jobs of a CSV or YAML manifest: rows of ``clip`` (relative to IN_DIR), optional ``output`` (relative to
    OUT_DIR; default: the clip's path) and optional ``reference`` (relative to IN_DIR or absolute; default: the
    ``--reference``). Only retiming: a ``kind`` other than ``retime`` is refused."""
    root = in_dir.resolve()
    jobs = []
    for i, row in enumerate(_manifest_rows(manifest), start=1):
        where = f"{manifest} entry {i}"
        kind = str(row.get("kind") or "retime").strip()
        if kind != "retime":
            raise BatchError(f"{where}: kind {kind!r}: batch runs retime jobs only")
        if not row.get("clip"):
            raise BatchError(f"{where}: no 'clip'")
        clip_rel = safe_relative(str(row["clip"]), f"{where}: clip")
        out_rel = safe_relative(str(row.get("output") or clip_rel), f"{where}: output")
        if not out_rel.lower().endswith(".bvh"):
            raise BatchError(f"{where}: output {out_rel!r} must end in .bvh")
        clip_path = root.joinpath(*clip_rel.split("/"))
        if not is_within(clip_path.resolve(), root):
            raise BatchError(f"{where}: clip {clip_rel!r} resolves outside IN_DIR ({clip_path.resolve()})")
        ref = reference
        if row.get("reference"):
            r = Path(str(row["reference"]))
            ref = r if r.is_absolute() else root / r
        jobs.append(Job(clip_rel, clip_path, out_rel, ref))
    seen: dict[str, str] = {}
    for j in jobs:
        if j.output in seen:
            raise BatchError(f"{manifest}: output {j.output!r} is given twice ({seen[j.output]} and {j.name})")
        seen[j.output] = j.name
    return jobs


def reference_name(reference: Path, in_dir: Path) -> str:
    """The reference's name in the sidecars: its path relative to IN_DIR if inside, else its file name."""
    real, root = reference.resolve(), in_dir.resolve()
    return real.relative_to(root).as_posix() if is_within(real, root) else reference.name


def _file_id(path: Path) -> tuple[int, int] | None:
    """Device and inode of an existing file (links followed), else None."""
    try:
        st = path.stat()
    except OSError:
        return None
    return st.st_dev, st.st_ino


def refuse_input_overwrites(outputs: Iterable[Path], inputs: Iterable[Path]) -> None:
    """:func:`pipeline.io.safe_paths.refuse_overwrite` for a whole batch: raise ``OverwriteError`` (one line naming
    both paths) if any output path is the same file as any input.

    A batch has thousands of outputs and inputs, so the pairs are not all compared: an output can only be the
    same file as an input with the same device and inode (both exist) or, where one of them does not exist, the
    same resolved path. The candidates found that way go through :func:`~pipeline.io.safe_paths.refuse_overwrite`,
    which decides and words the error.
    """
    by_id: dict[tuple[int, int], list[Path]] = {}
    by_path: dict[str, list[Path]] = {}
    for inp in inputs:
        fid = _file_id(inp)
        if fid is not None:
            by_id.setdefault(fid, []).append(inp)
        by_path.setdefault(os.path.normcase(os.path.realpath(inp)), []).append(inp)
    for out in outputs:
        fid = _file_id(out)
        candidates = by_id.get(fid, []) if fid is not None else []
        candidates = candidates + by_path.get(os.path.normcase(os.path.realpath(out)), [])
        if candidates:
            refuse_overwrite([out], candidates)
