"""A family of synthetic walks for the mean's tests: cadence, stride and arm swing spread (seeded) around known
values, written as BVH clips with their ground truth."""

from __future__ import annotations

import numpy as np

from pipeline.synth.gait import GaitParams, generate, write_clip

CADENCE, STRIDE, ARMS = 110.0, 130.0, 20.0


def family_params(n: int = 5, seed: int = 7) -> list[GaitParams]:
    """Walks whose cadence, stride and arm swing are spread (seeded) around known values."""
    rng = np.random.default_rng(seed)
    return [GaitParams(n_steps=6, cadence=CADENCE * (1 + 0.05 * rng.uniform(-1, 1)),
                       stride_length=STRIDE * (1 + 0.05 * rng.uniform(-1, 1)),
                       arm_swing=ARMS * (1 + 0.2 * rng.uniform(-1, 1)), fps=30.0, start_frames=3, stop_frames=3,
                       seed=i) for i in range(n)]


def write_family(folder, params) -> list:
    folder.mkdir(parents=True, exist_ok=True)
    motions = []
    for i, p in enumerate(params):
        m, truth = generate(p)
        write_clip(folder / f"walk_{i:02d}.bvh", m, truth)
        motions.append(m)
    return motions
