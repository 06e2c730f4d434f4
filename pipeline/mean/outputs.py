"""Mean, the outputs: the mean BVH, its sidecar, USD, and the per-clip summary with every clip's warp.

Files (all checked before any work by :func:`check_mean_outputs`: none may be a clip of the folder, the folder
itself or the config; every one writable with its format's extension; then written all-or-nothing by
:func:`pipeline.io.atomic.write_files_atomic`):

* ``OUT.bvh`` the mean motion (the starting clip's skeleton and frame time) and ``OUT.bvh.json``, the sidecar:
  iterations, energies, changes, step sizes, tolerance, why it stopped, the clips used and left out;
* ``--usd`` the same motion as UsdSkel with the sidecar's record as customLayerData;
* ``mean_summary.csv`` and ``mean_summary.json`` beside OUT: one row per clip, outliers first (the clips used
  sorted by elastic distance to the mean, largest first, then those left out with their reason): distance,
  landmarks, the warp's slope range (clip seconds per mean second, over 0.25 s) and its values at 11 evenly
  spaced times (the reason column flags a warp beyond ``match.max_speed_ratio``: a clip of another length or
  step count);
* ``mean_warps.csv`` beside OUT: per mean frame, the (fractional) frame of every clip shown there.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np

from pipeline.body.units import guess_unit
from pipeline.io.atomic import write_files_atomic
from pipeline.io.bvh import format_bvh
from pipeline.io.outputs import output_checks, sidecar_bytes, sidecar_meta, sidecar_path, usd_entry
from pipeline.io.safe_paths import OverwriteError, check_outputs, same_file
from pipeline.mean.average import clip_frames
from pipeline.mean.job import MeanResult
from pipeline.metrics.clip import contact_quality

#: The warp's speed range (clip seconds per mean second) is measured over this much of the mean (seconds), as
#: a retime reports stretches beyond ``match.max_speed_ratio`` only when they last this long.
SPEED_WINDOW_S = 0.25

SUMMARY_FIELDS = ["clip", "status", "distance", "energy", "landmarks", "slope_min", "slope_max", "frames",
                  "duration_s", "warp_csv", "reason"]


def summary_paths(bvh_path: str | Path) -> dict[str, Path]:
    """The summary files beside the mean BVH."""
    folder = Path(bvh_path).parent
    return {"summary_csv": folder / "mean_summary.csv", "summary_json": folder / "mean_summary.json",
            "warps_csv": folder / "mean_warps.csv"}


def check_mean_outputs(bvh_path: str | Path, folder: str | Path, inputs=(), usd_path: str | Path | None = None
                       ) -> None:
    """Refuse, before any work, outputs that are an input (a clip, the folder, the config) or cannot be written."""
    from pipeline.mean.clipset import scan_folder

    outs = output_checks(bvh_path, usd_path=usd_path)
    outs += [(p, None, name.replace("_", " ")) for name, p in summary_paths(bvh_path).items()]
    for p, _, _ in outs:
        if same_file(p, folder):
            raise OverwriteError(f"refusing to write {p}: it is the folder of clips {folder}")
    clips = [p for _, p in scan_folder(Path(folder))] if Path(folder).is_dir() else []
    check_outputs(outs, [*clips, *inputs])


def _warp_record(result: MeanResult, i: int, alignment: dict) -> dict:
    n = result.estimate.n_frames
    frames = clip_frames(alignment["grid"], alignment["phi"], n, int(result.n_frames[i]))
    dt_mean = result.estimate.curve.frame_time_s
    # Sustained speed: over SPEED_WINDOW_S of the mean (a DP warp's single steps are spiky).
    w = max(1, min(n - 1, int(round(SPEED_WINDOW_S / dt_mean))))
    slope = (frames[w:] - frames[:-w]) / w * result.frame_times_s[i] / dt_mean
    t = np.linspace(0.0, 1.0, 11)
    phi = np.interp(t, np.linspace(0.0, 1.0, n), frames / (result.n_frames[i] - 1))
    return {"frames": frames, "slope_min": float(slope.min()), "slope_max": float(slope.max()),
            "phi_samples": [float(x) for x in phi]}


def warp_records(result: MeanResult) -> list[dict]:
    """Every used clip's warp: its frame at each mean frame, its sustained speed range and 11 samples."""
    return [_warp_record(result, i, al) for i, al in enumerate(result.karcher.alignments)]


