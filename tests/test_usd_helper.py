"""The USD helper process (pipeline.usd_helper): the same bytes as the in-process export, the in-process error when
the export fails, the in-process bytes when the helper dies, no process left behind; and a CLI retime with --usd
whose own process never loads usd-core."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pipeline.bvh import write_bvh
from pipeline.motion import Joint, Motion, Skeleton
from pipeline.synth import GaitParams, generate
from pipeline.usd import USDC_MAGIC, usd_bytes
from pipeline.usd_helper import UsdHelper

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="the USD helper needs os.fork (POSIX)")


def _motion(frames: int = 12) -> Motion:
    rot = ("Zrotation", "Xrotation", "Yrotation")
    sk = Skeleton((Joint("Hips", -1, (0.0, 90.0, 0.0), ("Xposition", "Yposition", "Zposition", *rot)),
                   Joint("Leg", 0, (0.0, -40.0, 0.0), rot)))  # fmt: skip
    rng = np.random.default_rng(3)
    return Motion(sk, rng.uniform(-60.0, 60.0, size=(frames, sk.n_channels)), 1.0 / 30.0, source="h.bvh")


KW = {"meters_per_unit": 0.01, "metadata": {"method": "test", "energies": [1.0, 0.5]}}


def _gone(pid: int) -> bool:
    try:
        os.waitpid(pid, os.WNOHANG)
    except ChildProcessError:
        return True
    return False


def _no_in_process_export(monkeypatch) -> None:
    """From here on this process cannot export (the helper, forked before, keeps the real function)."""
    import pipeline.usd

    def refuse(*_a, **_k):
        raise AssertionError("exported in-process")

    monkeypatch.setattr(pipeline.usd, "usd_bytes", refuse)


def test_helper_bytes_equal_the_in_process_export_and_it_is_reaped(monkeypatch):
    m = _motion()
    expected = {fmt: usd_bytes(m, fmt=fmt, **KW) for fmt in ("usda", "usdc")}
    with UsdHelper.start() as helper:
        assert helper is not None
        _no_in_process_export(monkeypatch)
        text = helper.submit(m, **KW)
        assert text() == expected["usda"]
        assert text() is text()  # made once
        crate = helper.submit(m, fmt="usdc", **KW)()  # a second request to the same helper
        assert crate.startswith(USDC_MAGIC)
        assert crate == expected["usdc"]
        pid = helper.pid
    assert helper.closed and _gone(pid)


def test_a_one_request_helper_exits_after_its_answer():
    m = _motion()
    helper = UsdHelper.start(max_requests=1)
    assert helper is not None
    try:
        assert helper.submit(m, **KW)() == usd_bytes(m, **KW)
        for _ in range(200):  # it exits by itself, without being closed
            done, _ = os.waitpid(helper.pid, os.WNOHANG)
            if done:
                break
            time.sleep(0.01)
        assert done == helper.pid
        assert helper.submit(m, fmt="usdc", **KW)() == usd_bytes(m, fmt="usdc", **KW)  # in-process
    finally:
        helper.close()


def test_an_export_error_is_raised_in_the_caller_as_without_the_helper():
    m = _motion()
    with pytest.raises(ValueError, match="Y-up or Z-up") as plain:
        usd_bytes(m, up_axis="X", **KW)
    with UsdHelper.start() as helper:
        pending = helper.submit(m, up_axis="X", **KW)
        with pytest.raises(ValueError, match="Y-up or Z-up") as via_helper:
            pending()
    assert str(via_helper.value) == str(plain.value)


@pytest.mark.parametrize("when", ["before the request", "after the request"])
def test_a_dead_helper_gives_the_in_process_bytes(when: str):
    m = _motion()
    helper = UsdHelper.start()
    assert helper is not None
    try:
        if when == "before the request":
            os.kill(helper.pid, signal.SIGKILL)
            time.sleep(0.05)
        pending = helper.submit(m, **KW)
        if when == "after the request":
            os.kill(helper.pid, signal.SIGKILL)
        assert pending() == usd_bytes(m, **KW)
        assert helper.closed  # a failed helper is not asked again
        assert helper.submit(m, **KW)() == usd_bytes(m, **KW)
    finally:
        helper.close()
    assert _gone(helper.pid)


def test_a_read_after_close_or_an_unpicklable_request_exports_in_process():
    m = _motion()
    helper = UsdHelper.start()
    assert helper is not None
    pending = helper.submit(m, **KW)
    helper.close()
    with open(os.devnull, "rb") as f1, open(__file__, "rb") as f2:  # may take the closed pipes' numbers
        assert f1.fileno() > 0 and f2.fileno() > 0
        assert pending() == usd_bytes(m, **KW)

    class LocalMotion(Motion):  # a local class cannot be pickled
        pass

    local = LocalMotion(m.skeleton, m.values, m.frame_time_s, source=m.source)
    with UsdHelper.start() as helper:
        assert helper.submit(local, **KW)() == usd_bytes(m, **KW)
        assert not helper.closed  # the helper itself did not fail: the next request goes to it
        assert helper.submit(m, **KW)() == usd_bytes(m, **KW)


def test_closing_a_helper_that_never_answered_stops_it():
    helper = UsdHelper.start()
    assert helper is not None
    helper.close()  # still loading usd-core: killed, not waited for
    assert _gone(helper.pid)


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    d = tmp_path_factory.mktemp("helper_clips")
    write_bvh(generate(GaitParams(n_steps=6, fps=60.0, seed=1))[0], d / "a.bvh")
    write_bvh(generate(GaitParams(n_steps=6, fps=60.0, cadence=96.0, seed=2))[0], d / "b.bvh")
    return d


def _cli(args: list[str], env_extra: dict[str, str] | None = None) -> list[str]:
    """Run the CLI in a child Python that prints, at its exit, whether it loaded any pxr module itself."""
    code = (
        "import atexit, sys\n"
        "atexit.register(lambda: print('PXR_LOADED', any(m == 'pxr' or m.startswith('pxr.') for m in sys.modules)))\n"
        "from pipeline.cli import main\n"
        f"sys.argv = ['elastic-mocap', *{args!r}]\n"
        "main()\n"
    )
    env = {**os.environ, **(env_extra or {})}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, env=env)
    assert out.returncode == 0, out.stderr
    return out.stdout.splitlines()


@pytest.mark.parametrize("command", ["retime", "blend"])
def test_cli_with_usd_writes_the_in_process_bytes_without_loading_usd_core(clips, tmp_path, command):
    a, b = str(clips / "a.bvh"), str(clips / "b.bvh")
    pair = ["--reference", a, b] if command == "retime" else [a, b]
    outputs = {}
    for helper in ("1", "0"):
        out = tmp_path / helper
        lines = _cli([command, "-q", *pair, "-o", str(out / "o.bvh"), "--usd", str(out / "o.usda")],
                     {"ELASTIC_MOCAP_USD_HELPER": helper})  # fmt: skip
        assert lines[-1] == f"PXR_LOADED {helper == '0'}"
        outputs[helper] = {p.name: p.read_bytes() for p in sorted(out.iterdir())}
    assert sorted(outputs["1"]) == ["o.bvh", "o.bvh.json", "o.usda"]
    assert outputs["1"] == outputs["0"]
    assert outputs["1"]["o.usda"].startswith(b"#usda 1.0")


def _children() -> set[int]:
    tid = os.getpid()
    return {int(x) for x in Path(f"/proc/{tid}/task/{tid}/children").read_text().split()}


def test_cli_with_export_usd_in_the_config_uses_the_helper_too(clips, tmp_path):
    cfg = tmp_path / "usd.yaml"
    cfg.write_text("export:\n  usd: true\n")
    lines = _cli(["retime", "-q", "--config", str(cfg), "--reference", str(clips / "a.bvh"), str(clips / "b.bvh"),
                  "-o", str(tmp_path / "o.bvh")])  # fmt: skip
    assert lines[-1] == "PXR_LOADED False"
    assert (tmp_path / "o.usda").read_bytes().startswith(b"#usda 1.0")


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="reads the child list from /proc")
def test_a_failed_job_leaves_no_helper_behind(clips, tmp_path):
    from click.testing import CliRunner

    from pipeline.cli import main

    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n")
    before = _children()
    res = CliRunner().invoke(main, ["retime", "-q", "--reference", str(clips / "a.bvh"), str(bad),
                                    "-o", str(tmp_path / "o.bvh"), "--usd", str(tmp_path / "o.usda")])  # fmt: skip
    assert res.exit_code == 1, res.output
    assert _children() <= before
    assert not list(tmp_path.glob("o.*"))


def test_cli_binary_usd_through_the_helper_is_a_crate_made_once(clips, tmp_path):
    lines = _cli(["retime", "-q", "--reference", str(clips / "a.bvh"), str(clips / "b.bvh"),
                  "-o", str(tmp_path / "o.bvh"), "--usd", str(tmp_path / "o.usdc")])  # fmt: skip
    assert lines[-1] == "PXR_LOADED False"  # the job asked the helper for a crate: nothing rebuilt in-process
    from pxr import Usd, UsdSkel

    data = (tmp_path / "o.usdc").read_bytes()
    assert data.startswith(USDC_MAGIC)
    stage = Usd.Stage.Open(str(tmp_path / "o.usdc"))
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/Motion/Animation"))
    assert len(anim.GetRotationsAttr().GetTimeSamples()) > 100
