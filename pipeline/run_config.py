"""``elastic-mocap run CONFIG``: the one job (retime, blend, compare, loop or mean) that the config's ``job`` names.

It sits above :mod:`pipeline.jobs.retime_blend` (one retime or blend job) and :mod:`pipeline.jobs.compare` (the four
methods), so that neither imports the other's caller.
"""

from __future__ import annotations

import os
from pathlib import Path

from pipeline.config import ConfigError, load_config
from pipeline.config_use import warn_unused_keys
from pipeline.io.outputs import check_job_outputs
from pipeline.jobs.compare import compare_job
from pipeline.jobs.retime_blend import Progress, blend_job, retime_job, write_outputs


def run_config(path: str | Path, progress: Progress | None = None) -> list[Path]:
    """``elastic-mocap run CONFIG``: the job its ``job`` section describes, with that config.

    Every output (the BVH, its sidecar, the USD with ``export.usd``, the warp table ``OUT.warp.json`` of a
    retime; every file of a compare) is checked before any work: none may be a clip or the config itself.
    """
    cfg = load_config(path)
    warn_unused_keys(cfg, "run", path)
    job = cfg.job
    base = Path(path).resolve().parent
    needed = ("clip", "output") if job.kind in ("loop", "mean") else ("reference", "clip", "output")
    missing = [k for k in needed if getattr(job, k) is None]
    if missing:
        folder = " (kind mean: clip is the folder)" if job.kind == "mean" else ""
        raise ConfigError(f"{path}: job.{missing[0]} is required for `run`{folder}")

    def resolve(p: Path | None) -> Path:
        assert p is not None  # the job keys checked above
        return p if p.is_absolute() else Path(os.path.normpath(base / p))

    clip, out = resolve(job.clip), resolve(job.output)
    usd_path = cfg.export.usd_path(out)
    if job.kind == "mean":
        return _run_mean(cfg, clip, out, usd_path, Path(path), base, progress)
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


def _run_mean(cfg, folder: Path, out: Path, usd_path: Path | None, path: Path, base: Path,
              progress: Progress | None) -> list[Path]:
    """``job.kind: mean``: the mean of the folder ``job.clip`` into ``job.output`` (``mean`` section's settings;
    relative paths from the config's folder). Progress lines name each aligned clip."""
    from pipeline.mean import mean_clips
    from pipeline.mean.outputs import check_mean_outputs, write_mean_outputs

    ref = cfg.mean.reference
    if ref is not None and not ref.is_absolute() and (base / ref).exists():
        ref = Path(os.path.normpath(base / ref))
    check_mean_outputs(out, folder, [path], usd_path)
    say = (lambda i, n, row: progress(f"{row['round']}: {row.get('clip', 'energy')} "
                                      f"{row.get('error') or row.get('energy')}")) if progress else None
    res = mean_clips(folder, cfg, reference=ref, progress=say, exclude=(out,))
    return write_mean_outputs(res, out, usd_path, [path])
