"""Semantic fuzz beside the BVH fuzz: mutated but parseable clips through retime and blend (issue 14).

Each case is a clip that parses (frames dropped or repeated, a channel scaled by 1e3, a joint's rotations zeroed,
the root frozen, a 2-frame clip, a 1-frame clip), written to a file and run through :func:`retime_job` and
:func:`blend_job` in-process. The result is either a job output that writes completely, or an error of the
package's own kinds (the ``ValueError`` family its CLI reports as one line) whose message names the file; never
another exception type, never a partial output. Randomness is seeded.

The second half (issue 26) runs mutations through the CLI (retime, blend, landmarks, loop): NaN or inf in one
channel, 1e300 degrees, one or two frames, ``Frame Time`` 0, negative or 1e9, bones of 1e-9, random 720-degree
jumps, 30-degree noise, a root that only spins.
"""

from __future__ import annotations

import os
import re
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from pipeline.body.motion import Motion
from pipeline.config import Config
from pipeline.io.bvh import format_bvh
from pipeline.jobs.retime_blend import blend_job, retime_job, write_outputs
from pipeline.synth.gait import GaitParams, generate

RNG_SEED = 20261221


def _base() -> tuple[Motion, Motion]:
    a = generate(GaitParams(n_steps=4, fps=30.0, start_frames=6, stop_frames=6, seed=1))[0]
    b = generate(GaitParams(n_steps=4, fps=30.0, start_frames=6, stop_frames=6, cadence=95.0, seed=2))[0]
    return a, b


