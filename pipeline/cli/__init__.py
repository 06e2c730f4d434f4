"""The ``elastic-mocap`` command line (console script ``pipeline.cli.main:main``; also ``python -m pipeline.cli``):
thin click commands over the Python API. :mod:`~pipeline.cli.main` holds the group and most commands,
:mod:`~pipeline.cli.view`, :mod:`~pipeline.cli.loop` and :mod:`~pipeline.cli.mean` one command each,
:mod:`~pipeline.cli.common` what they share and :mod:`~pipeline.cli.progress` the progress bars."""

import os as _os

# One BLAS / OpenMP thread for every command, set before numpy loads (issue 27): the products are small (the DP's
# Gram matrix of two curves, about 60 MFLOP at 1000 frames), and a second OpenBLAS thread spins while it waits:
# a retime of two 2000-frame clips took 6.8 s of CPU with two threads on 2 cores against 2.6 s with one (and
# more wall time on a busy machine). The batch workers pin the same (pipeline.batch.worker.pin_threads). A value
# set in the environment is kept.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")