def summary_rows(result: MeanResult, warps_name: str = "mean_warps.csv", warps: list[dict] | None = None
                 ) -> list[dict]:
    """One row per clip, outliers first (module docstring); ``warps`` are :func:`warp_records`'s (computed if
    not given)."""
    rows = []
    r = result.config.match.max_speed_ratio
    warps = warp_records(result) if warps is None else warps
    for i, (name, al, w) in enumerate(zip(result.names, result.karcher.alignments, warps, strict=True)):
        notes = ["starting clip"] if name == result.reference else []
        if w["slope_max"] > r or w["slope_min"] < 1.0 / r:
            notes.append(f"warp speed {w['slope_min']:.3g}-{w['slope_max']:.3g}x beyond match.max_speed_ratio "
                         f"{r:g}: the mean averages whole clips, so one of another length or step count is "
                         "squeezed or stretched")
        rows.append({
            "clip": name, "status": "used", "distance": float(np.sqrt(max(al["energy"]["total"], 0.0))),
            "energy": al["energy"]["total"], "landmarks": al["landmarks"], "slope_min": w["slope_min"],
            "slope_max": w["slope_max"], "frames": int(result.n_frames[i]), "duration_s": float(result.durations_s[i]),
            "warp_csv": warps_name, "reason": "; ".join(notes),
            "phi_samples": w["phi_samples"],
        })
    rows.sort(key=lambda r: -r["distance"])
    for e in result.left_out:
        rows.append({"clip": e.name, "status": "left out", "reason": e.reason})
    return rows


def _csv(rows: list[dict]) -> bytes:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=SUMMARY_FIELDS, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue().encode()


def _warps_csv(result: MeanResult, warps: list[dict]) -> bytes:
    cols = [w["frames"] for w in warps]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["mean_frame", *result.names])
    for j in range(result.estimate.n_frames):
        writer.writerow([j, *(f"{c[j]:.4f}" for c in cols)])
    return buf.getvalue().encode()


def mean_record(result: MeanResult, meters_per_unit: float | None = None) -> dict:
    """The sidecar's content: the iteration and the clips (no timings, so that outputs are reproducible), with
    the config and its ``mean`` section (:func:`pipeline.io.outputs.sidecar_meta`). ``meters_per_unit``: the
    export's (guessed from the mean if not given)."""
    k = result.karcher
    mpu = _meters_per_unit(result) if meters_per_unit is None else meters_per_unit
    return sidecar_meta("mean", result.config, {
        "folder": str(result.folder),
        "reference": result.reference, "reference_choice": result.reference_reason,
        "iterations": k.iterations, "energies": k.energies, "changes": k.changes, "steps": k.steps,
        "rejected_steps": k.rejected, "last_change": k.last_change, "stop": k.stop, "tolerance": result.settings["tol"],
        "max_iter": result.settings["max_iter"], "frames": result.estimate.n_frames,
        "common_steps": result.settings["common_steps"], "crops": result.settings["crops"],
        "contacts": result.contacts if result.contacts is not None else result.settings["contacts"],
        "duration_s": (result.estimate.n_frames - 1) * result.estimate.curve.frame_time_s,
        "clips_used": result.names,
        "clips_left_out": [{"clip": e.name, "reason": e.reason} for e in result.left_out],
        "root_motion": "mean of the warped clips' steps in the walker's own frame, from the starting clip's start",
        # The mean's planted feet (sliding m/s, height and penetration cm), as a blend's sidecar reports them.
        "contact_quality": contact_quality(result.motion, meters_per_unit=mpu, up_axis=result.up_axis),
    }, sections=("mean",))


def _meters_per_unit(result: MeanResult) -> float:
    cfg = result.config
    return cfg.export.meters_per_unit or guess_unit(result.motion, result.up_axis)[1]


def mean_files(result: MeanResult, bvh_path: str | Path, usd_path: str | Path | None = None
               ) -> list[tuple[Path, bytes]]:
    """Every ``(path, bytes)`` the mean writes (module docstring)."""
    from pipeline.io.usd import usd_bytes

    cfg = result.config
    mpu = _meters_per_unit(result)  # the unit guess runs forward kinematics: once
    record = mean_record(result, mpu)
    warps = warp_records(result)
    rows = summary_rows(result, warps=warps)
    paths = summary_paths(bvh_path)
    plan = [
        (Path(bvh_path), format_bvh(result.motion, cfg.export.precision).encode()),
        (sidecar_path(bvh_path), sidecar_bytes(record)),
        (paths["summary_csv"], _csv(rows)),
        (paths["summary_json"], (json.dumps({"mean": str(bvh_path), "rows": rows}, indent=1, allow_nan=False)
                                 + "\n").encode()),
        (paths["warps_csv"], _warps_csv(result, warps)),
    ]
    if usd_path is not None:
        plan.append(usd_entry(usd_path, None, lambda fmt: usd_bytes(
            result.motion, fmt=fmt, meters_per_unit=mpu, metadata=record, up_axis=result.up_axis)))
    return plan


def write_mean_outputs(result: MeanResult, bvh_path: str | Path, usd_path: str | Path | None = None,
                       inputs=()) -> list[Path]:
    """Check every output (:func:`check_mean_outputs`), then write them all-or-nothing."""
    check_mean_outputs(bvh_path, result.folder, [*result.inputs, *inputs], usd_path)
    return write_files_atomic(mean_files(result, bvh_path, usd_path))
