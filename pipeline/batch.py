"""Studio batch retiming: every clip of a folder (or a manifest) retimed onto a reference, in parallel, resumable.

DESIGN.md section 6 ("Batch"). The client (this process) finds the jobs, checks every path, hashes the inputs and
sends each worker the *content* of the reference and of one clip (bytes, so a cluster needs no shared disk). A
worker parses them (:func:`pipeline.bvh.parse_bvh` with the relative names as sources, so that the sidecar is the
same whichever machine ran it), applies the skip rule and runs the one-job path :func:`pipeline.run.retime_job`;
it returns the output files as bytes and a summary row. Only the client writes, atomically, under ``OUT_DIR``.

Executors
---------
``serial``  in this process (BLAS pinned to one thread for the run, so results equal the workers').
``pool``    :class:`concurrent.futures.ProcessPoolExecutor` with the ``spawn`` context (numba and ``fork`` do not
            mix); the initializer pins BLAS to one thread (threadpoolctl), sets ``NUMBA_NUM_THREADS=1``, ignores
            SIGINT (the client handles Ctrl-C) and warms the numba kernels with a tiny :func:`align`.
``dask``    :mod:`dask.distributed`: an existing scheduler or a ``LocalCluster(threads_per_worker=1)``; the same
            set-up runs on every worker through a :class:`distributed.WorkerPlugin`; the reference is scattered
            once; tasks go through ``client.submit`` and ``distributed.as_completed``.

Every executor keeps at most ``2 x workers`` clips in flight, so memory does not grow with the folder.

Skip rule and modes
-------------------
A clip whose knee-crossing count differs from the reference's is *skipped* with that reason, unless

* ``partial`` ("free end"): with ``n = min(nA, nB)`` common landmarks, both clips keep their start and are cut
  after their ``n``-th landmark plus a common tail: ``tail = min(tail_A, r tail_B)`` seconds of reference time,
  where ``tail_X`` is the time to the clip's end, or half the time to its next (unmatched) landmark, and
  ``r = (thetaA_n - thetaA_1) / (thetaB_n - thetaB_1)`` (seconds of A per second of B; 1 when n = 1) extrapolates
  the timing past the last landmark. So the end of B's axis is not pinned to B's end: B's extra steps are dropped,
  or A is retimed only as far as B reaches. Needs ``n >= 1``.
* ``crop`` (``--crop-to-landmarks``): both are cut to the span from their first to their ``n``-th common landmark,
  with a margin of ``min(0.25 s, half the time to the neighbouring landmark, what both clips have)`` of reference
  time (``/ r`` in B) on either side so that the edge landmarks are still detected in the cut clips. Needs
  ``n >= 2``.

Clips whose counts agree are retimed whole in every mode. The row's ``mode`` says what was done.

Resuming
--------
``OUT_DIR/.elastic-mocap-batch.json`` (written atomically after every clip) holds per output the job hash:
SHA-256 of the package version, the config (as JSON), the mode, the USD switch, the reference's name and content
hash, the clip's name and content hash and the output path. A rerun reports a clip whose hash is unchanged and
whose recorded outputs are still there with the recorded content hashes as ``unchanged`` and does not send it to a
worker; ``force`` redoes all. Changing the reference changes every hash. (A ``landmarks.manual_file`` is hashed by
its path in the config, not by its content.) Failed and skipped clips are always retried.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any, Literal

from pipeline import __version__
from pipeline.atomic import write_bytes_atomic

STATE_NAME = ".elastic-mocap-batch.json"
SUMMARY_JSON = "summary.json"
SUMMARY_CSV = "summary.csv"
STATE_FORMAT = 1
CROP_MARGIN_S = 0.25

Mode = Literal["skip", "partial", "crop"]
Status = Literal["done", "skipped", "failed", "unchanged", "pending"]

CSV_COLUMNS = (
    "clip", "output", "status", "reason", "mode", "frames_in", "frames_out", "landmarks_reference",
    "landmarks_clip", "landmarks_matched", "energy_total", "energy_data", "energy_landmark", "residual_max_ms",
    "seconds",
)


class BatchError(ValueError):
    """A batch that cannot start: an unsafe path, a bad manifest, an unusable reference."""


class BatchInterrupted(Exception):
    """Ctrl-C / SIGTERM stopped the batch; the state and the summary of what was finished are saved."""

    def __init__(self, result: BatchResult):
        super().__init__(f"interrupted: {result.counts()}")
        self.result = result


# ---------------------------------------------------------------------------------------------------------------
# Jobs and path safety


@dataclass(frozen=True)
class Job:
    """One clip to retime: its path, its name (posix path relative to IN_DIR, the source in the sidecar), the
    reference it goes onto and the output BVH path relative to OUT_DIR."""

    name: str
    clip_path: Path
    output: str
    reference_path: Path
    refused: str | None = None


def _is_within(path: Path, root: Path) -> bool:
    try:
        path.relative_to(root)
    except ValueError:
        return False
    return True


def safe_relative(entry: str, what: str) -> str:
    """``entry`` as a clean relative posix path, or :class:`BatchError` for an absolute path or a ``..``."""
    text = str(entry).strip().replace("\\", "/")
    if not text:
        raise BatchError(f"{what}: empty path")
    p = PurePosixPath(text)
    if p.is_absolute() or (len(text) > 1 and text[1] == ":"):
        raise BatchError(f"{what} {entry!r}: absolute paths are refused (give a path relative to the folder)")
    if any(part == ".." for part in p.parts):
        raise BatchError(f"{what} {entry!r}: '..' is refused (outputs stay inside OUT_DIR)")
    parts = [q for q in p.parts if q not in (".", "")]
    if not parts:
        raise BatchError(f"{what} {entry!r}: not a file path")
    return "/".join(parts)


def output_target(out_root: Path, rel: str) -> Path:
    """The absolute path of output ``rel`` under ``out_root``; refused if an existing link leads it outside."""
    rel = safe_relative(rel, "output")
    root = out_root.resolve()
    target = root.joinpath(*rel.split("/"))
    # Folders that exist already may be links: the resolved parent must still be inside OUT_DIR.
    if not _is_within(target.parent.resolve(), root):
        raise BatchError(f"output {rel!r}: a symlink leads outside OUT_DIR ({target.parent.resolve()})")
    return target


def _output_names(rel: str, usd: bool) -> dict[str, str]:
    """Relative output paths per role: the BVH, its sidecar ``.bvh.json`` and the optional ``.usda``."""
    p = PurePosixPath(rel)
    names = {"bvh": rel, "sidecar": f"{rel}.json"}
    if usd:
        names["usd"] = str(p.with_suffix(".usda"))
    return names


def folder_jobs(in_dir: Path, reference: Path, exclude: Path | None = None) -> list[Job]:
    """Every ``*.bvh`` under ``in_dir`` (recursive, sorted by relative path), the reference itself and the folder
    ``exclude`` (OUT_DIR, when it lies inside IN_DIR) left out.

    Links to folders are not followed (the tree would not be a tree); a file link that resolves outside
    ``in_dir`` becomes a refused job (reported as failed, nothing read or written).
    """
    root = in_dir.resolve()
    ref = reference.resolve()
    jobs = []
    skip = exclude.resolve() if exclude is not None else None
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        dirnames[:] = sorted(d for d in dirnames if (Path(dirpath) / d).resolve() != skip)
        for fn in sorted(filenames):
            if not fn.lower().endswith(".bvh"):
                continue
            path = Path(dirpath) / fn
            rel = path.relative_to(root).as_posix()
            real = path.resolve()
            if real == ref:
                continue
            refused = None
            if path.is_symlink() and not _is_within(real, root):
                refused = f"refused: {rel} is a symlink to {real}, outside IN_DIR"
            jobs.append(Job(rel, path, rel, reference, refused))
    jobs.sort(key=lambda j: j.name)
    return jobs


def _manifest_rows(path: Path) -> list[dict[str, Any]]:
    text = path.read_text(encoding="utf-8")
    if path.suffix.lower() == ".csv":
        reader = csv.DictReader(io.StringIO(text))
        if reader.fieldnames is None or "clip" not in [f.strip() for f in reader.fieldnames]:
            raise BatchError(f"{path}: a CSV manifest needs a header with a 'clip' column (and optional "
                             "'output', 'reference')")
        return [{k.strip(): (v or "").strip() for k, v in row.items() if k is not None} for row in reader]
    import yaml

    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise BatchError(f"{path}: invalid YAML: {getattr(exc, 'problem', None) or exc}") from None
    if isinstance(data, dict):
        data = data.get("jobs")
    if not isinstance(data, list) or not all(isinstance(r, dict) for r in data):
        raise BatchError(f"{path}: a YAML manifest is a list of {{clip, output, reference}} mappings "
                         "(or a mapping with such a list under 'jobs')")
    return data


def manifest_jobs(manifest: Path, in_dir: Path, reference: Path) -> list[Job]:
    """Jobs of a CSV or YAML manifest: rows of ``clip`` (relative to IN_DIR), optional ``output`` (relative to
    OUT_DIR; default: the clip's path) and optional ``reference`` (relative to IN_DIR or absolute; default: the
    ``--reference``). Only retiming: a ``kind`` other than ``retime`` is refused."""
    root = in_dir.resolve()
    jobs = []
    for i, row in enumerate(_manifest_rows(manifest), start=1):
        where = f"{manifest} entry {i}"
        kind = str(row.get("kind") or "retime").strip()
        if kind != "retime":
            raise BatchError(f"{where}: kind {kind!r}: batch runs retime jobs only")
        if not row.get("clip"):
            raise BatchError(f"{where}: no 'clip'")
        clip_rel = safe_relative(str(row["clip"]), f"{where}: clip")
        out_rel = safe_relative(str(row.get("output") or clip_rel), f"{where}: output")
        if not out_rel.lower().endswith(".bvh"):
            raise BatchError(f"{where}: output {out_rel!r} must end in .bvh")
        clip_path = root.joinpath(*clip_rel.split("/"))
        if not _is_within(clip_path.resolve(), root):
            raise BatchError(f"{where}: clip {clip_rel!r} resolves outside IN_DIR ({clip_path.resolve()})")
        ref = reference
        if row.get("reference"):
            r = Path(str(row["reference"]))
            ref = r if r.is_absolute() else root / r
        jobs.append(Job(clip_rel, clip_path, out_rel, ref))
    seen: dict[str, str] = {}
    for j in jobs:
        if j.output in seen:
            raise BatchError(f"{manifest}: output {j.output!r} is given twice ({seen[j.output]} and {j.name})")
        seen[j.output] = j.name
    return jobs


def reference_name(reference: Path, in_dir: Path) -> str:
    """The reference's name in the sidecars: its path relative to IN_DIR if inside, else its file name."""
    real, root = reference.resolve(), in_dir.resolve()
    return real.relative_to(root).as_posix() if _is_within(real, root) else reference.name


