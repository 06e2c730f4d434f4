"""``elastic-mocap loop``: a walk cycle that repeats without a seam (:mod:`pipeline.loop`), registered on the
command group in :mod:`pipeline.cli.main`."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli.common import (
    CONTEXT,
    checked_usd_path,
    config_option,
    load_settings,
    page_options,
    progress_printer,
    usd_format_of,
    user_errors,
)


@click.command(context_settings=CONTEXT)
@click.argument("clip", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Output BVH: exactly the cycle's frames (a sidecar OUT.bvh.json reports the span and the seam).")
@click.option("--cycles", type=click.IntRange(min=1), default=None,
              help="Consecutive gait cycles in the loop (default: loop.cycles of the config, 1).")
@click.option("--in-place", "root", flag_value="in-place", default=None,
              help="Remove the mean travel and turn (a treadmill cycle).")
@click.option("--travel", "root", flag_value="travel",
              help="Keep the cycle's travel and turn, the same every cycle (the default: loop.root).")
@click.option("--usd", "usd_out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write USD (UsdSkel) here (.usda text, .usdc/.usd binary).")
@click.option("--view", "view_page", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write an HTML page (.html) that plays the clip and the cycle repeated three times.")
@click.option("-q", "--quiet", is_flag=True, help="Print nothing but errors.")
@config_option
@user_errors
def loop(clip: Path, output: Path, cycles: int | None, root: str | None, usd_out: Path | None,
         view_page: Path | None, quiet: bool, config_path: Path | None) -> None:
    """Make a seamless walk cycle of CLIP: the gait cycle between two same-side knee crossings whose ends are
    closest (away from starts, stops, turns and foot lifts), closed by the projection onto closed curves in SRV
    space.

    The BVH has exactly the cycle's frames: the frame after the last is the first. With --travel the cycle
    turns and travels by the same amounts every time (the sidecar's root.travel_per_cycle and
    root.turn_per_cycle_deg); planted feet stay planted through the seam (loop.contacts: preserve).

    \b
    Examples:
      elastic-mocap loop walk.bvh -o walk_cycle.bvh
      elastic-mocap loop walk.bvh -o treadmill.bvh --in-place --cycles 2 --usd treadmill.usda
      elastic-mocap loop walk.bvh -o walk_cycle.bvh --view walk_cycle.html
    """
    from pipeline.loop import loop_job
    from pipeline.loop.outputs import check_loop_outputs, write_loop_outputs

    usd_out = checked_usd_path(usd_out)
    cfg = load_settings(config_path, command="loop")
    usd_path = cfg.export.usd_path(output, usd_out)
    inputs = [clip, config_path]
    check_loop_outputs(output, inputs, usd_path=usd_path)
    if view_page is not None:
        from pipeline.io.safe_paths import check_outputs
        from pipeline.viz.player.page import PAGE_SUFFIXES

        check_outputs([(view_page, PAGE_SUFFIXES, "--view")], inputs)
    res = loop_job(clip, cfg, cycles=cycles, root=root, usd=usd_out is not None or None,
                   usd_format=usd_format_of(usd_out), progress=progress_printer(quiet))
    extra = []
    if view_page is not None:
        from pipeline.viz.player.scenes import loop_page_bytes

        assert res.clip is not None  # the job's input, as it read it
        extra.append((view_page, loop_page_bytes(res.clip, res, page_options(cfg))))
    for p in write_loop_outputs(res, output, usd_path=usd_path, inputs=inputs, extra=extra):
        if not quiet:  # -q: nothing printed (issue 26); errors still are
            click.echo(str(p))
    s = res.summary
    assert s is not None
    if not quiet:
        click.echo(f"cycle: frames {s.frames[0]}-{s.frames[1]} ({s.seconds[0]:.3f}-{s.seconds[1]:.3f} s, "
                   f"{s.frames_out} frames, {s.cycles} cycle(s)); seam {s.seam_raw_ratio:.2f}x -> "
                   f"{s.seam_closed_ratio:.2f}x the median frame step", err=True)
