"""Commands' longer ends: ``retime CLIP --beats/--bpm`` (the job, its extra files, its summary) and what a
``retime`` and a ``blend`` print after their files, read off the job's :class:`~pipeline.jobs.results.JobSummary`
(issues #26, #27, #28); kept beside :mod:`pipeline.cli.main` to keep it short."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import click

from pipeline.cli.common import page_options, usd_format_of

if TYPE_CHECKING:
    from pipeline.jobs.results import JobOutput


def retime_to_times(clip: Path, cfg, beats_file: Path | None, bpm: float | None, offset_s: float | None,
                     output: Path, usd_out: Path | None, usd_path: Path | None, warp_out: Path | None,
                     contacts_mode: str, plot: Path | None, view_page: Path | None, inputs: list[Path]) -> None:
    """``retime CLIP --beats FILE`` / ``--bpm N``: the job, its extra files and its summary."""
    from pipeline.jobs.beats import read_beats, retime_to_times_job
    from pipeline.jobs.retime_blend import write_outputs

    beats = read_beats(beats_file) if beats_file is not None else None
    res = retime_to_times_job(clip, cfg, beats_s=beats, bpm=bpm, offset_s=offset_s, usd=usd_out is not None or None,
                              usd_format=usd_format_of(usd_out), contacts=contacts_mode)
    extra = []
    if plot is not None:
        from pipeline.viz.retime_warp import beats_result_png

        extra.append((plot, beats_result_png(res)))
    if view_page is not None:
        from pipeline.io.load import load_clip
        from pipeline.viz.player.scenes import beats_page_bytes

        extra.append((view_page, beats_page_bytes(load_clip(clip, cfg), res, page_options(cfg))))
    for p in write_outputs(res, output, usd_path=usd_path, warp_path=warp_out, inputs=inputs, extra=extra):
        click.echo(str(p))
    s = res.summary
    assert s is not None and s.beats is not None and s.speed is not None and s.quality is not None
    click.echo(f"{s.beats.n_beats} steps on {'the beats' if bpm is None else f'{bpm:g} bpm'}, worst "
               f"{s.beats.worst_frames_off:.2f} frames off; output {s.beats.output_start_s:.3f} s onwards, "
               f"{s.frames_out} frames", err=True)
    click.echo(f"warp speed {s.speed.min:.2f}-{s.speed.max:.2f}x; motion: joints' jerk "
               f"{s.quality.jerk_ratio:.2f}x the input's; speed ratio changes up to "
               f"{s.quality.speed_rate_max_per_s:.2f}/s", err=True)


def retime_summary(res: JobOutput) -> None:
    """What a retime onto a reference did (issue #26): its landmarks, rigs, matched span, speed and smoothness."""
    s, sp = res.summary, res.span
    assert s is not None and sp is not None and s.speed is not None and s.quality is not None
    if s.residual_ms:
        click.echo(f"{len(s.residual_ms)} landmarks matched, worst residual {s.worst_residual_ms:.2f} ms", err=True)
    if s.events is not None:
        click.echo(f"events: {s.events.found[0]} in the reference, {s.events.found[1]} in the clip, "
                   f"{s.events.matched} matched, {sum(s.events.unmatched)} unmatched", err=True)
    if s.across_landmarks:
        click.echo(f"across skeletons: matched on {len(s.across_landmarks)} body landmarks both rigs have "
                   f"({', '.join(s.across_landmarks)}); B keeps its rig", err=True)
    click.echo(f"matched span ({s.ends} ends): reference {sp.a_s[0]:.3f}-{sp.a_s[1]:.3f} s "
               f"(frames {sp.a_frames[0]}-{sp.a_frames[1]}), clip {sp.b_s[0]:.3f}-{sp.b_s[1]:.3f} s "
               f"(frames {sp.b_frames[0]}-{sp.b_frames[1]})", err=True)
    click.echo(f"warp speed {s.speed.min:.2f}-{s.speed.max:.2f}x", err=True)
    q = s.quality
    click.echo(f"motion: joints' jerk {q.jerk_ratio:.2f}x the input's, acceleration {q.accel_ratio:.2f}x "
               f"(scaled by the mean speed ratio {q.mean_speed_ratio:.2f}); speed ratio changes up to "
               f"{q.speed_rate_max_per_s:.2f}/s", err=True)


def blend_summary(res: JobOutput) -> None:
    """What a blend did, as retime says it (issue #26): landmarks, span, duration, feet and smoothness."""
    s, out = res.summary, res.motion
    assert s is not None
    if s.events is not None:
        click.echo(f"events: {s.events.found[0]} in A, {s.events.found[1]} in B, {s.events.matched} matched",
                   err=True)
    if s.blend_span is not None:
        sp = s.blend_span
        click.echo(f"matched span (free ends): A frames {sp.a_frames[0]}-{sp.a_frames[1]}, B frames "
                   f"{sp.b_frames[0]}-{sp.b_frames[1]}", err=True)
    duration_s = (out.n_frames - 1) * out.frame_time_s
    click.echo(f"{s.method} at tau {s.tau:g}: {out.n_frames} frames, {duration_s:.3f} s", err=True)
    if s.quality is not None and s.sliding_ratio is not None:
        click.echo(f"feet: planted sliding {s.sliding_ratio:.2f}x the worse input's; motion: joints' jerk "
                   f"{s.quality.jerk_ratio:.2f}x the jerkier input's at the blend's tempo", err=True)


def fitted_table(text: str, width: int | None = None) -> str:
    """A whitespace-separated table (compare's ``table.txt``: method, tau, then one column per figure) in blocks
    of figure columns that fit ``width`` characters (default the batch table's, issue #26), headers shortened in
    the middle; ``table.txt`` itself keeps every name whole."""
    from pipeline.batch.summary import TABLE_WIDTH, fit_middle

    width = width or TABLE_WIDTH
    lines = [ln.split() for ln in text.splitlines() if ln.strip() and not set(ln.strip()) <= {"-"}]
    head, rows = lines[0], lines[1:]
    cell, label = 11, 25
    per_block = max(1, (width - label) // (cell + 1))
    out: list[str] = []
    for start in range(2, len(head), per_block):
        cols = range(start, min(start + per_block, len(head)))
        top = f"{head[0]:<18} {head[1]:>5} " + " ".join(f"{fit_middle(head[c], cell):>{cell}}" for c in cols)
        out += ([""] if out else []) + [top, "-" * len(top)]
        for r in rows:
            out.append(f"{r[0]:<18} {r[1]:>5} " + " ".join(f"{fit_middle(r[c], cell):>{cell}}" for c in cols))
    return "\n".join(out)
