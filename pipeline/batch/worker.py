"""Batch stage, the worker side: a worker process's set-up and one clip's retiming, as plain functions.

Whatever executor runs them (:mod:`pipeline.batch.executors`, :mod:`pipeline.batch.dask_cluster`), a worker is set up
once by :func:`setup_worker` (one BLAS / OpenMP / numba thread: the workers are the parallelism, and the results
equal the serial run's; the numba kernels warmed by a tiny alignment) and then runs :func:`process_clip` per clip.
:func:`process_clip` takes plain data (the clip's and the reference's bytes, the config as JSON data) and returns
the output files as bytes and a summary row: it writes nothing, and a problem of the clip is its result, not an
exception. It applies the skip rule and the ``partial`` / ``crop`` cuts (:func:`crop_spans`; the rule and the cuts
are described in :mod:`pipeline.batch`) and then the one-job path :func:`pipeline.jobs.retime_blend.retime_job`.
"""

from __future__ import annotations

import functools
import json
import os
import signal
from typing import TYPE_CHECKING, Any, Literal

from pipeline.errors import InputError
from pipeline.landmarks.steps import NoStepsError
from pipeline.timing import Stopwatch

if TYPE_CHECKING:
    from pipeline.jobs.results import JobSummary, MatchedSpan

CROP_MARGIN_S = 0.25

Mode = Literal["skip", "partial", "crop"]


def pin_threads() -> None:
    """One BLAS / OpenMP / numba thread in this process (the workers are the parallelism).

    The variables reach libraries not loaded yet (numba reads ``NUMBA_NUM_THREADS`` at import); threadpoolctl
    limits the BLAS libraries already loaded (numpy and scipy are imported here so that it sees them).
    """
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ[var] = "1"
    import numpy  # noqa: F401  (load the BLAS libraries so that threadpoolctl sees them)
    import scipy.linalg  # noqa: F401

    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is optional; the variables above still apply
        return
    threadpool_limits(limits=1)


def blas_threads() -> int:
    """The largest thread count of the BLAS libraries loaded here (0 if threadpoolctl is missing)."""
    try:
        from threadpoolctl import threadpool_info
    except ImportError:  # pragma: no cover
        return 0
    return max((int(i.get("num_threads", 0)) for i in threadpool_info() if i.get("user_api") == "blas"), default=0)


@functools.cache
def warm_up() -> None:
    """Compile or load (cache) the numba kernels with a tiny landmark alignment, once per process."""
    import numpy as np

    import pipeline.jobs.retime_blend  # noqa: F401  (the stages' imports, so that the first clip is not slower)
    from pipeline.elastic.align import align
    from pipeline.elastic.srv import srv

    t = np.linspace(0.0, 1.0, 24)
    c0 = np.stack([np.sin(3 * t), np.cos(2 * t), t], axis=1)
    c1 = np.stack([np.sin(3 * t**1.3), np.cos(2 * t**1.3), t**1.3], axis=1)
    align(srv(c0), srv(c1), [0.5], [0.5 ** (1 / 1.3)])


def setup_worker() -> None:
    """A worker's set-up: pinned threads, then warm numba kernels (the Dask worker plugin runs this). What the
    warm-up might warn is no clip's: it is not shown (a worker's stderr names no clip)."""
    import warnings

    pin_threads()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        warm_up()


def init_pool_worker() -> None:
    """Process-pool initializer: SIGINT left to the client (it cancels and saves), then :func:`setup_worker`."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    setup_worker()


@functools.lru_cache(maxsize=1)
def _reference(name: str, data: bytes, cfg_json: str) -> tuple[Any, Any]:
    """Parsed reference and its events (:func:`pipeline.landmarks.events.detect_events`, whose ``knees`` are its
    landmarks), kept for the next clip (every clip of a batch shares them) and handed to each retime."""
    from pipeline.config import Config
    from pipeline.io.bvh import parse_bvh
    from pipeline.jobs.options import clip_events, stage_options

    cfg = Config.model_validate(json.loads(cfg_json))
    motion = parse_bvh(data.decode("utf-8"), source=name)
    options = stage_options(cfg)
    return motion, clip_events(motion, options)


def crop_spans(ea, eb, n_a: int, n_b: int, dt_a: float, dt_b: float, mode: Mode) -> tuple[tuple[int, int], ...]:
    """Frame spans ``(first, last)`` (inclusive) of A and B for the partial and crop modes (:mod:`pipeline.batch`,
    "Skip rule and modes"), from both clips' landmark frames ``ea``, ``eb``, frame counts and frame times."""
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


