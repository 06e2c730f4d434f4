"""``elastic-mocap view``: a self-contained HTML page that plays clips side by side (issue #18)."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli.common import CONTEXT, config_option, load_settings, page_options, user_errors
from pipeline.errors import InputError


@click.command("view", context_settings=CONTEXT)
@click.argument("clips", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="The page to write (.html): one file, no network needed to open it.")
@config_option
@user_errors
def view(clips: tuple[Path, ...], output: Path, config_path: Path | None) -> None:
    """Write one HTML page that plays CLIPS together: skeletons (metres, Y up) on a shared timeline, each clip's
    events (kept and rejected) and foot contacts on a strip under the players.

    A clip written by `retime` or `blend` (its .bvh.json sidecar beside it) is labelled with its method.
    Open the page in any browser; PAGE#t=1.25 opens paused at 1.25 s, #t=1.25&play plays, #clip=2 shows one clip.

    \b
    Examples:
      elastic-mocap view sample_bvh/walk_6steps.bvh sample_bvh/walk_limp_late.bvh -o walks.html
      elastic-mocap view out/compare/*.bvh -o all.html
    """
    from pipeline.io.load import load_clip
    from pipeline.viz.player.page import check_page_output, write_page
    from pipeline.viz.player.scenes import view_scene

    check_page_output(output, [*clips, config_path])
    for clip in clips:
        if not clip.is_file():
            raise InputError(f"{clip}: no such clip")
    cfg = load_settings(config_path, command="view")
    motions = [load_clip(c, cfg) for c in clips]
    click.echo(str(write_page(output, view_scene(clips, page_options(cfg), motions), [*clips, config_path])))

