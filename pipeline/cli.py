"""The ``elastic-mocap`` command line: thin click commands over the Python API.

Exit codes: 0 success, 1 a user error (one-line message on stderr, no traceback), 2 a usage error (click's own).
Set ``ELASTIC_MOCAP_DEBUG=1`` to see the traceback of a user error.
"""

from __future__ import annotations

import functools
import json
import os
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from pipeline import __version__

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 110}


class UserFacingError(click.ClickException):
    exit_code = 1

    def show(self, file: Any = None) -> None:
        click.echo(f"error: {self.message}", err=True)


def user_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn the errors a user can cause (bad files, bad config, bad data) into exit code 1 and one line."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("default")
                warnings.showwarning = _show_warning
                return fn(*args, **kwargs)
        except (ValueError, OSError, KeyError) as exc:
            if os.environ.get("ELASTIC_MOCAP_DEBUG"):
                raise
            msg = str(exc) if not isinstance(exc, KeyError) else str(exc.args[0])
            if isinstance(exc, OSError) and exc.filename and str(exc.filename) not in msg:
                msg = f"{exc.filename}: {exc.strerror or msg}"
            raise UserFacingError(msg.splitlines()[0] if msg else type(exc).__name__) from None

    return wrapper


def _show_warning(message: Any, category: Any, filename: str, lineno: int, file: Any = None, line: Any = None):
    click.echo(f"warning: {message}", err=True)


def _config_option(fn: Callable[..., Any]) -> Callable[..., Any]:
    return click.option(
        "--config", "config_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
        help="YAML config (see configs/default.yaml); defaults apply to every key it leaves out.",
    )(fn)


def _load(config_path: Path | None, overrides: dict[str, Any] | None = None):
    from pipeline.config import load_config

    return load_config(config_path, overrides)


@click.group(context_settings=CONTEXT)
@click.version_option(__version__, prog_name="elastic-mocap")
def main() -> None:
    """Landmark-guided elastic retiming and blending of motion capture (BVH in, BVH and USD out).

    \b
    Examples:
      elastic-mocap inspect sample_bvh/walk_4steps.bvh
      elastic-mocap retime --reference A.bvh B.bvh -o B_on_A.bvh --usd B_on_A.usda
      elastic-mocap blend A.bvh B.bvh --tau 0.5 -o mid.bvh
      elastic-mocap compare A.bvh B.bvh -o out/compare
    """


@main.command(context_settings=CONTEXT)
@click.argument("clips", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object per clip instead of a table.")
@_config_option
@user_errors
def inspect(clips: tuple[Path, ...], as_json: bool, config_path: Path | None) -> None:
    """Describe BVH clips: joints, channel orders, frames, fps, duration, unit guess, travel, warnings.

    \b
    Examples:
      elastic-mocap inspect walk.bvh
      elastic-mocap inspect --json sample_bvh/*.bvh
    """
    from pipeline.clipinfo import clip_info, format_clip_info

    cfg = _load(config_path)
    for path in clips:
        info = clip_info(path, cfg)
        if as_json:
            click.echo(json.dumps(info, sort_keys=True))
        else:
            click.echo(format_clip_info(info))


@main.command(context_settings=CONTEXT)
@click.argument("out", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--steps", default=4, show_default=True, help="Number of steps (>= 2), left foot first.")
@click.option("--cadence", default=110.0, show_default=True, help="Steps per minute.")
@click.option("--stride", default=130.0, show_default=True, help="Stride length in cm (one gait cycle = two steps).")
@click.option("--arm-swing", default=20.0, show_default=True, help="Peak arm swing, degrees.")
@click.option("--limp", default=0.0, show_default=True, help="0..1: asymmetric stance/swing on --limp-side.")
@click.option("--limp-side", type=click.Choice(["left", "right"]), default="left", show_default=True)
@click.option("--obstacle-step", type=int, default=None, help="High knee lift at step K (0-based).")
@click.option("--turn", default=0.0, show_default=True, help="Heading change per step, degrees (positive: left).")
@click.option("--heading", default=0.0, show_default=True, help="Initial world heading, degrees.")
@click.option("--start-frames", default=30, show_default=True, help="Standing frames before the walk.")
@click.option("--stop-frames", default=30, show_default=True, help="Standing frames after the walk.")
@click.option("--scale", default=1.0, show_default=True, help="Skeleton and stride scale.")
@click.option("--tpose", is_flag=True, help="Add a leading T-pose frame.")
@click.option("--jitter", default=0.0, show_default=True, help="Upper-body noise standard deviation, degrees.")
@click.option("--gimbal-joint", default=None, help="Hold this upper-body joint near gimbal lock.")
@click.option("--fps", default=120.0, show_default=True, help="Frame rate.")
@click.option("--seed", default=0, show_default=True, help="Random seed (jitter).")
@click.option("--precision", default=4, show_default=True, help="Decimals written to the BVH.")
@click.option("--samples", "samples_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Write the committed sample set (sample_bvh/) into this folder instead.")
@user_errors
def synth(out: Path | None, samples_dir: Path | None, precision: int, **kw: Any) -> None:
    """Generate a synthetic walk with its ground truth (knee crossings, foot contacts) in OUT.json.

    \b
    Examples:
      elastic-mocap synth walk.bvh --steps 6 --fps 60
      elastic-mocap synth limp.bvh --limp 0.4 --limp-side right --turn 10
      elastic-mocap synth --samples sample_bvh
    """
    from pipeline.synth import GaitParams, generate, write_clip

    if samples_dir is not None:
        from pipeline.synth_samples import write_samples

        for p in write_samples(samples_dir):
            click.echo(str(p))
        return
    if out is None:
        raise click.UsageError("give OUT (a .bvh path) or --samples DIR")
    params = GaitParams(
        n_steps=kw["steps"], cadence=kw["cadence"], stride_length=kw["stride"], arm_swing=kw["arm_swing"],
        limp=kw["limp"], limp_side=kw["limp_side"], obstacle_step=kw["obstacle_step"],
        turn_rate_deg_per_step=kw["turn"], heading_deg=kw["heading"], start_frames=kw["start_frames"],
        stop_frames=kw["stop_frames"], scale=kw["scale"], tpose_frame=kw["tpose"], jitter_deg=kw["jitter"],
        gimbal_joint=kw["gimbal_joint"], fps=kw["fps"], seed=kw["seed"],
    )
    motion, truth = generate(params)
    bvh_path, json_path = write_clip(out, motion, truth, precision=precision)
    click.echo(f"wrote {bvh_path} ({motion.n_frames} frames at {motion.fps:g} fps) and {json_path}")


@main.command(context_settings=CONTEXT)
@click.option("-o", "--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=Path("out/figures"),
              show_default=True, help="Folder for the PNG figures.")
@click.option("--resolution", type=click.Choice(["low", "full"]), default="full", show_default=True,
              help="Sampling of the curves: low is quick, full is what the paper shows.")
@user_errors
def curves(out_dir: Path, resolution: str) -> None:
    """Reproduce the paper's 2-D experiments (open plane curves, closed hand outlines) as figures.

    \b
    Fig. 6.1-6.3: two open curves matched without and with three landmark choices;
    Fig. 6.7: two hand outlines interpolated without landmarks, with fingertip landmarks, and badly.
    \b
    Examples:
      elastic-mocap curves -o out/figures
      elastic-mocap curves --resolution low
    """
    from pipeline.curves2d import make_figures

    for p in make_figures(out_dir, resolution=resolution):
        click.echo(str(p))


def run_cli() -> None:  # pragma: no cover - console entry for `python -m pipeline.cli`
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    run_cli()
