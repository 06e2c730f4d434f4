"""Stage 4: match two joint-space curves with their landmarks through the elastic core.

The two curves are brought to a working grid (docs/design.md section 4, "Working grid"): by default both are resampled
in normalised time to a common number of uniform nodes N = min(max(n_a, n_b), max_nodes); the native grids are
used only on request and only when 0.8 <= (n_b - 1)/(n_a - 1) <= 1.25, because the stencil's index slopes become
warp slopes scaled by that ratio. The warp phi maps A's normalised time to B's (phi(0) = 0, phi(1) = 1) and
minimises the landmark energy (3.1) (or the symmetric energy of section 2.6).

Two choices differ from the plain discretisation, both because a clip samples a smooth motion:

* **Resampling by cubic spline** (``match.resample: cubic``, :func:`pipeline.elastic.curves.resample`). A clip
  upsampled piecewise-linearly (a 30 fps clip on the grid of a 120 fps one) is a polyline with a kink at every
  original frame, its SRV a step function with a jump there; the energy then prefers warps that line those kinks
  up with the other curve's, not the true correspondence. The C^2 spline through the frames has no kinks.
* **Winner by the smoothed model** (``match.refine.judge: smoothed``, :class:`pipeline.elastic.align.AlignOptions`).
  The refinement descends on a C^1 model of q_b; the DP and the refined warp are compared in that energy
  too, because the exact energy of the piecewise-constant SRVs rewards node-aligned warps (the DP's) by more
  than the true warp's residual.

Measured on retime(A∘gamma, onto=A) (tests/test_end_to_end.py, A at 60 fps synthetic and 30 fps Bandai, B the
spline of A sampled at gamma at 4x A's rate): max |phi - gamma^-1| fell from 0.28 / 0.16 A frames (linear
resampling, exact judge) to 0.025 / 0.016, the retimed joints' max error from 0.38% / 0.82% of the skeleton height
to 0.06% / 0.08%. Cubic resampling adds no work when both clips have N frames (no resampling); the smoothed
judge adds one smoothed-model energy per candidate warp.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from pipeline.config import MatchConfig
from pipeline.elastic.align import Alignment, AlignOptions, align
from pipeline.elastic.curves import resample
from pipeline.elastic.energy import DEFAULT_LANDMARK_WEIGHT, landmark_energy, symmetric_energy
from pipeline.elastic.srv import srv
from pipeline.elastic.warp_smooth import NoSmoothWarp, SmoothWarp, smooth_warp
from pipeline.errors import InputError
from pipeline.timing import Stopwatch


@dataclass
class MatchResult:
    """A matched pair: the warp phi on the working grid and what it cost.

    Attributes
    ----------
    grid : ndarray (N,)
        Normalised times of the working grid's nodes (A's time).
    phi : ndarray (N,)
        phi at those nodes: B's normalised time shown at A's normalised time.
    theta_a, theta_b : ndarray (K,)
        The matched landmarks in normalised time (A's and B's).
    residual_frames, residual_ms : ndarray (K,)
        phi(theta_a) - theta_b in B's frames and milliseconds.
    energy : dict
        ``data``, ``landmark`` and ``total`` of the winning warp, and the same after the DP alone.
    joint_shares : dict
        Each joint's share of ||q_a||^2 (the channels that dominate the match).
    winner : str
        ``"dp"`` or ``"refined"``: which warp won the landmark energy (before smoothing).
    timings_s : dict
    smoothing : SmoothWarp or None
        How the smooth warp came about (``match.smoothing: rate``); None for the exact optimum.
    """

    grid: np.ndarray
    phi: np.ndarray
    theta_a: np.ndarray
    theta_b: np.ndarray
    residual_frames: np.ndarray
    residual_ms: np.ndarray
    energy: dict
    joint_shares: dict
    winner: str
    n_frames_a: int
    n_frames_b: int
    frame_time_a_s: float
    frame_time_b_s: float
    timings_s: dict = field(default_factory=dict)
    alignment: Alignment | None = None
    smoothing: SmoothWarp | None = None

    def warp_frames(self, frames_a: np.ndarray) -> np.ndarray:
        """B's (fractional) frame shown at each of A's (fractional) frames."""
        t = np.asarray(frames_a, dtype=np.float64) / max(self.n_frames_a - 1, 1)
        phi = self.smoothing.at(t) if self.smoothing is not None else np.interp(t, self.grid, self.phi)
        return phi * (self.n_frames_b - 1)

    def summary(self) -> dict:
        """JSON-friendly record of the match (no timings, so that run metadata stays reproducible)."""
        return {
            "landmarks_a_frames": [float(x) for x in self.theta_a * (self.n_frames_a - 1)],
            "landmarks_b_frames": [float(x) for x in self.theta_b * (self.n_frames_b - 1)],
            "residual_frames": [float(x) for x in self.residual_frames],
            "residual_ms": [float(x) for x in self.residual_ms],
            "energy": {k: float(v) for k, v in self.energy.items()},
            "winner": self.winner,
            "grid_nodes": int(self.grid.size),
            "smoothing": self.smoothing.record() if self.smoothing is not None else "off",
        }


def working_grid_size(n_a: int, n_b: int, cfg: MatchConfig) -> tuple[int, int]:
    """Node counts of the working grids of A and B (docs/design.md section 4, "Working grid")."""
    if cfg.grid == "native":
        ratio = (n_b - 1) / max(n_a - 1, 1)
        if not 0.8 <= ratio <= 1.25:
            raise InputError(
                f"native grids need 0.8 <= (n_b-1)/(n_a-1) <= 1.25, got {n_b} vs {n_a} frames "
                f"(ratio {ratio:.3f}); use match.grid: common"
            )
        return n_a, n_b
    n = min(max(n_a, n_b), cfg.max_nodes)
    return n, n


def _checked(values_a, values_b, landmarks_a_frames, landmarks_b_frames):
    """The curves as ``(frames, d)`` float arrays of one ``d`` and at least 3 frames, and the landmarks as flat
    arrays of one length: ``(a, b, la, lb)``; else a ValueError saying which."""
    a = np.asarray(values_a, dtype=np.float64)
    b = np.asarray(values_b, dtype=np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise ValueError(f"curves must be (frames, d) with the same d, got {a.shape} and {b.shape}")
    if a.shape[0] < 3 or b.shape[0] < 3:
        raise InputError(f"clips need at least 3 frames to be matched, got {a.shape[0]} and {b.shape[0]}")
    la = np.asarray(landmarks_a_frames, dtype=np.float64).reshape(-1)
    lb = np.asarray(landmarks_b_frames, dtype=np.float64).reshape(-1)
    if la.size != lb.size:
        raise InputError(f"landmark counts differ: {la.size} in A, {lb.size} in B")
    return a, b, la, lb


def align_options(cfg: MatchConfig, use_landmarks: bool = True) -> AlignOptions:
    """The elastic core's options (:class:`pipeline.elastic.align.AlignOptions`) from the ``match`` section:
    the DP's stencil and band, the refinement's settings; exact landmarks only where landmarks are used."""
    return AlignOptions(
        M=cfg.dp.stencil,
        band=None if cfg.dp.band == "full" else cfg.dp.band,
        refine=cfg.refine.enabled,
        symmetric=cfg.symmetric,
        exact_landmarks=cfg.exact_landmarks and use_landmarks,
        min_slope=cfg.refine.min_slope,
        max_iter=cfg.refine.max_iter,
        memory=cfg.refine.memory,
        rtol=cfg.refine.rtol,
        window=cfg.refine.window,
        judge=cfg.refine.judge,
    )


def _smooth(grid: np.ndarray, phi: np.ndarray, th_a: np.ndarray, th_b: np.ndarray, dur_a_s: float, dur_b_s: float,
            cfg: MatchConfig, b_moving: np.ndarray, forced_slack: float, time_offset_a_s: float):
    """The smooth warp through the landmarks (:func:`pipeline.elastic.warp_smooth.smooth_warp`), or None with a
    warning where the landmarks leave no room for one (the optimum, which is increasing, is then kept)."""
    try:
        return smooth_warp(grid, phi, th_a, th_b, dur_a_s, dur_b_s, max_rate_per_s=cfg.max_speed_rate,
                           max_speed_ratio=cfg.max_speed_ratio, b_moving=b_moving, forced_slack=forced_slack)
    except NoSmoothWarp as exc:
        warnings.warn(f"the landmarks leave B almost no time around A {exc.start_s + time_offset_a_s:.2f}-"
                      f"{exc.end_s + time_offset_a_s:.2f} s: no smooth warp passes them, so the warp is the "
                      "energy's optimum, unsmoothed; check the landmarks, or use match.ends: free",
                      UserWarning, stacklevel=3)
        return None


def match_curves(
    values_a: np.ndarray,
    values_b: np.ndarray,
    landmarks_a_frames: Sequence[float] | np.ndarray,
    landmarks_b_frames: Sequence[float] | np.ndarray,
    cfg: MatchConfig,
    *,
    frame_time_a_s: float,
    frame_time_b_s: float,
    joint_shares: dict[str, float] | None = None,
    use_landmarks: bool = True,
    time_offset_a_s: float = 0.0,
    forced_speed_slack: float = 1.0,
    b_moving: np.ndarray | None = None,
    log=None,
) -> MatchResult:
    """Match curve B onto curve A: the warp minimising the landmark energy (3.1) on the working grid.

    Parameters
    ----------
    values_a, values_b : ndarray (n_a, d), (n_b, d)
        The two joint-space curves, one row per frame, same columns.
    landmarks_a_frames, landmarks_b_frames : sequence of float
        Matched landmarks in (fractional) frames of each clip; equal lengths.
    cfg : MatchConfig
    use_landmarks : bool
        False matches without landmarks (``elastic-reparam``: lambda = 0), with the same settings otherwise.
    time_offset_a_s : float
        A's time of the curves' first frame, for the warnings (a free end's span starts later).
    forced_speed_slack : float
        :func:`pipeline.elastic.warp_smooth.smooth_warp`'s ``forced_slack``.
    b_moving : ndarray of bool (n_b,), optional
        B's frames that move, for the smooth warp (where B stands still it follows the optimum loosely); default
        :func:`moving_frames` of ``values_b``. Callers that have B's body pass ``moving_frames(values_b, dt,
        body=...)``: a jump's flight holds the pose while the body flies (issue #24).

    With ``match.smoothing: rate`` (the default) the optimum is replaced by the smooth warp through the same
    landmarks (:func:`pipeline.elastic.warp_smooth.smooth_warp`): its speed ratio changes at most
    ``match.max_speed_rate`` per second; ``energy`` is then the smooth warp's, ``optimum_*`` the optimum's.
    """
    a, b, la, lb = _checked(values_a, values_b, landmarks_a_frames, landmarks_b_frames)
    n_a, n_b = a.shape[0], b.shape[0]
    theta_a, theta_b = la / (n_a - 1), lb / (n_b - 1)
    clock = Stopwatch()
    na_w, q_a, q_b = _working_srvs(a, b, cfg)
    resample_s = clock.split()

    weight = DEFAULT_LANDMARK_WEIGHT if cfg.landmark_weight is None else cfg.landmark_weight
    options = align_options(cfg, use_landmarks)
    th_a, th_b = (theta_a, theta_b) if use_landmarks else (np.empty(0), np.empty(0))
    try:
        al = align(q_a, q_b, th_a, th_b, landmark_weight=weight if use_landmarks else 0.0, options=options)
    except ValueError as exc:
        raise InputError(f"cannot match {n_b} frames onto {n_a} frames: {exc}") from None
    align_s = clock.split()

    grid = np.linspace(0.0, 1.0, na_w)
    phi, energy, smooth = np.asarray(al.phi, dtype=np.float64), _energies(al), None
    if cfg.smoothing == "rate":
        moving = moving_frames(b, frame_time_b_s) if b_moving is None else b_moving
        smooth = _smooth(grid, phi, th_a, th_b, (n_a - 1) * frame_time_a_s, (n_b - 1) * frame_time_b_s, cfg,
                         moving, forced_speed_slack, time_offset_a_s)
    if smooth is not None:
        phi = smooth.phi
        # The reported energy is the warp's own (3.1), recomputed; the optimum's stays beside it.
        fn = symmetric_energy if options.symmetric else landmark_energy
        e = fn(q_a, q_b, phi, th_a, th_b, al.lam)
        energy.update({f"optimum_{k}": energy[k] for k in ("data", "landmark", "total")})
        energy.update({k: float(getattr(e, k)) for k in ("data", "landmark", "total")})
        _warn_forced(smooth, cfg, time_offset_a_s)
    smooth_s = clock.split()
    residual_norm = (smooth.at(theta_a) if smooth is not None else np.interp(theta_a, grid, phi)) - theta_b
    residual_frames = residual_norm * (n_b - 1)
    if use_landmarks:  # without them (elastic-reparam) the residuals only say where the landmarks went
        _warn_unmatched(la, residual_frames, options)
    return MatchResult(
        grid=grid, phi=phi, theta_a=theta_a, theta_b=theta_b, residual_frames=residual_frames,
        residual_ms=residual_frames * frame_time_b_s * 1000.0, energy=energy, joint_shares=dict(joint_shares or {}),
        winner=al.winner, n_frames_a=n_a, n_frames_b=n_b, frame_time_a_s=frame_time_a_s,
        frame_time_b_s=frame_time_b_s, alignment=al, smoothing=smooth,
        timings_s={"resample_srv": resample_s, "align": align_s, "dp": al.dp_seconds, "refine": al.refine_seconds,
                   "smooth": smooth_s},
    )


def _working_srvs(a: np.ndarray, b: np.ndarray, cfg: MatchConfig) -> tuple[int, np.ndarray, np.ndarray]:
    """The curves resampled to the working grid (:func:`working_grid_size`, ``match.resample``): A's node count
    and both SRVs."""
    na_w, nb_w = working_grid_size(a.shape[0], b.shape[0], cfg)
    ca = resample(a, na_w, method=cfg.resample) if na_w != a.shape[0] else a
    cb = resample(b, nb_w, method=cfg.resample) if nb_w != b.shape[0] else b
    return na_w, srv(ca), srv(cb)


#: A landmark whose match lands farther than this from its partner (frames of B) is reported.
UNMATCHED_LANDMARK_FRAMES = 1.0


def _warn_unmatched(landmarks_a_frames: np.ndarray, residual_frames: np.ndarray, options: AlignOptions) -> None:
    """Warn when some landmark pair ends more than :data:`UNMATCHED_LANDMARK_FRAMES` apart.

    Why: the matched landmarks usually land within hundredths of a frame; a large residual means the pair cannot
    be joined by the DP's slopes [1/M, M] (e.g. hand-given landmarks that squeeze many frames of B into a few of
    A) and the refinement (slopes up to 1 / min_slope) is off or did not get there, or that the landmark weight
    loses against the data. The result is still the best warp found.
    """
    if options.exact_landmarks:
        return  # the DP passes through them (unreachable ones are a ValueError); residuals are snapping only
    far = np.flatnonzero(np.abs(residual_frames) > UNMATCHED_LANDMARK_FRAMES)
    if far.size == 0:
        return
    k = int(np.argmax(np.abs(residual_frames)))  # the worst is above the threshold, so among them
    warnings.warn(
        f"{far.size} of {residual_frames.size} landmarks end more than {UNMATCHED_LANDMARK_FRAMES:g} frame from "
        f"their partners (worst: landmark {k + 1} at A frame {landmarks_a_frames[k]:.1f}, "
        f"{residual_frames[k]:+.1f} frames of B): the stencil's slopes [1/{options.M}, {options.M}]"
        f"{'' if options.refine else ' (refinement off)'} may not reach them; check the landmarks, or raise "
        "match.dp.stencil, enable match.refine or use match.exact_landmarks",
        UserWarning,
        stacklevel=3,
    )


def _warn_forced(smooth: SmoothWarp, cfg: MatchConfig, time_offset_a_s: float) -> None:
    """Warn where the landmarks force the smooth warp past its rate or speed bounds (the landmarks win)."""
    for f in smooth.forced:
        warnings.warn(
            f"the landmarks force the warp's speed to change by up to {f['max_rate_per_s']:.2f}/s (above "
            f"match.max_speed_rate {cfg.max_speed_rate:g}/s) at A {f['start_s'] + time_offset_a_s:.2f}-"
            f"{f['end_s'] + time_offset_a_s:.2f} s: check the landmarks there", UserWarning, stacklevel=4)
    for f in smooth.speed_forced:
        warnings.warn(
            f"the landmarks force B to play at {f['min']:.2f}-{f['max']:.2f}x (outside 1/{cfg.max_speed_ratio:g}-"
            f"{cfg.max_speed_ratio:g}x, match.max_speed_ratio) at A {f['start_s'] + time_offset_a_s:.2f}-"
            f"{f['end_s'] + time_offset_a_s:.2f} s: check the landmarks there", UserWarning, stacklevel=4)


def _energies(al: Alignment) -> dict:
    out = {k: float(getattr(al.energy, k)) for k in ("data", "landmark", "total")}
    out.update({f"dp_{k}": float(getattr(al.dp_energy, k)) for k in ("data", "landmark", "total")})
    return out


#: A stretch of the warp beyond ``match.max_speed_ratio`` shorter than this (seconds of A) is not reported.
SPEED_STRETCH_MIN_S = 0.25


def _longest_run(mask: np.ndarray) -> tuple[int, int]:
    """Start and length of the longest run of True in ``mask`` ((0, 0) if none)."""
    best, start, run_start = 0, 0, None
    for i, v in enumerate(np.append(mask, False)):
        if v and run_start is None:
            run_start = i
        elif not v and run_start is not None:
            if i - run_start > best:
                best, start = i - run_start, run_start
            run_start = None
    return start, best


def speed_report(match: MatchResult, max_speed_ratio: float, warn: bool = True,
                 b_moving: np.ndarray | None = None, a_offset: int = 0) -> dict:
    """The warp's speed (B's seconds per A's second, per A frame step): its range and the longest stretches above
    ``max_speed_ratio`` and below its inverse (issue #16: no silent freezes or fast-forwards); warns when a
    stretch lasts longer than :data:`SPEED_STRETCH_MIN_S`.

    ``b_moving`` (bool per B frame of the match): where B stands still its speed is invisible, and those steps
    count in neither stretch (the range covers every step). ``a_offset``: added to the stretches' start frames (the
    match's frame 0 in A's own numbering)."""
    n = match.n_frames_a
    w = match.warp_frames(np.arange(n, dtype=np.float64))
    speed = np.diff(w) * match.frame_time_b_s / match.frame_time_a_s
    dt = match.frame_time_a_s
    seen = np.ones(speed.size, dtype=bool)
    if b_moving is not None and speed.size:
        mid = np.clip(np.round(0.5 * (w[:-1] + w[1:])).astype(int), 0, len(b_moving) - 1)
        seen = np.asarray(b_moving, dtype=bool)[mid]
    out: dict = {"min": float(speed.min()) if speed.size else 1.0, "max": float(speed.max()) if speed.size else 1.0,
                 "max_speed_ratio": float(max_speed_ratio)}
    for name, mask in (("fast", seen & (speed > max_speed_ratio)), ("slow", seen & (speed < 1.0 / max_speed_ratio))):
        start, length = _longest_run(mask)
        out[f"longest_{name}_s"] = float(length * dt)
        out[f"longest_{name}_start_frame"] = int(start) + a_offset if length else None
    if warn:
        for name, word, lim in (("fast", "faster", max_speed_ratio), ("slow", "slower", 1.0 / max_speed_ratio)):
            if out[f"longest_{name}_s"] > SPEED_STRETCH_MIN_S:
                warnings.warn(
                    f"the warp plays B {word} than {lim:.3g}x for {out[f'longest_{name}_s']:.2f} s (from A frame "
                    f"{out[f'longest_{name}_start_frame']}; speed range {out['min']:.2f}-{out['max']:.2f}x): check "
                    "the landmarks, or use match.ends: free for clips of other lengths", UserWarning, stacklevel=3)
    return out


def moving_frames(values: np.ndarray, frame_time_s: float, still_fraction: float = 0.1,
                  body: np.ndarray | None = None) -> np.ndarray:
    """Frames of a curve ``(n, d)`` that move (bool per frame): the pose's rate (smoothed over 0.2 s) above
    ``still_fraction`` of its median, or, with ``body`` (``(n, 3)``, the locomotion joint's positions), the body's
    speed (3-D, smoothed alike) above ``still_fraction`` of its 95th percentile.

    Why the body (issue #24): in a jump's flight the legs hold their pose while the whole body rises and falls, so
    the pose's rate alone calls the flight "standing still", and the smooth warp, which follows the optimum only
    loosely where B stands still, parked B at the apex (a 0.6 s hover over a 1.67x spacing difference). A body in
    flight is never still. The 95th percentile, not the median, is the body's scale: a take that mostly stands
    would otherwise count its sway as movement."""
    v = np.asarray(values, dtype=np.float64)
    if v.shape[0] < 2:
        return np.ones(v.shape[0], dtype=bool)
    k = max(1, int(round(0.1 / frame_time_s)))

    def smoothed(rate: np.ndarray) -> np.ndarray:
        return np.convolve(np.pad(rate, k, mode="edge"), np.ones(2 * k + 1) / (2 * k + 1), mode="valid")

    rate = smoothed(np.linalg.norm(np.gradient(v, axis=0), axis=1))
    moving = rate > still_fraction * float(np.median(rate))
    if body is not None:
        p = np.asarray(body, dtype=np.float64)
        if p.shape[0] != v.shape[0]:
            raise ValueError(f"body positions have {p.shape[0]} frames, the curve {v.shape[0]}")
        speed = smoothed(np.linalg.norm(np.gradient(p, axis=0), axis=1))
        scale = float(np.percentile(speed, 95.0))
        if scale > 0:
            moving |= speed > still_fraction * scale
    return moving
