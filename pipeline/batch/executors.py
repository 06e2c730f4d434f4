"""Batch stage, the executors: where the clips run, as :class:`concurrent.futures.Executor` objects.

:func:`open_executor` opens one of three, and :func:`pipeline.batch.run_batch` runs one loop over any of them
(``submit`` a clip, wait for its future):

``serial``  :class:`SerialExecutor`: each clip runs in this process when submitted (BLAS pinned to one thread for
            the run, so results equal the workers').
``pool``    :class:`concurrent.futures.ProcessPoolExecutor` with the ``spawn`` context (numba and ``fork`` do not
            mix); its initializer :func:`pipeline.batch.worker.init_pool_worker` pins BLAS to one thread, leaves
            SIGINT to the client and warms the numba kernels; every worker is started before the first clip.
``dask``    :mod:`dask.distributed` (:mod:`pipeline.batch.dask_cluster`): an existing scheduler or a ``LocalCluster``.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from pipeline.batch.jobs import BatchError
from pipeline.batch.worker import init_pool_worker, warm_up


class SerialExecutor(cf.Executor):
    """Runs each call in this process when it is submitted; returns its future, already completed."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future:
        fut: cf.Future = cf.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except Exception as exc:  # noqa: BLE001 - the future carries it, as a worker's would
            fut.set_exception(exc)
        return fut


def _noop(_x: int) -> int:
    return 0


@contextmanager
def open_executor(kind: str = "pool", workers: int | None = None, scheduler: str | None = None,
                  dask_local: int | None = None) -> Iterator[tuple[cf.Executor, int]]:
    """An executor and its number of workers, ready (workers started and warm); shut down on leaving.

    Parameters
    ----------
    kind : "serial", "pool" or "dask"
    workers : int, optional
        Pool size (default ``os.cpu_count()``).
    scheduler, dask_local
        For ``dask``, exactly one: a scheduler's address, or the number of workers of a LocalCluster.
    """
    if kind == "serial":
        try:
            from threadpoolctl import threadpool_limits
        except ImportError:  # pragma: no cover - the workers' environment variables do not reach this process
            limits = None
        else:
            limits = threadpool_limits(limits=1)
        try:
            warm_up()
            yield SerialExecutor(), 1
        finally:
            if limits is not None:
                limits.restore_original_limits()
    elif kind == "pool":
        n = max(1, int(workers or os.cpu_count() or 1))
        pool = cf.ProcessPoolExecutor(n, mp_context=mp.get_context("spawn"), initializer=init_pool_worker)
        try:
            list(pool.map(_noop, range(2 * n)))  # start every worker now (and wait for its warm-up)
            yield pool, n
        finally:
            # Clips still running finish (a few seconds at most) and are discarded; queued ones are cancelled.
            pool.shutdown(wait=True, cancel_futures=True)
    elif kind == "dask":
        if (scheduler is None) == (dask_local is None):
            raise BatchError("dask needs exactly one of a scheduler address and a LocalCluster size")
        from pipeline.batch.dask_cluster import dask_executor

        with dask_executor(scheduler, dask_local) as opened:
            yield opened
    else:
        raise BatchError(f"unknown executor {kind!r}")
