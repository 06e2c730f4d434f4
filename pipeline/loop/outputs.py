"""Loop, the job's files: the cycle's BVH, its ``OUT.bvh.json`` sidecar and the USD, checked before any work and
written all-or-nothing (docs/design.md section 10, "Inputs are sacred"; as :mod:`pipeline.jobs.retime_blend` does for
retime and
blend, without importing the matching stages: a loop runs no DP, and numba's import would be a third of its time).

Checks: :func:`pipeline.io.safe_paths.check_outputs` over :func:`pipeline.io.outputs.output_checks` (no output is an
input, through links included; every output can be written and has its format's extension). Writes:
:func:`pipeline.io.atomic.write_files_atomic`; the sidecar's path and the USD entry are :mod:`pipeline.io.outputs`'s.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.body.motion import Motion
from pipeline.io.atomic import write_files_atomic
from pipeline.io.outputs import output_checks, sidecar_path, usd_entry
from pipeline.io.safe_paths import check_outputs
from pipeline.io.usd import usd_bytes

__all__ = ["LoopOutput", "LoopSummary", "check_loop_outputs", "write_loop_outputs"]


@dataclass(frozen=True)
class LoopSummary:
    """What ``loop`` prints (issue #27), typed: the cycle's span (the clip's own frames, inclusive, and seconds),
    its gait cycles and frames, and the seam's pose change before and after the closing, as multiples of the
    input's median frame step (None for a clip that does not move)."""

    frames: tuple[int, int]
    seconds: tuple[float, float]
    cycles: int
    frames_out: int
    seam_raw_ratio: float | None
    seam_closed_ratio: float | None

    @classmethod
    def of(cls, record: dict) -> LoopSummary:
        """From the loop's record (:func:`pipeline.loop.job.loop_clip`): its ``span`` and ``seam``."""
        sp, seam = record["span"], record["seam"]
        return cls((sp["frames"][0], sp["frames"][1]), (sp["s"][0], sp["s"][1]), sp["cycles"], record["frames_out"],
                   seam["raw_ratio"], seam["closed_ratio"])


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
    #: The cycle played three times with its travel (what ``loop --view`` shows; the feet are measured on it).
    repeated: Motion | None = None
    summary: LoopSummary | None = None
    #: The clip as the job read it (the page shows it: not read again).
    clip: Motion | None = None


def check_loop_outputs(bvh_path: str | Path, inputs, usd_path: str | Path | None = None) -> None:
    """Refuse, before any work, outputs that are inputs or cannot be written."""
    check_outputs(output_checks(bvh_path, usd_path=usd_path), inputs)


def write_loop_outputs(output: LoopOutput, bvh_path: str | Path, *, usd_path: str | Path | None = None,
                       inputs=(), extra: Sequence[tuple[Path, bytes]] = ()) -> list[Path]:
    """Write the BVH, its sidecar and (if asked for) the USD, in the format its extension names; all-or-nothing,
    after :func:`check_loop_outputs` (with the job's clip among the inputs)."""
    bvh_path = Path(bvh_path)
    check_loop_outputs(bvh_path, [*output.inputs, *inputs], usd_path)
    plan = [(bvh_path, output.files["bvh"]), (sidecar_path(bvh_path), output.files["sidecar"])]
    if usd_path is not None:
        plan.append(usd_entry(usd_path, output.files.get("usd"), lambda fmt: usd_bytes(
            output.motion, fmt=fmt, meters_per_unit=output.meters_per_unit, metadata=output.record,
            up_axis=output.up_axis)))
    plan += [(Path(p), data) for p, data in extra]  # e.g. the --view page: with the job's files, all or nothing
    return write_files_atomic(plan)
