"""An independent DP for the elastic matcher's tests: the optimal energy over the coprime stencil by a pure-Python
node DP, each edge's data term by dense merging of its breakpoints (no code from pipeline/elastic/dp.py but the
stencil's list of moves)."""

from __future__ import annotations

import math

from pipeline.elastic.dp import coprime_stencil


def ref_edge_data(q0, q1, k, l, i, j):
    """int_{t_k}^{t_i} |q0 - sqrt(m) q1(phi)|^2 dt on one affine edge, by dense merging of its breakpoints."""
    N0, N1 = q0.shape[0], q1.shape[0]
    t0, t1, s0, s1 = k / N0, i / N0, l / N1, j / N1
    m = (s1 - s0) / (t1 - t0)
    bps = sorted({t0, t1} | {u / N0 for u in range(k, i + 1)} | {t0 + (v / N1 - s0) / m for v in range(l, j + 1)})
    tot = 0.0
    for x0, x1 in zip(bps[:-1], bps[1:], strict=True):
        if x1 - x0 < 1e-14:
            continue
        tm = 0.5 * (x0 + x1)
        u = min(int(tm * N0), N0 - 1)
        v = min(int((s0 + m * (tm - t0)) * N1), N1 - 1)
        diff = q0[u] - math.sqrt(m) * q1[v]
        tot += (x1 - x0) * float(diff @ diff)
    return tot


def ref_dp(q0, q1, M, th0, th1, lam, symmetric):
    """Independent node DP (pure Python) over the stencil with edge costs by dense merging; optimal energy."""
    N0, N1 = q0.shape[0], q1.shape[0]
    moves = coprime_stencil(M).tolist()
    const = sum(lam * b * b for a, b in zip(th0, th1, strict=True) if a == 0.0)
    if symmetric:
        const += sum(lam * a * a for a, b in zip(th0, th1, strict=True) if b == 0.0)
    H = {(0, 0): const}
    for i in range(1, N0 + 1):
        for j in range(1, N1 + 1):
            best = math.inf
            for a, b in moves:
                k, l = i - a, j - b
                if (k, l) not in H:
                    continue
                t0, t1, s0, s1 = k / N0, i / N0, l / N1, j / N1
                m = (s1 - s0) / (t1 - t0)
                e = H[(k, l)] + ref_edge_data(q0, q1, k, l, i, j)
                for x, y in zip(th0, th1, strict=True):
                    if t0 < x <= t1:
                        e += lam * (s0 + m * (x - t0) - y) ** 2
                    if symmetric and s0 < y <= s1:
                        e += lam * (t0 + (y - s0) / m - x) ** 2
                best = min(best, e)
            if best < math.inf:
                H[(i, j)] = best
    return H[(N0, N1)]