# ---------------------------------------------------------------------------------------------------------------
# Worker side


# glibc mallopt parameters (malloc.h) and the values set in every worker: the largest mmap threshold glibc's own
# dynamic rule can reach on 64-bit (DEFAULT_MMAP_THRESHOLD_MAX) and twice that for trimming, as that rule keeps.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024
TRIM_THRESHOLD_BYTES = 2 * MMAP_THRESHOLD_BYTES


def _tune_malloc() -> bool:
    """Let glibc serve a clip's temporary arrays from the heap instead of fresh ``mmap`` pages; True if applied.

    Why: a Dask nanny starts its worker with ``MALLOC_TRIM_THRESHOLD_=65536`` (``distributed.nanny.pre-spawn-
    environ``). Setting any malloc threshold switches off glibc's dynamic mmap threshold, so every array above
    128 KiB (a clip's (frames, dims) temporaries in the warp refinement are 0.1-1 MB) is a new ``mmap`` whose
    pages are zero-filled on first touch and unmapped on free: measured ~470 000 minor page faults and ~0.6 s of
    system time per 1200-frame clip on a Dask worker, against ~5 000 and ~0.03 s in a pool worker, which made a
    Dask clip about twice as slow. ``mallopt`` at run time works on any worker (also one of an existing cluster
    whose environment we do not control, or a pool worker spawned from a client a LocalCluster already set the
    variable in). Memory is still returned to the system once more than :data:`TRIM_THRESHOLD_BYTES` is free at
    the top of the heap. Elsewhere than glibc this does nothing.
    """
    import ctypes

    try:
        libc = ctypes.CDLL("libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and \
        bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))


def _pin_threads() -> None:
    """One BLAS / OpenMP / numba thread in this process (the workers are the parallelism), and glibc's malloc
    tuned for many mid-size temporary arrays (:func:`_tune_malloc`)."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ[var] = "1"
    _tune_malloc()
    import numpy  # noqa: F401  (load the BLAS libraries so that threadpoolctl sees them)
    import scipy.linalg  # noqa: F401

    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is optional; the variables above still apply
        return
    global _LIMITS
    _LIMITS = threadpool_limits(limits=1)


_LIMITS: Any = None
_WARM = False


def blas_threads() -> int:
    """The largest thread count of the BLAS libraries loaded here (0 if threadpoolctl is missing)."""
    try:
        from threadpoolctl import threadpool_info
    except ImportError:  # pragma: no cover
        return 0
    return max((int(i.get("num_threads", 0)) for i in threadpool_info() if i.get("user_api") == "blas"), default=0)


def warm_up() -> None:
    """Compile or load (cache) the numba kernels with a tiny landmark alignment, once per process."""
    global _WARM
    if _WARM:
        return
    import numpy as np

    import pipeline.run  # noqa: F401  (the stages' imports, so that the first clip is not slower)
    from pipeline.elastic.align import align
    from pipeline.elastic.srv import srv

    t = np.linspace(0.0, 1.0, 24)
    c0 = np.stack([np.sin(3 * t), np.cos(2 * t), t], axis=1)
    c1 = np.stack([np.sin(3 * t**1.3), np.cos(2 * t**1.3), t**1.3], axis=1)
    align(srv(c0), srv(c1), [0.5], [0.5 ** (1 / 1.3)])
    _WARM = True


def init_worker() -> None:
    """Process-pool initializer: pinned threads, SIGINT left to the client, warm numba."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _pin_threads()
    warm_up()


_REF_CACHE: dict[tuple[str, str], tuple[Any, Any]] = {}


def _reference(name: str, data: bytes, cfg: Any) -> tuple[Any, Any]:
    """Parsed reference and its landmarks, cached per worker (every clip of a batch shares them)."""
    from pipeline.bvh import parse_bvh
    from pipeline.knee_crossings import LandmarkOptions
    from pipeline.manual_landmarks import landmarks_for

    key = (name, hashlib.sha256(data).hexdigest() + json.dumps(cfg.model_dump(mode="json"), sort_keys=True))
    if key not in _REF_CACHE:
        motion = parse_bvh(data.decode("utf-8"), source=name)
        lm = landmarks_for(motion, LandmarkOptions.from_config(cfg.landmarks, cfg.unroll))
        _REF_CACHE.clear()
        _REF_CACHE[key] = (motion, lm)
    return _REF_CACHE[key]


def _crop_spans(ea, eb, n_a: int, n_b: int, dt_a: float, dt_b: float, mode: Mode) -> tuple[tuple[int, int], ...]:
    """Frame spans ``(first, last)`` (inclusive) of A and B for the partial and crop modes (module docstring)."""
    n = min(len(ea), len(eb))
    rate = ((ea[n - 1] - ea[0]) * dt_a) / ((eb[n - 1] - eb[0]) * dt_b) if n >= 2 else 1.0

    def room_after(e, k: int, n_frames: int, dt: float) -> float:
        return ((e[k + 1] - e[k]) / 2 if len(e) > k + 1 else (n_frames - 1 - e[k])) * dt

    def room_before(e, dt: float) -> float:
        return e[0] * dt

    tail_s = min(room_after(ea, n - 1, n_a, dt_a), room_after(eb, n - 1, n_b, dt_b) * rate)
    if mode == "crop":
        tail_s = min(tail_s, CROP_MARGIN_S)
        head_s = min(CROP_MARGIN_S, room_before(ea, dt_a), room_before(eb, dt_b) * rate)
        start_a, start_b = ea[0] - head_s / dt_a, eb[0] - head_s / (rate * dt_b)
    else:
        start_a = start_b = 0.0
    end_a, end_b = ea[n - 1] + tail_s / dt_a, eb[n - 1] + tail_s / (rate * dt_b)

    def span(s: float, e: float, n_frames: int) -> tuple[int, int]:
        lo, hi = max(int(round(s)), 0), min(int(round(e)), n_frames - 1)
        return lo, hi

    return span(start_a, end_a, n_a), span(start_b, end_b, n_b)


def _row_from_record(record: dict) -> dict[str, Any]:
    m = record["match"]
    res = [abs(x) for x in m.get("residual_ms", [])]
    return {
        "frames_in": record["frames_in"], "frames_out": record["frames_out"],
        "landmarks_matched": len(m.get("residual_ms", [])),
        "energy": dict(m.get("energy", {})), "residual_max_ms": max(res) if res else None,
    }


def process_clip(task: dict[str, Any], reference_data: bytes | None = None) -> dict[str, Any]:
    """Retime one clip (runs in a worker). ``task`` holds plain data: the names, the clip's bytes, the config as
    JSON data, the mode and the USD switch; the reference's bytes come in ``task`` or as ``reference_data`` (a
    scattered Dask future). Returns ``{"status", "reason", "files": {role: bytes}, "row", "seconds"}``; never
    raises for a problem of the clip (it is the result), and writes nothing."""
    t0, cpu0 = time.perf_counter(), time.thread_time()
    # blas_threads goes to the summary (not the sidecar): it shows the pin held in every executor.
    out: dict[str, Any] = {"name": task["name"], "output": task["output"], "files": {},
                           "row": {"blas_threads": blas_threads()}}
    try:
        import warnings

        from pipeline.bvh import BVHWarning, parse_bvh
        from pipeline.config import Config
        from pipeline.knee_crossings import LandmarkOptions
        from pipeline.landmarks import LandmarkWarning
        from pipeline.manual_landmarks import landmarks_for
        from pipeline.pair_lift import check_compatible
        from pipeline.run import retime_job

        cfg = Config.model_validate(task["config"])
        ref_bytes = reference_data if reference_data is not None else task["reference_data"]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", LandmarkWarning)
            if cfg.parse.strict_frames:
                warnings.simplefilter("error", BVHWarning)
            else:
                warnings.simplefilter("ignore", BVHWarning)
            a, la = _reference(task["reference"], ref_bytes, cfg)
            try:
                text = task["clip_data"].decode("utf-8")
            except UnicodeDecodeError as exc:
                raise ValueError(f"{task['name']}: not a text BVH file ({exc.reason} at byte {exc.start})") from None
            b = parse_bvh(text, source=task["name"])
            frames_in = b.n_frames
            check_compatible(a, b)
            if cfg.landmarks.source == "knees":
                lb = landmarks_for(b, LandmarkOptions.from_config(cfg.landmarks, cfg.unroll))
                na, nb = la.n_events, lb.n_events
                out["row"].update(landmarks_reference=na, landmarks_clip=nb)
                mode = "full"
                if na != nb:
                    if task["mode"] == "skip":
                        out.update(status="skipped", reason=f"knee crossings differ: {nb} in the clip, {na} in the "
                                   "reference (use --partial or --crop-to-landmarks)")
                        return out
                    need = 2 if task["mode"] == "crop" else 1
                    if min(na, nb) < need:
                        out.update(status="skipped", reason=f"{task['mode']} needs {need} common landmark(s), "
                                   f"have {min(na, nb)} ({nb} in the clip, {na} in the reference)")
                        return out
                    (a0, a1), (b0, b1) = _crop_spans(la.events_frame, lb.events_frame, a.n_frames, b.n_frames,
                                                     a.frame_time_s, b.frame_time_s, task["mode"])
                    a = a.with_values(a.values[a0:a1 + 1])
                    b = b.with_values(b.values[b0:b1 + 1])
                    mode = task["mode"]
                    out["row"]["spans"] = {"reference": [a0, a1], "clip": [b0, b1]}
                out["row"]["mode"] = mode
            res = retime_job(a, b, cfg, usd=task["usd"])
        out["files"] = {role: res.files[role] for role in ("bvh", "sidecar", "usd") if role in res.files}
        out["row"].update(_row_from_record(res.record), frames_in=frames_in)
        out["status"], out["reason"] = "done", ""
    except Exception as exc:  # noqa: BLE001 - failure isolation: any problem of one clip is its result
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        out.update(status="failed", reason=f"{type(exc).__name__}: {msg}", files={})
    finally:
        out["seconds"] = time.perf_counter() - t0
        # CPU time of the thread that ran the clip: with ``seconds`` it tells computing from waiting for a core.
        out["row"]["cpu_seconds"] = time.thread_time() - cpu0
    return out


# ---------------------------------------------------------------------------------------------------------------
# Executors


class _Executor:
    """The protocol of the three executors: ``start()`` (workers up and warm), ``submit(task)``, ``pending()``
    (clips in flight), ``next_result()`` (blocks until one finishes: ``(handle, result)``), ``close(cancel)``."""

    workers = 1

    def start(self) -> None: ...

    def submit(self, task: dict) -> Any: ...

    def pending(self) -> int: ...

    def next_result(self) -> tuple[Any, dict]: ...

    def close(self, cancel: bool = False) -> None: ...


class SerialExecutor(_Executor):
    def __init__(self) -> None:
        self._queue: list[dict] = []
        self._limits = None

    def start(self) -> None:
        # The workers run with one BLAS thread; so does this process while it runs the clips (same bytes).
        try:
            from threadpoolctl import threadpool_limits

            self._limits = threadpool_limits(limits=1)
        except ImportError:  # pragma: no cover
            self._limits = None
        warm_up()

    def submit(self, task: dict) -> Any:
        self._queue.append(task)
        return task["output"]

    def next_result(self) -> tuple[Any, dict]:
        task = self._queue.pop(0)
        return task["output"], process_clip(task)

    def pending(self) -> int:
        return len(self._queue)

    def close(self, cancel: bool = False) -> None:
        self._queue.clear()
        if self._limits is not None:
            self._limits.restore_original_limits()
            self._limits = None


class PoolExecutor(_Executor):
    def __init__(self, workers: int, context: str = "spawn") -> None:
        import concurrent.futures as cf
        import multiprocessing as mp

        self.workers = max(1, int(workers))
        self._cf = cf
        self._pool = cf.ProcessPoolExecutor(self.workers, mp_context=mp.get_context(context),
                                            initializer=init_worker)
        self._futures: dict[Any, str] = {}

    def start(self) -> None:
        # Start every worker now (and wait for their warm-up) so that timings are warm.
        list(self._pool.map(_noop, range(self.workers * 2)))

    def submit(self, task: dict) -> Any:
        fut = self._pool.submit(process_clip, task)
        self._futures[fut] = task["output"]
        return fut

    def next_result(self) -> tuple[Any, dict]:
        while True:
            done, _ = self._cf.wait(self._futures, timeout=0.25, return_when=self._cf.FIRST_COMPLETED)
            if done:
                fut = next(iter(done))
                return fut, _result_or_failure(fut, self._futures.pop(fut))

    def pending(self) -> int:
        return len(self._futures)

    def close(self, cancel: bool = False) -> None:
        # Running clips finish (a few seconds at most) and are discarded; queued ones are cancelled.
        self._pool.shutdown(wait=True, cancel_futures=cancel)
        self._futures.clear()


def _result_or_failure(fut: Any, output: str) -> dict[str, Any]:
    """A future's result; a worker that died (or a task the scheduler lost) is that clip's failure only."""
    try:
        return fut.result()
    except Exception as exc:  # noqa: BLE001 - BrokenProcessPool, KilledWorker, CancelledError, ...
        msg = str(exc).splitlines()[0] if str(exc) else ""
        return {"name": output, "output": output, "files": {}, "row": {}, "status": "failed",
                "reason": f"worker error: {type(exc).__name__}: {msg}", "seconds": None}


def _noop(_x: int) -> int:
    return 0


def _dask_setup_plugin_class() -> type:
    """The Dask worker plugin class: the pool initializer's set-up (threads pinned, warm numba) on every worker,
    including workers that join later. Built on first use so that importing this module never imports
    distributed; module-level ``__getattr__`` finds it by name when a worker unpickles it."""
    cls = globals().get("DaskWorkerSetup")
    if cls is None:
        from distributed import WorkerPlugin

        def setup(self: Any, worker: Any = None) -> None:
            _pin_threads()
            warm_up()

        cls = type("DaskWorkerSetup", (WorkerPlugin,), {"name": "elastic-mocap-setup", "setup": setup,
                                                        "__module__": __name__})
        globals()["DaskWorkerSetup"] = cls
    return cls


def __getattr__(name: str) -> Any:
    if name == "DaskWorkerSetup":
        return _dask_setup_plugin_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class DaskExecutor(_Executor):
    def __init__(self, scheduler: str | None = None, local_workers: int | None = None) -> None:
        from distributed import Client, LocalCluster, as_completed

        self._cluster = None
        if scheduler is not None:
            self._client = Client(scheduler)
        else:
            self._cluster = LocalCluster(n_workers=int(local_workers or 1), threads_per_worker=1, processes=True,
                                         dashboard_address=None)
            self._client = Client(self._cluster)
        self._client.register_plugin(_dask_setup_plugin_class()(), name="elastic-mocap-setup")
        self.workers = max(1, sum(self._client.nthreads().values()))
        self._ac = as_completed()
        self._futures: dict[Any, str] = {}
        self._ref: dict[str, Any] = {}

    def start(self) -> None:
        self._client.wait_for_workers(1)

    def scatter_reference(self, key: str, data: bytes) -> Any:
        if key not in self._ref:
            self._ref[key] = self._client.scatter(data, broadcast=True, hash=True)
        return self._ref[key]

    def submit(self, task: dict) -> Any:
        ref = self.scatter_reference(task["reference_sha"], task.pop("reference_data"))
        # pure=False: an identical resubmission (a retry) must run again, not reuse a cached result.
        fut = self._client.submit(process_clip, task, ref, pure=False)
        self._ac.add(fut)
        self._futures[fut] = task["output"]
        return fut

    def next_result(self) -> tuple[Any, dict]:
        fut = next(self._ac)
        res = _result_or_failure(fut, self._futures.pop(fut))
        fut.release()
        return fut, res

    def pending(self) -> int:
        return len(self._futures)

    def close(self, cancel: bool = False) -> None:
        if cancel and self._futures:
            with suppress(Exception):
                self._client.cancel(list(self._futures))
        self._futures.clear()
        with suppress(Exception):
            self._client.close()
        if self._cluster is not None:
            with suppress(Exception):
                self._cluster.close()


def make_executor(kind: str = "pool", workers: int | None = None, scheduler: str | None = None,
                  dask_local: int | None = None):
    """``"serial"``, ``"pool"`` (``workers``, default ``os.cpu_count()``) or ``"dask"`` (``scheduler`` address or
    ``dask_local`` workers)."""
    if kind == "serial":
        return SerialExecutor()
    if kind == "pool":
        return PoolExecutor(workers or os.cpu_count() or 1)
    if kind == "dask":
        if (scheduler is None) == (dask_local is None):
            raise BatchError("dask needs exactly one of a scheduler address and a LocalCluster size")
        return DaskExecutor(scheduler, dask_local)
    raise BatchError(f"unknown executor {kind!r}")


# ---------------------------------------------------------------------------------------------------------------
# Interrupts


class _Interrupts:
    """SIGINT and SIGTERM raise KeyboardInterrupt, except inside :meth:`critical` (writing one clip's files and the
    state), where they are held until it ends: a clip is either fully recorded or not at all."""

    def __init__(self) -> None:
        self._depth = 0
        self._pending = False
        self._old: dict[int, Any] = {}

    def _handler(self, signum: int, frame: Any) -> None:
        if self._depth:
            self._pending = True
            return
        raise KeyboardInterrupt(f"signal {signum}")

    def __enter__(self) -> _Interrupts:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc: Any) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()

    @contextmanager
    def critical(self) -> Iterator[None]:
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
        if not self._depth and self._pending:
            self._pending = False
            raise KeyboardInterrupt("signal")


