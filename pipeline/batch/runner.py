"""Batch stage, the loop and its public API: every clip of a folder (or a manifest) retimed onto a reference, in
parallel, resumable (:func:`run_batch`).

docs/design.md section 6 ("Batch"). The client (this process) finds the jobs (:mod:`pipeline.batch.jobs`), checks every
path (no output may land outside OUT_DIR or on an input), hashes the inputs and sends each worker the *content* of
the reference and of one clip (bytes, so a cluster needs no shared disk). A worker (:mod:`pipeline.batch.worker`)
parses them (with the relative names as sources, so that the sidecar is the same whichever machine ran it),
applies the skip rule and runs the one-job path :func:`pipeline.jobs.retime_blend.retime_job`; it returns the output
files as bytes and a summary row. Only the client writes, atomically, under ``OUT_DIR``; the resume state
(:mod:`pipeline.batch.state`) and the summary (:mod:`pipeline.batch.summary`) after every clip.

The clips run on a :class:`concurrent.futures.Executor` (:mod:`pipeline.batch.executors`: in this process, a
process pool, or Dask through :mod:`pipeline.batch.dask_cluster`); one loop keeps at most ``2 x workers`` clips in
flight, so memory does not grow with the folder. A clip that fails, or whose worker dies, is that clip's failure only.

Skip rule and modes
-------------------
With ``landmarks.select: matched`` (the default) and ``match.ends: free`` (the default) a clip whose
knee-crossing count differs from the reference's is retimed over its common part: the events of both clips are
paired (:mod:`pipeline.landmarks.correspondence`) and free ends (the free-end DP,
:func:`pipeline.match.free_ends.free_end_dp_span`, the same matching as ``retime``) cut what only one clip has; the
row's ``mode`` is ``common part`` and its reason says so, and the columns ``events_reference``, ``events_clip``,
``events_matched`` and ``events_unmatched`` count the events. ``partial`` with ``select: matched`` does the same
with fixed ends configured. Otherwise (``select: first:K`` and the like, or ``match.ends: fixed`` without
``--partial``) such a clip is *skipped* with that reason, unless

* ``partial`` ("free end", for ``select`` other than ``matched``): with ``n = min(nA, nB)`` common landmarks, both
  clips keep their start and are cut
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

Inputs are never written
------------------------
Before any clip runs, the batch is refused (:class:`pipeline.io.safe_paths.OverwriteError`, nothing written) if
OUT_DIR is IN_DIR, or if any file the batch may write or delete (every job's BVH, sidecar and USD, the files the
state records for it, ``summary.csv``, ``summary.json``, the state file) is an input: a clip, a reference or the
manifest. OUT_DIR may lie inside IN_DIR: the scan does not enter it.

Resuming
--------
``OUT_DIR/.elastic-mocap-batch.json`` (written atomically after every clip) holds per output the job hash: SHA-256
of the package version, a hash of the package's code, the config (as JSON), the mode, the USD switch, the
reference's name and content hash, the clip's name and content hash and the output path. A rerun reports a clip
whose hash is unchanged and whose recorded outputs are still there with the recorded content hashes with the
first run's row, whole (status, reason, warnings, figures; ``reused`` true), and does not send it to a worker;
``force`` redoes all. Changing the reference, or the code, changes
every hash. (A ``landmarks.manual_file`` is hashed by its path in the config, not by its content.) Failed and
skipped clips are always retried. Ctrl-C or SIGTERM cancels the queued clips and saves the state and the summary
of what was finished; a rerun completes the batch. With workers the interrupt takes effect at the dispatch loop's
next check (within 0.25 s), never inside the executor's own calls, whose locks it could leave held.
"""

from __future__ import annotations

import concurrent.futures as cf
import signal
import threading
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from pathlib import Path
from typing import Any

from pipeline.batch.executors import SerialExecutor, open_executor
from pipeline.batch.jobs import (
    BatchError,
    Job,
    folder_jobs,
    manifest_jobs,
    output_names,
    output_target,
    reference_name,
    refuse_input_overwrites,
)
from pipeline.batch.state import (
    STATE_NAME,
    code_hash,
    job_hash,
    load_state,
    outputs_intact,
    recorded_files,
    remove_outputs,
    save_state,
    sha256,
)
from pipeline.batch.summary import DONE, SUMMARY_CSV, SUMMARY_JSON, BatchResult, format_table, write_summary
from pipeline.batch.worker import Mode, process_clip
from pipeline.io.atomic import write_files_atomic
from pipeline.io.safe_paths import check_folder, make_folder, refuse_overwrite
from pipeline.timing import Stopwatch

ProgressFn = Callable[[int, int, dict[str, Any]], None]


