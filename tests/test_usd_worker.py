"""The USD worker process (pipeline/usd_worker.py): the same bytes as the in-process export, errors raised as
in-process, a dead worker replaced by the in-process export, and no process left behind."""

from __future__ import annotations

import pytest
from shared_data import SAMPLES

from pipeline.bvh import read_bvh
from pipeline.usd import usd_bytes
from pipeline.usd_worker import UsdWorker


@pytest.fixture(scope="module")
def motion():
    return read_bvh(SAMPLES / "walk_4steps.bvh")


def test_worker_bytes_equal_the_in_process_export(motion):
    meta = {"method": "test", "landmarks": [1.5, 2.5]}
    with UsdWorker() as worker:
        assert worker.running
        text = worker.usd_bytes(motion, fmt="usda", meters_per_unit=0.01, metadata=meta)
        crate = worker.usd_bytes(motion, fmt="usdc", meters_per_unit=0.01, metadata=meta)
        again = worker.usd_bytes(motion, fmt="usda", meters_per_unit=0.01, metadata=meta)  # several requests
        assert worker.running
    assert text == usd_bytes(motion, fmt="usda", meters_per_unit=0.01, metadata=meta)
    assert again == text
    assert crate[:8] == b"PXR-USDC"
    assert crate == usd_bytes(motion, fmt="usdc", meters_per_unit=0.01, metadata=meta)


def test_errors_of_the_export_are_raised_as_in_process(motion):
    with pytest.raises(ValueError) as in_process:
        usd_bytes(motion, fmt="fbx")
    with UsdWorker() as worker:
        with pytest.raises(ValueError) as via_worker:
            worker.usd_bytes(motion, fmt="fbx")
        assert str(via_worker.value) == str(in_process.value)
        assert worker.running  # an export error does not end the worker
        assert worker.usd_bytes(motion).startswith(b"#usda")


def test_a_dead_worker_is_replaced_by_the_in_process_export(motion):
    want = usd_bytes(motion, meters_per_unit=0.01)
    with UsdWorker() as worker:
        worker._proc.kill()
        worker._proc.wait()
        assert not worker.running
        assert worker.usd_bytes(motion, meters_per_unit=0.01) == want


def test_not_started_builds_in_process_and_close_ends_the_child(motion):
    worker = UsdWorker(start=False)
    assert not worker.running
    assert worker.usd_bytes(motion, meters_per_unit=0.01) == usd_bytes(motion, meters_per_unit=0.01)
    worker.start()
    proc = worker._proc
    assert worker.running
    worker.close()
    assert proc.returncode == 0  # the child saw the end of its input and exited by itself
    assert not worker.running


def test_leaving_the_block_on_an_error_stops_the_child():
    with pytest.raises(RuntimeError), UsdWorker() as worker:
        proc = worker._proc
        raise RuntimeError("job failed")
    assert proc.poll() is not None


def test_cli_usd_made_by_the_worker_equals_the_in_process_job(tmp_path):
    from click.testing import CliRunner

    from pipeline.cli import main
    from pipeline.run import retime_job, write_outputs

    a, b = SAMPLES / "walk_6steps.bvh", SAMPLES / "walk_limp_left.bvh"
    for ext in ("usda", "usdc"):
        usd = tmp_path / f"cli.{ext}"
        res = CliRunner().invoke(main, ["retime", "-r", str(a), str(b), "-o", str(tmp_path / "cli.bvh"),
                                        "--usd", str(usd), "-q"])
        assert res.exit_code == 0, res.output
        job = retime_job(a, b, usd=True)  # in this process, no worker
        write_outputs(job, tmp_path / "api.bvh", usd_path=tmp_path / f"api.{ext}")
        assert usd.read_bytes() == (tmp_path / f"api.{ext}").read_bytes()
        assert (tmp_path / "cli.bvh").read_bytes() == (tmp_path / "api.bvh").read_bytes()


def test_the_cli_process_leaves_usd_core_to_the_worker(tmp_path):
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from pipeline.cli import main\n"
        "try:\n"
        f"    main(['retime', '-r', {str(SAMPLES / 'walk_6steps.bvh')!r}, {str(SAMPLES / 'walk_4steps.bvh')!r},"
        f" '-o', {str(tmp_path / 'o.bvh')!r}, '--usd', {str(tmp_path / 'o.usda')!r}, '-q'])\n"
        "except SystemExit as e:\n"
        "    assert not e.code, e.code\n"
        "print('pxr' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "False", out.stderr
    assert (tmp_path / "o.usda").read_text().startswith("#usda 1.0")


def test_submitted_exports_are_collected_in_any_order_without_blocking(motion):
    """Each submit starts the build; a second submit reads the first reply off the pipe (so neither process can
    block on a full pipe: a reply is megabytes), and results are handed out per ticket."""
    short = motion.with_values(motion.values[:40])
    with UsdWorker() as worker:
        first = worker.submit(motion, meters_per_unit=0.01)
        second = worker.submit(short, meters_per_unit=0.01)
        assert second() == usd_bytes(short, meters_per_unit=0.01)
        assert first() == usd_bytes(motion, meters_per_unit=0.01)
        pending = worker.submit(motion)  # never collected: closing must not hang on the child's unread reply
        proc = worker._proc
    assert proc.poll() is not None
    assert pending().startswith(b"#usda")  # built here once the child is gone
