"""Stage 5b: blend two clips at weight tau with one of the paper's four methods (docs/design.md section 6).

The pair is unrolled on a common channel set with B lifted onto A's branches
(:func:`pipeline.unroll.pair_lift.unroll_pair`), so all four methods see the same curves; they differ only in the
warp and the curve blend:

==================  =====================  ================================================
method              warp                   curve blend
==================  =====================  ================================================
linear              id                     (1 - tau) c_a + tau c_b on the common grid
elastic             id                     SRV geodesic
elastic-reparam     DP + refinement        SRV geodesic of c_a and c_b∘phi (lambda = 0)
elastic-landmarks   DP + refinement        SRV geodesic of c_a and c_b∘phi (landmark energy)
==================  =====================  ================================================

Timing (through gamma_tau), root motion, lift and output skeleton (A's) are the same for all four. With
``blend.contacts: preserve`` (the default) the three elastic methods then keep the inputs' foot contacts
(:mod:`pipeline.contacts`: detected on A and B, scheduled through gamma_tau, solved by leg IK); ``linear`` stays raw,
and so do tau = 0 and tau = 1 (the output is then A, or B at A's rate, with its own feet).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from pipeline.blend.clearance_keep import hold_dominant_legs, keep_clearances, shared_clearances
from pipeline.blend.curves import METHODS, blend_curve, blend_root_motion, blended_timing
from pipeline.body.kinematics import place_joint
from pipeline.body.motion import Motion
from pipeline.body.semantics import LandmarkError, heading_plane_axes, leg_length
from pipeline.config import BlendConfig, MatchConfig
from pipeline.contacts.apply import preserve_blend
from pipeline.contacts.detect import ContactOptions
from pipeline.errors import InputError
from pipeline.match.pair import MatchResult, match_curves, moving_frames
from pipeline.unroll.curve import JointCurve, UnrollOptions, roll
from pipeline.unroll.diagnostics import joint_energy_shares
from pipeline.unroll.pair_lift import unroll_pair

WARPED = ("elastic-reparam", "elastic-landmarks")



@dataclass
class BlendResult:
    """The blended motion and what it took."""

    motion: Motion
    method: str
    tau: float
    match: MatchResult | None
    anchor_corrections: np.ndarray
    zero_crossings: int
    output_times_a: np.ndarray  # A's normalised time shown at each output frame
    landmarks_out_frames: np.ndarray
    contacts: dict | None = None
    #: B's (fractional) frame shown at each output frame (A's is ``output_times_a * (n_a - 1)``)
    frames_b: np.ndarray | None = None

    def summary(self) -> dict:
        out = {
            "method": self.method,
            "tau": self.tau,
            "frames": self.motion.n_frames,
            "anchor_corrections_max": float(self.anchor_corrections.max()) if self.anchor_corrections.size else 0.0,
            "zero_crossings": self.zero_crossings,
            "landmarks_out_frames": [float(x) for x in self.landmarks_out_frames],
        }
        if self.match is not None:
            out["match"] = self.match.summary()
        if self.contacts is not None:
            out["contacts"] = self.contacts
        return out


#: :func:`pipeline.match.pair.match_curves`'s ``forced_speed_slack`` for a blend's warp (see its use).
BLEND_FORCED_SPEED_SLACK = 0.5


def _sample_rows(x: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Rows of ``x`` (frames, k) linearly interpolated at fractional ``frames``."""
    idx = np.arange(x.shape[0], dtype=np.float64)
    return np.stack([np.interp(frames, idx, x[:, c]) for c in range(x.shape[1])], axis=1)


def _leg_length(motion: Motion) -> float:
    """Leg length (file units), the scale of a walker's stride; NaN where no knees are found."""
    try:
        return float(leg_length(motion))
    except LandmarkError:
        return float("nan")


