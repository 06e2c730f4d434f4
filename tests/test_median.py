"""pipeline.median.median equals np.median bit for bit, without importing numpy.ma; a retime process never imports
numpy.ma (np.median and np.unique would, 10-70 ms)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.median import median


@pytest.mark.parametrize("n", [1, 2, 3, 4, 7, 8, 100, 1001])
def test_median_equals_numpy_bitwise(n: int) -> None:
    rng = np.random.default_rng(n)
    for _ in range(40):
        x = rng.normal(size=n) * 10.0 ** rng.uniform(-8, 8)
        if n > 3:
            x[rng.integers(0, n, size=n // 3)] = x[0]  # ties
        assert median(x).hex() == float(np.median(x)).hex()
        assert median(x.reshape(1, -1)) == median(x)  # all elements, as np.median without an axis


def test_median_of_nan_and_empty_is_nan() -> None:
    assert np.isnan(median(np.array([1.0, np.nan, 2.0])))
    assert np.isnan(median(np.array([np.nan])))
    assert np.isnan(median(np.array([])))


def test_a_retime_process_does_not_import_numpy_ma(tmp_path: Path) -> None:
    from pipeline.bvh import write_bvh
    from pipeline.synth import GaitParams, generate  # synth uses scipy, which imports numpy.ma: not in the child

    write_bvh(generate(GaitParams(n_steps=6, fps=60.0, tpose_frame=True, seed=1))[0], tmp_path / "a.bvh")
    write_bvh(generate(GaitParams(n_steps=6, fps=60.0, cadence=96.0, seed=2))[0], tmp_path / "b.bvh")
    code = (
        "import sys\n"
        "from pipeline.run import retime_job\n"
        f"out = retime_job({str(tmp_path / 'a.bvh')!r}, {str(tmp_path / 'b.bvh')!r}, usd=True)\n"
        "assert out.files['usd'] and out.files['bvh'] and out.record['landmarks']\n"
        "print('numpy.ma' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parents[1])  # fmt: skip
    assert out.stdout.strip() == "False", out.stdout + out.stderr
