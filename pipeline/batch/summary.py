"""Batch stage, the summary: one row per clip in ``OUT_DIR/summary.json`` and ``summary.csv``, and the text table.

:class:`BatchResult` is what :func:`pipeline.batch.run_batch` returns: the rows in job order, the counts per
status, the executor and the wall time. :func:`write_summary` writes both files atomically (the JSON with every
field of every row, the CSV with :data:`CSV_COLUMNS`); :func:`format_table` is the table the command prints.

A verdict per clip (issue 26): ``status`` is ``done``, ``done-with-warnings`` (every warning its job raised is in
``warnings``), ``skipped`` or ``failed`` (``reason`` says why), or ``pending`` for a clip an interrupt left
undone. A clip is *clean* (:func:`is_clean`) when it is ``done`` with no warning; ``batch --strict`` fails on any
other. ``reused`` marks a row carried over whole from the previous run (its outputs unchanged). Each CSV column
has one format whatever the run: numbers as ``%.6g``, ``warnings`` joined by `` | ``, ``reused`` ``yes`` / ``no``.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline import __version__
from pipeline.io.atomic import write_bytes_atomic

SUMMARY_JSON = "summary.json"
SUMMARY_CSV = "summary.csv"

CSV_COLUMNS = (
    "clip", "output", "status", "reason", "warnings", "mode", "frames_in", "frames_out", "landmarks_reference",
    "landmarks_clip", "landmarks_matched", "events_reference", "events_clip", "events_matched", "events_unmatched",
    "energy_total", "energy_data", "energy_landmark", "residual_max_ms", "jerk_ratio", "sliding_ratio",
    "seconds", "reused",
)

#: The statuses of a clip whose outputs were written.
DONE = ("done", "done-with-warnings")
WARNING_SEPARATOR = " | "


def is_clean(row: dict[str, Any]) -> bool:
    """Whether a clip's verdict is clean: done, and its job raised no warning."""
    return row.get("status") == "done" and not row.get("warnings")


@dataclass
class BatchResult:
    """Rows in job order (one per clip), where the summary went, and whether the run was interrupted."""

    rows: list[dict[str, Any]]
    out_dir: Path
    interrupted: bool = False
    executor: str = "serial"
    workers: int = 1
    wall_s: float = 0.0

    def counts(self) -> dict[str, int]:
        """How many clips ended with each status."""
        out: dict[str, int] = {}
        for r in self.rows:
            out[r["status"]] = out.get(r["status"], 0) + 1
        return out

    @property
    def failed(self) -> bool:
        """Whether any clip failed (the command then exits with 1)."""
        return any(r["status"] == "failed" for r in self.rows)

    def not_clean(self) -> list[dict[str, Any]]:
        """The rows whose verdict is not clean (:func:`is_clean`): what ``--strict`` fails on."""
        return [r for r in self.rows if not is_clean(r)]


def _csv_value(row: dict[str, Any], col: str) -> Any:
    if col == "warnings":
        return WARNING_SEPARATOR.join(row.get("warnings") or [])
    if col == "reused":
        return "yes" if row.get("reused") else "no"
    if col.startswith("energy_"):
        v = (row.get("energy") or {}).get(col[7:])
    else:
        v = row.get(col)
    if v is None:
        return ""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


def _events_cell(r: dict[str, Any]) -> str:
    """The table's events column, one format for every row and run: the clip's and the reference's counts and
    the pairs the match used, ``clip/reference mK`` (the matched events where the correspondence ran, else the
    knee crossings found and the landmarks used)."""
    if r.get("events_matched") is not None:
        return f"{r.get('events_clip')}/{r.get('events_reference')} m{r['events_matched']}"
    if r.get("landmarks_clip") is not None:
        return f"{r.get('landmarks_clip')}/{r.get('landmarks_reference')} m{r.get('landmarks_matched') or 0}"
    return ""


def _why(r: dict[str, Any]) -> str:
    """The table's last column: why a clip failed or was skipped, else its warnings first (the first one, and how
    many more: what needs a look), then the reason."""
    ws = r.get("warnings") or []
    parts = [f"warning: {ws[0]}" + (f" (+{len(ws) - 1} more)" if len(ws) > 1 else "")] if ws else []
    if r.get("reason"):
        parts.insert(0 if r.get("status") in ("failed", "skipped") else len(parts), r["reason"])
    return "; ".join(parts)


def write_summary(result: BatchResult) -> None:
    """``summary.json`` (every row, with the counts) and ``summary.csv`` (:data:`CSV_COLUMNS`), atomically."""
    doc = {"elastic_mocap": __version__, "counts": result.counts(), "interrupted": result.interrupted,
           "executor": result.executor, "workers": result.workers, "wall_s": result.wall_s,
           "clips": result.rows}
    write_bytes_atomic(result.out_dir / SUMMARY_JSON, (json.dumps(doc, indent=1, sort_keys=True) + "\n").encode())
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in result.rows:
        w.writerow([_csv_value(r, c) for c in CSV_COLUMNS])
    write_bytes_atomic(result.out_dir / SUMMARY_CSV, buf.getvalue().encode())


TABLE_WIDTH = 100  # the printed table's width (issue 26); summary.csv keeps every name and reason whole


def fit_middle(text: str, width: int) -> str:
    """``text`` shortened in the middle to ``width`` characters (a clip's name keeps its folder and its end)."""
    if len(text) <= width:
        return text
    head = (width - 3) // 2
    return text[:head] + "..." + text[len(text) - (width - 3 - head):]


def format_table(result: BatchResult, max_rows: int = 40, *, only_not_clean: bool = False) -> str:
    """A text table of at most :data:`TABLE_WIDTH` columns: one line per clip (the first ``max_rows``; with
    ``only_not_clean`` only the clips whose verdict is not clean, what ``-q`` still prints), the reason and the
    warnings indented on the next line, then the counts."""
    rows = result.not_clean() if only_not_clean else result.rows
    lines = [f"{'clip':<36} {'status':<18} {'frames':>11} {'events':>9} {'res ms':>7} {'s':>6}"]
    for r in rows[:max_rows]:
        frames = f"{r.get('frames_in', '')}->{r.get('frames_out', '')}" if r.get("frames_out") is not None else ""
        res = "" if r.get("residual_max_ms") is None else f"{r['residual_max_ms']:.2f}"
        sec = "reused" if r.get("reused") else ("" if r.get("seconds") is None else f"{r['seconds']:.2f}")
        lines.append(f"{fit_middle(r['clip'], 36):<36} {r['status']:<18} {frames:>11} {_events_cell(r):>9} {res:>7} "
                     f"{sec:>6}")
        why = _why(r)
        if why:
            lines.append("    " + (why if len(why) <= TABLE_WIDTH - 4 else why[:TABLE_WIDTH - 7] + "..."))
    if len(rows) > max_rows:
        lines.append(f"... {len(rows) - max_rows} more in summary.csv")
    reused = sum(bool(r.get("reused")) for r in result.rows)
    lines.append(", ".join(f"{k} {v}" for k, v in sorted(result.counts().items()))
                 + (f" ({reused} reused)" if reused else "") + f"  ({result.wall_s:.1f} s)")
    return "\n".join(lines)
