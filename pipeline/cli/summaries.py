"""Two commands' longer ends: ``retime CLIP --beats/--bpm`` (the job, its extra files, its summary) and what a
``blend`` prints after its files (issues #26, #28); kept beside :mod:`pipeline.cli.main` to keep it short."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli.common import usd_format_of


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
        from pipeline.viz.player.scenes import beats_page_bytes

        extra.append((view_page, beats_page_bytes(clip, res, cfg)))
    for p in write_outputs(res, output, usd_path=usd_path, warp_path=warp_out, inputs=inputs, extra=extra):
        click.echo(str(p))
    r = res.record
    off = max(abs(x) for x in r["landed_frames_off"])
    click.echo(f"{len(r['beats_s'])} steps on {'the beats' if bpm is None else f'{bpm:g} bpm'}, worst "
               f"{off:.2f} frames off; output {r['output_start_s']:.3f} s onwards, {r['frames_out']} frames",
               err=True)
    q = r["motion_quality"]
    click.echo(f"warp speed {r['speed']['min']:.2f}-{r['speed']['max']:.2f}x; motion: joints' jerk "
               f"{q['jerk_ratio']:.2f}x the input's; speed ratio changes up to {q['speed_rate_max_per_s']:.2f}/s",
               err=True)


def blend_summary(r: dict, out) -> None:
    """What a blend did, as retime says it (issue #26): landmarks, span, duration, feet and smoothness."""
    lm = r.get("landmarks") or {}
    if lm.get("select") == "matched":
        click.echo(f"events: {lm['found'][0]} in A, {lm['found'][1]} in B, {lm.get('matched', 0)} matched",
                   err=True)
    span = (r.get("matched_span") or {}).get("span")
    if span:
        click.echo(f"matched span ({r['matched_span']['ends']} ends): A frames {span['a_frames'][0]}-"
                   f"{span['a_frames'][1]}, B frames {span['b_frames'][0]}-{span['b_frames'][1]}", err=True)
    duration_s = (out.n_frames - 1) * out.frame_time_s
    click.echo(f"{r['method']} at tau {r['tau']:g}: {out.n_frames} frames, {duration_s:.3f} s", err=True)
    q, sl = r.get("motion_quality") or {}, r.get("sliding") or {}
    if q and sl.get("ratio") is not None:
        click.echo(f"feet: planted sliding {sl['ratio']:.2f}x the worse input's; motion: joints' jerk "
                   f"{q['jerk_ratio']:.2f}x the jerkier input's at the blend's tempo", err=True)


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
