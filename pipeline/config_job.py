"""``elastic-mocap run CONFIG``: the one job (retime, blend, compare or loop) that a config's ``job`` section names.

It sits above :mod:`pipeline.run` (one retime or blend job) and :mod:`pipeline.compare` (the four methods), so
that neither imports the other's caller.
"""

from __future__ import annotations

import os
from pathlib import Path

from pipeline.compare import compare_job
from pipeline.config import load_config
from pipeline.run import Progress, blend_job, check_job_outputs, retime_job, write_outputs


def run_config(path: str | Path, progress: Progress | None = None) -> list[Path]:
    """``elastic-mocap run CONFIG``: the job its ``job`` section describes, with that config.

    Every output (the BVH, its sidecar, the USD with ``export.usd``, the warp table ``OUT.warp.json`` of a
    retime; every file of a compare) is checked before any work: none may be a clip or the config itself.
    """
    cfg = load_config(path)
    job = cfg.job
    base = Path(path).resolve().parent
    needed = ("clip", "output") if job.kind == "loop" else ("reference", "clip", "output")
    missing = [k for k in needed if getattr(job, k) is None]
    if missing:
        raise ValueError(f"{path}: job.{missing[0]} is required for `run`")

    def resolve(p: Path) -> Path:
        return p if p.is_absolute() else Path(os.path.normpath(base / p))

    clip, out = resolve(job.clip), resolve(job.output)
    usd_path = out.with_suffix(".usda") if cfg.export.usd else None
    if job.kind == "loop":
        from pipeline.loop import loop_job
        from pipeline.loop.outputs import check_loop_outputs, write_loop_outputs

        check_loop_outputs(out, [clip, Path(path)], usd_path=usd_path)
        return write_loop_outputs(loop_job(clip, cfg, progress=progress), out, usd_path=usd_path, inputs=[Path(path)])
    ref = resolve(job.reference)
    inputs = [ref, clip, Path(path)]
    if job.kind == "retime":
        warp_path = out.with_suffix(".warp.json")
        check_job_outputs(out, inputs, usd_path=usd_path, warp_path=warp_path)
        res = retime_job(ref, clip, cfg, progress=progress)
        return write_outputs(res, out, usd_path=usd_path, warp_path=warp_path, inputs=inputs)
    if job.kind == "blend":
        check_job_outputs(out, inputs, usd_path=usd_path)
        res = blend_job(ref, clip, cfg, progress=progress)
        return write_outputs(res, out, usd_path=usd_path, inputs=inputs)
    return compare_job(ref, clip, out, cfg, progress=progress, inputs=[Path(path)])
