"""Smooth time warps: the landmark energy's minimiser made into a tempo a person could have (issue #23).

The exact minimiser phi* of the landmark energy (3.1) is piecewise linear with slopes from the DP's stencil and
the refinement's free steps: its speed ratio may jump from one frame to the next (1.77x -> 0.59x on a Bandai
pair), and a motion played through it stutters. A person's tempo changes gradually. This module replaces phi*
by a warp near it whose speed changes at most ``max_rate_per_s`` per second, through the same landmarks and with
the same (fixed) ends.

The model, in seconds: A's time x in [0, T_a], B's time y(x) in [0, T_b], y(0) = 0, y(T_a) = T_b. y is a
uniform cubic B-spline (knot spacing about :data:`KNOT_SPACING_S`), so its speed ratio s = y' is C^1 and the
rate of change of the speed, y'', is continuous and piecewise linear: its extremes sit on the knots, where the
bound is checked exactly. The warp minimises

    J(y) = sum_k w_k (y(x_k) - y*_k)^2                       fidelity to the optimum y* = T_b phi* (grid x_k;
                                                             w_k small where B stands still)
         + tau^6 int (y''')^2 dx                             the jerk of time, tau = JERK_SCALE_S
         + rho sum_j spacing dist(y''(knot_j), [-R', R'])^2  the rate bound, R' = RATE_MARGIN max_rate_per_s
         + mu rho sum_k w_k (dist(y'(x_k), [1/S, S]) / bound)^2   the speed range, S = max_speed_ratio

under the linear equality constraints y(0) = 0, y(T_a) = T_b and y(x_i) = y_i at the landmarks (A's landmark
time onto B's: the landmark lands exactly, up to rounding). The two bounds are Moreau-Yosida penalties, solved by
semismooth Newton (each step a quadratic problem on the current active set; it stops when the set stops
changing), with continuation in rho until the bound holds. They are penalties, not hard constraints, because
the landmarks win: where two landmarks need B to change speed faster than the bound (or to leave the speed
range), no warp through them keeps it, and the penalty spreads the excess as little as it can; the result says
where and by how much (``forced``, ``speed_forced``). Elsewhere the bound acts only where the optimum's tempo
changes too fast, so the warp stays the optimum's where that is already smooth.

Each step is one banded solve of the KKT system, the constraint rows interleaved with the coefficients so that it
stays banded (:func:`_constrained_solve`), so the cost is linear in the clip's duration.

References
----------
Bauer, Eslitzbichler, Grasmair, Landmark-guided elastic shape analysis of human character motions (2017), eq. (3.1).
Hintermueller, Ito, Kunisch, The primal-dual active set strategy as a semismooth Newton method (2003).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.linalg import solve_banded

#: Knot spacing of the smooth warp's spline (seconds of A): a tempo changes over a third of a second or more, so
#: 20 knots per second hold every warp the rate bound allows, and keep the system small and well conditioned.
KNOT_SPACING_S = 0.05
#: Time scale of the jerk term (seconds): the jerk of time weighs as a shift of the warp over this long. A
#: person's tempo drifts over steps, not frames (measured: docs/design.md section 6, "Smooth warps").
JERK_SCALE_S = 0.1
#: The rate (and speed range) aimed at, as a fraction of the bound promised: the penalty's small excess stays
#: inside the bound.
RATE_MARGIN = 0.95
#: Weights of the rate penalty tried in turn (per (1/s)^2 of excess and second of A, against the fidelity's
#: s^2 per second of A); the strongest keeps the system's condition number near 1e11.
RATE_PENALTIES = (1e-1, 1e0, 1e1, 1e2, 1e3)
#: Weight of the speed-range penalty against the rate penalty's (per unit of speed ratio squared, against per
#: (1/s)^2): a speed 0.1 outside the range costs as much as a rate 1/s above the bound, so where the landmarks
#: force one of them the warp changes speed fast rather than freeze or run backwards.
SPEED_PENALTY = 1e2
#: The lower speed bound where B stands still (its speed is invisible there, but time must not stop or run back).
STILL_MIN_SPEED = 0.05
#: Weight of the fit to the optimum where B stands still, against where it moves.
STILL_FIDELITY = 0.01
#: Semismooth Newton steps per weight (the active sets usually settle in 2-5), and the relative fall of J below
#: which a step ends them (where the landmarks force the bounds the strong penalties only crawl: 1e-7 of J moves
#: the warp by far less than a frame).
NEWTON_STEPS = 30
NEWTON_RTOL = 1e-7


class NoSmoothWarp(ValueError):
    """The landmarks (or the ends) leave B so little time somewhere (``start_s`` to ``end_s`` of A's span) that
    no increasing smooth warp was found."""

    def __init__(self, start_s: float, end_s: float) -> None:
        self.start_s, self.end_s = start_s, end_s
        super().__init__(f"no increasing smooth warp through the landmarks was found: around A {start_s:.2f}-"
                         f"{end_s:.2f} s they leave B almost no time")


@dataclass(frozen=True)
class SmoothWarp:
    """A smooth warp on the working grid, and how it came about.

    Attributes
    ----------
    phi : ndarray (N,)
        The warp at the grid's nodes, normalised (phi[0] = 0, phi[-1] = 1), strictly increasing.
    max_rate_per_s : float
        The largest rate of change of the speed ratio, |d^2 y / dx^2| (B seconds per A second, per A second).
    raw_max_rate_per_s : float
        The same of the optimum phi* on the grid (finite differences of its slopes).
    speed_range : tuple of float
        Smallest and largest speed ratio dy/dx on the grid.
    max_shift_s : float
        Largest |y - y*| on the grid (seconds of B): how far the smooth warp moved from the optimum.
    coef : ndarray (knot intervals + 3,)
        The spline's coefficients (B's seconds); :meth:`at` evaluates it anywhere.
    spacing_s, duration_a_s, duration_b_s : float
        Its knot spacing and the spans' durations.
    forced : list of dict
        Stretches of A (``start_s``, ``end_s``, ``max_rate_per_s``) where the landmarks force a rate above the
        bound; empty when it holds everywhere.
    speed_forced : list of dict
        Stretches where the speed ratio leaves [1 / max_speed_ratio, max_speed_ratio] (``start_s``, ``end_s``,
        ``min``, ``max``).
    """

    phi: np.ndarray
    max_rate_per_s: float
    raw_max_rate_per_s: float
    speed_range: tuple[float, float]
    max_shift_s: float
    coef: np.ndarray
    spacing_s: float
    duration_a_s: float
    duration_b_s: float
    forced: list[dict[str, float]] = field(default_factory=list)
    speed_forced: list[dict[str, float]] = field(default_factory=list)

    def at(self, t: np.ndarray) -> np.ndarray:
        """The warp at A's normalised times ``t`` (B's normalised time): the spline itself, C^2, not an
        interpolation of the grid's nodes (whose kinks would show in the speed between nodes)."""
        x = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0) * self.duration_a_s
        y = _basis(x, self.spacing_s, self.coef.size - 3) @ self.coef
        result: np.ndarray = np.clip(y / self.duration_b_s, 0.0, 1.0)
        return result

    def record(self) -> dict[str, Any]:
        """JSON-friendly summary (for sidecars)."""
        return {"max_rate_per_s": float(self.max_rate_per_s), "raw_max_rate_per_s": float(self.raw_max_rate_per_s),
                "speed_range": [float(self.speed_range[0]), float(self.speed_range[1])],
                "max_shift_s": float(self.max_shift_s), "forced": list(self.forced),
                "speed_forced": list(self.speed_forced)}


