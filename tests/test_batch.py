"""Batch retiming (docs/design.md section 6, "Batch"): failure isolation, byte-identical executors, resuming after a
real signal, path safety, the skip rule and its partial / crop modes."""

from __future__ import annotations

import csv
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from shared_data import synth_clip

from pipeline.batch import STATE_NAME, BatchError, format_table, run_batch
from pipeline.batch.summary import DONE
from pipeline.cli.main import main
from pipeline.config import Config, load_config
from pipeline.io.bvh import read_bvh
from pipeline.landmarks.knee_crossings import LandmarkOptions
from pipeline.landmarks.manual import landmarks_for

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "pipeline.cli.main"]  # run from ROOT: this checkout's package
CFG = Config()
#: The paper's landmarks (the first three knee crossings) with whole clips: the skip rule and its partial / crop
#: modes.
CFG_FIRST3 = load_config(None, {"landmarks": {"select": "first:3"}, "match": {"ends": "fixed"}})


def _good_tree(root: Path, n: int = 3) -> Path:
    """n good clips (same step count as the reference, other cadences), one in a subfolder."""
    cadences = [100.0, 120.0, 105.0, 115.0, 95.0, 125.0, 110.0, 98.0, 118.0, 102.0]
    for i in range(n):
        synth_clip(root / ("walks" if i % 2 else "") / f"clip{i:02d}.bvh", cadence=cadences[i % len(cadences)], seed=i,
              jitter_deg=0.5)
    return root


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    return synth_clip(tmp_path_factory.mktemp("ref") / "ref.bvh", cadence=110.0)


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        yield c


def _files(root: Path) -> dict[str, bytes]:
    skip = {"summary.json", "summary.csv", STATE_NAME}
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name not in skip}


def _verdict(row: dict) -> str:
    """A row's status, or ``unchanged`` where a rerun reused the first run's row (status kept, ``reused`` set)."""
    return "unchanged" if row.get("reused") else row["status"]


def _summary(out: Path) -> dict[str, dict]:
    return {r["clip"]: r for r in json.loads((out / "summary.json").read_text())["clips"]}


