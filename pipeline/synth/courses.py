"""The generator's obstacle courses and walking styles (issue #24), and the analytic clearance peaks of a clip.

Real takes hold what the plain generator walk does not: obstacle courses done by stepping over or by jumping,
with obstacles spaced differently from one take to the other, turn-arounds, ordinary swings of 0.3-0.5 leg lengths
(a catwalk, a stomping walk) and stylised high steps without an obstacle. :data:`STYLES` are walks without an
obstacle (no clearance event may be found in them); :data:`COURSES` are pairs of clips over the same three
obstacles (one steps over, the other jumps; spacings 1.4-1.8 times apart); :data:`COMBINATIONS` every pairing of
step-overs and jumps at spacings alike and 1.7-1.8 times apart, with the same and the other lead leg;
:func:`clearance_peaks` gives a clip's clearances from the closed-form model (no forward kinematics of the written
channels).

The peaks: an obstacle step lifts its foot on ``sin^2`` of its swing's extended phase, and so does a jump both
feet, and the toe joint (the foot's lowest point, the level foot's ankle standing ``ANKLE_H`` above it) follows
that lift exactly; so the peak is at the middle of the swing in extended phase, mapped to time by the model's
``tau_of_phase`` (the lift's maximum does not depend on how phase maps to time).
"""

from __future__ import annotations

from pipeline.synth.gait import GaitParams
from pipeline.synth.model import JUMP_FLIGHT, _Model

__all__ = ["COMBINATIONS", "COURSES", "STYLES", "clearance_peaks", "course"]

#: Walks without an obstacle, one of each style (60 fps, 8-10 steps).
STYLES: dict[str, GaitParams] = {
    "plain": GaitParams(n_steps=8, fps=60.0),
    # Ordinary swings of 0.3-0.5 leg lengths (the leg is about 86 cm): a catwalk's long, high swings, a stomp.
    "catwalk": GaitParams(n_steps=8, fps=60.0, swing_lift=28.0, stride_length=110.0),
    "stomp": GaitParams(n_steps=8, fps=60.0, swing_lift=42.0, cadence=95.0),
    # Stylised high knees without an obstacle: every other step higher still.
    "high-knees": GaitParams(n_steps=8, fps=60.0, swing_lift=30.0, high_knee_steps=(1, 3, 5, 7), high_knee_lift=40.0),
    # A turn-around of 160 degrees over one step's travel, and one on the spot.
    "turn-around": GaitParams(n_steps=10, fps=60.0, turn_step=4, turn_deg=160.0),
    "spot-turn": GaitParams(n_steps=8, fps=60.0, spot_turn_step=4, spot_turn_deg=160.0),
    "turning": GaitParams(n_steps=8, fps=60.0, turn_rate_deg_per_step=20.0),
    "limp": GaitParams(n_steps=8, fps=60.0, limp=0.7),
}

#: Pairs over three obstacles at 120 fps: (A, B); spacings in time (a jump pauses the walk for ``JUMP_S``).
COURSES: dict[str, tuple[GaitParams, GaitParams]] = {
    # One clip steps over, the other jumps at the same steps (its spacings 1.73 times longer: the jumps' pauses).
    "stepover-vs-jump": (GaitParams(n_steps=11, fps=120.0, obstacle_steps=(2, 5, 8)),
                         GaitParams(n_steps=11, fps=120.0, jump_steps=(2, 5, 8))),
    # Spacings 1.33 and 1.67 times A's (steps 3, 3 against 4, 5), stepping over both.
    "spacing-1.4-1.7": (GaitParams(n_steps=11, fps=120.0, obstacle_steps=(2, 5, 8)),
                        GaitParams(n_steps=14, fps=120.0, obstacle_steps=(2, 6, 11), seed=1)),
    # A steps over obstacles 7 steps apart, B jumps over obstacles 2 steps apart: A's spacings 1.67 times B's.
    "spacing-1.7-jump": (GaitParams(n_steps=19, fps=120.0, obstacle_steps=(2, 9, 16)),
                         GaitParams(n_steps=9, fps=120.0, jump_steps=(2, 4, 6))),
    # Two step-overs and a jump against three jumps (the third obstacle done differently, as in issue #24).
    "mixed": (GaitParams(n_steps=11, fps=120.0, obstacle_steps=(2, 5), jump_steps=(8,)),
              GaitParams(n_steps=11, fps=120.0, jump_steps=(2, 5, 8))),
}


