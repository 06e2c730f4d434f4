"""The mean's alignments on the batch executors: a process pool and a real Dask LocalCluster (2 worker processes
each) give the same mean, to 1e-12 (deterministic work units, combined in clip order)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from mean_family import family_params, write_family

from pipeline.mean import mean_clips

pytest.importorskip("distributed")


def test_pool_and_dask_give_the_same_mean(tmp_path):
    params = [replace(p, n_steps=4) for p in family_params(3, seed=3)]
    write_family(tmp_path, params)
    pool = mean_clips(tmp_path, executor="pool", workers=2, max_iter=2)
    dask = mean_clips(tmp_path, executor="dask", dask_local=2, max_iter=2)
    assert pool.karcher.iterations >= 1  # a step was taken: the estimate is not the starting clip
    assert pool.motion.n_frames == dask.motion.n_frames
    assert np.max(np.abs(pool.motion.values - dask.motion.values)) <= 1e-12
    assert np.allclose(pool.karcher.energies, dask.karcher.energies, rtol=0, atol=1e-12)
    # And the pool gives what this process gives (BLAS pinned to one thread in both).
    serial = mean_clips(tmp_path, executor="serial", max_iter=2)
    assert np.max(np.abs(pool.motion.values - serial.motion.values)) <= 1e-12
