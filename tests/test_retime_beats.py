"""Retime onto beats or a tempo (issue #28): B's steps land on the given times, the warp stays smooth.

The steps are found again in the written file by the tests' own FK (tests/fk_reference.py: zero crossings of the
knee signal, no gates), and the smoothness from the warp table and the file's joints.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from click.testing import CliRunner
from fk_reference import knee_zero_crossings, world_positions
from shared_data import BANDAI, needs_bandai

from pipeline.cli.main import main
from pipeline.config import Config
from pipeline.io.bvh import parse_bvh, read_bvh
from pipeline.jobs.beats import BeatsError, read_beats, retime_to_times_job

WALK = "dataset-1_walk_normal_001.bvh"
KNEES, HIPS = ("LowerLeg_L", "LowerLeg_R"), ("UpperLeg_L", "UpperLeg_R")


def rising_tempo(n: int, start_bpm: float = 90.0, end_bpm: float = 110.0, t0: float = 0.4) -> np.ndarray:
    """n beats whose tempo rises linearly (per beat) from start_bpm to end_bpm."""
    periods = 60.0 / np.linspace(start_bpm, end_bpm, n - 1)
    return t0 + np.concatenate([[0.0], np.cumsum(periods)])


def steps_on_beats(res, beats: np.ndarray) -> np.ndarray:
    """Distance (output frames) from each beat to the nearest knee crossing of the written file."""
    out = parse_bvh(res.files["bvh"].decode(), "out")
    z = knee_zero_crossings(world_positions(out), [j.name for j in out.skeleton.joints], KNEES, HIPS)
    z = z + res.record["span"]["a_frames"][0]  # the file's frame 0 is this frame of the music's timeline
    dt = out.frame_time_s
    return np.array([np.min(np.abs(z - t / dt)) for t in beats])


def smoothness(res) -> tuple[float, float]:
    """The speed ratio's rate of change (p99, per second, from the warp table) and the joints' median jerk of the
    file against B's, scaled by the mean speed ratio cubed (the tests' own FK)."""
    t = res.warp_table
    a_t, b_t = np.asarray(t["a_time_s"]), np.asarray(t["b_time_s"])
    s = np.diff(b_t) / np.diff(a_t)
    rate = np.abs(np.diff(s)) / np.diff(a_t)[1:]
    out = parse_bvh(res.files["bvh"].decode(), "out")
    b = read_bvh(BANDAI / WALK)
    b0, b1 = int(np.floor(min(t["b_frame"]))), int(np.ceil(max(t["b_frame"])))
    jo = np.linalg.norm(np.diff(world_positions(out), 3, axis=0), axis=-1) / out.frame_time_s**3
    jb = np.linalg.norm(np.diff(world_positions(b)[b0:b1 + 1], 3, axis=0), axis=-1) / b.frame_time_s**3
    r = (b_t[-1] - b_t[0]) / (a_t[-1] - a_t[0])
    return float(np.percentile(rate, 99)), float(np.median(jo) / (r**3 * np.median(jb)))


@needs_bandai
def test_a_walk_at_100_bpm_steps_on_every_beat():
    res = retime_to_times_job(BANDAI / WALK, Config(), bpm=100.0)
    beats = np.asarray(res.record["beats_s"])
    np.testing.assert_allclose(np.diff(beats), 0.6, atol=1e-12)
    assert steps_on_beats(res, beats).max() <= 1.0
    rate, jerk = smoothness(res)
    assert rate <= 3.0 * 1.02 and jerk <= 1.25
    # the whole of B at that tempo: its first and last frames are shown
    t = res.warp_table
    assert min(t["b_frame"]) < 1.0 and max(t["b_frame"]) > read_bvh(BANDAI / WALK).n_frames - 2


@needs_bandai
def test_a_walk_on_a_tempo_rising_from_90_to_110_bpm(tmp_path):
    n = len(json.loads(json.dumps(retime_to_times_job(BANDAI / WALK, Config(), bpm=100.0).record["beats_s"])))
    beats = rising_tempo(n)
    path = tmp_path / "beats.txt"
    path.write_text("# a tempo from 90 to 110 bpm\n" + "\n".join(f"{t:.6f}" for t in beats) + "\n")
    res = retime_to_times_job(BANDAI / WALK, Config(), beats_s=read_beats(path))
    # the output starts on the first beat and ends on the last: a crossing on the file's first or last frame is
    # no sign change inside it, so those two are read off the warp table (B's step frames shown there)
    assert steps_on_beats(res, beats)[1:-1].max() <= 1.0
    t = res.warp_table
    steps = res.record["steps_b_frames"]
    shown = np.interp(beats[[0, -1]], t["a_time_s"], t["b_frame"])
    assert np.abs(shown - np.asarray(steps)[[0, -1]]).max() <= 1.0
    rate, jerk = smoothness(res)
    assert rate <= 3.0 * 1.02 and jerk <= 1.25
    # the output spans the beats given, on the music's timeline
    assert t["a_time_s"][0] >= beats[0] - 1e-9 and t["a_time_s"][-1] <= beats[-1] + 1e-9
    assert t["a_time_s"][0] - beats[0] < 1 / 30 and beats[-1] - t["a_time_s"][-1] < 1 / 30


@needs_bandai
def test_a_tempo_b_cannot_follow_is_warned_about_naming_the_beats():
    beats = np.array([0.0, 0.5, 0.6, 1.1, 5.0, 5.5])  # one 0.1 s step (fast), one 3.9 s step (slow)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        retime_to_times_job(BANDAI / WALK, Config(), beats_s=beats)
    said = [str(w.message) for w in caught if "between beats" in str(w.message)]
    assert any("faster" in m and "beats 2 and 3" in m for m in said)
    assert any("slower" in m and "beats 4 and 5" in m for m in said)


def test_beat_files_one_per_line_or_csv_and_their_errors(tmp_path):
    p = tmp_path / "b.csv"
    p.write_text("bar,time_s\n1,0.5\n1,1.0\n2,1.5\n")
    np.testing.assert_allclose(read_beats(p), [0.5, 1.0, 1.5])
    p.write_text("0.5\n\n1.0  # a comment\n")
    np.testing.assert_allclose(read_beats(p), [0.5, 1.0])
    p.write_text("0.5\n0.4\n")
    with pytest.raises(BeatsError, match=r"b.csv:2: beat times must increase"):
        read_beats(p)
    p.write_text("0.5\nsoon\n")
    with pytest.raises(BeatsError, match=r"b.csv:2: expected a time in seconds, got 'soon'"):
        read_beats(p)


def test_the_cli_takes_one_timing_and_writes_nothing_on_a_bad_beat_file(tmp_path):
    clip = "sample_bvh/walk_6steps.bvh"
    out = tmp_path / "o.bvh"
    r = CliRunner().invoke(main, ["retime", clip, "-o", str(out)])
    assert r.exit_code == 2 and "give the timing once" in r.output
    r = CliRunner().invoke(main, ["retime", clip, "--bpm", "100", "-r", clip, "-o", str(out)])
    assert r.exit_code == 2
    bad = tmp_path / "beats.txt"
    bad.write_text("1\nx\n")
    r = CliRunner().invoke(main, ["retime", clip, "--beats", str(bad), "-o", str(out)])
    assert r.exit_code == 1 and "beats.txt:2" in r.output and not out.exists()
    r = CliRunner().invoke(main, ["retime", clip, "--bpm", "110", "-o", str(out), "--warp-out",
                                  str(tmp_path / "w.csv"), "--plot", str(tmp_path / "w.png")])
    assert r.exit_code == 0, r.output
    assert out.exists() and (tmp_path / "w.csv").exists() and (tmp_path / "w.png").exists()
    side = json.loads((tmp_path / "o.bvh.json").read_text())
    assert side["bpm"] == 110.0 and "motion_quality" in side
