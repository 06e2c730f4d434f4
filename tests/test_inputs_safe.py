"""Inputs are never overwritten (issue 14): every command that writes refuses an output that is an input (directly,
through a symlink, through ``..``) before any work, with one line naming both paths, exit 1, inputs unchanged;
outputs that cannot be written fail at once; a failed rerun keeps the previous run's files byte for byte."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from cli_run import run_cli

from pipeline.config import Config
from pipeline.io import atomic
from pipeline.io.atomic import write_files_atomic
from pipeline.io.safe_paths import OverwriteError
from pipeline.jobs.retime_blend import retime_job, write_outputs


def _snapshot(paths) -> dict[Path, bytes]:
    return {Path(p): Path(p).read_bytes() for p in paths}


def _assert_refused(rc: int, err: str, out_path, in_path, before: dict[Path, bytes]) -> None:
    lines = err.strip().splitlines()
    assert rc == 1, err
    assert len(lines) == 1 and lines[0].startswith("error: refusing to write"), err
    assert str(out_path) in lines[0] and str(in_path) in lines[0], lines[0]
    assert "Traceback" not in err
    for p, data in before.items():
        assert p.read_bytes() == data, f"{p} changed"


def _aliases(target: Path, tmp: Path, suffix: str) -> dict[str, Path]:
    """Three spellings of ``target``: itself, a symlink to it (named with ``suffix``), a path through ``..``."""
    (tmp / "sub").mkdir(exist_ok=True)
    link = tmp / f"link{suffix}"
    if not link.exists():
        link.symlink_to(target)
    return {"direct": target, "symlink": link, "dotdot": target.parent / "sub" / ".." / target.name}


@pytest.fixture
def work(two_walks, tmp_path) -> dict[str, Path]:
    """Fresh copies of the clips in tmp_path (the tests point outputs at them)."""
    out = {}
    for k, p in two_walks.items():
        q = tmp_path / p.name
        q.write_bytes(p.read_bytes())
        out[k] = q
    return out


@pytest.mark.parametrize("how", ["direct", "symlink", "dotdot"])
@pytest.mark.parametrize("which", ["a", "b"])
def test_retime_refuses_output_onto_an_input(work, tmp_path, how, which):
    before = _snapshot(work.values())
    out = _aliases(work[which], tmp_path, ".bvh")[how]
    rc, _, err = run_cli("retime", "-r", work["a"], work["b"], "-o", out, "-q")
    _assert_refused(rc, err, out, work[which], before)


@pytest.mark.parametrize("how", ["direct", "symlink", "dotdot"])
def test_retime_refuses_usd_and_warp_onto_an_input(work, tmp_path, how):
    """The USD path (through a ``.usda`` symlink to B) and a warp table that is an input are refused too."""
    before = _snapshot(work.values())
    usd = _aliases(work["b"], tmp_path, ".usda")[how]
    if how == "symlink":
        rc, _, err = run_cli("retime", "-r", work["a"], work["b"], "-o", tmp_path / "o.bvh", "--usd", usd)
        _assert_refused(rc, err, usd, work["b"], before)
    # a sidecar OUT.bvh.json that is an input: the input here is a clip named like a sidecar
    side_in = tmp_path / "c.bvh.json"
    side_in.write_bytes(work["b"].read_bytes())
    rc, _, err = run_cli("retime", "-r", work["a"], side_in, "-o", tmp_path / "c.bvh")
    _assert_refused(rc, err, tmp_path / "c.bvh.json", side_in, _snapshot([*work.values(), side_in]))
    assert not (tmp_path / "c.bvh").exists()


@pytest.mark.parametrize("how", ["direct", "symlink", "dotdot"])
def test_blend_refuses_output_onto_an_input(work, tmp_path, how):
    before = _snapshot(work.values())
    out = _aliases(work["a"], tmp_path, ".bvh")[how]
    rc, _, err = run_cli("blend", work["a"], work["b"], "--tau", "0.5", "-o", out)
    _assert_refused(rc, err, out, work["a"], before)


@pytest.mark.parametrize("how", ["direct", "symlink", "dotdot"])
def test_compare_refuses_a_folder_that_holds_an_input_it_would_write(work, tmp_path, how):
    d = tmp_path / "cmp"
    d.mkdir()
    victim = d / "linear_tau0.5.bvh"  # a file compare writes into its folder
    if how == "symlink":
        victim.symlink_to(work["a"])
        args, inp = (work["a"], work["b"], "-o", d), work["a"]
    else:
        victim.write_bytes(work["a"].read_bytes())
        out_dir = d if how == "direct" else d / ".." / "cmp"
        args, inp = (victim, work["b"], "-o", out_dir), victim
    before = _snapshot([*work.values(), victim])
    rc, _, err = run_cli("compare", *args, "--no-figures", "-q")
    _assert_refused(rc, err, "linear_tau0.5.bvh", inp, before)
    assert sorted(p.name for p in d.iterdir()) == ["linear_tau0.5.bvh"]


@pytest.mark.parametrize("how", ["direct", "symlink", "dotdot"])
def test_run_refuses_output_onto_an_input(work, tmp_path, how):
    out = _aliases(work["b"], tmp_path, ".bvh")[how]
    cfg = tmp_path / "job.yaml"
    cfg.write_text(f"job:\n  kind: retime\n  reference: {work['a']}\n  clip: {work['b']}\n  output: {out}\n")
    before = _snapshot([*work.values(), cfg])
    rc, _, err = run_cli("run", cfg, "-q")
    _assert_refused(rc, err, Path(os.path.normpath(out)) if how != "symlink" else out, work["b"], before)
    rc2, _, err2 = run_cli("run", "--config", cfg, "-q")  # the --config spelling does the same
    assert (rc2, err2) == (rc, err)


@pytest.mark.parametrize("how", ["direct", "symlink", "dotdot"])
def test_synth_refuses_to_write_its_config(tmp_path, how):
    """synth's ground truth OUT.bvh.json that is the --config file (JSON is YAML) is refused."""
    cfg = tmp_path / "w.bvh.json"
    cfg.write_text('{"export": {"precision": 3}}\n')
    alias = _aliases(cfg, tmp_path, ".bvh.json")[how]
    out = alias.with_name(alias.name[: -len(".json")])
    before = _snapshot([cfg])
    rc, _, err = run_cli("synth", out, "--steps", "2", "--config", alias)
    _assert_refused(rc, err, alias, alias, before)
    assert not out.exists()