# ---------------------------------------------------------------------------------------------------------------
# State and summary


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def job_hash(cfg_data: dict, mode: str, usd: bool, ref_name: str, ref_sha: str, clip_name: str, clip_sha: str,
             output: str) -> str:
    """SHA-256 of everything an output depends on (module docstring, "Resuming")."""
    blob = json.dumps({"version": __version__, "config": cfg_data, "mode": mode, "usd": usd, "reference": ref_name,
                       "reference_sha256": ref_sha, "clip": clip_name, "clip_sha256": clip_sha, "output": output},
                      sort_keys=True, separators=(",", ":"))
    return _sha(blob.encode())


def load_state(out_root: Path) -> dict[str, Any]:
    path = out_root / STATE_NAME
    try:
        state = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return {"format": STATE_FORMAT, "clips": {}}
    except (OSError, ValueError):
        # A state file we cannot read only costs a full rerun.
        return {"format": STATE_FORMAT, "clips": {}}
    if not isinstance(state, dict) or state.get("format") != STATE_FORMAT or not isinstance(state.get("clips"), dict):
        return {"format": STATE_FORMAT, "clips": {}}
    return state


def save_state(out_root: Path, state: dict[str, Any]) -> None:
    write_bytes_atomic(out_root / STATE_NAME, (json.dumps(state, indent=1, sort_keys=True) + "\n").encode())


