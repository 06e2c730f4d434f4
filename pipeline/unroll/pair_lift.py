"""Stage 2 for a pair of clips: compatibility, the common channel set and the per-pair lift (docs/design.md section 5,
"Matchable clips", "Channel set per pair", "Per-pair lift").

Two clips are matched only with the same joints, hierarchy and channels (:func:`check_compatible`, else
:class:`~pipeline.unroll.curve.IncompatibleClips` naming the first difference). Their curves share one channel set: the
joints moving in either clip (:func:`common_joints`), and the position channels moving in either. Joint space is
a torus, so B's curve is moved onto A's branches (:func:`lift`): per joint, the Euler branch and the shifts by
2 pi k per channel that bring B's first frame nearest A's first frame, the same rotations throughout.
:func:`unroll_pair` does all of it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pipeline.body.kinematics import ClipKinematics
from pipeline.body.motion import Motion, Skeleton, same_layout
from pipeline.unroll.curve import (
    IncompatibleClips,
    JointCurve,
    PreparedClip,
    UnrollOptions,
    assemble_curve,
    moving_joints,
    prepare_clip,
    preset_joints,
    smooth_matching,
)
from pipeline.unroll.euler_filter import euler_flip, is_tait_bryan

__all__ = ["check_compatible", "common_joints", "lift", "unroll_pair"]



def check_compatible(a: Motion | Skeleton, b: Motion | Skeleton) -> None:
    """Raise :class:`~pipeline.unroll.curve.IncompatibleClips` naming the first difference of joints, hierarchy or
    channel layout.

    Different frame counts, frame rates and bone lengths are fine (docs/design.md section 5, "Matchable clips").
    """
    ska = a.skeleton if isinstance(a, Motion) else a
    skb = b.skeleton if isinstance(b, Motion) else b
    diff = same_layout(ska, skb)
    if diff is not None:
        na = (a.source if isinstance(a, Motion) else None) or "clip A"
        nb = (b.source if isinstance(b, Motion) else None) or "clip B"
        raise IncompatibleClips(f"{na} and {nb} cannot be matched: {diff}")


def common_joints(motion_a: Motion, motion_b: Motion, options: UnrollOptions | None = None) -> list[int]:
    """Joints of the pair's curve: in the preset and with a rotation channel moving in either clip."""
    options = options or UnrollOptions()
    check_compatible(motion_a, motion_b)
    pa = prepare_clip(motion_a, options)
    pb = prepare_clip(motion_b, options)
    return _common(pa, pb, options)


def _common(pa: PreparedClip, pb: PreparedClip, options: UnrollOptions) -> list[int]:
    preset = preset_joints(pa.motion, options)
    return sorted(set(moving_joints(pa, preset)) | set(moving_joints(pb, preset)))