def blend_pair(
    motion_a: Motion,
    motion_b: Motion,
    tau: float,
    method: str,
    landmarks_a_frames: Sequence[float] | np.ndarray,
    landmarks_b_frames: Sequence[float] | np.ndarray,
    *,
    unroll_options: UnrollOptions | None = None,
    match_config: MatchConfig | None = None,
    blend_config: BlendConfig | None = None,
    curves: tuple[JointCurve, JointCurve] | None = None,
    match: MatchResult | None = None,
    contact_options: ContactOptions | None = None,
) -> BlendResult:
    """Blend A and B at ``tau`` (0 gives A, 1 gives B) with ``method``; the output uses A's skeleton and rate.

    Parameters
    ----------
    landmarks_a_frames, landmarks_b_frames : sequence of float
        Matched landmarks in each clip's curve frames (after any dropped T-pose frame).
    curves : (JointCurve, JointCurve), optional
        The pair as :func:`pipeline.unroll.pair_lift.unroll_pair` returns it, to reuse across methods and tau.
    match : MatchResult, optional
        A match of this pair for this method, to reuse across tau.
    contact_options : ContactOptions, optional
        The inputs' contact detection for ``blend.contacts: preserve`` (the ``contacts`` config section).
    """
    if method not in METHODS:
        raise InputError(f"unknown blend method {method!r}; expected one of {', '.join(METHODS)}")
    blend_config = blend_config or BlendConfig()
    match_config = match_config or MatchConfig()
    ca, cb = curves if curves is not None else unroll_pair(motion_a, motion_b, unroll_options)
    la = np.asarray(landmarks_a_frames, dtype=np.float64)
    lb = np.asarray(landmarks_b_frames, dtype=np.float64)

    match, w_grid, w_phi = _blend_warp(method, match, ca, cb, la, lb, match_config)
    anchors = la / max(ca.n_frames - 1, 1) if la.size else np.empty(0)
    grid = blend_knots(ca.n_frames, cb.n_frames, w_grid, w_phi, anchors)
    phi = np.interp(grid, w_grid, w_phi)
    a_frames_grid = grid * (ca.n_frames - 1)
    b_frames = phi * (cb.n_frames - 1)  # B's frame shown at each knot

    c_a = _sample_rows(ca.values, a_frames_grid)
    c_b = _sample_rows(cb.values, b_frames)
    cblend = blend_curve(method, tau, c_a, c_b, anchors, blend_config.anchoring, knots=grid)

    dur_a = (ca.n_frames - 1) * ca.frame_time_s
    dur_b = (cb.n_frames - 1) * cb.frame_time_s
    shown = blended_timing(grid, phi, tau, dur_a, dur_b, ca.frame_time_s, blend_config.timing)
    values = np.stack([np.interp(shown, grid, cblend.values[:, c]) for c in range(ca.d)], axis=1)

    knots = (grid, a_frames_grid, b_frames, shown)
    out_heading, loco_world = _blend_root(motion_a, motion_b, ca, cb, tau, knots)
    translations, src, b_at = _blend_tracks(motion_a, ca, cb, tau, knots)
    blended = replace(
        ca, values=values, heading_rad=out_heading if ca.heading_joint >= 0 else ca.heading_rad[:1].repeat(shown.size),
        translations=translations, source_values=src, matching_values=values,
        locomotion_positions=loco_world,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = roll(blended, motion_a)
    out = place_joint(out, ca.locomotion_joint, loco_world)
    contacts = None
    if blend_config.contacts == "preserve" and method != "linear" and 0.0 < tau < 1.0:
        # The inputs' contacts through gamma_tau: A's and B's frames shown at each output frame. At tau = 0 and 1
        # the output is an input (A, or B at A's rate) and keeps that input's own feet.
        # The obstacles the inputs clear together, cleared as high in the output (issue #24): the dominant input's
        # legs held where the clips lead with different legs, then the contacts, then the feet lifted where short.
        a_at = shown * (ca.n_frames - 1)
        shared = shared_clearances(motion_a, motion_b, tau, a_at, b_at, out.n_frames, out.frame_time_s, ca.up_axis,
                                   contact_options)
        out, held = hold_dominant_legs(out, shared, *((motion_b, b_at) if tau > 0.5 else (motion_a, a_at)))
        # the inputs' contacts, detected once for the clearances and the contacts' schedule
        out, contacts = preserve_blend(out, motion_a, motion_b, tau, a_at, b_at, ca.up_axis, contact_options,
                                       shared.contacts if shared is not None else None)
        out, contacts["clearances"] = keep_clearances(out, shared, ca.up_axis)
        contacts["clearances"]["held"] = held
    lm_out = _landmarks_out(la, ca.n_frames, shown)
    return BlendResult(out, method, float(tau), match, cblend.corrections, cblend.zero_crossings, shown, lm_out,
                       contacts, b_at)


def _blend_warp(method: str, match: MatchResult | None, ca: JointCurve, cb: JointCurve, la: np.ndarray,
                lb: np.ndarray, match_config: MatchConfig) -> tuple[MatchResult | None, np.ndarray, np.ndarray]:
    """The method's warp ``(match, grid, phi)``: the given or a new match for the warped methods, the identity
    (and no match) for ``linear`` and ``elastic``."""
    if method not in WARPED:
        identity = np.array([0.0, 1.0])
        return None, identity, identity
    if match is None:
        match = match_curves(
            ca.matching_values, cb.matching_values, la, lb, match_config,
            frame_time_a_s=ca.frame_time_s, frame_time_b_s=cb.frame_time_s,
            joint_shares=joint_energy_shares(ca), use_landmarks=method == "elastic-landmarks",
            # where the landmarks force a speed out of range, stay near the optimum's pairing of poses: the
            # contacts' schedule pairs the inputs' stances through it (a 1 s take blended with a 6.5 s walk
            # slid 3.6x the worse input with slack 1, 1.15x with 0.5)
            forced_speed_slack=BLEND_FORCED_SPEED_SLACK,
            # a jump's flight holds the pose while the body flies: it is not standing still (issue #24)
            b_moving=moving_frames(cb.matching_values, cb.frame_time_s, body=cb.locomotion_positions),
        )
    return match, match.grid, match.phi


def _blend_root(motion_a: Motion, motion_b: Motion, ca: JointCurve, cb: JointCurve, tau: float,
                knots: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Root motion on the knots, then at the output frames: ``(heading, locomotion joint's world position)``.

    ``knots``: ``(grid, A's frames, B's frames at the knots, the knot time shown at each output frame)``."""
    grid, a_frames_grid, b_frames, shown = knots
    horiz = heading_plane_axes(ca.up_axis)
    up = "XYZ".index(ca.up_axis)
    pa = _sample_rows(ca.locomotion_positions, a_frames_grid)
    pb = _sample_rows(cb.locomotion_positions, b_frames)
    ha = np.interp(a_frames_grid, np.arange(ca.n_frames), ca.heading_rad)
    hb = np.interp(b_frames, np.arange(cb.n_frames), cb.heading_rad)
    # B's stride scaled to A's body: the hip height ratio, measured as leg length (a skeleton property; the median
    # hip height would also follow each gait's crouch and bob).
    leg_a, leg_b = _leg_length(motion_a), _leg_length(motion_b)
    scale_b = leg_a / leg_b if np.isfinite(leg_a) and np.isfinite(leg_b) and leg_b > 0 else 1.0
    heading, hpos, height = blend_root_motion(tau, ha, pa[:, horiz], pa[:, up], hb, pb[:, horiz], pb[:, up], scale_b)
    out_heading = np.interp(shown, grid, heading)
    loco_world = np.zeros((shown.size, 3))
    loco_world[:, horiz[0]] = np.interp(shown, grid, hpos[:, 0])
    loco_world[:, horiz[1]] = np.interp(shown, grid, hpos[:, 1])
    loco_world[:, up] = np.interp(shown, grid, height)
    return out_heading, loco_world


def _blend_tracks(motion_a: Motion, ca: JointCurve, cb: JointCurve, tau: float,
                  knots: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the curve does not carry, at the output frames: the translation tracks other than the locomotion
    joint's (blended linearly through the warp), the channels outside the curve ((1 - tau) a + tau b through the
    warp, B's angles first moved by whole turns to lie nearest A's), and B's frame shown at each output frame."""
    grid, a_frames_grid, b_frames, shown = knots
    tr_a = _sample_rows(ca.translations, a_frames_grid) if ca.translations.size else ca.translations
    tr_b = _sample_rows(cb.translations, b_frames) if cb.translations.size else cb.translations
    if ca.translations.size:
        tr = (1.0 - tau) * tr_a + tau * tr_b
        translations = np.stack([np.interp(shown, grid, tr[:, c]) for c in range(tr.shape[1])], axis=1)
    else:
        translations = np.zeros((shown.size, 0))
    src_a = _sample_rows(ca.source_values, shown * (ca.n_frames - 1))
    b_at = np.interp(shown, grid, b_frames)
    src_b = _sample_rows(cb.source_values, b_at)
    rot_cols = _rotation_column_mask(motion_a)
    turns = np.round((src_a[0] - src_b[0]) / 360.0) * rot_cols
    return translations, (1.0 - tau) * src_a + tau * (src_b + 360.0 * turns), b_at


def blend_knots(n_a: int, n_b: int, w_grid: np.ndarray, w_phi: np.ndarray, anchors: np.ndarray) -> np.ndarray:
    """A's normalised times where both curves and the warp are linear in between (exact sampling).

    The union of A's frames, the warp's nodes, the preimages phi^{-1} of B's frames and the landmark anchors:
    on every piece between two of them, c_a, phi and so c_b∘phi are affine, so the SRV geodesic computed on these
    knots is exact, and tau = 0 and tau = 1 give back A's and B's frames.
    """
    b_in_a = np.interp(np.linspace(0.0, 1.0, n_b), w_phi, w_grid)
    t = np.unique(np.concatenate([np.linspace(0.0, 1.0, n_a), w_grid, b_in_a, anchors]))
    # Merge knots closer than rounding, which would make zero-length segments.
    keep = np.concatenate([[True], np.diff(t) > 1e-12])
    t = t[keep]
    t[0], t[-1] = 0.0, 1.0
    return t


def _rotation_column_mask(motion: Motion) -> np.ndarray:
    return np.array([lab.endswith("rotation") for lab in motion.skeleton.channel_labels()], dtype=np.float64)


def _landmarks_out(la: np.ndarray, n_a: int, shown: np.ndarray) -> np.ndarray:
    """Output frames where A's landmarks are shown."""
    if la.size == 0:
        return la
    t = la / max(n_a - 1, 1)
    return np.interp(t, shown, np.arange(shown.size, dtype=np.float64))


