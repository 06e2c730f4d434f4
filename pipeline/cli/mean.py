"""``elastic-mocap mean``: the elastic Karcher mean of a folder of clips (:mod:`pipeline.mean`)."""

from __future__ import annotations

from contextlib import ExitStack
from pathlib import Path
from typing import Any

import click

from pipeline.cli.common import CONTEXT, checked_usd_path, config_option, load_settings, user_errors


class MeanProgress:
    """Progress of the Karcher iteration: one bar per round over the clips' alignments on a terminal (count, ETA,
    current clip; :func:`pipeline.cli.progress.progress_bar`), else one stderr line per aligned clip and per step."""

    def __init__(self) -> None:
        self._stack = ExitStack()
        self._bar: Any = None
        self._round: Any = None

    def __call__(self, i: int, n: int, row: dict[str, Any]) -> None:
        from pipeline.cli.progress import progress_bar

        if row["stage"] == "align":
            if self._bar is None or row["round"] != self._round:
                self.close()
                self._round = row["round"]
                self._bar = self._stack.enter_context(progress_bar(n, f"mean, {row['round']}"))
            what = f"error: {row['error']}" if row.get("error") else f"distance^2 {row['energy']:.4g}"
            self._bar.update(row["clip"], line=f"[{row['round']}] [{i}/{n}] {row['clip']} {what}")
        else:
            self.close()
            click.echo(f"[{row['round']}] energy {row['energy']:.6g}", err=True)

    def close(self) -> None:
        self._stack.close()
        self._bar = None


@click.command("mean", context_settings=CONTEXT)
@click.argument("folder", type=click.Path(file_okay=False, path_type=Path))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="The mean BVH (OUT.bvh.json, mean_summary.csv/json and mean_warps.csv are written beside it).")
@click.option("--reference", "-r", default=None,
              help="Starting clip (a path or a name in FOLDER); default: the clip of median duration.")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Local worker processes for the alignments (default: mean.workers, else the cores).")
@click.option("--scheduler", default=None, help="Address of a running Dask scheduler (tcp://host:8786).")
@click.option("--dask-local", type=click.IntRange(min=1), default=None,
              help="Start a Dask LocalCluster with this many single-threaded worker processes.")
@click.option("--usd", "usd_out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write the mean as USD (UsdSkel) here (.usda text, .usdc/.usd binary).")
@click.option("--max-iter", type=click.IntRange(min=1), default=None, help="Most Karcher steps (mean.max_iter, 10).")
@click.option("--tol", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Stop when a step moves the mean less than this (relative L2 change; mean.tol, 5e-3).")
@click.option("--common-steps", is_flag=True, default=None,
              help="Cut every clip to the same number of gait cycles first (takes of other step counts).")
@click.option("--contacts", "contacts_mode", type=click.Choice(["off", "preserve"]), default=None,
              help="preserve: pin the clips' planted feet on the mean by leg IK (mean.contacts, off).")
@click.option("-q", "--quiet", is_flag=True, help="No progress lines.")
@config_option
@user_errors
def mean(folder: Path, output: Path, reference: str | None, workers: int | None, scheduler: str | None,
         dask_local: int | None, usd_out: Path | None, max_iter: int | None, tol: float | None,
         common_steps: bool | None, contacts_mode: str | None, quiet: bool, config_path: Path | None) -> None:
    """The elastic Karcher mean with landmarks of the clips of FOLDER (every *.bvh, recursive).

    Every clip is aligned to the current mean with its events as landmarks (landmarks.select: matched), the
    aligned clips are averaged in SRV space, the mean is re-centred on the family's mean timing, and this is
    repeated until the mean moves less than --tol. Clips of another skeleton, or unreadable, are left out with
    the reason. The sidecar records the energies; mean_summary.csv lists every clip's distance to the mean
    (outliers first) and its warp. No output may be a clip of FOLDER; the output BVH may lie in FOLDER and is then
    not read as a clip (an earlier mean under another name would be).

    \b
    Examples:
      elastic-mocap mean walks/ -o walk_mean.bvh
      elastic-mocap mean walks/ -o out/mean.bvh --usd out/mean.usda --workers 2
      elastic-mocap mean walks/ -o out/mean.bvh --dask-local 4 --reference walks/take_03.bvh
    """
    from pipeline.mean import mean_clips
    from pipeline.mean.outputs import check_mean_outputs, write_mean_outputs

    if sum(x is not None for x in (workers, scheduler, dask_local)) > 1:
        raise click.UsageError("give at most one of --workers, --scheduler and --dask-local")
    usd_out = checked_usd_path(usd_out)
    cfg = load_settings(config_path, command="mean")
    inputs = [config_path] if config_path is not None else []
    usd_out = cfg.export.usd_path(output, usd_out)
    check_mean_outputs(output, folder, inputs, usd_out)
    executor = "dask" if scheduler or dask_local else "pool"
    progress = None if quiet else MeanProgress()
    try:
        res = mean_clips(folder, cfg, reference=reference, max_iter=max_iter, tol=tol, executor=executor,
                         workers=workers, scheduler=scheduler, dask_local=dask_local, progress=progress,
                         exclude=(output,), common_steps=True if common_steps else None, contacts=contacts_mode)
    finally:
        if progress is not None:
            progress.close()
    for p in write_mean_outputs(res, output, usd_out, inputs):
        click.echo(str(p))
    k = res.karcher
    click.echo(f"{len(res.names)} clips averaged ({len(res.left_out)} left out), {k.iterations} iterations, "
               f"stopped on {k.stop}, energy {k.energies[0]:.4g} -> {k.energies[-1]:.4g}", err=True)
