"""``python -m pipeline.cli``: the same command line as the ``elastic-mocap`` console script."""

from pipeline.cli.main import run_cli

run_cli()