class BatchInterrupted(Exception):
    """Ctrl-C / SIGTERM stopped the batch; the state and the summary of what was finished are saved."""

    def __init__(self, result: BatchResult):
        super().__init__(f"interrupted: {result.counts()}")
        self.result = result


def run_batch(
    reference: str | Path,
    in_dir: str | Path,
    out_dir: str | Path,
    cfg: Any = None,
    *,
    manifest: str | Path | None = None,
    executor: str | cf.Executor = "pool",
    workers: int | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
    force: bool = False,
    mode: Mode = "skip",
    usd: bool | None = None,
    progress: ProgressFn | None = None,
) -> BatchResult:
    """Retime every clip of ``in_dir`` (or of ``manifest``) onto ``reference`` into ``out_dir``.

    Parameters
    ----------
    reference : path
        Clip A (its timing is followed); if it lies inside ``in_dir`` it is not a job.
    in_dir, out_dir : path
        Input tree and output tree (mirrored: ``OUT_DIR/rel/clip.bvh``, ``.bvh.json``, optional ``.usda``).
        ``out_dir`` may lie inside ``in_dir`` (it is not scanned), but may not be ``in_dir``.
    cfg : Config
        The stages' configuration (default: the defaults).
    manifest : path, optional
        CSV or YAML list of ``clip`` / ``output`` / ``reference`` instead of scanning ``in_dir``.
    executor : "serial", "pool", "dask", or a :class:`concurrent.futures.Executor`
        Where the clips run (:func:`pipeline.batch.executors.open_executor`). An executor object is used as it
        is and left open (the benchmark reuses one across runs); ``workers`` then gives its size.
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

    Returns
    -------
    BatchResult
        Also written to ``summary.json`` / ``summary.csv``.

    Raises
    ------
    pipeline.io.safe_paths.OverwriteError
        An output (folder or file) would be an input; raised before anything is written.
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
    # OUT_DIR = IN_DIR would replace every clip by its retimed version. The resolved path too: "in/new/.." is
    # IN_DIR once "in/new" is made, though it names no existing folder yet.
    out_root = out_dir.resolve()
    refuse_overwrite([out_dir, out_root], [in_dir])
    check_folder(out_dir, "the batch output folder")  # before any clip runs, naming the folder (issue 26)
    jobs = manifest_jobs(Path(manifest), in_dir, reference) if manifest else folder_jobs(in_dir, reference, out_root)
    usd = cfg.export.usd if usd is None else bool(usd)
    cfg_data = Config.model_validate(cfg.model_dump(mode="json")).model_dump(mode="json")
    state = load_state(out_root)
    _refuse_writes_onto_inputs(out_root, jobs, reference, manifest, usd, state)

    # References: read, hashed and checked once here (an unusable reference is one clear error, not N failures).
    refs: dict[Path, dict[str, Any]] = {}
    for job in jobs:
        if job.reference_path not in refs:
            refs[job.reference_path] = _check_reference(job.reference_path, in_dir, cfg)
    make_folder(out_dir, "the batch output folder")

    code = code_hash()
    clock = Stopwatch()
    rows, todo = _plan(jobs, refs, out_root, state, job_key=(code, cfg_data, mode, usd), force=force)
    for job in jobs:  # refused or unreadable now: stale outputs of an earlier run must not look current
        if rows[job.output]["status"] == "failed":
            remove_outputs(out_root, state, job.output)

    name = executor if isinstance(executor, str) else type(executor).__name__
    result = BatchResult([rows[j.output] for j in jobs], out_dir, executor=name)
    total = len(jobs)
    finished = 0

    def report(row: dict[str, Any]) -> None:
        nonlocal finished
        finished += 1
        if progress:
            progress(finished, total, row)

    for r in result.rows:
        if r["status"] != "pending":
            report(r)

    def task_for(job: Job, info: dict[str, Any]) -> dict[str, Any]:
        ref = info["ref"]
        return {"name": job.name, "output": job.output, "reference": ref["name"], "reference_data": ref["data"],
                "clip_data": job.clip_path.read_bytes(), "config": cfg_data, "mode": mode, "usd": usd}

    def record(output: str, info: dict[str, Any], res: dict[str, Any]) -> None:
        _record(res, rows[output], info, out_root, state)

    opened = open_executor(executor, workers, scheduler, dask_local) if isinstance(executor, str) else \
        nullcontext((executor, max(1, workers or 1)))
    # In this process only the serial executor runs clips: there an interrupt may stop one at once. With workers,
    # the main thread is inside the executor's own locks (submit, wait), where an exception raised by a signal
    # handler can leave a lock held and the shutdown waiting on it for ever: the interrupt waits for the loop.
    serial = executor == "serial" or isinstance(executor, SerialExecutor)
    with _Interrupts(immediate=serial) as guard:
        try:
            with opened as (ex, n_workers):
                result.workers = n_workers
                _dispatch(ex, max(2 * n_workers, 2), todo, task_for, record, report, rows, guard)
        except KeyboardInterrupt:
            result.interrupted = True
        finally:
            result.wall_s = clock.seconds
            for r in result.rows:
                if r["status"] == "pending" and result.interrupted:
                    r["reason"] = "interrupted"
            with guard.critical():
                save_state(out_root, state)
                write_summary(result)
    if result.interrupted:
        raise BatchInterrupted(result)
    return result


def _dispatch(ex: cf.Executor, limit: int, todo: list[tuple[Job, dict[str, Any]]],
              task_for: Callable[[Job, dict[str, Any]], dict[str, Any]],
              record: Callable[[str, dict[str, Any], dict[str, Any]], None],
              report: Callable[[dict[str, Any]], None], rows: dict[str, dict[str, Any]], guard: _Interrupts) -> None:
    """Run the ``todo`` jobs on ``ex``, at most ``limit`` in flight, in order: each finished clip is recorded
    (``record``, never interrupted half-way) and reported. An interrupt held by ``guard`` is raised between two
    waits; whatever has not started then is cancelled."""
    queue = deque(todo)
    infos = {job.output: info for job, info in todo}
    inflight: dict[cf.Future, str] = {}  # in submission order
    try:
        while queue or inflight:
            guard.check()
            # Fill up to the limit, but a finished clip is recorded first (the serial executor finishes each clip
            # as it is submitted).
            while queue and len(inflight) < limit and not any(f.done() for f in inflight):
                job, info = queue.popleft()
                try:
                    inflight[ex.submit(process_clip, task_for(job, info))] = job.output
                except (OSError, cf.BrokenExecutor) as exc:
                    reason = f"OSError: {exc.strerror or exc}" if isinstance(exc, OSError) else \
                        f"worker error: {type(exc).__name__}: {exc}"
                    rows[job.output].update(status="failed", reason=reason)
                    report(rows[job.output])
            if not inflight:
                continue
            cf.wait(inflight, timeout=0.25, return_when=cf.FIRST_COMPLETED)
            for fut in [f for f in inflight if f.done()]:
                output = inflight.pop(fut)
                res = _result_or_failure(fut, output)
                with guard.critical():
                    record(output, infos[output], res)
                report(rows[output])
        guard.check()  # an interrupt during the last clip or the executor's start still counts
    finally:
        for fut in inflight:  # interrupted: what has not run yet never will
            fut.cancel()


def _plan(jobs: list[Job], refs: dict[Path, dict[str, Any]], out_root: Path, state: dict[str, Any],
          job_key: tuple[str, Any, Mode, bool], force: bool
          ) -> tuple[dict[str, dict[str, Any]], list[tuple[Job, dict[str, Any]]]]:
    """Every job's summary row (by output) and the jobs still to run: a refused or unreadable clip is failed here,
    an unchanged one (the same hash of code, config, mode, USD, reference and clip, its outputs intact) keeps its
    earlier row unless ``force``; the rest are to do, with their hash and reference."""
    code, cfg_data, mode, usd = job_key
    rows: dict[str, dict[str, Any]] = {}
    todo: list[tuple[Job, dict[str, Any]]] = []
    for job in jobs:
        ref = refs[job.reference_path]
        base = {"clip": job.name, "output": job.output, "reference": ref["name"], "status": "pending", "reason": "",
                "mode": None, "frames_in": None, "frames_out": None, "landmarks_reference": ref["landmarks"],
                "landmarks_clip": None, "landmarks_matched": None, "energy": {}, "residual_max_ms": None,
                "seconds": None, "warnings": [], "reused": False}
        rows[job.output] = base
        if job.refused:
            base.update(status="failed", reason=job.refused)
            continue
        try:
            output_target(out_root, job.output)
            data = job.clip_path.read_bytes()
        except (BatchError, OSError) as exc:
            base.update(status="failed", reason=str(exc) if isinstance(exc, BatchError)
                        else f"{type(exc).__name__}: {exc.strerror or exc}")
            continue
        h = job_hash(code, cfg_data, mode, usd, ref["name"], ref["sha"], job.name, sha256(data), job.output)
        base["hash"] = h
        prev = state["clips"].get(job.output)
        if not force and prev and prev.get("hash") == h and prev.get("status") == "done" and \
                outputs_intact(out_root, prev.get("files", {})):
            # The first run's row, whole: its status, reason, warnings and figures are still this output's.
            base.update(prev.get("row", {}), reused=True)
            if base["status"] == "pending":  # a state written before rows kept their verdict
                base["status"] = "done"
            continue
        del data  # read again at submission: at most the in-flight clips are held in memory
        todo.append((job, {"hash": h, "ref": ref}))
    return rows, todo


def _refuse_writes_onto_inputs(out_root: Path, jobs: list[Job], reference: Path, manifest: str | Path | None,
                               usd: bool, state: dict[str, Any]) -> None:
    """``OverwriteError`` if any file the batch may write or delete is an input (module docstring)."""
    outputs = [out_root / SUMMARY_JSON, out_root / SUMMARY_CSV, out_root / STATE_NAME]
    for job in jobs:
        for rel in [*output_names(job.output, usd).values(), *recorded_files(state, job.output)]:
            try:
                outputs.append(output_target(out_root, rel))
            except BatchError:
                continue  # never written: the job fails with that reason
    inputs = [reference, *{job.reference_path for job in jobs}, *(job.clip_path for job in jobs)]
    if manifest is not None:
        inputs.append(Path(manifest))
    refuse_input_overwrites(outputs, inputs)


def _check_reference(path: Path, in_dir: Path, cfg: Any) -> dict[str, Any]:
    """A reference's name, bytes, SHA-256 and knee-crossing count; :class:`BatchError` if it cannot be used."""
    from pipeline.io.bvh import parse_bvh
    from pipeline.jobs.options import stage_options
    from pipeline.landmarks.manual import landmarks_for

    try:
        data = path.read_bytes()
        name = reference_name(path, in_dir)
        motion = parse_bvh(data.decode("utf-8"), source=name)
        n = None
        if cfg.landmarks.source == "knees":
            options = stage_options(cfg)  # the job's events and contacts gate the crossings, as in the worker
            n = landmarks_for(motion, options.landmarks, event_options=options.events,
                              contact_options=options.contacts).n_events
    except (OSError, ValueError) as exc:
        raise BatchError(f"reference {path}: {exc}") from None
    return {"name": name, "data": data, "sha": sha256(data), "landmarks": n}