def course(kind: str, spacing: int, cadence: float = 110.0, seed: int = 0, first: int = 2) -> GaitParams:
    """Three obstacles ``spacing`` steps apart from step ``first`` on (120 fps), each stepped over (``kind``
    ``"step"``: the foot of that step, left for even steps) or jumped (``"jump"``: a pause of ``JUMP_S``), three
    steps after the last."""
    steps = (first, first + spacing, first + 2 * spacing)
    n = first + 2 * spacing + 3
    if kind == "step":
        return GaitParams(n_steps=n, fps=120.0, cadence=cadence, seed=seed, obstacle_steps=steps)
    if kind == "jump":
        return GaitParams(n_steps=n, fps=120.0, cadence=cadence, seed=seed, jump_steps=steps)
    raise ValueError(f"kind must be 'step' or 'jump', got {kind!r}")


#: Every combination of issue #24's "done when", as pairs (A, B) over three obstacles at 120 fps: step-over against
#: step-over (the same lead legs, and the other lead leg at every obstacle), jump against jump, step-over against
#: jump, the obstacle spacings (in time) about the same (1.05-1.1x) or 1.67-1.83x apart. Each pair read both ways
#: (B onto A, A onto B) also gives jump against step-over and the spacings' inverse.
COMBINATIONS: dict[str, tuple[GaitParams, GaitParams]] = {
    "step-step-1.1": (course("step", 3), course("step", 3, 100.0, 1)),
    "step-step-1.8": (course("step", 3), course("step", 5, 100.0, 1)),
    "step-step-1.8-other-leg": (course("step", 3), course("step", 5, 100.0, 1, first=3)),
    "jump-jump-1.05": (course("jump", 2), course("jump", 2, 100.0, 1)),
    "jump-jump-1.8": (course("jump", 2), course("jump", 5, 100.0, 1)),
    "step-jump-1.05": (course("step", 4), course("jump", 2, 110.0, 1)),
    "step-jump-1.7": (course("step", 7), course("jump", 2, 110.0, 1)),
}


def clearance_peaks(params: GaitParams) -> list[dict]:
    """The clip's clearances, sorted by time: per obstacle step ``{"kind": "step-over", "side", "step",
    "peak_frame", "height_cm"}`` and per jump ``{"kind": "jump", "side": None, ...}`` (frames as the written
    clip's: frame 0 the first written, a T-pose frame included)."""
    params.validate()
    m = _Model(params)
    dt = 1.0 / params.fps
    offset = 1 if params.tpose_frame else 0
    out = []
    obstacles = params.all_obstacle_steps()
    for foot, side in ((0, "left"), (1, "right")):
        for k, q0, q1, lift, _ in m.swings[foot]:
            if k in obstacles:
                out.append({"kind": "step-over", "side": side, "step": int(k), "height_cm": float(lift * params.scale),
                            "peak_frame": offset + m.tau_of_phase(0.5 * (q0 + q1)) / dt})
    for k, kind, _, _, qs in m.pauses:
        if kind == "jump":
            mid = qs + 0.5 * (JUMP_FLIGHT[0] + JUMP_FLIGHT[1])
            out.append({"kind": "jump", "side": None, "step": int(k),
                        "height_cm": float(params.jump_height * params.scale),
                        "peak_frame": offset + m.tau_of_phase(mid) / dt})
    return sorted(out, key=lambda c: c["peak_frame"])