def test_synth_config_sets_precision(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("export:\n  precision: 2\n")
    rc, _, err = run_cli("synth", tmp_path / "w.bvh", "--steps", "2", "--fps", "30", "--config", cfg)
    assert rc == 0, err
    row = (tmp_path / "w.bvh").read_text().split("Frame Time:")[1].splitlines()[1].split()
    assert all(len(v.split(".")[1]) == 2 for v in row if "." in v)


def test_curves_refuses_a_folder_that_is_a_file_before_work(tmp_path):
    f = tmp_path / "afile"
    f.write_bytes(b"keep")
    rc, _, err = run_cli("curves", "--resolution", "low", "-o", f / "figs")
    fig = f / "figs" / "curves2d_fig6_1_open_curves.png"
    assert rc == 1 and err.strip() == f"error: cannot write the figure {fig}: {f} is a file, not a folder"
    assert f.read_bytes() == b"keep"


@pytest.mark.parametrize(("args", "needle"), [
    (["-o", "{t}/afile/x.bvh"], "{t}/afile is a file, not a folder"),
    (["-o", "{t}/out.usda"], "the name must end in .bvh"),
    (["-o", "{t}/o.bvh", "--warp-out", "{t}/w.txt"], "the name must end in .json or .csv"),
    (["-o", "{t}/o.bvh", "--warp-out", "{t}/o.bvh.json"], "twice"),
])
def test_retime_checks_outputs_before_work(work, tmp_path, args, needle):
    (tmp_path / "afile").write_bytes(b"x")
    args = [a.replace("{t}", str(tmp_path)) for a in args]
    rc, out, err = run_cli("retime", "-r", work["a"], work["b"], *args)  # no -q: no progress line may appear
    assert rc == 1 and needle.replace("{t}", str(tmp_path)) in err and len(err.strip().splitlines()) == 1, err
    assert not list(tmp_path.glob("o.*")) and not (tmp_path / "out.usda").exists()


def test_unwritable_folder_is_refused(work, tmp_path, monkeypatch):
    """As root, permission bits do not stop a write, so the check asks ``os.access``; here it is told the folder
    is read-only (the one fake in this file: the real thing cannot be had as root)."""
    ro = tmp_path / "ro"
    ro.mkdir()
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, m, **kw: False if Path(p) == ro else real(p, m, **kw))
    rc, _, err = run_cli("blend", work["a"], work["b"], "-o", ro / "x.bvh")
    assert rc == 1 and f"the folder {ro} is not writable" in err


