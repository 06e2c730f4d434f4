"""Blends of clips of unequal length (issue #24): ``match.ends: free`` (the default, as for retime) blends over
the matched span only.

A walk of 9.1 s blended with a walk-and-turn of 3.4 s over their whole lengths makes the warp squeeze A's
eleven steps against B's three; the blend then shuffles (knee crossings every 0.2 s). With free ends the pair's
matched span comes from the free-end DP (:func:`pipeline.match.free_ends.free_end_dp_span`, the same as retime's): both
clips are cut to it, the landmarks shifted, and the blend runs on the cut pair. The parts of either clip outside
the span have no partner: they are left out and a warning says how much.

:func:`crop_curve` cuts a :class:`~pipeline.unroll.curve.JointCurve` to a frame range (every per-frame array);
:func:`matched_span_pair` does the whole step for a blend.
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Any

import numpy as np

from pipeline.body.motion import Motion
from pipeline.config import MatchConfig
from pipeline.match.free_ends import free_end_dp_span
from pipeline.unroll.curve import JointCurve

__all__ = ["SpanWarning", "crop_curve", "matched_span_pair"]


class SpanWarning(UserWarning):
    """Part of a clip has no partner in the other and is left out of a blend."""


def crop_curve(curve: JointCurve, lo: int, hi: int) -> JointCurve:
    """The curve's frames ``lo..hi`` (inclusive, curve frames): every array with one row per frame is cut."""
    n = curve.n_frames
    changes: dict[str, Any] = {}
    for f in dataclasses.fields(curve):
        v = getattr(curve, f.name)
        if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == n:
            changes[f.name] = v[lo:hi + 1].copy()
    return dataclasses.replace(curve, **changes)


def matched_span_pair(a: Motion, b: Motion, ca: JointCurve, cb: JointCurve, la: np.ndarray, lb: np.ndarray,
                      cfg: MatchConfig) -> tuple[Motion, Motion, JointCurve, JointCurve, np.ndarray, np.ndarray, dict]:
    """The pair cut to its matched span, for a blend with ``match.ends: free``.

    ``a``, ``b`` are the motions as their curves see them (:func:`pipeline.jobs.retime_blend.trimmed`), ``la``, ``lb``
    the matched landmarks in curve frames. Returns the cut motions, curves and landmarks, and a record (``span``: the
    kept frames of each clip in its own numbering, ``left_out_s``: seconds of each clip left out). A warning
    (:class:`SpanWarning`) names each clip that loses more than a frame at either end and how much. Without
    landmarks, nothing is cut (the free-end DP needs matched events to bound the span).
    """
    la = np.asarray(la, dtype=np.float64)
    lb = np.asarray(lb, dtype=np.float64)
    span, free_record = free_end_dp_span(ca.matching_values, cb.matching_values, la, lb, cfg,
                                         ca.frame_time_s, cb.frame_time_s)
    a0, a1, b0, b1 = span
    record = {
        "ends": "free", "free_ends": free_record,
        "span": {"a_frames": [a0 + ca.first_frame, a1 + ca.first_frame],
                 "b_frames": [b0 + cb.first_frame, b1 + cb.first_frame]},
        "left_out_s": {"a": [a0 * ca.frame_time_s, (ca.n_frames - 1 - a1) * ca.frame_time_s],
                       "b": [b0 * cb.frame_time_s, (cb.n_frames - 1 - b1) * cb.frame_time_s]},
    }
    parts = []
    for name, curve, lo, hi in (("A", ca, a0, a1), ("B", cb, b0, b1)):
        head, tail = lo, curve.n_frames - 1 - hi
        if head > 1 or tail > 1:
            dur = (curve.n_frames - 1) * curve.frame_time_s
            cut = (head + tail) * curve.frame_time_s
            parts.append(f"{curve.source or name} ({name}): {cut:.2f} s of {dur:.2f} s (frames "
                         f"{curve.first_frame}-{lo + curve.first_frame - 1} and {hi + curve.first_frame + 1}-"
                         f"{curve.n_frames - 1 + curve.first_frame})" if head and tail else
                         f"{curve.source or name} ({name}): {cut:.2f} s of {dur:.2f} s (frames "
                         + (f"{curve.first_frame}-{lo + curve.first_frame - 1})" if head else
                            f"{hi + curve.first_frame + 1}-{curve.n_frames - 1 + curve.first_frame})"))
    if parts:
        warnings.warn("blend over the matched span (match.ends: free): left out, no partner in the other clip: "
                      + "; ".join(parts) + ". match.ends: fixed blends the whole clips.", SpanWarning, stacklevel=3)
    if span == (0, ca.n_frames - 1, 0, cb.n_frames - 1):
        return a, b, ca, cb, la, lb, record
    a_cut = a.with_values(a.values[a0:a1 + 1])
    b_cut = b.with_values(b.values[b0:b1 + 1])
    return (a_cut, b_cut, crop_curve(ca, a0, a1), crop_curve(cb, b0, b1), la - a0, lb - b0, record)
