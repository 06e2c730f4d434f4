"""pipeline.io.usd._continuous_quats_xyzw (vectorised) against the frame-by-frame definition, bitwise."""

from __future__ import annotations

import numpy as np

from pipeline.io.usd import _continuous_quats_xyzw


def _sequential(quats: np.ndarray) -> np.ndarray:
    """The definition: frame 0 to w >= 0, then each frame flipped when its dot with the (flipped) previous is < 0."""
    q = np.array(quats, dtype=np.float64)
    if len(q) == 0:
        return q
    q[0] *= np.where(q[0, :, 3:4] < 0.0, -1.0, 1.0)
    for k in range(1, len(q)):
        dots = (q[k] * q[k - 1]).sum(axis=1)
        q[k] *= np.where(dots < 0.0, -1.0, 1.0)[:, None]
    return q


def test_matches_sequential_definition_bitwise() -> None:
    rng = np.random.default_rng(3)
    for t in range(60):
        F, J = int(rng.integers(1, 30)), int(rng.integers(1, 5))
        q = np.cumsum(rng.normal(scale=0.2, size=(F, J, 4)), axis=0) + np.array([0.0, 0.0, 0.0, 1.0])
        q /= np.linalg.norm(q, axis=2, keepdims=True)
        q *= rng.choice([-1.0, 1.0], size=(F, J, 1))  # what a converter's arbitrary sign choice looks like
        if t % 4 == 0 and F > 2:
            q[F // 2, 0] = [0.0, 0.0, 0.0, 0.0]  # a zero dot: no flip there, the chain restarts
        got = _continuous_quats_xyzw(q)
        assert got.tobytes() == _sequential(q).tobytes()
        assert np.all(got[0, :, 3] >= 0.0)
        good = np.abs(q).sum(axis=2) > 0
        d = (got[1:] * got[:-1]).sum(axis=2)
        assert np.all(d[good[1:] & good[:-1]] >= 0.0)


def test_empty_and_input_untouched() -> None:
    assert _continuous_quats_xyzw(np.zeros((0, 2, 4))).shape == (0, 2, 4)
    q = np.array([[[0.0, 0.0, 0.0, -1.0]], [[0.0, 0.0, 0.0, 1.0]]])
    before = q.copy()
    out = _continuous_quats_xyzw(q)
    assert np.array_equal(q, before)
    assert np.array_equal(out, [[[0.0, 0.0, 0.0, 1.0]], [[0.0, 0.0, 0.0, 1.0]]])