def test_landmarks_plot_into_a_file(work, tmp_path):
    rc, _, err = run_cli("landmarks", work["a"], "--plot", work["b"] / "lm.png")
    assert rc == 1 and err.strip() == f"error: cannot write --plot {work['b'] / 'lm.png'}: {work['b']} is a file, " \
        "not a folder"


def test_api_entry_points_refuse(work, tmp_path):
    res = retime_job(work["a"], work["b"], Config())
    before = _snapshot(work.values())
    with pytest.raises(OverwriteError, match="it is the input"):
        write_outputs(res, work["b"])
    with pytest.raises(OverwriteError, match="it is the input"):
        write_outputs(res, tmp_path / "o.bvh", warp_path=tmp_path / "sub" / ".." / "a.bvh.csv",
                      inputs=[tmp_path / "a.bvh.csv"])
    assert _snapshot(work.values()) == before


def test_failed_rerun_keeps_the_previous_outputs(work, tmp_path):
    """A rerun whose last file cannot be written leaves the previous run's BVH and sidecar byte for byte.

    The failure is real: the last file's name is so long (250 characters) that its temporary file beside it
    (``.NAME.XXXX.tmp``) exceeds the file system's 255-byte name limit, so the low-level write of that file
    fails after the others were made.
    """
    out = tmp_path / "o.bvh"
    rc, _, err = run_cli("retime", "-r", work["a"], work["b"], "-o", out, "--warp-out", tmp_path / "w.csv", "-q")
    assert rc == 0, err
    before = _snapshot([out, tmp_path / "o.bvh.json", tmp_path / "w.csv"])
    long_warp = tmp_path / ("w" * 246 + ".csv")
    rc, _, err = run_cli("retime", "-r", work["a"], work["b"], "-o", out, "--warp-out", long_warp, "--end", "1.5", "-q")
    assert rc == 1 and "name too long" in err.lower(), err
    assert _snapshot(before) == before
    assert not long_warp.exists()
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []  # no temporaries, backups


def test_write_files_atomic_restores_when_a_replace_fails(tmp_path, monkeypatch):
    """The replace phase: the first targets are already the new files when the last replace fails; they are put
    back from their backups (and a new target that had no earlier file is removed). The failure is injected by
    wrapping ``os.replace`` for the last target only (a replace that fails on its own cannot be arranged as
    root); everything else runs for real."""
    old = {tmp_path / "x.bvh": b"old x", tmp_path / "x.bvh.json": b"old json"}
    for p, data in old.items():
        p.write_bytes(data)
    last = tmp_path / "w.json"
    real = os.replace

    def replace(src, dst):
        if Path(dst) == last:
            raise OSError(28, "No space left on device", str(dst))
        return real(src, dst)

    monkeypatch.setattr(atomic.os, "replace", replace)
    plan = [(tmp_path / "x.bvh", b"new x"), (tmp_path / "new.usda", b"new usd"), (tmp_path / "x.bvh.json", b"new"),
            (last, b"table")]
    with pytest.raises(OSError, match="No space"):
        write_files_atomic(plan)
    assert {p: p.read_bytes() for p in old} == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.bvh", "x.bvh.json"]
    monkeypatch.setattr(atomic.os, "replace", real)
    assert write_files_atomic(plan) == [p for p, _ in plan]
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == {p.name: d for p, d in plan}


def test_a_path_through_a_missing_folder_and_dotdot_is_the_folder_it_resolves_to(tmp_path):
    """``in/new/..`` names ``in`` once a writer makes ``in/new``: the check must not wait for that."""
    from pipeline.io.safe_paths import same_file

    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "a.bvh").write_text("x")
    assert same_file(tmp_path / "in" / "new" / ".." / "a.bvh", tmp_path / "in" / "a.bvh")
    assert not same_file(tmp_path / "in" / "new" / "a.bvh", tmp_path / "in" / "a.bvh")
