"""Loop, the job's files: the cycle's BVH, its ``OUT.bvh.json`` sidecar and the USD, checked before any work and
written all-or-nothing (docs/design.md section 10, "Inputs are sacred"; as :mod:`pipeline.run` does for retime and
blend, without importing the matching stages: a loop runs no DP, and numba's import would be a third of its time).

Checks: :func:`pipeline.safe_paths.check_outputs` (no output is an input, through links included; every output can
be written and has its format's extension). Writes: :func:`pipeline.atomic.write_files_atomic`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.atomic import write_files_atomic
from pipeline.motion import Motion
from pipeline.safe_paths import check_outputs
from pipeline.usd import USD_FORMATS, USDC_MAGIC, usd_bytes

__all__ = ["LoopOutput", "check_loop_outputs", "sidecar_bytes", "write_loop_outputs"]


@dataclass
class LoopOutput:
    """What a loop job produced: file contents keyed by role (``bvh``, ``sidecar``, ``usd``), the record the
    sidecar carries, the cycle, and the clip it came from (never written over)."""

    files: dict[str, bytes]
    record: dict
    motion: Motion
    meters_per_unit: float
    up_axis: str
    inputs: tuple[str, ...] = ()
    timings_s: dict = field(default_factory=dict)


def sidecar_bytes(meta: dict) -> bytes:
    """The sidecar's JSON, sorted and indented as retime's and blend's are."""
    return (json.dumps(meta, indent=1, sort_keys=True, allow_nan=False) + "\n").encode()


def _sidecar_path(bvh_path: Path) -> Path:
    return bvh_path.with_name(bvh_path.name + ".json")


def check_loop_outputs(bvh_path: str | Path, inputs, usd_path: str | Path | None = None) -> None:
    """Refuse, before any work, outputs that are inputs or cannot be written."""
    outs: list[tuple[Path, tuple[str, ...] | None, str]] = [
        (Path(bvh_path), (".bvh",), "the BVH output"), (_sidecar_path(Path(bvh_path)), None, "the sidecar")]
    if usd_path is not None:
        outs.append((Path(usd_path), tuple(USD_FORMATS), "the USD output"))
    check_outputs(outs, inputs)


def write_loop_outputs(output: LoopOutput, bvh_path: str | Path, *, usd_path: str | Path | None = None,
                       inputs=()) -> list[Path]:
    """Write the BVH, its sidecar and (if asked for) the USD, in the format its extension names; all-or-nothing,
    after :func:`check_loop_outputs` (with the job's clip among the inputs)."""
    bvh_path = Path(bvh_path)
    check_loop_outputs(bvh_path, [*output.inputs, *inputs], usd_path)
    plan = [(bvh_path, output.files["bvh"]), (_sidecar_path(bvh_path), output.files["sidecar"])]
    if usd_path is not None:
        fmt = USD_FORMATS[Path(usd_path).suffix.lower()]
        data = output.files.get("usd")
        if data is None or (fmt == "usdc") != data.startswith(USDC_MAGIC):
            data = usd_bytes(output.motion, fmt=fmt, meters_per_unit=output.meters_per_unit,
                             metadata=output.record, up_axis=output.up_axis)
        plan.append((Path(usd_path), data))
    return write_files_atomic(plan)
