"""Batch stage, the resume state: ``OUT_DIR/.elastic-mocap-batch.json`` and the hash of what produced each output.

The state holds, per output (its BVH path relative to OUT_DIR), the job hash (:func:`job_hash`), the files written
with their SHA-256 and the summary row. A rerun finds a clip ``unchanged`` when its job hash is the recorded one
and the recorded files are still there with the recorded content; otherwise the clip is redone.

The job hash covers everything an output depends on: the package version and a hash of the package's own code
(:func:`code_hash`: a change of the code may retime a clip differently, whatever the version says), the config,
the mode, the USD switch, the reference's and the clip's names and contents, and the output path.
"""

from __future__ import annotations

import hashlib
import json
from contextlib import suppress
from pathlib import Path
from typing import Any

from pipeline import __version__
from pipeline.batch.jobs import BatchError, output_target
from pipeline.io.atomic import write_bytes_atomic

STATE_NAME = ".elastic-mocap-batch.json"
STATE_FORMAT = 1


def sha256(data: bytes) -> str:
    """The SHA-256 of ``data`` as hex."""
    return hashlib.sha256(data).hexdigest()


def code_hash(package_dir: Path | None = None) -> str:
    """SHA-256 over every ``.py`` file of the ``pipeline`` package (the one imported here, by default), in the order
    of their posix paths relative to the package, each as its relative path, its length and its bytes."""
    if package_dir is None:
        import pipeline

        package_dir = Path(pipeline.__file__).resolve().parent
    h = hashlib.sha256()
    for rel, path in sorted((p.relative_to(package_dir).as_posix(), p) for p in package_dir.rglob("*.py")):
        data = path.read_bytes()
        h.update(f"{rel}\0{len(data)}\0".encode())
        h.update(data)
    return h.hexdigest()


def job_hash(code: str, cfg_data: dict, mode: str, usd: bool, ref_name: str, ref_sha: str, clip_name: str,
             clip_sha: str, output: str) -> str:
    """SHA-256 of everything an output depends on (module docstring); ``code`` is :func:`code_hash`'s."""
    blob = json.dumps({"version": __version__, "code_sha256": code, "config": cfg_data, "mode": mode, "usd": usd,
                       "reference": ref_name, "reference_sha256": ref_sha, "clip": clip_name, "clip_sha256": clip_sha,
                       "output": output}, sort_keys=True, separators=(",", ":"))
    return sha256(blob.encode())


def _empty() -> dict[str, Any]:
    return {"format": STATE_FORMAT, "clips": {}}


def load_state(out_root: Path) -> dict[str, Any]:
    """The state of an earlier run in ``out_root``; an empty one if there is none or it cannot be read (that only
    costs a full rerun)."""
    try:
        state = json.loads((out_root / STATE_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return _empty()
    if not isinstance(state, dict) or state.get("format") != STATE_FORMAT or not isinstance(state.get("clips"), dict):
        return _empty()
    return state


def save_state(out_root: Path, state: dict[str, Any]) -> None:
    """Write the state atomically."""
    write_bytes_atomic(out_root / STATE_NAME, (json.dumps(state, indent=1, sort_keys=True) + "\n").encode())


def recorded_files(state: dict[str, Any], output: str) -> list[str]:
    """The files (relative to OUT_DIR) the state records for ``output``."""
    return list((state["clips"].get(output) or {}).get("files", {}))


def outputs_intact(out_root: Path, files: dict[str, str]) -> bool:
    """Whether every recorded file is still there with its recorded SHA-256 (and there is at least one)."""
    if not files:
        return False
    for rel, sha in files.items():
        try:
            if sha256(output_target(out_root, rel).read_bytes()) != sha:
                return False
        except (OSError, BatchError):
            return False
    return True


def remove_outputs(out_root: Path, state: dict[str, Any], output: str) -> None:
    """Forget ``output`` and delete the files recorded for it (a clip that failed now must not look current)."""
    prev = state["clips"].pop(output, None)
    for rel in (prev or {}).get("files", {}):
        with suppress(OSError, BatchError):
            output_target(out_root, rel).unlink()