@dataclass(frozen=True)
class _Rows:
    """Rows of a uniform cubic B-spline basis matrix: row r is ``vals[r]`` at columns ``start[r] .. start[r] + 3``."""

    start: np.ndarray
    vals: np.ndarray

    def __matmul__(self, coef: np.ndarray) -> np.ndarray:
        result: np.ndarray = np.einsum("rk,rk->r", self.vals, coef[self.start[:, None] + np.arange(4)])
        return result

    def gram_banded(self, weights: np.ndarray, n_coef: int) -> np.ndarray:
        """sum_r w_r v_r v_r^T in the upper band storage of :func:`scipy.linalg.cholesky_banded` (bandwidth 3)."""
        ab = np.zeros((4, n_coef))
        for p in range(4):
            for q in range(p, 4):
                np.add.at(ab[3 - (q - p)], self.start + q, weights * self.vals[:, p] * self.vals[:, q])
        return ab

    def transpose_times(self, v: np.ndarray, n_coef: int) -> np.ndarray:
        out = np.zeros(n_coef)
        np.add.at(out, (self.start[:, None] + np.arange(4)).reshape(-1), (self.vals * v[:, None]).reshape(-1))
        return out



def _basis(x: np.ndarray, spacing: float, n_intervals: int, deriv: int = 0) -> _Rows:
    """The uniform cubic B-spline basis (or its ``deriv``-th derivative) at ``x``.

    Knots at j * spacing, j = -3 .. n_intervals + 3; coefficient j (0 .. n_intervals + 2) belongs to the basis
    function whose support starts at knot j - 3. On interval i (x in [i, i+1) spacing, local u in [0, 1)) the
    four functions i .. i+3 are [(1-u)^3, 3u^3 - 6u^2 + 4, -3u^3 + 3u^2 + 3u + 1, u^3] / 6.
    """
    t = np.asarray(x, dtype=np.float64) / spacing
    i = np.clip(np.floor(t).astype(np.int64), 0, n_intervals - 1)
    u = t - i
    one = np.ones_like(u)
    if deriv == 0:
        w = [(1 - u) ** 3, 3 * u**3 - 6 * u**2 + 4, -3 * u**3 + 3 * u**2 + 3 * u + 1, u**3]
    elif deriv == 1:
        w = [-3 * (1 - u) ** 2, 9 * u**2 - 12 * u, -9 * u**2 + 6 * u + 3, 3 * u**2]
    elif deriv == 2:
        w = [6 * (1 - u), 18 * u - 12, -18 * u + 6, 6 * u]
    else:
        w = [-6 * one, 18 * one, -18 * one, 6 * one]
    return _Rows(start=i, vals=np.stack(w, axis=1) / 6.0 / spacing**deriv)


