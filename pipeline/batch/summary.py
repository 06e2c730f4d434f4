"""Batch stage, the summary: one row per clip in ``OUT_DIR/summary.json`` and ``summary.csv``, and the text table.

:class:`BatchResult` is what :func:`pipeline.batch.run_batch` returns: the rows in job order, the counts per
status, the executor and the wall time. :func:`write_summary` writes both files atomically (the JSON with every
field of every row, the CSV with :data:`CSV_COLUMNS`); :func:`format_table` is the table the command prints.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline import __version__
from pipeline.atomic import write_bytes_atomic

SUMMARY_JSON = "summary.json"
SUMMARY_CSV = "summary.csv"

CSV_COLUMNS = (
    "clip", "output", "status", "reason", "mode", "frames_in", "frames_out", "landmarks_reference",
    "landmarks_clip", "landmarks_matched", "events_reference", "events_clip", "events_matched", "events_unmatched",
    "energy_total", "energy_data", "energy_landmark", "residual_max_ms",
    "seconds",
)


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


def _csv_value(row: dict[str, Any], col: str) -> Any:
    if col.startswith("energy_"):
        v = (row.get("energy") or {}).get(col[7:])
    else:
        v = row.get(col)
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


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


def format_table(result: BatchResult, max_rows: int = 40) -> str:
    """A short text table: one line per clip (the first ``max_rows``), then the counts."""
    lines = [f"{'clip':<36} {'status':<9} {'frames':>11} {'events':>11} {'res ms':>7} {'s':>6}  reason"]
    for r in result.rows[:max_rows]:
        frames = f"{r.get('frames_in', '')}->{r.get('frames_out', '')}" if r.get("frames_out") is not None else ""
        # Events of the clip and the reference, and how many pairs the matching used ("12/10 m9"), or the knee
        # crossings found and the landmarks used ("15/15 u3").
        if r.get("events_matched") is not None:
            lm = f"{r.get('events_clip')}/{r.get('events_reference')} m{r['events_matched']}"
        elif r.get("landmarks_clip") is not None:
            lm = f"{r.get('landmarks_clip')}/{r.get('landmarks_reference')} u{r.get('landmarks_matched') or 0}"
        else:
            lm = ""
        res = "" if r.get("residual_max_ms") is None else f"{r['residual_max_ms']:.2f}"
        sec = "" if r.get("seconds") is None else f"{r['seconds']:.2f}"
        lines.append(f"{r['clip'][:36]:<36} {r['status']:<9} {frames:>11} {lm:>11} {res:>7} {sec:>6}  "
                     f"{(r.get('reason') or '')[:70]}")
    if len(result.rows) > max_rows:
        lines.append(f"... {len(result.rows) - max_rows} more in summary.csv")
    lines.append(", ".join(f"{k} {v}" for k, v in sorted(result.counts().items())) + f"  ({result.wall_s:.1f} s)")
    return "\n".join(lines)