@dataclass
class BatchResult:
    """Rows in job order (one per clip), where the summary went, and whether the run was interrupted."""

    rows: list[dict[str, Any]]
    out_dir: Path
    interrupted: bool = False
    executor: str = "serial"
    workers: int = 1
    wall_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for r in self.rows:
            out[r["status"]] = out.get(r["status"], 0) + 1
        return out

    @property
    def failed(self) -> bool:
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
           "executor": result.executor, "workers": result.workers, "wall_s": result.wall_s, **result.extra,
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
    lines = [f"{'clip':<36} {'status':<9} {'frames':>11} {'lm':>5} {'res ms':>7} {'s':>6}  reason"]
    for r in result.rows[:max_rows]:
        frames = f"{r.get('frames_in', '')}->{r.get('frames_out', '')}" if r.get("frames_out") is not None else ""
        lm = "" if r.get("landmarks_clip") is None else f"{r.get('landmarks_clip')}/{r.get('landmarks_reference')}"
        res = "" if r.get("residual_max_ms") is None else f"{r['residual_max_ms']:.2f}"
        sec = "" if r.get("seconds") is None else f"{r['seconds']:.2f}"
        lines.append(f"{r['clip'][:36]:<36} {r['status']:<9} {frames:>11} {lm:>5} {res:>7} {sec:>6}  "
                     f"{(r.get('reason') or '')[:70]}")
    if len(result.rows) > max_rows:
        lines.append(f"... {len(result.rows) - max_rows} more in summary.csv")
    lines.append(", ".join(f"{k} {v}" for k, v in sorted(result.counts().items())) + f"  ({result.wall_s:.1f} s)")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------------------------
