"""Progress of long commands (issue #18): a bar with the count, the current item and an ETA on a terminal (a real
process on a pseudo-terminal, python's ``pty``), the plain lines of before when stderr is not a terminal."""

from __future__ import annotations

import io
import os
import pty
import re
import select
import shutil
import subprocess
import sys

import pytest
from cli_run import cli
from shared_data import REPO, SAMPLES

from pipeline.cli.progress import is_terminal, progress_bar

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals are POSIX")


def run_on_a_terminal(args: list[str], timeout: float = 240.0) -> tuple[int, str, str]:
    """Run ``python args`` with stderr on a pseudo-terminal (stdout a pipe); return (code, stdout, terminal)."""
    master, slave = pty.openpty()
    env = {**os.environ, "COLUMNS": "120", "NUMBA_CACHE_DIR": str(REPO / ".numba_cache"), "ELASTIC_MOCAP_AOT": "0"}
    proc = subprocess.Popen([sys.executable, *args], cwd=REPO, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=slave, env=env)
    os.close(slave)
    chunks = []
    while True:
        ready, _, _ = select.select([master], [], [], timeout)
        if not ready:
            proc.kill()
            pytest.fail("no output from the terminal within the timeout")
        try:
            data = os.read(master, 4096)
        except OSError:  # EIO: the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    out = proc.stdout.read().decode()
    proc.wait(timeout=timeout)
    return proc.returncode, out, b"".join(chunks).decode(errors="replace")


def test_plain_lines_when_the_stream_is_not_a_terminal():
    buf = io.StringIO()
    assert not is_terminal(buf)
    with progress_bar(3, "mean", stream=buf) as bar:
        bar.message("[elastic-mocap] starting")
        for k in range(3):
            bar.update(f"clip {k}", line=f"[{k + 1}/3] clip {k} done")
        bar.update("no line")  # an item without a plain line prints nothing
    assert buf.getvalue().splitlines() == ["[elastic-mocap] starting", "[1/3] clip 0 done", "[2/3] clip 1 done",
                                           "[3/3] clip 2 done"]


def test_a_bar_with_count_current_item_and_eta_on_a_terminal():
    code = ("import time\n"
            "from pipeline.cli.progress import progress_bar\n"
            "with progress_bar(3, 'mean') as bar:\n"
            "    for k in range(3):\n"
            "        time.sleep(0.3)\n"
            "        bar.update(f'clip_{k}.bvh', line=f'PLAIN LINE {k}')\n"
            "        if k == 0:\n"
            "            import warnings; warnings.warn('odd clip')\n")
    rc, _, term = run_on_a_terminal(["-c", code])
    assert rc == 0, term
    # A warning during the bar starts on a line of its own (not glued to the bar's line).
    assert re.search(r"clip_0\.bvh\s*\r?\n[^\r\n]*UserWarning: odd clip", term), term
    assert "PLAIN LINE" not in term
    assert re.search(r"mean\s+\[#+-*\]\s+1/3\s+ETA 00:0\d\s+clip_0\.bvh", term), term
    assert "2/3" in term and "3/3" in term and "clip_2.bvh" in term
    assert "\r" in term  # redrawn in place, not a line per item


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("batch")
    (d / "clips").mkdir()
    for name in ("walk_4steps.bvh", "walk_fast.bvh"):
        shutil.copy(SAMPLES / name, d / "clips" / name)
    return d


def test_batch_prints_its_plain_lines_when_stderr_is_not_a_terminal_and_a_bar_on_one(folder):
    ref = SAMPLES / "walk_6steps.bvh"
    res = cli("batch", "--reference", ref, folder / "clips", folder / "out", "--serial")
    lines = [x for x in res.stderr.splitlines() if x.startswith("[")]
    assert len(lines) == 2
    for k, x in enumerate(sorted(lines)):
        assert re.fullmatch(rf"\[{k + 1}/2\] walk_\w+\.bvh done \d+\.\d\d s", x), x
    # The rerun on a terminal: both clips unchanged, shown on a bar with the count and the current clip.
    rc, out, term = run_on_a_terminal(["-m", "pipeline.cli.main", "batch", "--reference", str(ref),
                                       str(folder / "clips"), str(folder / "out"), "--serial"])
    assert rc == 0, term
    assert not re.search(r"\[\d/2\] walk", term), term
    assert re.search(r"batch\s+\[#+-*\]\s+1/2\s+ETA \d\d:\d\d\s+walk_\w+\.bvh unchanged", term), term
    assert "2/2" in term
    assert "summary:" in out


def test_compare_draws_its_steps_on_a_terminal(tmp_path):
    rc, out, term = run_on_a_terminal(["-m", "pipeline.cli.main", "compare", str(SAMPLES / "walk_4steps.bvh"),
                                       str(SAMPLES / "walk_fast.bvh"), "-o", str(tmp_path / "cmp"),
                                       "--methods", "linear", "--tau", "0.5", "--no-figures"])
    assert rc == 0, term
    assert "[elastic-mocap] linear tau=0.5" not in term  # the plain lines are for logs
    # 1 preparation + tau 0, 0.5 and 1 = 4 steps.
    assert re.search(r"compare\s+\[#+-*\]\s+1/4\s+ETA \d\d:\d\d\s+pair prepared", term), term
    assert re.search(r"3/4\s+ETA \d\d:\d\d\s+linear tau=0\.5", term), term
    assert "4/4" in term and "files in" in out


def test_mean_draws_a_bar_per_karcher_round_on_a_terminal(folder, tmp_path):
    rc, out, term = run_on_a_terminal(["-m", "pipeline.cli.main", "mean", str(folder / "clips"), "-o",
                                       str(tmp_path / "mean.bvh"), "--max-iter", "1", "--workers", "1"])
    assert rc == 0, term
    assert not re.search(r"\] \[\d/2\] walk", term), term  # the plain lines are for logs
    # A bar for the alignments to the starting clip, then one for the first Karcher step.
    for label in ("mean, start", "mean, iteration 1"):
        assert re.search(rf"{label}\s+\[#+-*\]\s+1/2\s+ETA \d\d:\d\d\s+walk_\w+\.bvh", term), term
    assert "2/2" in term and "mean.bvh" in out
