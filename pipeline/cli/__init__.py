"""The ``elastic-mocap`` command line (console script ``pipeline.cli.main:main``; also ``python -m pipeline.cli``):
thin click commands over the Python API. :mod:`~pipeline.cli.main` holds the group and most commands,
:mod:`~pipeline.cli.view`, :mod:`~pipeline.cli.loop` and :mod:`~pipeline.cli.mean` one command each,
:mod:`~pipeline.cli.common` what they share and :mod:`~pipeline.cli.progress` the progress bars."""