# The batch


ProgressFn = Callable[[int, int, dict[str, Any]], None]


def run_batch(
    reference: str | Path,
    in_dir: str | Path,
    out_dir: str | Path,
    cfg: Any = None,
    *,
    manifest: str | Path | None = None,
    executor: str = "pool",
    workers: int | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
    force: bool = False,
    mode: Mode = "skip",
    usd: bool | None = None,
    progress: ProgressFn | None = None,
    _executor: Any = None,
) -> BatchResult:
    """Retime every clip of ``in_dir`` (or of ``manifest``) onto ``reference`` into ``out_dir``.

    Parameters
    ----------
    reference : path
        Clip A (its timing is followed); if it lies inside ``in_dir`` it is not a job.
    in_dir, out_dir : path
        Input tree and output tree (mirrored: ``OUT_DIR/rel/clip.bvh``, ``.bvh.json``, optional ``.usda``).
    cfg : Config
        The stages' configuration (default: the defaults).
    manifest : path, optional
        CSV or YAML list of ``clip`` / ``output`` / ``reference`` instead of scanning ``in_dir``.
    executor : "serial", "pool" or "dask"
    workers, scheduler, dask_local
        Pool size; Dask scheduler address or LocalCluster size.
    force : bool
        Redo every clip, even unchanged ones.
    mode : "skip", "partial" or "crop"
        What happens to clips whose knee-crossing count differs from the reference's (module docstring).
    usd : bool, optional
        Also write ``.usda`` (default ``export.usd``).
    progress : callable(index, total, row), optional
        Called once per finished clip (``index`` counts from 1).
    _executor : an executor from :func:`make_executor`, already started (reused across runs by the benchmark).

    Returns
    -------
    BatchResult
        Also written to ``summary.json`` / ``summary.csv``.

    Raises
    ------
    BatchError
        Unsafe manifest entries, a missing folder, an unusable reference.
    BatchInterrupted
        Ctrl-C or SIGTERM: queued clips cancelled, workers shut down, state and summary saved, no partial file.
    """
    from pipeline.config import Config

    cfg = cfg or Config()
    if mode not in ("skip", "partial", "crop"):
        raise BatchError(f"unknown mode {mode!r}")
    in_dir, out_dir, reference = Path(in_dir), Path(out_dir), Path(reference)
    if not in_dir.is_dir():
        raise BatchError(f"{in_dir}: not a folder")
    if not reference.is_file():
        raise BatchError(f"{reference}: reference clip not found")
    out_dir.mkdir(parents=True, exist_ok=True)
    out_root = out_dir.resolve()
    jobs = manifest_jobs(Path(manifest), in_dir, reference) if manifest else folder_jobs(in_dir, reference, out_root)
    usd = cfg.export.usd if usd is None else bool(usd)
    cfg_data = Config.model_validate(cfg.model_dump(mode="json")).model_dump(mode="json")

    # References: read, hashed and checked once here (an unusable reference is one clear error, not N failures).
    refs: dict[Path, dict[str, Any]] = {}
    for job in jobs:
        if job.reference_path not in refs:
            refs[job.reference_path] = _check_reference(job.reference_path, in_dir, cfg)

    state = load_state(out_root)
    t_start = time.perf_counter()
    rows: dict[str, dict[str, Any]] = {}
    todo: list[tuple[Job, dict[str, Any]]] = []
    for job in jobs:
        ref = refs[job.reference_path]
        base = {"clip": job.name, "output": job.output, "reference": ref["name"], "status": "pending", "reason": "",
                "mode": None, "frames_in": None, "frames_out": None, "landmarks_reference": ref["landmarks"],
                "landmarks_clip": None, "landmarks_matched": None, "energy": {}, "residual_max_ms": None,
                "seconds": None}
        rows[job.output] = base
        if job.refused:
            base.update(status="failed", reason=job.refused)
            continue
        try:
            target = output_target(out_root, job.output)
            data = job.clip_path.read_bytes()
        except (BatchError, OSError) as exc:
            base.update(status="failed", reason=str(exc) if isinstance(exc, BatchError)
                        else f"{type(exc).__name__}: {exc.strerror or exc}")
            continue
        h = job_hash(cfg_data, mode, usd, ref["name"], ref["sha"], job.name, _sha(data), job.output)
        base["hash"] = h
        prev = state["clips"].get(job.output)
        if not force and prev and prev.get("hash") == h and prev.get("status") == "done" and \
                _outputs_intact(out_root, prev.get("files", {})):
            base.update({k: v for k, v in prev.get("row", {}).items() if k in base})
            base.update(status="unchanged", reason="inputs, reference and config unchanged", seconds=0.0)
            continue
        del data  # read again at submission: at most the in-flight clips are held in memory
        todo.append((job, {"target": target, "hash": h, "ref": ref}))

    for job in jobs:  # refused or unreadable now: stale outputs of an earlier run must not look current
        if rows[job.output]["status"] == "failed":
            _remove_outputs(out_root, state, job.output)

    result = BatchResult([rows[j.output] for j in jobs], out_dir, executor=executor)
    total = len(jobs)
    finished = 0
    for r in result.rows:
        if r["status"] != "pending":
            finished += 1
            if progress:
                progress(finished, total, r)

    def task_for(job: Job, info: dict[str, Any]) -> dict[str, Any]:
        ref = info["ref"]
        return {"name": job.name, "output": job.output, "reference": ref["name"], "reference_sha": ref["sha"],
                "reference_data": ref["data"], "clip_data": job.clip_path.read_bytes(), "config": cfg_data,
                "mode": mode, "usd": usd}

    ex = _executor
    own = ex is None
    with _Interrupts() as guard:
        try:
            if own:
                ex = make_executor(executor, workers, scheduler, dask_local)
                ex.start()
            result.workers = ex.workers
            queue = list(todo)
            infos = {job.output: info for job, info in todo}
            limit = max(2 * ex.workers, 2)
            while queue or ex.pending():
                while queue and ex.pending() < limit:
                    job, info = queue.pop(0)
                    try:
                        ex.submit(task_for(job, info))
                    except OSError as exc:
                        rows[job.output].update(status="failed", reason=f"OSError: {exc.strerror or exc}")
                        finished += 1
                if not ex.pending():
                    continue
                _handle, res = ex.next_result()
                with guard.critical():
                    _record(res, rows[res["output"]], infos[res["output"]], out_root, state)
                    finished += 1
                if progress:
                    progress(finished, total, rows[res["output"]])
        except KeyboardInterrupt:
            result.interrupted = True
        finally:
            if own and ex is not None:
                with suppress(KeyboardInterrupt):
                    ex.close(cancel=True)
            result.wall_s = time.perf_counter() - t_start
            for r in result.rows:
                if r["status"] == "pending" and result.interrupted:
                    r["reason"] = "interrupted"
            with guard.critical():
                save_state(out_root, state)
                write_summary(result)
    if result.interrupted:
        raise BatchInterrupted(result)
    return result


