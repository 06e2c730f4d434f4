"""No steps, no retime (issue #24): a clip without knee crossings or clearances has nothing to be retimed by.

A standing take retimed onto a walk used to exit 0 ("0 matched, warp speed 0.01-5.29x"); ``mean`` averaged it
with walks and ``batch`` marked it done. The landmark stage now counts each clip's *steps* (knee crossings while a
leg swings, and clearances: kinds ``clearance``, ``lift``, ``jump``) and, where a clip has none, raises
:class:`NoStepsError` with what to do: ``match.no_steps: uniform`` in the config (``retime --uniform``) asks
for a plain uniform retime instead, B stretched evenly over A (:func:`uniform_match`).

Only detected landmarks are counted (``landmarks.source: knees``): manual landmarks are the user's, and
``source: none`` asks for landmark-free matching.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pipeline.body.semantics import LandmarkError

__all__ = ["STEP_KINDS", "NoStepsError", "no_steps_message", "step_count", "uniform_match"]

#: Event kinds that are steps: knee crossings and clearances (before and after issue #24 merged lift and jump).
STEP_KINDS = ("knee", "clearance", "lift", "jump")


class NoStepsError(LandmarkError):
    """A clip of a pair has no step (no knee crossing, no clearance): the job is refused (batch: skipped)."""


def step_count(counts: dict[str, int]) -> int:
    """Steps among a clip's event counts (:meth:`pipeline.landmarks.events.ClipEvents.counts`)."""
    return int(sum(counts.get(k, 0) for k in STEP_KINDS))


def no_steps_message(names: Sequence[str]) -> str:
    """The refusal: which clips have no step, and how to ask for a uniform retime instead."""
    which = " and ".join(names)
    return (f"{which}: no steps (no knee crossing while a leg swings, no clearance; a standing take?), so there is "
            "nothing to retime by. For a plain uniform retime instead (B stretched evenly over A), set "
            "`match: {no_steps: uniform}` in the config (retime: --uniform)")


def uniform_match(n_frames_a: int, n_frames_b: int, frame_time_a_s: float, frame_time_b_s: float):
    """The uniform warp ``phi(t) = t`` as a :class:`pipeline.match.pair.MatchResult` (``winner: "uniform"``): B's
    frame ``(n_b - 1) k / (n_a - 1)`` shown at A's frame ``k``."""
    from pipeline.match.pair import MatchResult

    empty = np.empty(0)
    return MatchResult(grid=np.array([0.0, 1.0]), phi=np.array([0.0, 1.0]), theta_a=empty, theta_b=empty,
                       residual_frames=empty, residual_ms=empty, energy={}, joint_shares={}, winner="uniform",
                       n_frames_a=int(n_frames_a), n_frames_b=int(n_frames_b), frame_time_a_s=float(frame_time_a_s),
                       frame_time_b_s=float(frame_time_b_s))