def _stretches(x: np.ndarray, mask: np.ndarray, values: np.ndarray) -> list[tuple[float, float, np.ndarray]]:
    """Runs of True in ``mask`` as (start x, end x, the values on the run)."""
    out: list[tuple[float, float, np.ndarray]] = []
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return out
    breaks = np.flatnonzero(np.diff(idx) > 1)
    for run in np.split(idx, breaks + 1):
        out.append((float(x[run[0]]), float(x[run[-1]]), values[run]))
    return out


def _constrained_solve(H: np.ndarray, C: _Rows, g: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """The minimiser of c^T H c / 2 - g^T c under C c = rhs: the KKT system [[H, C^T], [C, 0]] [c; l] = [g; rhs],
    with each multiplier l_r placed right after the last coefficient its row touches, so that the system stays
    banded (bandwidth 3 plus the constraints that share a window of four coefficients), solved by banded LU with
    partial pivoting (:func:`scipy.linalg.solve_banded`) in O(m) for m coefficients.

    ``H`` is (4, m) in the upper band storage of :meth:`_Rows.gram_banded`. Why not a Schur complement: it needs
    H^-1 C^T, dense (m, K), whose K banded solves made O(m K) work and memory (a 72,000-frame take: 12,000
    coefficients, 1,009 constraints, 6 of its 7 s of smoothing). The constraint rows are scaled to H's diagonal
    so that the pivots compare like with like (the scaling leaves c unchanged).
    """
    m = H.shape[1]
    n_con = C.start.size
    last = C.start + 3  # the last coefficient each constraint row touches
    # Order: coefficient j (key 2j), then the multipliers whose row ends at j (key 2j + 1), in their order.
    keys = np.concatenate([2 * np.arange(m), 2 * last + 1])
    order = np.argsort(keys, kind="stable")
    pos = np.empty(m + n_con, dtype=np.int64)
    pos[order] = np.arange(m + n_con)
    pc, pl = pos[:m], pos[m:]
    sigma = float(np.mean(np.abs(H[3])))
    rows, cols, vals = [], [], []
    for d in range(4):  # H[j, j + d] = H[3 - d, j + d], both triangles (the diagonal once)
        j = np.arange(m - d)
        for r_, c_ in [(pc[j], pc[j + d])] + ([(pc[j + d], pc[j])] if d else []):
            rows.append(r_)
            cols.append(c_)
            vals.append(H[3 - d, j + d])
    for q in range(4):  # C[r, start_r + q] and its transpose
        cc = pc[C.start + q]
        rows += [pl, cc]
        cols += [cc, pl]
        vals += [sigma * C.vals[:, q], sigma * C.vals[:, q]]
    r_all, c_all, v_all = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    band = int(np.max(np.abs(r_all - c_all)))
    ab = np.zeros((2 * band + 1, m + n_con))
    np.add.at(ab, (band + r_all - c_all, c_all), v_all)
    b = np.empty(m + n_con)
    b[pc], b[pl] = g, sigma * rhs
    result: np.ndarray = solve_banded((band, band), ab, b, check_finite=False)[pc]
    return result


def smooth_warp(
    grid: np.ndarray,
    phi: np.ndarray,
    theta_a: np.ndarray,
    theta_b: np.ndarray,
    duration_a_s: float,
    duration_b_s: float,
    *,
    max_rate_per_s: float = 3.0,
    max_speed_ratio: float = 2.5,
    b_moving: np.ndarray | None = None,
    forced_slack: float = 1.0,
) -> SmoothWarp:
    """A warp near ``phi`` whose speed ratio changes at most ``max_rate_per_s`` per second (module doc).

    Parameters
    ----------
    grid : ndarray (N,)
        A's normalised times of the working grid (uniform, 0 to 1).
    phi : ndarray (N,)
        The optimum warp at those nodes (B's normalised time), increasing, phi[0] = 0, phi[-1] = 1.
    theta_a, theta_b : ndarray (K,)
        Matched landmarks (normalised times of A and B); the smooth warp passes through them.
    duration_a_s, duration_b_s : float
        Durations of A's and B's matched spans, so that speed ratios are B seconds per A second.
    max_rate_per_s : float
        Bound on |d(speed ratio)/dt| (per second of A).
    max_speed_ratio : float
        The speed ratio is kept in [1 / max_speed_ratio, max_speed_ratio] unless the landmarks force it out.
    b_moving : ndarray of bool, optional
        Whether B moves, per sample of B's normalised time (uniform, e.g. per frame). Where B stands still its
        speed is invisible, so the lower speed bound there is only :data:`STILL_MIN_SPEED` (the warp may hold B's
        still pose over A's longer standing), and nothing there is reported.
    forced_slack : float in (0, 1]
        Where the landmarks need a mean speed outside the range, the bounds there become that mean times
        ``forced_slack`` (lower) and over it (upper).

    Returns
    -------
    SmoothWarp

    Raises
    ------
    ValueError
        Durations that are not positive, or grids of other shapes.
    NoSmoothWarp
        Landmarks so close that no increasing warp through them was found (callers keep the optimum).
    """
    grid = np.asarray(grid, dtype=np.float64)
    phi = np.asarray(phi, dtype=np.float64)
    T_a, T_b = float(duration_a_s), float(duration_b_s)
    if not (T_a > 0.0 and T_b > 0.0 and np.isfinite(T_a) and np.isfinite(T_b)):
        raise ValueError(f"durations must be positive and finite, got {T_a!r} and {T_b!r}")
    if grid.size < 2 or grid.shape != phi.shape:
        raise ValueError(f"grid and phi must be (N,) with N >= 2, got {grid.shape} and {phi.shape}")
    model = _Model(grid * T_a, phi * T_b, T_a, T_b, np.asarray(theta_a, dtype=np.float64) * T_a,
                   np.asarray(theta_b, dtype=np.float64) * T_b, _moving_on_grid(phi, b_moving),
                   max_rate_per_s, max_speed_ratio, forced_slack)
    return model.result(model.continuation())


def _moving_on_grid(phi: np.ndarray, b_moving: np.ndarray | None) -> np.ndarray:
    """Whether B moves at each grid node's warped time (all True without ``b_moving``)."""
    if b_moving is None or np.size(b_moving) == 0:
        return np.ones(phi.size, dtype=bool)
    mov = np.asarray(b_moving, dtype=bool)
    return np.asarray(mov[np.clip(np.round(phi * (mov.size - 1)).astype(np.int64), 0, mov.size - 1)])


class _Model:
    """The smooth warp's problem (module doc) on A's grid x (seconds) for the optimum y* (B's seconds): the spline
    bases, the fixed part of the quadratic model, the speed bounds, and its damped semismooth Newton solver."""

    def __init__(self, x: np.ndarray, y_star: np.ndarray, T_a: float, T_b: float, x_landmarks: np.ndarray,
                 y_landmarks: np.ndarray, moving: np.ndarray, max_rate_per_s: float, max_speed_ratio: float,
                 forced_slack: float) -> None:
        self.x, self.y_star, self.moving, self.T_a, self.T_b = x, y_star, moving, T_a, T_b
        self.max_rate_per_s = max_rate_per_s
        h = np.diff(x)
        raw_slopes = np.diff(y_star) / h
        self.raw_rate = float(np.max(np.abs(np.diff(raw_slopes)) / (0.5 * (h[:-1] + h[1:])))) if h.size > 1 else 0.0
        n_int = max(3, int(round(T_a / KNOT_SPACING_S)))
        self.spacing = spacing = T_a / n_int
        self.m = m = n_int + 3
        self.w_fid = np.concatenate([[h[0] / 2], 0.5 * (h[:-1] + h[1:]), [h[-1] / 2]])  # trapezoid weights (A s)
        self.E = _basis(x, spacing, n_int)
        self.S1 = _basis(x, spacing, n_int, deriv=1)
        self.knots = knots = np.arange(n_int + 1) * spacing
        self.R2 = _basis(knots, spacing, n_int, deriv=2)  # y'' is piecewise linear: its extremes sit on the knots
        self.D3 = _basis(knots[:-1] + 0.5 * spacing, spacing, n_int, deriv=3)  # y''' per interval (constant)
        xa = np.concatenate([[0.0], x_landmarks, [T_a]])
        self.yb = yb = np.concatenate([[0.0], y_landmarks, [T_b]])
        self.C = _basis(xa, spacing, n_int)
        # Where B stands still, which of its still frames is shown does not show: the fit to the optimum there is
        # loose, so that the optimum's freezes and dashes through standing (its choice among still frames is
        # arbitrary) do not pull the warp off where B moves.
        self.w_fit = self.w_fid * np.where(moving, 1.0, STILL_FIDELITY)
        self.base = (self.E.gram_banded(self.w_fit, m)
                     + JERK_SCALE_S**6 * self.D3.gram_banded(np.full(n_int, spacing), m))
        self.rhs_fid = self.E.transpose_times(self.w_fit * y_star, m)
        self.lo_promised, self.hi_promised = 1.0 / max_speed_ratio, max_speed_ratio
        # Where the constraints themselves need B slower (or faster) than the range on average (a 1 s take matched
        # onto 2.7 s of A), the bounds give way to the segment's mean speed times (over) forced_slack, and the
        # stretch is reported as forced: pulling every speed towards the range would only bend the warp away (a 1 s
        # Bandai take: 0.18 s of its 1 s). A retime (slack 1) plays such a stretch near its mean speed; a blend
        # (slack 0.5, pipeline.blend) keeps closer to the optimum's pairing of poses, which its contacts rely on.
        order = np.argsort(xa)
        seg_speed = np.diff(yb[order]) / np.maximum(np.diff(xa[order]), 1e-12)
        seg_mean = seg_speed[np.clip(np.searchsorted(xa[order], x, side="right") - 1, 0, seg_speed.size - 1)]
        self.hi = np.maximum(self.hi_promised, seg_mean / forced_slack) * RATE_MARGIN  # aimed inside, as the rate
        self.lo = np.where(moving, np.minimum(self.lo_promised, forced_slack * seg_mean) / RATE_MARGIN,
                           STILL_MIN_SPEED)
        self.bound = RATE_MARGIN * max_rate_per_s
        self.jerk_w = np.full(n_int, spacing * JERK_SCALE_S**6)

    def speed_w(self, ds: np.ndarray) -> np.ndarray:
        """Weights of the speed penalty: relative to the bound that is crossed, so that where the constraints
        force the speed below its bounds the deficit is shared in proportion to them (a still stretch, bound
        STILL_MIN_SPEED, gives up a proportionally small part and time never runs backwards)."""
        return np.asarray(self.w_fid / np.where(ds < 0.0, self.lo, self.hi) ** 2)

    def penalties(self, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The speeds and rates of ``c``, and their distances to the allowed ranges (0 inside)."""
        s_now, r_now = self.S1 @ c, self.R2 @ c
        return s_now, r_now, s_now - np.clip(s_now, self.lo, self.hi), r_now - np.clip(r_now, -self.bound, self.bound)

    def active_sets(self, c: np.ndarray) -> bytes:
        """Which speed and rate samples lie outside their ranges at ``c`` (the model's active sets)."""
        _, _, ds, dr = self.penalties(c)
        return np.concatenate([ds < 0, ds > 0, dr < 0, dr > 0]).tobytes()

    def objective(self, c: np.ndarray, rho: float) -> float:
        """J of the module doc (every term >= 0; convex and C^1 in the coefficients)."""
        _, _, ds, dr = self.penalties(c)
        return float(np.sum(self.w_fit * (self.E @ c - self.y_star) ** 2) + np.sum(self.jerk_w * (self.D3 @ c) ** 2)
                     + rho * (np.sum(self.spacing * dr**2) + SPEED_PENALTY * np.sum(self.speed_w(ds) * ds**2)))

    def newton_point(self, c: np.ndarray, rho: float) -> np.ndarray:
        """The minimiser, under the constraints, of J's quadratic model at ``c`` (its active sets frozen): one
        banded solve of the KKT system (:func:`_constrained_solve`)."""
        m = self.m
        s_now, r_now, ds, dr = self.penalties(c)
        ws = np.where(ds != 0.0, SPEED_PENALTY * rho * self.speed_w(ds), 0.0)
        wr = np.where(dr != 0.0, rho * self.spacing, 0.0)
        H = self.base + self.S1.gram_banded(ws, m) + self.R2.gram_banded(wr, m)
        g = (self.rhs_fid + self.S1.transpose_times(ws * (s_now - ds), m)
             + self.R2.transpose_times(wr * (r_now - dr), m))
        return _constrained_solve(H, self.C, g, self.yb)

    def solve(self, rho: float, coef: np.ndarray) -> np.ndarray:
        """Damped semismooth Newton for one rate weight ``rho``, from the feasible ``coef``. The model matches J's
        value and gradient at ``coef``, so its minimiser is a descent direction; steps are halved until J falls
        (a full step can overshoot where a strong penalty switches on), which makes the iteration converge."""
        j_now = self.objective(coef, rho)
        for _ in range(NEWTON_STEPS):
            step = self.newton_point(coef, rho) - coef
            alpha = 1.0
            while alpha > 1e-6:
                trial = coef + alpha * step
                j_trial = self.objective(trial, rho)
                if j_trial <= j_now:
                    break
                alpha *= 0.5
            else:
                break
            # A full step that leaves the active sets as they were lands on the minimiser of J itself (J is
            # the model there): done, as when J stops falling.
            settled = alpha == 1.0 and self.active_sets(trial) == self.active_sets(coef)
            done = settled or j_now - j_trial <= NEWTON_RTOL * max(j_now, 1e-30)
            coef, j_now = trial, j_trial
            if done:
                break
        return coef

    def continuation(self) -> np.ndarray:
        """Continuation in the rate weight: each weight starts from the last one's warp and the loop stops once the
        bound holds (a weak penalty leaves an excess, a strong one conditions the system badly). What is still
        above the bound at the strongest weight is what the landmarks force."""
        moving, lo, hi = self.moving, self.lo, self.hi
        coef = self.newton_point(np.zeros(self.m), 0.0)  # the fidelity's own fit through the constraints: feasible
        last_excess = np.inf
        for rho in RATE_PENALTIES:
            coef = self.solve(rho, coef)
            s_now = self.S1 @ coef
            excess = max(0.0, float(np.abs(self.R2 @ coef).max()) - self.max_rate_per_s)
            in_range = np.all(s_now[moving] >= lo[moving] * RATE_MARGIN) and np.all(s_now <= hi / RATE_MARGIN)
            if excess == 0.0 and in_range:
                break
            if excess > 0.95 * last_excess:
                break  # a stronger penalty no longer lowers the rate: what is left is what the landmarks force
            last_excess = excess
        return coef

    def result(self, coef: np.ndarray) -> SmoothWarp:
        """The warp of the coefficients, its rates and speeds, and the stretches where the bounds were forced."""
        x, T_b = self.x, self.T_b
        y = self.E @ coef
        y[0], y[-1] = 0.0, T_b
        s = self.S1 @ coef
        if np.any(np.diff(y) <= 0.0) or np.any(s <= 0.0):
            bad = x[np.flatnonzero(s <= 0.0)] if np.any(s <= 0.0) else x[1:][np.diff(y) <= 0.0]
            raise NoSmoothWarp(float(bad.min()), float(bad.max()))
        rate = np.abs(self.R2 @ coef)
        forced = [{"start_s": a, "end_s": b, "max_rate_per_s": float(v.max())}
                  for a, b, v in _stretches(self.knots, rate > self.max_rate_per_s, rate)]
        outside = self.moving & ((s < self.lo_promised * (1 - 1e-3)) | (s > self.hi_promised * (1 + 1e-3)))
        speed_forced = [{"start_s": a, "end_s": b, "min": float(v.min()), "max": float(v.max())}
                        for a, b, v in _stretches(x, outside, s)]
        return SmoothWarp(phi=y / T_b, max_rate_per_s=float(rate.max()), raw_max_rate_per_s=self.raw_rate,
                          speed_range=(float(s.min()), float(s.max())),
                          max_shift_s=float(np.max(np.abs(y - self.y_star))), coef=coef, spacing_s=self.spacing,
                          duration_a_s=self.T_a, duration_b_s=T_b, forced=forced, speed_forced=speed_forced)
