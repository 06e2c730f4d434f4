"""Batch retiming: every clip of a folder (or a manifest) retimed onto one reference, on a pool or a Dask cluster.

Modules: :mod:`~pipeline.batch.runner` (the loop and its public API), :mod:`~pipeline.batch.jobs` (the folder scan,
the manifest, safe output names), :mod:`~pipeline.batch.worker` (one clip in a worker), :mod:`~pipeline.batch.executors`
and :mod:`~pipeline.batch.dask_cluster` (where the clips run), :mod:`~pipeline.batch.state` (the resume state) and
:mod:`~pipeline.batch.summary` (summary.csv / summary.json).
"""

from pipeline.batch.runner import STATE_NAME, BatchError, BatchInterrupted, BatchResult, format_table, run_batch

__all__ = ["BatchError", "BatchInterrupted", "BatchResult", "STATE_NAME", "format_table", "run_batch"]
