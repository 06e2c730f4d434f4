"""Known-warp test pairs: c1 = c0∘gamma for smooth seeded curves, with gamma^{-1} computed independently.

Used by the tests and the benchmarks of the matcher (docs/design.md section 7, "Warp recovery"): the true warp from
c0's time to c1's time is phi = gamma^{-1}, found here by bisection, which shares nothing with the DP or the
refinement.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.special import erf

from .srv import srv

Warp = Callable[[np.ndarray], np.ndarray]


def smooth_curve(t: np.ndarray, d: int, seed: int) -> np.ndarray:
    """A smooth seeded curve ``(len(t), d)``: a drift (keeps |c'| away from 0) plus four sinusoids per coordinate."""
    rng = np.random.default_rng(seed)
    out = np.outer(t, rng.normal(size=d) + 1.0)
    for f in range(1, 5):
        a = rng.normal(size=d) / f**1.5
        ph = rng.uniform(0.0, 2.0 * np.pi, size=d)
        out += a * np.sin(np.pi * f * t[:, None] + ph)
    return out


def smooth_gamma(s: np.ndarray) -> np.ndarray:
    """gamma(s) = s + 0.3 sin(2 pi s) / (2 pi): slopes 0.7 to 1.3."""
    result: np.ndarray = s + 0.3 * np.sin(2.0 * np.pi * s) / (2.0 * np.pi)
    return result


def strong_gamma(s: np.ndarray) -> np.ndarray:
    """gamma' proportional to 0.3 + 3.2 exp(-(s - 0.55)^2 / (2 w^2)), normalised: slopes 0.3 to 3.5."""
    mu, w = 0.55, 0.0873
    z = w * np.sqrt(2.0)

    def g(x: np.ndarray | float) -> np.ndarray:
        result: np.ndarray = 0.3 * x + 3.2 * w * np.sqrt(np.pi / 2.0) * (erf((x - mu) / z) - erf(-mu / z))
        return result

    result: np.ndarray = g(s) / g(1.0)
    return result


WARPS: dict[str, Warp] = {"smooth": smooth_gamma, "strong": strong_gamma}


def inverse_warp(gamma: Warp, t: np.ndarray) -> np.ndarray:
    """gamma^{-1}(t) by bisection (60 halvings: to rounding) for an increasing gamma of [0, 1] onto itself."""
    t = np.asarray(t, dtype=np.float64)
    lo, hi = np.zeros_like(t), np.ones_like(t)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        below = gamma(mid) < t
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    result: np.ndarray = 0.5 * (lo + hi)
    return result


def random_warp(rng: np.random.Generator, n: int, strength: float = 1.0) -> np.ndarray:
    """Node values (n,) of a seeded random strictly increasing warp from 0 to 1 (slopes about e^-s to e^s)."""
    steps = np.exp(strength * rng.uniform(-1.0, 1.0, size=n - 1))
    phi = np.concatenate([[0.0], np.cumsum(steps)])
    phi /= phi[-1]
    phi[-1] = 1.0
    return phi


def warped_pair(n0: int, n1: int, d: int, gamma: Warp, seed: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SRVs of c0 (n0 samples) and c1 = c0∘gamma (n1 samples), and gamma^{-1} at c0's nodes (the true phi)."""
    c0 = smooth_curve(np.linspace(0.0, 1.0, n0), d, seed)
    c1 = smooth_curve(gamma(np.linspace(0.0, 1.0, n1)), d, seed)
    return srv(c0), srv(c1), inverse_warp(gamma, np.linspace(0.0, 1.0, n0))