def _check_reference(path: Path, in_dir: Path, cfg: Any) -> dict[str, Any]:
    from pipeline.bvh import parse_bvh
    from pipeline.knee_crossings import LandmarkOptions
    from pipeline.manual_landmarks import landmarks_for

    try:
        data = path.read_bytes()
        name = reference_name(path, in_dir)
        motion = parse_bvh(data.decode("utf-8"), source=name)
        n = None
        if cfg.landmarks.source == "knees":
            n = landmarks_for(motion, LandmarkOptions.from_config(cfg.landmarks, cfg.unroll)).n_events
    except (OSError, ValueError) as exc:
        raise BatchError(f"reference {path}: {exc}") from None
    return {"name": name, "data": data, "sha": _sha(data), "landmarks": n}


def _outputs_intact(out_root: Path, files: dict[str, str]) -> bool:
    if not files:
        return False
    for rel, sha in files.items():
        try:
            if _sha(output_target(out_root, rel).read_bytes()) != sha:
                return False
        except (OSError, BatchError):
            return False
    return True


def _remove_outputs(out_root: Path, state: dict[str, Any], output: str) -> None:
    prev = state["clips"].pop(output, None)
    for rel in (prev or {}).get("files", {}):
        with suppress(OSError, BatchError):
            output_target(out_root, rel).unlink()


