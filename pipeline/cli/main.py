"""The ``elastic-mocap`` command line: thin click commands over the Python API.

Exit codes: 0 success, 1 a user error (one-line message on stderr, no traceback), 2 a usage error (click's own),
141 when the reader of stdout went away (``| head``; quietly, as other command-line tools do).
Set ``ELASTIC_MOCAP_DEBUG=1`` to see the traceback of a user error. Every writer checks its outputs before any
work (:mod:`pipeline.io.safe_paths`): an output that is an input, or that cannot be written, is a user error.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, Literal

import click

from pipeline import __version__
from pipeline.cli.common import (
    CONTEXT,
    UserFacingError,
    checked_usd_path,
    config_option,
    load_settings,
    page_options,
    progress_printer,
    usd_format_of,
    user_errors,
)
from pipeline.cli.loop import loop
from pipeline.cli.mean import mean
from pipeline.cli.view import view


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
@config_option
@user_errors
def inspect(clips: tuple[Path, ...], as_json: bool, config_path: Path | None) -> None:
    """Describe BVH clips: joints, channel orders, frames, fps, duration, unit guess, travel, warnings.

    \b
    Examples:
      elastic-mocap inspect walk.bvh
      elastic-mocap inspect --json sample_bvh/*.bvh
    """
    from pipeline.jobs.clip_info import clip_info, format_clip_info

    cfg = load_settings(config_path, command="inspect")
    for path in clips:
        info = clip_info(path, cfg)
        if as_json:
            click.echo(json.dumps(info, sort_keys=True))
        else:
            click.echo(format_clip_info(info))


def _steps(text: str, option: str) -> tuple[int, ...]:
    """A comma-separated list of step indices (``"2,5,8"``; empty: none)."""
    try:
        return tuple(int(x) for x in text.replace(" ", "").split(",") if x)
    except ValueError:
        raise click.BadParameter(f"expected step numbers separated by commas, e.g. 2,5,8; got {text!r}",
                                 param_hint=option) from None


@main.command(context_settings=CONTEXT)
@click.argument("out", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--steps", default=4, show_default=True, help="Number of steps (>= 2), left foot first.")
@click.option("--cadence", default=110.0, show_default=True, help="Steps per minute.")
@click.option("--stride", default=130.0, show_default=True, help="Stride length in cm (one gait cycle = two steps).")
@click.option("--arm-swing", default=20.0, show_default=True, help="Peak arm swing, degrees.")
@click.option("--limp", default=0.0, show_default=True, help="0..1: asymmetric stance/swing on --limp-side.")
@click.option("--limp-side", type=click.Choice(["left", "right"]), default="left", show_default=True)
@click.option("--obstacle-step", type=int, default=None, help="High knee lift at step K (0-based).")
@click.option("--obstacle-steps", default="", help="An obstacle course: more obstacle steps, e.g. 2,5,8.")
@click.option("--jump-steps", default="", help="More two-footed jumps, before steps e.g. 2,5,8 (2 apart or more).")
@click.option("--swing-lift", default=8.0, show_default=True, help="Peak lift of an ordinary swing, cm.")
@click.option("--obstacle-lift", default=35.0, show_default=True, help="Peak lift of an obstacle step, cm.")
@click.option("--turn", default=0.0, show_default=True, help="Heading change per step, degrees (positive: left).")
@click.option("--jump-step", type=int, default=None,
              help="A two-footed jump in place before step K (2..steps-2): stop, jump, land, walk on.")
@click.option("--jump-height", default=30.0, show_default=True, help="Peak lift of the jump, cm.")
@click.option("--spot-turn-step", type=int, default=None,
              help="A turn on the spot before step K (2..steps-2): stop, pivot with small shuffles, walk on.")
@click.option("--spot-turn-deg", default=180.0, show_default=True,
              help="The turn on the spot, degrees (positive: left).")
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
@config_option
@user_errors
def synth(out: Path | None, samples_dir: Path | None, precision: int, config_path: Path | None, **kw: Any) -> None:
    """Generate a synthetic walk with its ground truth (knee crossings, foot contacts) in OUT.json.

    \b
    Examples:
      elastic-mocap synth walk.bvh --steps 6 --fps 60
      elastic-mocap synth limp.bvh --limp 0.4 --limp-side right --turn 10
      elastic-mocap synth jump.bvh --steps 6 --jump-step 2 --spot-turn-step 4
      elastic-mocap synth course.bvh --steps 11 --obstacle-steps 2,5 --jump-steps 8
      elastic-mocap synth --samples sample_bvh
      elastic-mocap synth walk.bvh --config configs/default.yaml   # export.precision of the config

    With --config, the config's export.precision sets the decimals unless --precision is given.
    """
    from pipeline.synth.gait import GaitParams, generate, write_clip

    if config_path is not None:
        cfg = load_settings(config_path, command="synth")
        if click.get_current_context().get_parameter_source("precision") is click.core.ParameterSource.DEFAULT:
            precision = cfg.export.precision
    if samples_dir is not None:
        from pipeline.synth.samples import write_samples

        for p in write_samples(samples_dir):
            click.echo(str(p))
        return
    if out is None:
        raise click.UsageError("give OUT (a .bvh path) or --samples DIR")
    from pipeline.io.safe_paths import check_outputs

    check_outputs([(out, (".bvh",), "the BVH output"), (out.with_name(out.name + ".json"), None, "the ground truth")],
                  [config_path])
    params = GaitParams(
        n_steps=kw["steps"], cadence=kw["cadence"], stride_length=kw["stride"], arm_swing=kw["arm_swing"],
        limp=kw["limp"], limp_side=kw["limp_side"], obstacle_step=kw["obstacle_step"],
        turn_rate_deg_per_step=kw["turn"], heading_deg=kw["heading"], start_frames=kw["start_frames"],
        stop_frames=kw["stop_frames"], scale=kw["scale"], tpose_frame=kw["tpose"], jitter_deg=kw["jitter"],
        gimbal_joint=kw["gimbal_joint"], fps=kw["fps"], seed=kw["seed"], jump_step=kw["jump_step"],
        jump_height=kw["jump_height"], spot_turn_step=kw["spot_turn_step"], spot_turn_deg=kw["spot_turn_deg"],
        obstacle_steps=_steps(kw["obstacle_steps"], "--obstacle-steps"),
        jump_steps=_steps(kw["jump_steps"], "--jump-steps"), swing_lift=kw["swing_lift"],
        obstacle_lift=kw["obstacle_lift"],
    )
    motion, truth = generate(params)
    bvh_path, json_path = write_clip(out, motion, truth, precision=precision, inputs=[config_path])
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
    from pipeline.viz.curves2d import check_figure_outputs, make_figures

    check_figure_outputs(out_dir)
    for p in make_figures(out_dir, resolution=resolution):
        click.echo(str(p))


@main.command(context_settings=CONTEXT)
@click.option("--reference", "-r", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Clip A: the timing to follow (any rig: another skeleton is matched on body landmarks).")
@click.option("--beats", "beats_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Instead of a reference: beat times, one per line (seconds) or a CSV with a time_s column; "
                   "B's steps land on them in order.")
@click.option("--bpm", type=float, default=None, help="Instead of a reference: a tempo; B's steps land on its beats.")
@click.option("--offset", "offset_s", type=float, default=None,
              help="With --bpm: the time of the first beat (default: B's lead-in starts at 0 s).")
@click.argument("clip", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Output BVH (a sidecar OUT.bvh.json with the run's metadata is written next to it).")
@click.option("--usd", "usd_out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write USD (UsdSkel) here (.usda text, .usdc/.usd binary).")
@click.option("--warp-out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the A-frame -> B-frame map here (.json or .csv) for audio, props or a DCC time warp.")
@click.option("--start", "start_s", type=float, default=None, help="Crop the output: start, seconds on A's timeline.")
@click.option("--end", "end_s", type=float, default=None, help="Crop the output: end, seconds on A's timeline.")
@click.option("--contacts", "contacts_mode", type=click.Choice(["off", "preserve"]), default="off", show_default=True,
              help="preserve: pin B's planted feet in the retimed output by leg IK (slerped frames can slide).")
@click.option("--view", "view_page", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write an HTML page (.html) that plays A, B and the result with the warp.")
@click.option("--plot", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write a PNG of the warp against the identity and B's speed ratio over time, with the "
                   "match.max_speed_ratio limits.")
@click.option("--uniform", is_flag=True,
              help="A clip without steps (a standing take): retime uniformly instead of refusing "
                   "(match.no_steps: uniform).")
@click.option("-q", "--quiet", is_flag=True, help="No progress messages.")
@config_option
@user_errors
def retime(reference: Path | None, beats_file: Path | None, bpm: float | None, offset_s: float | None, clip: Path,
           output: Path, usd_out: Path | None, warp_out: Path | None,
           start_s: float | None, end_s: float | None, contacts_mode: str, plot: Path | None,
           view_page: Path | None, uniform: bool, quiet: bool, config_path: Path | None) -> None:
    """Retime CLIP (B) so that its steps land where the reference's (A) steps land, at A's frame rate; or, with
    --beats or --bpm, on the given times.

    The output keeps B's skeleton and world placement. Landmarks are the knee crossings (see `landmarks`);
    the warp minimises the landmark-guided elastic energy (DP, then gradient refinement) and is smoothed so that
    its speed changes at most match.max_speed_rate per second. A reference on another rig is matched on the
    body landmarks both rigs have (hips, knees, ankles, toes, wrists, head).

    \b
    Examples:
      elastic-mocap retime --reference walk_a.bvh walk_b.bvh -o b_on_a.bvh
      elastic-mocap retime -r a.bvh b.bvh -o out.bvh --usd out.usda --warp-out warp.csv
      elastic-mocap retime -r a.bvh b.bvh -o out.bvh --start 1.0 --end 4.5 --config configs/retime.yaml
      elastic-mocap retime -r a.bvh b.bvh -o out.bvh --view out.html
      elastic-mocap retime -r a.bvh b.bvh -o out.bvh --plot warp.png
      elastic-mocap retime walk.bvh --bpm 100 -o walk_100bpm.bvh
      elastic-mocap retime walk.bvh --beats beats.csv -o walk_on_beats.bvh --warp-out warp.csv
      elastic-mocap retime -r walk.bvh standing.bvh -o out.bvh --uniform
    """
    from pipeline.io.outputs import output_checks
    from pipeline.io.safe_paths import check_outputs
    from pipeline.jobs.retime_blend import retime_job, write_outputs

    timings = sum(x is not None for x in (reference, beats_file, bpm))
    if timings != 1:
        raise click.UsageError("give the timing once: --reference A, --beats FILE or --bpm N")
    if offset_s is not None and bpm is None:
        raise click.UsageError("--offset goes with --bpm")
    if reference is None and (start_s is not None or end_s is not None):
        raise click.UsageError("--start/--end crop a reference's timeline; with --beats, give only the beats wanted")
    usd_out = checked_usd_path(usd_out)
    cfg = load_settings(config_path, {"match": {"no_steps": "uniform"}} if uniform else None, command="retime")
    usd_path = cfg.export.usd_path(output, usd_out)
    inputs = [reference or beats_file, clip, config_path]
    outs = output_checks(output, usd_path=usd_path, warp_path=warp_out)
    if plot is not None:
        outs.append((plot, (".png",), "--plot"))
    if view_page is not None:
        from pipeline.viz.player.page import PAGE_SUFFIXES

        outs.append((view_page, PAGE_SUFFIXES, "--view"))
    check_outputs(outs, inputs)
    if reference is None:
        from pipeline.cli.summaries import retime_to_times

        retime_to_times(clip, cfg, beats_file, bpm, offset_s, output, usd_out, usd_path, warp_out, contacts_mode,
                        plot, view_page, [x for x in inputs if x is not None])
        return
    res = retime_job(reference, clip, cfg, usd=usd_out is not None or None, start_s=start_s, end_s=end_s,
                     progress=progress_printer(quiet), usd_format=usd_format_of(usd_out), contacts=contacts_mode)
    extra = []  # written with the job's files, all or nothing
    if plot is not None:
        from pipeline.viz.retime_warp import retime_result_png

        extra.append((plot, retime_result_png(res, uses_landmarks=cfg.landmarks.source != "none")))
    if view_page is not None:
        from pipeline.viz.player.scenes import pair_page_bytes

        extra.append((view_page, pair_page_bytes("retime", res, page_options(cfg))))
    for p in write_outputs(res, output, usd_path=usd_path, warp_path=warp_out, inputs=inputs, extra=extra):
        click.echo(str(p))
    from pipeline.cli.summaries import retime_summary

    retime_summary(res)


@main.command(context_settings=CONTEXT)
@click.argument("clip_a", type=click.Path(dir_okay=False, path_type=Path))
@click.argument("clip_b", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--tau", type=click.FloatRange(0, 1), default=None,
              help="Blend weight: 0 gives A, 1 gives B (default: blend.tau of the config, 0.5).")
@click.option("--method", type=click.Choice(["linear", "elastic", "elastic-reparam", "elastic-landmarks"]),
              default=None, help="Blend method (default: blend.method of the config, elastic-landmarks).")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path), help="Output BVH.")
@click.option("--usd", "usd_out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write USD here.")
@click.option("--view", "view_page", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write an HTML page (.html) that plays A, B and the blend with the warp.")
@click.option("-q", "--quiet", is_flag=True, help="No progress messages.")
@config_option
@user_errors
def blend(clip_a: Path, clip_b: Path, tau: float | None, method: str | None, output: Path, usd_out: Path | None,
          view_page: Path | None, quiet: bool, config_path: Path | None) -> None:
    """Blend two clips into a new motion at weight TAU along the elastic geodesic (A's skeleton and rate).

    \b
    Examples:
      elastic-mocap blend walk.bvh tired_walk.bvh --tau 0.5 -o half_tired.bvh
      elastic-mocap blend a.bvh b.bvh --tau 0.3 --method elastic -o out.bvh --usd out.usda
      elastic-mocap blend a.bvh b.bvh --tau 0.5 -o mid.bvh --view mid.html
    """
    from pipeline.io.outputs import output_checks
    from pipeline.io.safe_paths import check_outputs
    from pipeline.jobs.retime_blend import blend_job, write_outputs

    usd_out = checked_usd_path(usd_out)
    cfg = load_settings(config_path, command="blend")
    usd_path = cfg.export.usd_path(output, usd_out)
    inputs = [clip_a, clip_b, config_path]
    outs = output_checks(output, usd_path=usd_path)
    if view_page is not None:
        from pipeline.viz.player.page import PAGE_SUFFIXES

        outs.append((view_page, PAGE_SUFFIXES, "--view"))
    check_outputs(outs, inputs)
    res = blend_job(clip_a, clip_b, cfg, tau=tau, method=method, usd=usd_out is not None or None,
                    progress=progress_printer(quiet), usd_format=usd_format_of(usd_out))
    extra = []  # written with the job's files, all or nothing
    if view_page is not None:
        from pipeline.viz.player.scenes import pair_page_bytes

        extra.append((view_page, pair_page_bytes("blend", res, page_options(cfg))))
    for p in write_outputs(res, output, usd_path=usd_path, inputs=inputs, extra=extra):
        click.echo(str(p))
    if not quiet:  # -q: the files only (a blend has no verdict to keep)
        from pipeline.cli.summaries import blend_summary

        blend_summary(res)


def _tau_list(ctx: click.Context, param: click.Parameter, value: str | None) -> tuple[float, ...] | None:
    """``--tau 0.3,0.6``: distinct weights in [0, 1]."""
    if value is None:
        return None
    out: list[float] = []
    for part in value.split(","):
        try:
            tau = float(part)
        except ValueError:
            raise click.BadParameter(f"{part.strip()!r} is not a number (give e.g. 0.3,0.6)") from None
        if not 0.0 <= tau <= 1.0:
            raise click.BadParameter(f"{tau:g} is not in [0, 1]")
        if tau in out:
            raise click.BadParameter(f"{tau:g} is given twice")
        out.append(tau)
    return tuple(out)


def _method_list(ctx: click.Context, param: click.Parameter, value: str | None) -> tuple[str, ...] | None:
    """``--methods linear,elastic-landmarks``: distinct known method names."""
    from pipeline.blend.curves import METHODS

    if value is None:
        return None
    out: list[str] = []
    for part in value.split(","):
        name = part.strip()
        if name not in METHODS:
            raise click.BadParameter(f"unknown method {name!r} (choose from {', '.join(METHODS)})")
        if name in out:
            raise click.BadParameter(f"{name} is given twice")
        out.append(name)
    return tuple(out)


@main.command(context_settings=CONTEXT)
@click.argument("clip_a", type=click.Path(dir_okay=False, path_type=Path))
@click.argument("clip_b", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder for the outputs, metrics.json, table.txt and figures.")
@click.option("--tau", "taus", callback=_tau_list, default=None, metavar="T1,T2,...",
              help="Blend weights to write, comma-separated, each in [0, 1] (default 0.25,0.5,0.75; 0 and 1 are "
                   "always run as checks).")
@click.option("--methods", callback=_method_list, default=None, metavar="M1,M2,...",
              help="Methods to run, comma-separated (default: all four: linear, elastic, elastic-reparam, "
                   "elastic-landmarks).")
@click.option("--no-figures", is_flag=True, help="Skip the figures.")
@click.option("-q", "--quiet", is_flag=True, help="No progress messages.")
@config_option
@user_errors
def compare(clip_a: Path, clip_b: Path, out_dir: Path, taus: tuple[float, ...] | None,
            methods: tuple[str, ...] | None, no_figures: bool, quiet: bool, config_path: Path | None) -> None:
    """Run the paper's four methods (linear, elastic, elastic-reparam, elastic-landmarks) at tau 0.25/0.5/0.75.

    Writes <method>_tau<tau>.bvh/.usda/.bvh.json, metrics.json (foot sliding, steps, hop, lean, drift,
    landmark residuals), table.txt and figures (warp, stick-figure strips, foot trajectories, metrics).
    --tau and --methods choose what runs. On a terminal a progress bar shows the steps done, the current step
    and the time left.

    \b
    Examples:
      elastic-mocap compare sample_bvh/walk_6steps.bvh sample_bvh/walk_limp_left.bvh -o out/compare
      elastic-mocap compare a.bvh b.bvh -o out/cmp --tau 0.3,0.6 --methods linear,elastic-landmarks
    """
    from pipeline.cli.progress import progress_bar
    from pipeline.jobs.compare import METHODS, TAUS, compare_job, compare_steps

    taus = taus or TAUS
    methods = methods or METHODS
    cfg = load_settings(config_path, command="compare")
    with progress_bar(compare_steps(taus, methods, not no_figures), "compare") as bar:
        say = None if quiet else (lambda msg: bar.message(f"[elastic-mocap] {msg}", msg))
        paths = compare_job(clip_a, clip_b, out_dir, cfg, progress=say, figures=not no_figures,
                            inputs=[config_path], taus=taus, methods=methods, step=None if quiet else bar.update)
    from pipeline.cli.summaries import fitted_table

    click.echo(fitted_table((out_dir / "table.txt").read_text()))
    click.echo(f"{len(paths)} files in {out_dir}")


@main.command("run", context_settings=CONTEXT)
@click.argument("config_file", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("-q", "--quiet", is_flag=True, help="No progress messages.")
@config_option
@user_errors
def run_cmd(config_file: Path | None, quiet: bool, config_path: Path | None) -> None:
    """Run the job a config file describes (its `job` section: kind, reference, clip, output).

    The config is CONFIG_FILE or --config (the same thing, as the other commands spell it; give one).
    Relative paths in the `job` section are relative to the config file.

    \b
    Examples:
      elastic-mocap run configs/retime.yaml
      elastic-mocap run --config configs/blend.yaml
    """
    from pipeline.run_config import run_config

    if (config_file is None) == (config_path is None):
        raise click.UsageError("give the job's config once: CONFIG_FILE or --config FILE")
    job_file = config_file or config_path
    assert job_file is not None  # one of the two, checked above
    for p in run_config(job_file, progress=progress_printer(quiet)):
        click.echo(str(p))


@main.command(context_settings=CONTEXT)
@click.argument("clip", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the contact intervals per foot as JSON.")
@click.option("--plot", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write a PNG of both feet's height and speed with the intervals.")
@config_option
@user_errors
def contacts(clip: Path, as_json: bool, plot: Path | None, config_path: Path | None) -> None:
    """Find when each foot of CLIP is planted (height above the clip's ground and horizontal speed).

    \b
    Examples:
      elastic-mocap contacts walk.bvh
      elastic-mocap contacts walk.bvh --json --plot walk_contacts.png
    """
    from pipeline.contacts.detect import detect_contacts
    from pipeline.io.load import load_clip
    from pipeline.io.safe_paths import check_outputs
    from pipeline.jobs.options import stage_options
    from pipeline.jobs.validate import check_frame_time, check_values

    cfg = load_settings(config_path, command="contacts")
    if plot is not None:
        check_outputs([(plot, (".png",), "--plot")], [clip, config_path])
    motion = load_clip(clip, cfg)
    check_frame_time(motion)
    check_values(motion)
    options = stage_options(cfg)
    res = detect_contacts(motion, options.up_axis, options.contacts)
    if plot is not None:
        from pipeline.viz.contacts import plot_contacts

        plot_contacts(res, plot, title=f"contacts of {clip.name}")
    summary = res.summary()
    if as_json:
        click.echo(json.dumps(summary, sort_keys=True))
        return
    for side, foot in summary["feet"].items():
        click.echo(f"{clip}: {side} foot planted {foot['planted_fraction']:.0%} of the clip, "
                   f"{len(foot['intervals_frame'])} interval(s)")
        for (a, b), (ta, tb) in zip(foot["intervals_frame"], foot["intervals_s"], strict=True):
            click.echo(f"  frames {a:6d}-{b:6d}   {ta:8.3f}-{tb:8.3f} s")
    if plot is not None:
        click.echo(f"plot: {plot}")


@main.command(context_settings=CONTEXT)
@click.argument("clip", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the result (events, rejected events) as JSON.")
@click.option("--plot", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write a PNG of the knee signal, the speed gate and the events.")
@click.option("--manual", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Read landmarks from this YAML/JSON file instead of detecting knee crossings.")
@config_option
@user_errors
def landmarks(clip: Path, as_json: bool, plot: Path | None, manual: Path | None, config_path: Path | None) -> None:
    """Find the knee crossings of CLIP (left knee passing the right going forward, gated: in a swing of the left
    leg, not in a fast turn): the paper's landmarks, and every event of the clip (knee crossings of both sides,
    clearances: obstacle steps and jumps, turns, starts, stops).

    \b
    Examples:
      elastic-mocap landmarks walk.bvh
      elastic-mocap landmarks walk.bvh --json --plot walk_landmarks.png
    """
    from pipeline.io.load import load_clip
    from pipeline.jobs.options import clip_events, stage_options
    from pipeline.jobs.validate import check_frame_time, check_values
    from pipeline.landmarks.manual import landmarks_for
    from pipeline.viz.events import plot_events
    from pipeline.viz.knee_crossings import plot_landmarks

    cfg = load_settings(config_path, command="landmarks")
    if plot is not None:
        from pipeline.io.safe_paths import check_outputs

        check_outputs([(plot, (".png",), "--plot")], [clip, manual, config_path])
    motion = load_clip(clip, cfg)
    check_frame_time(motion)  # the checks retime makes of the values (issue 26: 1e300 degrees got through)
    check_values(motion)
    stages = stage_options(cfg)
    options = stages.landmarks
    events = clip_events(motion, stages) if manual is None else None
    res = events.knees if events is not None else landmarks_for(motion, options, manual)  # the gated crossings
    if plot is not None:
        if events is not None:
            plot_events(events, plot)
        else:
            plot_landmarks(res, plot)
    if as_json:
        out = res.to_dict()
        if events is not None:
            out["events"] = events.to_dict()
        click.echo(json.dumps(out, sort_keys=True))
        return
    click.echo(f"{clip}: {res.n_events} landmark(s) ({res.method}), knees {', '.join(res.knees) or '-'}")
    for fr, ts in zip(res.events_frame, res.events_s, strict=True):
        click.echo(f"  frame {fr:9.3f}   {ts:8.3f} s")
    for r in res.rejected:
        click.echo(f"  rejected at frame {r.frame:.2f} ({r.time_s:.3f} s): {r.reason}")
    if events is not None:
        click.echo("events: " + ", ".join(f"{v} {k}" for k, v in events.counts().items()))
        for e in events.events:
            feats = " ".join(f"{k} {v:.3g}" for k, v in e.features.items())
            click.echo(f"  {e.kind:9s} {e.side or '-':5s} frame {e.frame:9.3f}   {e.time_s:8.3f} s   {feats}")
    if plot is not None:
        click.echo(f"plot: {plot}")


@main.command(context_settings=CONTEXT)
@click.option("--reference", "-r", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Clip A: every clip is retimed onto its timing (left out of IN_DIR's jobs if inside).")
@click.argument("in_dir", type=click.Path(file_okay=False, path_type=Path))
@click.argument("out_dir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--manifest", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="CSV or YAML of jobs (clip, optional output and reference) instead of every *.bvh in IN_DIR.")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Local worker processes (default: the number of cores).")
@click.option("--serial", is_flag=True, help="Run the clips one by one in this process.")
@click.option("--scheduler", default=None, help="Address of a running Dask scheduler (tcp://host:8786).")
@click.option("--dask-local", type=click.IntRange(min=1), default=None,
              help="Start a Dask LocalCluster with this many single-threaded worker processes.")
@click.option("--force", is_flag=True, help="Redo every clip, even those unchanged since the last run.")
@click.option("--partial", is_flag=True,
              help="Clips whose knee-crossing count differs: retime up to the last common landmark (free end).")
@click.option("--crop-to-landmarks", is_flag=True,
              help="Clips whose knee-crossing count differs: crop both to their first..last common landmark.")
@click.option("-q", "--quiet", is_flag=True,
              help="No progress lines; the table lists only the clips whose verdict is not clean.")
@click.option("--strict", is_flag=True,
              help="Exit 1 unless every clip is clean (done, no warning): for CI over clip libraries.")
@config_option
@user_errors
def batch(reference: Path, in_dir: Path, out_dir: Path, manifest: Path | None, workers: int | None, serial: bool,
          scheduler: str | None, dask_local: int | None, force: bool, partial: bool, crop_to_landmarks: bool,
          quiet: bool, strict: bool, config_path: Path | None) -> None:
    """Retime every clip of IN_DIR (recursive *.bvh) onto the reference, mirroring the tree into OUT_DIR.

    Each clip gives OUT_DIR/<rel>.bvh and .bvh.json (and .usda with export.usd). A clip whose knee-crossing count
    differs from the reference's is retimed over its common part (landmarks.select: matched, the default); with
    first:K it is skipped unless --partial or --crop-to-landmarks. A rerun skips unchanged
    clips (state in OUT_DIR/.elastic-mocap-batch.json) and keeps their rows (reused: yes); OUT_DIR/summary.json
    and summary.csv list every clip with its verdict: done, done-with-warnings (every warning its job raised),
    skipped or failed, and the reason. Exit code 1 if any clip failed (with --strict: if any is not clean), 130 if
    interrupted (finished clips are kept; rerun to complete). On a terminal a
    progress bar shows the clips done, the current clip and the time left; elsewhere one line per clip.

    Inputs are never written: OUT_DIR may not be IN_DIR, and a batch whose outputs would land on a clip, the
    reference or the manifest is refused before any clip runs (exit 1). OUT_DIR may lie inside IN_DIR: its files
    are never scanned as inputs.

    \b
    Examples:
      elastic-mocap batch --reference ref.bvh clips/ out/retimed
      elastic-mocap batch -r ref.bvh clips/ out/retimed --workers 2 --partial
      elastic-mocap batch -r ref.bvh clips/ out/retimed --dask-local 4
      elastic-mocap batch -r ref.bvh clips/ out/retimed --scheduler tcp://10.0.0.5:8786 --config studio.yaml
      elastic-mocap batch -r ref.bvh clips/ out/retimed --manifest jobs.csv --force
    """
    from pipeline.batch import BatchInterrupted, format_table, run_batch

    if sum([serial, workers is not None, scheduler is not None, dask_local is not None]) > 1:
        raise click.UsageError("give at most one of --serial, --workers, --scheduler and --dask-local")
    if partial and crop_to_landmarks:
        raise click.UsageError("give at most one of --partial and --crop-to-landmarks")
    executor = "serial" if serial else ("dask" if scheduler or dask_local else "pool")
    mode: Literal["skip", "partial", "crop"] = "partial" if partial else ("crop" if crop_to_landmarks else "skip")
    cfg = load_settings(config_path, command="batch")

    from pipeline.cli.progress import progress_bar

    try:
        with progress_bar(None, "batch") as bar:  # the clip count is known once the jobs are listed

            def progress(i: int, n: int, row: dict[str, Any]) -> None:
                status = "unchanged" if row.get("reused") else row["status"]
                sec = f" {row['seconds']:.2f} s" if row.get("seconds") and not row.get("reused") else ""
                why = f" ({row['reason']})" if row["status"] in ("skipped", "failed") and row.get("reason") else ""
                if row.get("warnings"):
                    why += f" ({len(row['warnings'])} warning(s): {row['warnings'][0]})"
                bar.update(f"{row['clip']} {status}", line=f"[{i}/{n}] {row['clip']} {status}{sec}{why}", total=n)

            res = run_batch(reference, in_dir, out_dir, cfg, manifest=manifest, executor=executor, workers=workers,
                            scheduler=scheduler, dask_local=dask_local, force=force, mode=mode,
                            progress=None if quiet else progress)
    except BatchInterrupted as exc:
        click.echo(f"interrupted: {exc.result.counts()}; state saved in {out_dir}, rerun to finish", err=True)
        sys.exit(130)
    if not quiet or res.not_clean():  # -q silences progress, never a verdict that is not clean
        click.echo(format_table(res, only_not_clean=quiet))
    click.echo(f"summary: {out_dir / 'summary.csv'}")
    if res.failed:
        raise UserFacingError(f"{res.counts().get('failed', 0)} clip(s) failed (see {out_dir / 'summary.csv'})")
    if strict and res.not_clean():
        raise UserFacingError(f"--strict: {len(res.not_clean())} clip(s) not clean (see {out_dir / 'summary.csv'})")


# Commands that live in modules of their own (``pipeline/cli/*.py``), registered here.
for _command in (loop, mean, view):
    main.add_command(_command)


def run_cli() -> None:  # pragma: no cover - console entry for `python -m pipeline.cli`
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    run_cli()
