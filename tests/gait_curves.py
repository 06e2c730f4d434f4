"""Gait-like curves and a known warp for the matcher's tests: c1 = c0∘gamma of a few harmonics of a 6-cycle
fundamental (the shape of joint angles), with gamma smooth and increasing."""

from __future__ import annotations

import numpy as np


def gait_like(t: np.ndarray, d: int, seed: int, cycles: float = 6.0) -> np.ndarray:
    """Zero-mean periodic curves like joint angles: three harmonics per coordinate, seeded amplitudes/phases."""
    rng = np.random.default_rng(seed)
    out = np.zeros((t.size, d))
    for h in (1, 2, 3):
        amp = rng.normal(size=d) / h**1.5
        phase = rng.uniform(0.0, 2.0 * np.pi, size=d)
        out += amp * np.sin(2.0 * np.pi * cycles * h * t[:, None] + phase)
    return out


def gamma(s: np.ndarray) -> np.ndarray:
    return s + 0.08 * np.sin(2.0 * np.pi * s) / (2.0 * np.pi)