def _result_or_failure(fut: cf.Future, output: str) -> dict[str, Any]:
    """A future's result; a worker that died (or a task the scheduler lost) is that clip's failure only."""
    try:
        return fut.result()
    except Exception as exc:  # noqa: BLE001 - BrokenProcessPool, KilledWorker, CancelledError, ...
        msg = str(exc).splitlines()[0] if str(exc) else ""
        return {"name": output, "output": output, "files": {}, "row": {}, "status": "failed",
                "reason": f"worker error: {type(exc).__name__}: {msg}", "seconds": None}


def _record(res: dict[str, Any], row: dict[str, Any], info: dict[str, Any], out_root: Path,
            state: dict[str, Any]) -> None:
    """Write a finished clip's files (atomically, under OUT_DIR) and its state entry."""
    row.update({k: v for k, v in res.get("row", {}).items() if k != "spans"})
    if "spans" in res.get("row", {}):
        row["spans"] = res["row"]["spans"]
    row.update(status=res["status"], reason=res.get("reason", ""), seconds=res.get("seconds"))
    if res["status"] not in DONE:
        remove_outputs(out_root, state, res["output"])
        return
    names = output_names(res["output"], "usd" in res["files"])
    try:
        # All of the clip's files are the new ones or (on any failure) all the previous run's.
        write_files_atomic([(output_target(out_root, names[role]), data) for role, data in res["files"].items()])
    except (OSError, BatchError) as exc:
        row.update(status="failed", reason=f"writing outputs: {exc}")
        return
    written = {names[role]: sha256(data) for role, data in res["files"].items()}
    # The whole row (with its verdict) is kept: a rerun that reuses the outputs reports exactly this row.
    stored_row = {k: v for k, v in row.items() if k not in ("hash", "reused")}
    state["clips"][res["output"]] = {"hash": info["hash"], "status": "done", "files": written, "row": stored_row}
    save_state(out_root, state)


class _Interrupts:
    """SIGINT and SIGTERM become a KeyboardInterrupt: at once where ``immediate`` (the serial executor, whose
    clips run in this thread), else at the dispatch loop's next :meth:`check`; never inside :meth:`critical`
    (writing one clip's files and the state), where it is held until the section ends, so that a clip is either
    fully recorded or not at all."""

    def __init__(self, immediate: bool = True) -> None:
        self._immediate = immediate
        self._depth = 0
        self._pending = False
        self._old: dict[int, Any] = {}

    def _handler(self, signum: int, frame: Any) -> None:
        if self._depth or not self._immediate:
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

    def check(self) -> None:
        """Raise the held interrupt, if any, outside a critical section."""
        if self._pending and not self._depth:
            self._pending = False
            raise KeyboardInterrupt("signal")

    @contextmanager
    def critical(self) -> Iterator[None]:
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
        if self._immediate:
            self.check()


__all__ = [
    "BatchError", "BatchInterrupted", "BatchResult", "STATE_NAME", "format_table", "run_batch",
]
