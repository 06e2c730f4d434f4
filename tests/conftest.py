"""What the test modules share (issue 27).

Helpers live in plain modules beside the tests, imported by name, so that no test module imports another's:

* :mod:`shared_data`: where the committed samples and the real clips are (``needs_data`` / ``needs_bandai``);
* :mod:`cli_run`: the command line run in-process (``cli``, ``run_cli``, ``files_in``);
* :mod:`fk_reference`: forward kinematics of the tests' own, to judge the package's;
* :mod:`blend_bounds`: the blends' contact bounds and their measurement;
* :mod:`figure_checks`: what a written figure must show;
* :mod:`mean_family`: a family of synthetic walks for the mean;
* :mod:`dp_reference`: an independent pure-Python DP (the elastic matcher's optimal energy);
* :mod:`gait_curves`: gait-like curves and a known warp (the matcher's recovery tests);
* :mod:`hand_walker`: a hand-made 9-joint walker (the figures' tests);
* :mod:`usd_read`: exported USD read back with usd-core (stage, skeletons, UsdSkel joint positions).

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

from pipeline.synth.gait import GaitParams, generate, write_clip  # noqa: E402


@pytest.fixture
def sample_pair() -> tuple[Path, Path]:
    """Two committed sample walks (``walk_6steps``, the reference; ``walk_limp_late``): a retime that takes
    seconds."""
    return SAMPLES / "walk_6steps.bvh", SAMPLES / "walk_limp_late.bvh"


@pytest.fixture(scope="module")
def two_walks(tmp_path_factory) -> dict[str, Path]:
    """Two short generated walks written once per module (``a``; ``b`` at a slower cadence), 4 steps each: the
    inputs of the tests that run every writing command."""
    d = tmp_path_factory.mktemp("clips")
    a = generate(GaitParams(n_steps=4, fps=30.0, start_frames=8, stop_frames=8, seed=1))
    b = generate(GaitParams(n_steps=4, fps=30.0, start_frames=8, stop_frames=8, cadence=95.0, seed=2))
    pa, _ = write_clip(d / "a.bvh", *a)
    pb, _ = write_clip(d / "b.bvh", *b)
    return {"a": pa, "b": pb}