#: Warning classes that are a library's housekeeping (an API going away), never a clip's problem: not a verdict.
HOUSEKEEPING = (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning, FutureWarning)


def clip_warnings(caught: list) -> list[str]:
    """The messages of the warnings a clip's job raised (:func:`warnings.catch_warnings` records), in order, each
    once, without library housekeeping (:data:`HOUSEKEEPING`): the clip's verdict (issue 26). Any warning class
    counts, so that a check added to a stage later (jerk, sliding, ...) reaches the summary with no change here."""
    out: list[str] = []
    for w in caught:
        if issubclass(w.category, HOUSEKEEPING):
            continue
        msg = " ".join(str(w.message).split())  # one line in the table and the CSV
        if msg and msg not in out:
            out.append(msg)
    return out


def _row_from_summary(summary: JobSummary, span: MatchedSpan | None) -> dict[str, Any]:
    """The batch table's figures of one retime (:class:`~pipeline.jobs.results.JobSummary`, its matched span)."""
    res = [abs(x) for x in summary.residual_ms]
    q = summary.quality
    row: dict[str, Any] = {
        "frames_in": summary.frames_in, "frames_out": summary.frames_out, "landmarks_matched": len(res),
        "energy": dict(summary.energy), "residual_max_ms": max(res) if res else None,
        # The output's motion quality and foot sliding, where the retime job judged them (None otherwise).
        "jerk_ratio": q.jerk_ratio if q is not None else None, "sliding_ratio": summary.sliding_ratio,
    }
    if summary.events is not None:
        ev = summary.events
        row.update(events_reference=ev.found[0], events_clip=ev.found[1], events_matched=ev.matched,
                   events_unmatched=sum(ev.unmatched))
    if span is not None:
        row["span"] = span.record()
    return row


def _landmark_rule(a: Any, b: Any, la: Any, lb: Any, cfg: Any, mode: Mode, out: dict[str, Any]
                   ) -> tuple[Any, Any, Any] | None:
    """The skip rule and the ``partial`` / ``crop`` cuts (:mod:`pipeline.batch`, "Skip rule and modes") for the
    reference ``a`` and the clip ``b`` with their knee-crossing landmarks ``la``, ``lb``: the pair and config to
    retime, or None where the clip is skipped (``out``'s status and reason say why). Notes the landmark counts, the
    mode and the cut spans in ``out["row"]`` (and the reason of a common-part retime in ``out``)."""
    na, nb = la.n_events, lb.n_events
    out["row"].update(landmarks_reference=na, landmarks_clip=nb)
    used = "full"
    common = cfg.landmarks.select == "matched" and (
        (cfg.match.ends == "free" and mode != "crop") or mode == "partial")
    if na != nb and common:
        # The events' correspondence pairs what both clips have; free ends cut the rest.
        if cfg.match.ends != "free":
            cfg = cfg.model_copy(update={"match": cfg.match.model_copy(update={"ends": "free"})})
        used = "common part"
        out["reason"] = (f"knee crossings differ ({nb} in the clip, {na} in the reference): retimed "
                         "over the common part (matched events, free ends)")
    elif na != nb:
        if mode == "skip":
            out.update(status="skipped", reason=f"knee crossings differ: {nb} in the clip, {na} in the "
                       "reference (use --partial or --crop-to-landmarks)")
            return None
        need = 2 if mode == "crop" else 1
        if min(na, nb) < need:
            out.update(status="skipped", reason=f"{mode} needs {need} common landmark(s), "
                       f"have {min(na, nb)} ({nb} in the clip, {na} in the reference)")
            return None
        (a0, a1), (b0, b1) = crop_spans(la.events_frame, lb.events_frame, a.n_frames, b.n_frames,
                                         a.frame_time_s, b.frame_time_s, mode)
        a = a.with_values(a.values[a0:a1 + 1])
        b = b.with_values(b.values[b0:b1 + 1])
        used = mode
        out["row"]["spans"] = {"reference": [a0, a1], "clip": [b0, b1]}
    out["row"]["mode"] = used
    return a, b, cfg


