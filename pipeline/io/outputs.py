"""Export's files at the edge of every job: the sidecar's path and JSON, the output checks' list, and the USD entry.

Light on purpose (no matcher, no numba), as :mod:`pipeline.io.load` is: retime and blend
(:mod:`pipeline.jobs.retime_blend`),
loop (:mod:`pipeline.loop.outputs`) and mean (:mod:`pipeline.mean.outputs`) share these, and a loop imports no
matching stage. Run metadata goes to the ``OUT.bvh.json`` sidecar (sorted, indented; never timings, so that
outputs are reproducible; its keys and types are documented in docs/sidecar.md, versioned by
``schema_version``); the checks are those of :func:`pipeline.io.safe_paths.check_outputs` (docs/design.md section 10,
"Inputs are sacred").
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable
from pathlib import Path

from pipeline import __version__
from pipeline.config import TUNING_SECTIONS, Config
from pipeline.io.safe_paths import check_outputs
from pipeline.io.usd import USD_FORMATS, USDC_MAGIC

__all__ = [
    "SIDECAR_SCHEMA_VERSION", "check_job_outputs", "config_dump", "output_checks", "sidecar_bytes", "sidecar_meta",
    "sidecar_path", "usd_entry",
]

OutputCheck = tuple[Path, tuple[str, ...] | None, str]

#: Version of the sidecar's layout (docs/sidecar.md): raised when a key listed there is renamed, removed or retyped.
SIDECAR_SCHEMA_VERSION = 1


def sidecar_path(bvh_path: str | Path) -> Path:
    """The run-metadata sidecar beside a BVH output: ``OUT.bvh.json``."""
    bvh_path = Path(bvh_path)
    return bvh_path.with_name(bvh_path.name + ".json")


def output_checks(bvh_path: str | Path, *, usd_path: str | Path | None = None,
                  warp_path: str | Path | None = None) -> list[OutputCheck]:
    """The BVH, its sidecar and (if given) the USD and the warp table, with their extensions and names, as
    :func:`pipeline.io.safe_paths.check_outputs` takes them."""
    outs: list[OutputCheck] = [
        (Path(bvh_path), (".bvh",), "the BVH output"), (sidecar_path(bvh_path), None, "the sidecar"),
    ]
    if usd_path is not None:
        outs.append((Path(usd_path), tuple(USD_FORMATS), "the USD output"))
    if warp_path is not None:
        outs.append((Path(warp_path), (".json", ".csv"), "the warp table"))
    return outs


def check_job_outputs(bvh_path: str | Path, inputs, *, usd_path: str | Path | None = None,
                      warp_path: str | Path | None = None) -> None:
    """Refuse, before any work, outputs that are inputs or cannot be written (:func:`check_outputs` over
    :func:`output_checks`)."""
    check_outputs(output_checks(bvh_path, usd_path=usd_path, warp_path=warp_path), inputs)


def config_dump(cfg: Config, sections: Iterable[str] = ()) -> dict:
    """The config as JSON values, with these sections added back (``loop`` and ``mean`` are left out of every
    dump, so that the other jobs' sidecars and batch hashes stay as they were; their own sidecars record them).

    The finer stage options (:data:`pipeline.config.TUNING_SECTIONS`: ``events``, ``contacts``,
    ``correspondence``) appear only where a key differs from its default: a default run's sidecar is the one
    written before they could be set (issue #27)."""
    dump = cfg.model_dump(mode="json")
    for name in TUNING_SECTIONS:
        if getattr(cfg, name) == type(getattr(cfg, name))():
            dump.pop(name, None)
    return {**dump, **{s: getattr(cfg, s).model_dump(mode="json") for s in sections}}


def sidecar_meta(kind: str, cfg: Config, record: dict, *, sections: Iterable[str] = ()) -> dict:
    """A sidecar's content (docs/sidecar.md): its schema version, the package version, the job's kind, its config
    (:func:`config_dump` with ``sections``) and the job's record."""
    return {"schema_version": SIDECAR_SCHEMA_VERSION, "elastic_mocap": __version__, "kind": kind,
            "config": config_dump(cfg, sections), **record}


def sidecar_bytes(meta: dict) -> bytes:
    """The sidecar's JSON: keys sorted, indented by one, no NaN."""
    return (json.dumps(meta, indent=1, sort_keys=True, allow_nan=False) + "\n").encode()


def usd_entry(usd_path: str | Path, data: bytes | None, build: Callable[[str], bytes]) -> tuple[Path, bytes]:
    """The ``(path, bytes)`` of the USD output: ``data`` if its format (``.usda`` text; ``.usdc``, ``.usd``
    binary) is the one the path's extension names, else ``build(fmt)`` (also when there is no ``data``)."""
    fmt = USD_FORMATS[Path(usd_path).suffix.lower()]
    if data is None or (fmt == "usdc") != data.startswith(USDC_MAGIC):
        data = build(fmt)
    return Path(usd_path), data