def _record(res: dict[str, Any], row: dict[str, Any], info: dict[str, Any], out_root: Path,
            state: dict[str, Any]) -> None:
    """Write a finished clip's files (atomically, under OUT_DIR) and its state entry."""
    row.update({k: v for k, v in res.get("row", {}).items() if k != "spans"})
    if "spans" in res.get("row", {}):
        row["spans"] = res["row"]["spans"]
    row.update(status=res["status"], reason=res.get("reason", ""), seconds=res.get("seconds"))
    if res["status"] != "done":
        _remove_outputs(out_root, state, res["output"])
        return
    names = _output_names(res["output"], "usd" in res["files"])
    written = {}
    try:
        for role, data in res["files"].items():
            write_bytes_atomic(output_target(out_root, names[role]), data)
            written[names[role]] = _sha(data)
    except (OSError, BatchError) as exc:
        row.update(status="failed", reason=f"writing outputs: {exc}")
        for rel in written:
            with suppress(OSError):
                output_target(out_root, rel).unlink()
        state["clips"].pop(res["output"], None)
        return
    stored_row = {k: v for k, v in row.items() if k not in ("status", "reason", "hash")}
    state["clips"][res["output"]] = {"hash": info["hash"], "status": "done", "files": written, "row": stored_row}
    save_state(out_root, state)


__all__ = [
    "BatchError", "BatchInterrupted", "BatchResult", "Job", "STATE_NAME", "folder_jobs", "format_table",
    "job_hash", "make_executor", "manifest_jobs", "output_target", "process_clip", "run_batch", "safe_relative",
]