def lift(curve_b: JointCurve, curve_a: JointCurve) -> JointCurve:
    """B's curve moved onto A's branches (docs/design.md section 5, "Per-pair lift"); rotations unchanged.

    Joint space is a torus: per joint, B's whole track is put on the Euler branch (the triple or its flip,
    :func:`euler_flip`) and shifted by the multiples of 2 pi per channel that bring B's first frame nearest A's
    first frame. The heading track is shifted by the multiple of 2 pi nearest A's first heading. Exp-map curves
    must share their ``R_mean`` (use :func:`unroll_pair`); they are then shifted by ``2 pi n v_hat`` the same way.

    Returns
    -------
    JointCurve
        A new curve (B's rotations, A's branches); :func:`~pipeline.unroll.curve.roll` rolls it through rotations, so
        the numbers may differ from B's input while the rotations agree to about 1e-12 rad.

    Raises
    ------
    IncompatibleClips
        If the curves have different columns or rotation modes.
    """
    if curve_a.labels != curve_b.labels or curve_a.rotation != curve_b.rotation:
        first = next((f"column {i}: {x!r} vs {y!r}" for i, (x, y) in enumerate(zip(curve_a.labels, curve_b.labels,
                      strict=False)) if x != y), f"{curve_a.d} vs {curve_b.d} columns")
        if curve_a.rotation != curve_b.rotation:
            first = f"rotation {curve_a.rotation!r} vs {curve_b.rotation!r}"
        raise IncompatibleClips(f"cannot lift {curve_b.source or 'curve B'} onto {curve_a.source or 'curve A'}: "
                                f"{first}")
    vals = curve_b.values.copy()
    wraps = curve_b.wrap_counts.copy()
    branch = curve_b.branch.copy()
    sk = curve_b.skeleton
    if curve_b.n_frames and curve_a.n_frames:
        for j in curve_b.joints:
            cols = curve_b.joint_columns(j)
            ref = curve_a.values[0, cols]
            x = vals[:, cols]
            if curve_b.rotation == "expmap" and curve_b.columns[cols[0]].channel.startswith("expmap"):
                if not np.allclose(curve_a.expmap_means[j], curve_b.expmap_means[j], atol=1e-12):
                    raise IncompatibleClips(f"joint {sk.joints[j].name!r}: exp maps relative to different R_mean; "
                                            "unroll B with reference=curve_a (unroll_pair does)")
                th = np.linalg.norm(x[0])
                if th > 1e-12:
                    u = x[0] / th
                    best = min((0, -1, 1), key=lambda n: float(np.sum((x[0] + 2 * np.pi * n * u - ref) ** 2)))
                    if best:
                        th_all = np.linalg.norm(x, axis=1, keepdims=True)
                        vals[:, cols] = x + 2 * np.pi * best * x / np.where(th_all > 0, th_all, 1.0)
                        wraps[:, cols] += best
                continue
            order = sk.joints[j].rotation_order
            deg = np.rad2deg(x)
            can_flip = len(cols) == 3 and len(order) == 3 and (is_tait_bryan(order) or order[0] == order[2])
            cands = [(False, deg)]
            if can_flip:
                cands.append((True, euler_flip(deg, order)))
            pick: tuple[float, bool, np.ndarray, np.ndarray] | None = None
            for flipped, c in cands:
                k = np.round((np.rad2deg(ref) - c[0]) / 360.0)
                dist = float(np.sum((c[0] + 360.0 * k - np.rad2deg(ref)) ** 2))
                if pick is None or dist < pick[0] - 1e-12:
                    pick = (dist, flipped, c, k)
            assert pick is not None
            _, flipped, c, k = pick
            if not flipped and not np.any(k):
                continue
            vals[:, cols] = np.deg2rad(c + 360.0 * k[None, :])
            if flipped:
                # The flip maps (a, b, c) to (a + 180, 180 - b, c + 180): the wrap counts of the original
                # candidate no longer describe the new numbers, so they are recomputed from the input triple.
                branch[:, j] = 1 - branch[:, j]
                wraps[:, cols] = _wraps_from(np.rad2deg(vals[:, cols]), curve_b, j, cols, branch[:, j])
            else:
                wraps[:, cols] += k.astype(np.int64)[None, :]
    heading = curve_b.heading_rad.copy()
    if heading.size and curve_a.heading_rad.size and curve_b.heading_joint >= 0:
        heading += 2 * np.pi * np.round((curve_a.heading_rad[0] - heading[0]) / (2 * np.pi))
    weights = curve_b.weights
    matching = smooth_matching(vals, curve_b.frame_time_s, curve_b.smooth_hz, curve_b.source) * weights[None, :]
    return replace(curve_b, values=vals, wrap_counts=wraps, branch=branch, heading_rad=heading,
                   matching_values=matching)


def _wraps_from(new_deg: np.ndarray, curve: JointCurve, j: int, cols: list[int], branch: np.ndarray) -> np.ndarray:
    """Integer k with ``new_deg = candidate + 360 k``, the candidate being the input triple or its flip."""
    order = curve.skeleton.joints[j].rotation_order
    raw = curve.raw_degrees_from_wraps()[:, cols] if curve.rotation == "euler" else None
    if raw is None:
        return np.zeros(new_deg.shape, dtype=np.int64)
    cand = np.where(branch[:, None] == 1, euler_flip(raw, order), raw)
    return np.round((new_deg - cand) / 360.0).astype(np.int64)


def unroll_pair(motion_a: Motion, motion_b: Motion, options: UnrollOptions | None = None,
                kinematics: tuple[ClipKinematics, ClipKinematics] | None = None) -> tuple[JointCurve, JointCurve]:
    """Curves of a pair on a common channel set, B lifted onto A's branches (docs/design.md section 5).

    Checks compatibility (:class:`~pipeline.unroll.curve.IncompatibleClips`), takes the joints moving in either clip
    (within the ``channels`` preset) and the position channels moving in either clip, unrolls both (B's exp maps
    in A's chart), and lifts B (:func:`lift`). ``kinematics``: both clips'
    :func:`~pipeline.body.kinematics.clip_kinematics` if the caller has them (else they are computed here).
    """
    options = options or UnrollOptions()
    check_compatible(motion_a, motion_b)
    kin_a, kin_b = kinematics if kinematics is not None else (None, None)
    pa = prepare_clip(motion_a, options, None, kin_a)
    pb = prepare_clip(motion_b, options, pa.means if options.rotation == "expmap" else None, kin_b)
    joints = _common(pa, pb, options)
    tcols = sorted(set(pa.trans_cols) | set(pb.trans_cols))
    ca = assemble_curve(pa, joints, options, tcols)
    cb = assemble_curve(pb, joints, options, tcols)
    return ca, lift(cb, ca)



def unroll_clip(motion: Motion, options: UnrollOptions | None = None,
                kinematics: ClipKinematics | None = None) -> JointCurve:
    """The curve of one clip on its own channel set (the joints that move within the ``channels`` preset): what
    :func:`unroll_pair` gives A, without a partner (a retime across skeletons unrolls each clip alone)."""
    options = options or UnrollOptions()
    prepared = prepare_clip(motion, options, None, kinematics)
    return assemble_curve(prepared, _common(prepared, prepared, options), options, sorted(prepared.trans_cols))
