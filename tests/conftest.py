"""What the test modules share (issue 27).

Helpers live in plain modules beside the tests, imported by name, so that no test module imports another's:

* :mod:`shared_data`: where the committed samples and the real clips are (``needs_data`` / ``needs_bandai``);
* :mod:`cli_run`: the command line run in-process (``cli``, ``files_in``);
* :mod:`fk_reference`: forward kinematics of the tests' own, to judge the package's;
* :mod:`blend_bounds`: the blends' contact bounds and their measurement;
* :mod:`figure_checks`: what a written figure must show;
* :mod:`mean_family`: a family of synthetic walks for the mean.

This file puts ``tests/`` on ``sys.path`` (so that they import the same under any ``--import-mode``) and holds the
fixtures several modules use.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))

from shared_data import SAMPLES  # noqa: E402


@pytest.fixture
def sample_pair() -> tuple[Path, Path]:
    """Two committed sample walks (``walk_6steps``, the reference; ``walk_limp_late``): a retime that takes
    seconds."""
    return SAMPLES / "walk_6steps.bvh", SAMPLES / "walk_limp_late.bvh"