def _mutations(b: Motion) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(RNG_SEED)
    v = b.values
    sk = b.skeleton
    out: dict[str, np.ndarray] = {}
    keep = np.sort(rng.choice(v.shape[0], size=v.shape[0] * 2 // 3, replace=False))
    out["frames_dropped"] = v[keep]
    out["frames_repeated"] = v[np.sort(rng.integers(0, v.shape[0], size=v.shape[0]))]
    scaled = v.copy()
    scaled[:, rng.integers(0, v.shape[1])] *= 1e3
    out["channel_scaled_1e3"] = scaled
    zeroed = v.copy()
    j = int(rng.choice([i for i in range(1, len(sk)) if sk.joints[i].rotation_order]))
    zeroed[:, [sk.channel_index(j, c) for c in sk.joints[j].channels if c.endswith("rotation")]] = 0.0
    out["joint_zeroed"] = zeroed
    frozen = v.copy()
    frozen[:, : len(sk.joints[0].channels)] = v[0, : len(sk.joints[0].channels)]
    out["root_frozen"] = frozen
    out["two_frames"] = v[:2]
    out["one_frame"] = v[:1]
    return out


CASES = sorted(_mutations(_base()[1]))


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("semfuzz")
    a, b = _base()
    out = {"a": d / "a.bvh"}
    out["a"].write_text(format_bvh(a, 6))
    for name, values in _mutations(b).items():
        p = d / f"{name}.bvh"
        p.write_text(format_bvh(b.with_values(values), 6))
        out[name] = p
    return out


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("kind", ["retime", "blend"])
@pytest.mark.parametrize("side", ["a", "b"])
def test_mutated_clip_gives_a_result_or_a_named_error(files, tmp_path, case, kind, side):
    ref, clip = (files["a"], files[case]) if side == "b" else (files[case], files["a"])
    out = tmp_path / "out"
    out.mkdir()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            if kind == "retime":
                res = retime_job(ref, clip, Config())
            else:
                res = blend_job(ref, clip, Config(), tau=0.5)
        except ValueError as exc:  # BVHError, LandmarkError, IncompatibleClips, ClipError, ConfigError, ...
            assert type(exc).__module__.startswith("pipeline") or type(exc) is ValueError, type(exc)
            assert str(files[case]) in str(exc), f"{type(exc).__name__}: {exc}"
            assert not list(out.iterdir())
            return
    written = write_outputs(res, out / "o.bvh")
    assert [p.name for p in written] == ["o.bvh", "o.bvh.json"]
    assert all(p.stat().st_size > 0 for p in written)
    assert res.motion.n_frames >= 2 and np.isfinite(res.motion.values).all()


# --- Through the CLI (issue 26) ------------------------------------------------------------------------------------
# Mutations of a valid file that still parse (or that the parser refuses with its own message), each run through
# retime, blend, landmarks and loop as a user would: the command ends with exit 0, or exit 1 and one line
# "error: ..." naming the file; never a traceback, a partial or left-over file, or a run over a minute (a guard
# against a hang, not a timing). A seeded sample of the (mutation, command) pairs runs each time, plus the pairs
# that were bugs; ELASTIC_MOCAP_FUZZ_SEED picks another sample.

CLI_SEED = int(os.environ.get("ELASTIC_MOCAP_FUZZ_SEED", "20261225"))
CLI_SAMPLE = 10
HANG_GUARD_S = 60.0


def _cli_walk() -> Motion:
    """A 6-step walk at 30 fps: long enough for loop to find a cycle, short enough to keep each run fast."""
    return generate(GaitParams(n_steps=6, fps=30.0, start_frames=6, stop_frames=6, seed=3))[0]


def _rotation_columns(m: Motion) -> list[int]:
    return [m.skeleton.channel_index(j, c) for j, jt in enumerate(m.skeleton.joints) for c in jt.channels
            if c.endswith("rotation")]


def _with_frame_time(text: str, value: str) -> str:
    return re.sub(r"(?m)^Frame Time:.*$", f"Frame Time: {value}", text)


def _tiny_bones(text: str) -> str:
    def scale(match: re.Match) -> str:
        return match.group(1) + " ".join(f"{float(x) * 1e-9:.6g}" for x in match.group(2).split())

    return re.sub(r"(?m)^(\s*OFFSET\s+)(.*)$", scale, text)


def _mutated_text(name: str, m: Motion, rng: np.random.Generator) -> str:
    """The BVH text of mutation ``name`` of walk ``m``."""
    v = m.values.copy()
    rot = _rotation_columns(m)
    f, c = int(rng.integers(0, v.shape[0])), int(rng.choice(rot))
    if name in ("frame_time_0", "frame_time_negative", "frame_time_1e9"):
        value = {"frame_time_0": "0", "frame_time_negative": "-0.0333333", "frame_time_1e9": "1e9"}[name]
        return _with_frame_time(format_bvh(m, 6), value)
    if name == "bones_1e-9":
        return _tiny_bones(format_bvh(m, 6))
    if name in ("nan_channel", "inf_channel"):
        # The writer refuses a value BVH cannot hold: a marker written, then replaced by the token in the text.
        v[f, c] = 98765.25
        text = format_bvh(m.with_values(v), 6)
        token = "nan" if name == "nan_channel" else "inf"
        return re.sub(r"98765\.250*", token, text, count=1)
    if name == "rotation_1e300":
        v[f, c] = 1e300
    elif name == "one_frame":
        v = v[:1]
    elif name == "two_frames":
        v = v[v.shape[0] // 2:v.shape[0] // 2 + 2]  # mid-walk: two poses that differ
    elif name == "jumps_720":
        rows = rng.choice(v.shape[0], size=max(1, v.shape[0] // 10), replace=False)
        v[rows, rng.choice(rot, size=rows.size)] += 720.0 * rng.choice([-1.0, 1.0], size=rows.size)
    elif name == "noise_30deg":
        v[:, rot] += rng.normal(0.0, 30.0, size=(v.shape[0], len(rot)))
    elif name == "root_only_spins":
        v[:] = v[0]
        yaw = m.skeleton.channel_index(0, "Yrotation")
        v[:, yaw] = np.linspace(0.0, 720.0, v.shape[0])
    else:
        raise KeyError(name)
    return format_bvh(m.with_values(v), 6)


CLI_MUTATIONS = ("nan_channel", "inf_channel", "rotation_1e300", "one_frame", "two_frames", "frame_time_0",
                 "frame_time_negative", "frame_time_1e9", "bones_1e-9", "jumps_720", "noise_30deg",
                 "root_only_spins")
CLI_COMMANDS = ("retime", "blend", "landmarks", "loop")
#: The pairs that were bugs (issue 26): always run.
CLI_REGRESSIONS = [("frame_time_1e9", c) for c in CLI_COMMANDS] + [("rotation_1e300", "landmarks")]


def _cli_cases() -> list[tuple[str, str]]:
    pairs = [(m, c) for m in CLI_MUTATIONS for c in CLI_COMMANDS if (m, c) not in CLI_REGRESSIONS]
    rng = np.random.default_rng(CLI_SEED)
    pick = rng.choice(len(pairs), size=CLI_SAMPLE, replace=False)
    return CLI_REGRESSIONS + [pairs[int(i)] for i in sorted(pick)]


@pytest.fixture(scope="module")
def cli_files(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("semfuzz_cli")
    walk = _cli_walk()
    good = d / "good.bvh"
    good.write_text(format_bvh(walk, 6))
    out = {"good": good}
    for i, name in enumerate(CLI_MUTATIONS):
        p = d / f"{name}.bvh"
        p.write_text(_mutated_text(name, walk, np.random.default_rng(CLI_SEED + i)))
        out[name] = p
    return out


@pytest.mark.parametrize(("mutation", "command"), _cli_cases())
def test_a_mutated_file_through_the_cli_ends_cleanly(cli_files, tmp_path, mutation, command):
    from click.testing import CliRunner

    from pipeline.cli.main import main
    from pipeline.io.bvh import read_bvh

    bad, good = cli_files[mutation], cli_files["good"]
    out = tmp_path / "out"
    out.mkdir()
    target = out / "o.bvh"
    args = {"retime": ["retime", "-r", good, bad, "-o", target], "blend": ["blend", good, bad, "-o", target],
            "landmarks": ["landmarks", bad], "loop": ["loop", bad, "-o", target]}[command]
    t0 = time.perf_counter()
    res = CliRunner().invoke(main, [str(a) for a in args])
    elapsed = time.perf_counter() - t0
    err = res.stderr
    assert elapsed < HANG_GUARD_S, f"{command} on {mutation}: {elapsed:.0f} s"
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    assert "Traceback" not in err and "Traceback" not in res.stdout
    assert not [p for p in tmp_path.rglob("*") if p.name.endswith((".tmp", ".bak"))]
    if res.exit_code == 0:
        if command != "landmarks":
            m = read_bvh(target)  # complete: it parses, every value finite
            assert m.n_frames >= 1 and np.isfinite(m.values).all()
        return
    assert res.exit_code == 1, (res.exit_code, err)
    last = [x for x in err.splitlines() if x.strip()][-1]
    assert last.startswith("error: ") and str(bad) in last, last
    assert not target.exists()  # no output at all, not half of one


def test_frame_times_no_capture_has_are_refused_naming_the_file(cli_files, tmp_path):
    """The guard's two ends (:data:`pipeline.jobs.validate.MIN_FRAME_TIME_S` / ``MAX_FRAME_TIME_S``) and a smoothing
    scale under half a frame (what a 10 s frame time made of 0.5 s) leaving an angle track as it is."""
    from pipeline.body.semantics import smooth_angle
    from pipeline.io.bvh import read_bvh
    from pipeline.jobs.validate import MAX_FRAME_TIME_S, MIN_FRAME_TIME_S, ClipError, check_frame_time

    text = cli_files["good"].read_text()
    for value in (MAX_FRAME_TIME_S * 2, MIN_FRAME_TIME_S / 2):
        p = tmp_path / f"ft_{value:g}.bvh"
        p.write_text(_with_frame_time(text, f"{value:g}"))
        with pytest.raises(ClipError, match=re.escape(str(p))):
            check_frame_time(read_bvh(p))
    check_frame_time(read_bvh(cli_files["good"]))  # 30 fps passes
    h = np.cumsum(np.random.default_rng(1).normal(size=40))
    assert np.array_equal(smooth_angle(h, 0.05), h)
    assert np.all(np.isfinite(smooth_angle(h, 0.5)))