def process_clip(task: dict[str, Any]) -> dict[str, Any]:
    """Retime one clip (runs in a worker).

    Parameters
    ----------
    task : dict
        Plain data: ``name``, ``output``, ``reference`` (the names), ``clip_data`` and ``reference_data`` (the
        files' bytes), ``config`` (the config as JSON data), ``mode`` and ``usd``.

    Returns
    -------
    dict
        ``{"name", "output", "status", "reason", "files": {role: bytes}, "row", "seconds"}``. Never raises for a
        problem of the clip (it is the result), and writes nothing. ``status`` is ``done``, ``done-with-warnings``
        (the job raised warnings: ``row["warnings"]``, their messages, :func:`clip_warnings`), ``skipped`` or
        ``failed``.
    """
    clock = Stopwatch()
    # blas_threads goes to the summary (not the sidecar): it shows the pin held in every executor.
    out: dict[str, Any] = {"name": task["name"], "output": task["output"], "files": {},
                           "row": {"blas_threads": blas_threads()}}
    caught: list = []  # the clip's warnings (recorded below)
    try:
        import warnings

        from pipeline.config import Config
        from pipeline.io.bvh import BVHWarning, parse_bvh
        from pipeline.jobs.options import clip_events, stage_options
        from pipeline.jobs.retime_blend import retime_job

        cfg = Config.model_validate(task["config"])
        with warnings.catch_warnings():
            # The reference's own warnings are not this clip's (and it is parsed once per worker, cached); with
            # parse.strict_frames its frame-count mismatch is still an error, as before.
            warnings.simplefilter("ignore")
            if cfg.parse.strict_frames:
                warnings.simplefilter("error", BVHWarning)
            a, ev_a = _reference(task["reference"], task["reference_data"], json.dumps(task["config"], sort_keys=True))
        # Every warning of the clip's job is recorded for its verdict: none reaches a worker's stderr unnamed.
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            if cfg.parse.strict_frames:
                warnings.simplefilter("error", BVHWarning)
            try:
                text = task["clip_data"].decode("utf-8")
            except UnicodeDecodeError as exc:
                raise InputError(f"{task['name']}: not a text BVH file ({exc.reason} at byte {exc.start})") from None
            b = parse_bvh(text, source=task["name"])
            frames_in = b.n_frames
            # a reference on another rig is fine: retime_job matches the two on their body landmarks (issue #28)
            # B's events, detected once here (its step count) and handed to the retime unless B is cut; A's are
            # detected again inside the retime, so that what its detection says stays in the clip's verdict.
            events = None
            if cfg.landmarks.source == "knees":
                options = stage_options(cfg)
                ev_b = clip_events(b, options)
                ruled = _landmark_rule(a, b, ev_a.knees, ev_b.knees, cfg, task["mode"], out)
                if ruled is None:  # skipped: the reason is in out
                    out["row"]["warnings"] = clip_warnings(caught)
                    return out
                a, b, cfg = ruled
                # detected on the whole clips: cut ones are detected again inside the retime
                events = None if "spans" in out["row"] else (None, ev_b)
            res = retime_job(a, b, cfg, usd=task["usd"], events=events)
        found = clip_warnings(caught)
        out["files"] = {role: res.files[role] for role in ("bvh", "sidecar", "usd") if role in res.files}
        assert res.summary is not None  # a retime has its summary
        out["row"].update(_row_from_summary(res.summary, res.span), frames_in=frames_in, warnings=found)
        out["status"], out["reason"] = ("done-with-warnings" if found else "done"), out.get("reason", "")
    except NoStepsError as exc:  # issue #24: a standing take is skipped, with the refusal's reason
        out.update(status="skipped", reason=str(exc), files={})
    except Exception as exc:  # noqa: BLE001 - failure isolation: any problem of one clip is its result
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        out.update(status="failed", reason=f"{type(exc).__name__}: {msg}", files={})
        out["row"]["warnings"] = clip_warnings(caught)  # what the job said before it failed
    finally:
        out["seconds"] = clock.seconds
        # CPU time of the thread that ran the clip: with ``seconds`` it tells computing from waiting for a core.
        out["row"]["cpu_seconds"] = clock.cpu_seconds
    return out

