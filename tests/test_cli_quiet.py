"""Small CLI behaviours of issue 26: ``loop -q`` prints nothing; a warning raised twice in one command (the same
check made by two stages) is printed once."""

from __future__ import annotations

from click.testing import CliRunner
from shared_data import SAMPLES

from pipeline.cli.main import main
from pipeline.io.bvh import format_bvh, read_bvh


def test_loop_quiet_prints_nothing(tmp_path):
    res = CliRunner().invoke(main, ["loop", str(SAMPLES / "walk_6steps.bvh"), "-o", str(tmp_path / "c.bvh"), "-q"])
    assert res.exit_code == 0, res.output
    assert res.stdout == "" and res.stderr == ""
    assert read_bvh(tmp_path / "c.bvh").n_frames > 2


def test_a_warning_is_printed_once(tmp_path):
    """A clip walking in place (its root and feet never travel): the landmark stage's speed-gate warning."""
    walk = read_bvh(SAMPLES / "walk_6steps.bvh")
    v = walk.values.copy()
    v[:, :3] = v[0, :3]  # the root stays where it starts
    clip = tmp_path / "in_place.bvh"
    clip.write_text(format_bvh(walk.with_values(v), 6))
    res = CliRunner().invoke(main, ["landmarks", str(clip)])
    lines = [x for x in res.stderr.splitlines() if x.startswith("warning:")]
    assert lines, res.stderr
    assert len(lines) == len(set(lines))


def test_blend_prints_a_summary_as_retime_does(tmp_path):
    """Issue #26: what a blend did, on stderr after the files: its events, span, duration, feet and smoothness."""
    from click.testing import CliRunner

    from pipeline.cli.main import main

    r = CliRunner().invoke(main, ["blend", "sample_bvh/walk_6steps.bvh", "sample_bvh/walk_4steps.bvh", "-o",
                                  str(tmp_path / "m.bvh")])
    assert r.exit_code == 0, r.output
    assert "matched" in r.stderr and "at tau 0.5:" in r.stderr and " s\n" in r.stderr
    assert "planted sliding" in r.stderr and "jerk" in r.stderr
