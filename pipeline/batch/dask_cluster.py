"""Batch stage, Dask: the clips run on a :mod:`dask.distributed` cluster (the only module importing distributed).

An existing scheduler (``--scheduler tcp://host:8786``) or a ``LocalCluster`` of single-threaded worker processes
(``--dask-local N``). Every worker, also one that joins later, is set up by :class:`WorkerSetup` as a pool worker
is by its initializer (:func:`pipeline.batch.worker.setup_worker`). The clips go through the client's
:class:`concurrent.futures.Executor` (``client.get_executor``), so the batch loop is the same as for a process
pool; ``pure=False``: a resubmitted clip runs again instead of reusing a result the cluster keeps.
"""

from __future__ import annotations

import concurrent.futures as cf
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from typing import Any

import dask
from distributed import Client, LocalCluster, WorkerPlugin

from pipeline.batch.worker import setup_worker


def worker_environ() -> dict[str, Any]:
    """The environment a LocalCluster's workers start with: Dask's own (one BLAS / OpenMP thread) without its
    ``MALLOC_TRIM_THRESHOLD_``.

    Any ``MALLOC_*`` setting switches off glibc's adaptive mmap threshold, so every array of 128 kB or more is
    new memory from the kernel, page-faulted and zeroed again at each use: a clip's 2000-frame arrays made a Dask
    worker take 1.5-1.7x the CPU of a pool worker for the same clip (issue 27). Without it a worker keeps the
    freed memory for the next array, as the pool's workers do. (Workers started by hand for ``--scheduler``:
    unset it there, or ``distributed.nanny.pre-spawn-environ`` in their Dask config, for the same speed.)
    """
    env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", default={}) or {})
    env.pop("MALLOC_TRIM_THRESHOLD_", None)
    return env


class WorkerSetup(WorkerPlugin):
    """On every worker: one BLAS thread and warm numba kernels (:func:`pipeline.batch.worker.setup_worker`)."""

    name = "elastic-mocap-setup"

    def setup(self, worker: Any) -> None:
        setup_worker()


@contextmanager
def dask_executor(scheduler: str | None = None, local_workers: int | None = None
                  ) -> Iterator[tuple[cf.Executor, int]]:
    """The client's executor and the cluster's thread count, for a scheduler's address or a new LocalCluster of
    ``local_workers`` workers; client (and cluster) closed on leaving."""
    with ExitStack() as stack:
        if scheduler is not None:
            client = stack.enter_context(Client(scheduler))
        else:
            with dask.config.set({"distributed.nanny.pre-spawn-environ": worker_environ()}):
                cluster = stack.enter_context(LocalCluster(n_workers=int(local_workers or 1), threads_per_worker=1,
                                                           processes=True, dashboard_address=None))
            client = stack.enter_context(Client(cluster))
        client.register_plugin(WorkerSetup(), name=WorkerSetup.name)
        client.wait_for_workers(1)
        executor = client.get_executor(pure=False)
        try:
            yield executor, max(1, sum(client.nthreads().values()))
        finally:
            executor.shutdown(wait=False)  # cancels what is still in flight
