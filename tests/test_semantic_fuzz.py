"""Semantic fuzz beside the BVH fuzz: mutated but parseable clips through retime and blend (issue 14).

Each case is a clip that parses (frames dropped or repeated, a channel scaled by 1e3, a joint's rotations zeroed,
the root frozen, a 2-frame clip, a 1-frame clip), written to a file and run through :func:`retime_job` and
:func:`blend_job` in-process. The result is either a job output that writes completely, or an error of the
package's own kinds (the ``ValueError`` family its CLI reports as one line) whose message names the file; never
another exception type, never a partial output. Randomness is seeded.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from pipeline.bvh import format_bvh
from pipeline.config import Config
from pipeline.motion import Motion
from pipeline.run import blend_job, retime_job, write_outputs
from pipeline.synth import GaitParams, generate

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