def test_bad_clips_are_reported_and_the_others_done(tmp_path, reference):
    src = _good_tree(tmp_path / "in", 2)
    good = (src / "clip00.bvh").read_text()
    (src / "broken.bvh").write_text(good[: len(good) // 2])  # truncated in the MOTION rows
    # another rig is retimed (issue #28: matched on its body landmarks); a rig without findable legs is refused
    (src / "other_skeleton.bvh").write_text(good.replace("JOINT LeftFoot", "JOINT LeftAnkle"))
    (src / "no_legs.bvh").write_text(good.replace("JOINT LeftUpLeg", "JOINT Bone1").replace("JOINT LeftLeg",
                                                                                            "JOINT Bone2"))
    synth_clip(src / "six_steps.bvh", n_steps=8, cadence=110.0)  # more knee crossings than the reference
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["batch", "-r", str(reference), str(src), str(out), "--serial"])
    assert res.exit_code == 1, res.output
    rows = _summary(out)
    assert set(rows) == {"clip00.bvh", "walks/clip01.bvh", "broken.bvh", "other_skeleton.bvh", "no_legs.bvh",
                         "six_steps.bvh"}
    assert {rows["clip00.bvh"]["status"], rows["walks/clip01.bvh"]["status"]} <= {"done", "done-with-warnings"}
    assert rows["broken.bvh"]["status"] == "failed" and "BVHError" in rows["broken.bvh"]["reason"]
    assert rows["other_skeleton.bvh"]["status"] in ("done", "done-with-warnings")
    assert rows["no_legs.bvh"]["status"] == "failed" and "knee" in rows["no_legs.bvh"]["reason"].lower()
    six = rows["six_steps.bvh"]
    n_ref = landmarks_for(read_bvh(reference), LandmarkOptions.from_config(CFG.landmarks, CFG.unroll)).n_events
    n_six = landmarks_for(read_bvh(src / "six_steps.bvh"), LandmarkOptions.from_config(CFG.landmarks)).n_events
    assert n_six != n_ref
    # The default (select: matched, free ends) retimes it over the common part, and says so.
    # (its warp may be warned about, e.g. slow stretches at the cut: done, with or without warnings)
    assert six["status"] in ("done", "done-with-warnings") and six["mode"] == "common part"
    assert f"{n_six} in the clip, {n_ref} in the reference" in six["reason"] and "common part" in six["reason"]
    assert six["events_matched"] >= 2 * n_ref - 1 and six["events_unmatched"] >= 2 * (n_six - n_ref) - 1
    # Outputs exist for the good clips only; the BVH is the reference's length at its rate.
    names = sorted(_files(out))
    assert names == ["clip00.bvh", "clip00.bvh.json", "other_skeleton.bvh", "other_skeleton.bvh.json",
                     "six_steps.bvh", "six_steps.bvh.json", "walks/clip01.bvh", "walks/clip01.bvh.json"]
    out_motion = read_bvh(out / "walks" / "clip01.bvh")
    ref_motion = read_bvh(reference)
    assert out_motion.n_frames == ref_motion.n_frames
    assert out_motion.frame_time_s == pytest.approx(ref_motion.frame_time_s)
    sidecar = json.loads((out / "walks" / "clip01.bvh.json").read_text())
    assert sidecar["clip"] == "walks/clip01.bvh" and sidecar["reference"] == "ref.bvh"
    # summary.csv agrees with the files and with the clips themselves.
    with open(out / "summary.csv", newline="") as fh:
        table = {r["clip"]: r for r in csv.DictReader(fh)}
    assert {k: v["status"] for k, v in table.items()} == {k: v["status"] for k, v in rows.items()}
    src_frames = read_bvh(src / "walks" / "clip01.bvh").n_frames
    assert int(table["walks/clip01.bvh"]["frames_in"]) == src_frames
    assert int(table["walks/clip01.bvh"]["frames_out"]) == ref_motion.n_frames
    assert float(table["walks/clip01.bvh"]["residual_max_ms"]) < 1000 * ref_motion.frame_time_s
    counts = json.loads((out / "summary.json").read_text())["counts"]
    assert counts.get("done", 0) + counts.get("done-with-warnings", 0) == 4 and counts["failed"] == 2


def test_executors_give_byte_identical_outputs(tmp_path, reference, cluster):
    src = _good_tree(tmp_path / "in", 4)
    outs = {}
    for kind, kw in [("serial", {}), ("pool", {"workers": 2}), ("dask", {"scheduler": cluster.scheduler_address})]:
        outs[kind] = tmp_path / kind
        res = run_batch(reference, src, outs[kind], CFG, executor=kind, usd=True, **kw)
        assert [r["status"] for r in res.rows] == ["done"] * 4, res.rows
        # One BLAS thread in every executor (threadpoolctl, as seen inside the process that ran the clip).
        assert {r["blas_threads"] for r in res.rows} == {1}
    serial = _files(outs["serial"])
    assert len(serial) == 12 and any(k.endswith(".usda") for k in serial)
    assert _files(outs["pool"]) == serial
    assert _files(outs["dask"]) == serial


def _wait_for_state(out: Path, proc: subprocess.Popen, timeout_s: float = 60.0) -> int:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        try:
            n = len(json.loads((out / STATE_NAME).read_text())["clips"])
        except (OSError, ValueError, KeyError):
            n = 0
        if n >= 1:
            return n
        if proc.poll() is not None:
            pytest.fail(f"batch ended before it could be interrupted: {proc.communicate()}")
        time.sleep(0.01)
    pytest.fail("no clip finished in time")


@pytest.mark.parametrize(("sig", "executor"), [(signal.SIGTERM, ["--serial"]), (signal.SIGINT, ["--workers", "2"])])
def test_interrupted_run_resumes_without_redoing(tmp_path, reference, sig, executor):
    src = _good_tree(tmp_path / "in", 8)
    out = tmp_path / "out"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(ROOT / ".numba_cache")}
    proc = subprocess.Popen([*CLI, "batch", "-r", str(reference), str(src), str(out), *executor], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    _wait_for_state(out, proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    assert not [p for p in tmp_path.rglob("*") if p.name.endswith(".tmp")]
    state = json.loads((out / STATE_NAME).read_text())["clips"]
    assert 1 <= len(state) < 8
    first = {rel: (out / rel).stat().st_mtime_ns for rel in state}
    for rel, entry in state.items():  # every recorded clip is complete
        assert set(entry["files"]) == {rel, rel + ".json"}
        assert all((out / f).is_file() for f in entry["files"])
    rows = _summary(out)
    assert sum(r["status"] == "pending" for r in rows.values()) == 8 - len(state)

    res = run_batch(reference, src, out, CFG, executor="serial")
    by = {r["output"]: _verdict(r) for r in res.rows}
    assert {k for k, v in by.items() if v == "unchanged"} == set(state)
    assert {k for k, v in by.items() if v in DONE} == set(by) - set(state)
    assert {rel: (out / rel).stat().st_mtime_ns for rel in state} == first
    assert not [p for p in tmp_path.rglob("*") if p.name.endswith(".tmp")]

    # A new reference (another cadence) redoes everything; --force too.
    new_ref = synth_clip(tmp_path / "ref2" / "ref.bvh", cadence=104.0)
    res = run_batch(new_ref, src, out, CFG, executor="serial")
    assert all(r["status"] in DONE and not r["reused"] for r in res.rows), res.rows
    res = run_batch(new_ref, src, out, CFG, executor="serial", force=True)
    assert all(r["status"] in DONE and not r["reused"] for r in res.rows), res.rows


def test_unchanged_clip_rerun_and_editedsynth_clip(tmp_path, reference):
    src = _good_tree(tmp_path / "in", 2)
    out = tmp_path / "out"
    run_batch(reference, src, out, CFG, executor="serial")
    before = (out / "clip00.bvh").read_bytes()
    synth_clip(src / "walks" / "clip01.bvh", cadence=90.0, seed=7)  # the content changes
    (out / "clip00.bvh").write_bytes(before)  # rewritten, same bytes: still unchanged
    res = run_batch(reference, src, out, CFG, executor="serial")
    assert {r["clip"]: _verdict(r) for r in res.rows} == {"clip00.bvh": "unchanged", "walks/clip01.bvh": "done"}
    (out / "clip00.bvh").unlink()  # a missing output is redone
    res = run_batch(reference, src, out, CFG, executor="serial")
    assert {r["clip"]: _verdict(r) for r in res.rows} == {"clip00.bvh": "done", "walks/clip01.bvh": "unchanged"}
    assert (out / "clip00.bvh").read_bytes() == before


@pytest.mark.parametrize("output", ["../x.bvh", "a/../../x.bvh", "/tmp/elastic-mocap-escape.bvh"])
@pytest.mark.parametrize("fmt", ["csv", "yaml"])
def test_manifest_outputs_outside_out_dir_are_refused(tmp_path, reference, output, fmt):
    src = _good_tree(tmp_path / "in", 1)
    man = tmp_path / f"jobs.{fmt}"
    if fmt == "csv":
        man.write_text(f"clip,output\nclip00.bvh,{output}\n")
    else:
        man.write_text(f"jobs:\n  - clip: clip00.bvh\n    output: '{output}'\n")
    out = tmp_path / "out"
    with pytest.raises(BatchError, match=r"refused"):
        run_batch(reference, src, out, CFG, manifest=man, executor="serial")
    res = CliRunner().invoke(main, ["batch", "-r", str(reference), str(src), str(out), "--manifest", str(man),
                                    "--serial"])
    assert res.exit_code == 1 and "refused" in res.output
    assert not (tmp_path / "x.bvh").exists() and not Path("/tmp/elastic-mocap-escape.bvh").exists()


def test_manifest_jobs_and_their_outputs(tmp_path, reference):
    src = _good_tree(tmp_path / "in", 2)
    man = tmp_path / "jobs.yaml"
    man.write_text("- clip: walks/clip01.bvh\n  output: renamed/b.bvh\n- clip: clip00.bvh\n")
    out = tmp_path / "out"
    res = run_batch(reference, src, out, CFG, manifest=man, executor="serial")
    assert [(r["clip"], r["output"], r["status"]) for r in res.rows] == [
        ("walks/clip01.bvh", "renamed/b.bvh", "done"), ("clip00.bvh", "clip00.bvh", "done")]
    assert sorted(_files(out)) == ["clip00.bvh", "clip00.bvh.json", "renamed/b.bvh", "renamed/b.bvh.json"]
    man.write_text("- clip: ../elsewhere.bvh\n")
    with pytest.raises(BatchError, match=r"'\.\.' is refused"):
        run_batch(reference, src, out, CFG, manifest=man, executor="serial")


def test_symlinks_escaping_the_trees_are_refused(tmp_path, reference):
    src = _good_tree(tmp_path / "in", 1)
    outside = synth_clip(tmp_path / "elsewhere" / "outside.bvh", cadence=100.0)
    (src / "linked.bvh").symlink_to(outside)
    (src / "sub").mkdir()
    synth_clip(src / "sub" / "inner.bvh", cadence=100.0)
    out = tmp_path / "out"
    out.mkdir()
    escape = tmp_path / "escape"
    escape.mkdir()
    (out / "sub").symlink_to(escape, target_is_directory=True)  # an output folder that leads outside OUT_DIR
    res = run_batch(reference, src, out, CFG, executor="serial")
    rows = {r["clip"]: r for r in res.rows}
    assert rows["clip00.bvh"]["status"] == "done"
    assert rows["linked.bvh"]["status"] == "failed" and "outside IN_DIR" in rows["linked.bvh"]["reason"]
    assert rows["sub/inner.bvh"]["status"] == "failed" and "outside OUT_DIR" in rows["sub/inner.bvh"]["reason"]
    assert list(escape.iterdir()) == []
    assert not (out / "linked.bvh").exists()
    assert res.failed


def test_reference_inside_in_dir_and_out_dir_inside_are_not_jobs(tmp_path):
    src = _good_tree(tmp_path / "in", 2)
    ref = synth_clip(src / "ref.bvh", cadence=110.0)
    out = src / "retimed"
    run_batch(ref, src, out, CFG, executor="serial")
    res = run_batch(ref, src, out, CFG, executor="serial")  # the outputs inside IN_DIR are not new jobs
    assert sorted(r["clip"] for r in res.rows) == ["clip00.bvh", "walks/clip01.bvh"]
    assert {_verdict(r) for r in res.rows} == {"unchanged"}


def _events(motion) -> np.ndarray:
    return landmarks_for(motion, LandmarkOptions.from_config(CFG.landmarks, CFG.unroll)).events_s


@pytest.mark.parametrize("mode", ["partial", "crop"])
def test_count_mismatch_partial_and_crop(tmp_path, reference, mode):
    src = tmp_path / "in"
    synth_clip(src / "long.bvh", n_steps=8, cadence=100.0, seed=3)
    out = tmp_path / mode
    skipped = run_batch(reference, src, tmp_path / "skip", CFG_FIRST3, executor="serial")
    assert skipped.rows[0]["status"] == "skipped"
    res = run_batch(reference, src, out, CFG_FIRST3, executor="serial", mode=mode)
    row = res.rows[0]
    assert row["status"] in DONE and row["mode"] == mode, row
    ref = read_bvh(reference)
    ref_ev = _events(ref)
    got = _events(read_bvh(out / "long.bvh"))
    a0, a1 = row["spans"]["reference"]
    if mode == "partial":
        # Starts where the reference starts; ends after its last common landmark, before the clip's next one.
        assert a0 == 0 and a1 < ref.n_frames
        assert a1 * ref.frame_time_s > ref_ev[-1]
        expect = ref_ev
    else:
        # The span from the first to the last common landmark (plus the margin), on the reference's clock.
        assert a0 * ref.frame_time_s < ref_ev[0] < (a0 + 9) * ref.frame_time_s
        expect = ref_ev - a0 * ref.frame_time_s
    assert row["frames_out"] == a1 - a0 + 1
    # The knee crossings of the output land on the reference's (within a frame), found independently.
    n = min(len(got), len(expect))
    assert n >= len(expect) - 1 >= 1
    k = int(np.argmin(np.abs(got[0] - expect)))
    assert np.max(np.abs(got[:n - k] - expect[k:n])) < 1.5 * ref.frame_time_s


def test_count_mismatch_is_retimed_over_the_common_part_by_default(tmp_path, reference):
    src = tmp_path / "in"
    synth_clip(src / "long.bvh", n_steps=8, cadence=100.0, seed=3)
    res = run_batch(reference, src, tmp_path / "out", CFG, executor="serial")
    row = res.rows[0]
    assert row["status"] in DONE and row["mode"] == "common part" and "common part" in row["reason"], row
    ref = read_bvh(reference)
    span = row["span"]
    assert span["a_frames"] == [0, ref.n_frames - 1]  # the longer clip covers the reference
    assert row["frames_out"] == ref.n_frames and row["events_unmatched"] >= 1
    # The knee crossings of the output land on the reference's (within a frame), found independently.
    # (B walks on where the reference stops: its next step may begin inside the reference's tail.)
    ref_ev, got = _events(ref), _events(read_bvh(tmp_path / "out" / "long.bvh"))
    assert len(got) >= len(ref_ev)
    assert np.max(np.abs(got[:len(ref_ev)] - ref_ev)) < ref.frame_time_s
    assert "m" in format_table(res).splitlines()[1]


def test_bench_quick_figures(tmp_path):
    """bench/batch.py --quick: its clips/s and speed-up are the ratios of its own timings, and its "byte-identical"
    verdict holds when the kept outputs are compared here, also against a serial batch run by the test."""
    bench = ROOT / "bench" / "batch.py"
    keep = tmp_path / "bench"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(ROOT / ".numba_cache")}
    proc = subprocess.run([sys.executable, str(bench), "--quick", "--keep", str(keep)], capture_output=True,
                          text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    n = int(re.search(r"^(\d+) clips,", proc.stdout, re.M).group(1))
    assert n == len(list((keep / "clips").rglob("*.bvh"))) == 4
    runs = {(k, int(w)): (float(s), float(rate)) for k, w, s, rate in
            re.findall(r"^(pool|dask)\s+(\d) worker\(s\):\s+([\d.]+) s\s+([\d.]+) clips/s", proc.stdout, re.M)}
    assert set(runs) == {("pool", 1), ("pool", 2), ("dask", 1), ("dask", 2)}, proc.stdout
    for seconds, rate in runs.values():
        assert seconds > 0 and rate == pytest.approx(n / seconds, rel=2e-3, abs=2e-3)
    speedups = dict(re.findall(r"^(pool|dask)\s+speed-up 2 vs 1 workers: ([\d.]+)x", proc.stdout, re.M))
    for kind in ("pool", "dask"):
        s1, s2 = runs[(kind, 1)][0], runs[(kind, 2)][0]
        # The printed seconds are rounded to 0.5 ms, the printed ratio to 0.0005: the ratio of the printed
        # seconds may differ from it by their relative rounding errors.
        tol = (s1 / s2) * (0.0005 / s1 + 0.0005 / s2) + 0.0005
        assert float(speedups[kind]) == pytest.approx(s1 / s2, abs=1.01 * tol)
    assert re.search(r"^byte-identical: yes \((\d+) files", proc.stdout, re.M).group(1) == str(2 * n)
    serial = run_batch(keep / "reference.bvh", keep / "clips", tmp_path / "serial", CFG, executor="serial")
    assert [r["status"] for r in serial.rows] == ["done"] * n
    expect_files = _files(tmp_path / "serial")
    assert len(expect_files) == 2 * n
    for kind, w in runs:
        assert _files(keep / f"out_{kind}{w}") == expect_files, (kind, w)
