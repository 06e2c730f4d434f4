"""Procedural gait generator with analytic ground truth (knee crossings, foot contacts).

The figure is a CMU-like skeleton with MotionBuilder names (21 joints), **Y up, centimetres**, facing **+Z** at
heading 0 (its left is +X). Every non-root joint has ``Zrotation Xrotation Yrotation`` channels (order ZXY); the
root ``Hips`` has ``Xposition Yposition Zposition Zrotation Xrotation Yrotation``.

The model
---------
Everything is a closed-form function of the time ``tau`` (seconds since the first animated frame):

* **Phase.** The gait phase ``p`` counts steps: step ``k`` (left foot for even ``k``) swings over
  ``p in [k, k + 1 - DS]`` and both feet are down over ``[k + 1 - DS, k + 1]`` (``DS`` = 0.2 step). Time over
  the walk is ``t(p) = T (p + (alpha / pi)(1 - cos(pi p)))`` with ``T = 60 / cadence``; ``alpha = 0.3 limp``
  (sign by ``limp_side``) makes the steps of one leg longer than the other's: an asymmetric stance/swing. ``p`` is
  held at 0 while standing before the walk and at ``n_steps`` after it.
* **Root path.** The hips advance ``X(p) = step_length * integral of a smooth 0 -> 1 -> 0 speed ramp`` along the
  heading ``h = heading + turn_rate * X / step_length`` (closed-form arc), at a height limited by the legs' reach
  (an inverted-pendulum bob), with a small pelvic list (roll about the body's forward axis only).
* **Feet.** Each foot is planted between a landing and its next toe-off and moves on a minimum-jerk path with a
  ``sin^2`` lift during its swing; a foot lands (level) where the hips will be at its mid-stance. The foot is a
  rigid body whose toe joint (``ToeBase``) follows that path as a level foot's toe would, so it is held fixed in
  world coordinates through the whole stance. Over the heel rise, the last ``1 - HEEL_RISE_FROM`` (30%) of a stance
  after the first swing, the foot pitches heel up about the toe joint (pitch ``B S(v)``, ``v`` 0 -> 1, ``S``
  the minimum-jerk smoothstep, ``B = HEEL_PITCH_DEG``): the ankle rises and moves forward on an arc around the
  toe, at a constant distance from it (closed form: ankle = toe - ``R_y(heading) R_x(pitch) t``, ``t`` the toe's
  offset from the ankle). The swing lifts off from the toe and eases the pitch back to level over its first
  ``SWING_BLEND`` (``B (1 - S(u / SWING_BLEND))``). The toes do not bend (``ToeBase`` rotations stay zero, as
  before): the toe segment pitches with the foot, so its End Site, ``_TOE_TIP`` ahead of the toe joint, dips up
  to ``_TOE_TIP sin B`` (3.2 cm) below the ground at toe-off; the toe joint is the foot's ground point.
* **Pauses.** A two-footed jump (``jump_step``) or a turn on the spot (``spot_turn_step``) before step ``k`` splits
  the walk: the hips' speed ramps down to zero at phase ``k`` (the two landings before it side by side, as at the
  end of a walk) and up again after it, and the pause (``JUMP_S`` / ``SPOT_TURN_S`` seconds) holds ``p`` at ``k``.
  Swings and contacts run on an extended phase ``q`` that advances by one over each pause. In a jump the hips
  crouch, both feet and the hips rise by ``jump_height`` (``sin^2``) over the flight (``JUMP_FLIGHT`` of the pause)
  and crouch again; in a turn on the spot the hips stay put and their heading turns by ``spot_turn_deg``
  (smoothstep) while the feet shuffle four times (each foot twice) about them. The first step after a pause has
  no heel rise (like the first step of the clip).
* **Legs.** Analytic 2-link inverse kinematics in the pelvis frame: the thigh's ``Zrotation`` takes the leg
  plane, its ``Xrotation = -phi`` pitches it (the IK's target is the ankle of the foot model above, arc and
  all), the knee (``LeftLeg``) bends by ``Xrotation = kappa``, the ankle turns the foot to its heading and pitch
  (``R_y(heading) R_x(pitch)`` in the world; level outside the heel rise and the start of a swing). Because the
  pelvis never yaws relative to the heading or pitches, and the thigh's twist is zero, a knee's forward
  coordinate relative to its hip joint is exactly ``L_thigh sin(phi)`` whatever ankle position the IK solved for,
  and the hips are side by side; so the facing-direction knee difference is ``f = L_thigh (sin(phi_L) -
  sin(phi_R))``.

Ground truth is computed from this model, not by forward kinematics of the written file: the knee crossings
(docs/design.md section 6: ``f`` changes sign from - to +) are the roots of the closed-form ``sin(phi_L) -
sin(phi_R)``, bracketed on a grid of 16 samples per frame and refined with Brent's method to 1e-12 s, leaving
out any inside a pause (a jump or a turn on the spot is not a step). Contacts are intervals of the phase
schedule, mapped to frames through the closed-form ``t(p)``: ``foot_contacts`` are the stances, landing to
toe-off, over which the **toe joint** is planted (its world position fixed, on the ground); ``ankle_contacts``
are their parts over which the **ankle** is planted too, landing to the start of the heel rise (the whole stance
where there is none: the stances before the clip's first swing, before the first step after a pause and before
a jump's or a shuffle's swing, and the last one).
Frame ``i`` is at ``t = i * frame_time_s``, frame 0 being the first frame written (the T-pose frame if there is
one).

Units: centimetres (times ``scale``) and degrees; ``GaitParams.stride_length`` is one gait cycle (two steps).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import brentq

from pipeline.body.kinematics import axis_rotation, matrix_to_euler
from pipeline.body.motion import EndSite, Joint, Motion, Skeleton
from pipeline.errors import InputError
from pipeline.synth.model import (
    _ANKLE_H,
    _HIP_DROP,
    _HIP_HALF_WIDTH,
    _SHANK,
    _THIGH,
    _TOE_FWD,
    _TOE_TIP,
    DS,
    HEEL_PITCH_DEG,
    HEEL_RISE_FROM,
    JUMP_FLIGHT,
    JUMP_S,
    SPOT_TURN_S,
    SWING_BLEND,
    _Model,
)

__all__ = ["DS", "HEEL_PITCH_DEG", "HEEL_RISE_FROM", "JUMP_FLIGHT", "JUMP_S", "LEG_JOINTS", "SPOT_TURN_S",
           "SWING_BLEND", "GaitParams", "build_skeleton", "format_truth", "generate", "write_clip"]

_ZXY = ("Zrotation", "Xrotation", "Yrotation")
_ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition") + _ZXY


#: Joints whose rotation channels drive the knees and feet; they carry no jitter and cannot be the gimbal joint.
LEG_JOINTS = tuple(f"{s}{n}" for s in ("Left", "Right") for n in ("UpLeg", "Leg", "Foot", "ToeBase"))


@dataclass(frozen=True)
class GaitParams:
    """Parameters of a synthetic walk (lengths in centimetres before ``scale``; angles in degrees).

    Attributes
    ----------
    n_steps : int
        Number of steps (foot swings, >= 2), alternating, the left foot first.
    cadence : float
        Steps per minute.
    stride_length : float
        Length of one gait cycle (two steps), cm (multiplied by ``scale``).
    arm_swing : float
        Peak forward/backward arm swing, degrees.
    limp : float
        0..1: asymmetric timing (the ``limp_side`` leg has the shorter stance) and a hip dip on that side.
    limp_side : "left" or "right"
    obstacle_step : int or None
        Index of a step with a high knee lift (foot lifted ``obstacle_lift`` instead of ``swing_lift``).
    turn_rate_deg_per_step : float
        Change of heading per step of travel (positive turns left, towards +X at heading 0).
    start_frames, stop_frames : int
        Standing frames before and after the walk.
    heading_deg : float
        Initial world heading: the figure faces ``(sin h, 0, cos h)``.
    scale : float
        Skeleton and stride scale.
    tpose_frame : bool
        Write a leading T-pose frame (all rotations zero except the heading) before the animation.
    jitter_deg : float
        Standard deviation of seeded Gaussian noise added to upper-body rotation channels.
    gimbal_joint : str or None
        An upper-body joint whose ``Xrotation`` (the middle ZXY angle) is held in 88..89.9 degrees.
    fps : float
    seed : int
    swing_lift, obstacle_lift : float
        Peak foot (ankle) lift of a normal and of the obstacle step, cm.
    turn_step : int or None
        A step during whose travel the heading turns by ``turn_deg`` (smoothstep over one step's travel, on top
        of ``turn_rate_deg_per_step``); None: no such turn.
    turn_deg : float
        The turn of ``turn_step``, degrees (positive turns left).
    jump_step : int or None
        A two-footed jump before step ``jump_step`` (2 .. n_steps - 2): the walker slows to a stop with the feet
        side by side after step ``jump_step - 1``, crouches, both feet leave the ground together and land together
        in place (a pause of ``JUMP_S`` seconds), then walks on. None: no jump.
    jump_height : float
        Peak lift of both feet (and the hips) in the jump's flight, cm.
    spot_turn_step : int or None
        A turn on the spot before step ``spot_turn_step`` (2 .. n_steps - 2): the walker stops as for a jump, pivots
        by ``spot_turn_deg`` about the midpoint of its feet with four small shuffles (alternating feet, each foot
        twice, no forward travel; a pause of ``SPOT_TURN_S`` seconds), then walks on in its new direction.
        At least 2 steps from ``jump_step``.
    spot_turn_deg : float
        The turn on the spot, degrees (positive turns left).
    obstacle_steps, jump_steps : tuple of int
        An obstacle course (issue #24): more obstacle steps (lifted ``obstacle_lift``) and more two-footed jumps,
        besides ``obstacle_step`` and ``jump_step``. Every pause (jumps, the turn on the spot) at least 2 steps from
        the next.
    high_knee_steps : tuple of int
        Stylised high steps without an obstacle: these steps lift the foot ``high_knee_lift`` cm.
    high_knee_lift : float
    """

    n_steps: int = 4
    cadence: float = 110.0
    stride_length: float = 130.0
    arm_swing: float = 20.0
    limp: float = 0.0
    limp_side: str = "left"
    obstacle_step: int | None = None
    turn_rate_deg_per_step: float = 0.0
    start_frames: int = 30
    stop_frames: int = 30
    heading_deg: float = 0.0
    scale: float = 1.0
    tpose_frame: bool = False
    jitter_deg: float = 0.0
    gimbal_joint: str | None = None
    fps: float = 120.0
    seed: int = 0
    swing_lift: float = 8.0
    obstacle_lift: float = 35.0
    turn_step: int | None = None
    turn_deg: float = 90.0
    jump_step: int | None = None
    jump_height: float = 30.0
    spot_turn_step: int | None = None
    spot_turn_deg: float = 180.0
    obstacle_steps: tuple[int, ...] = ()
    jump_steps: tuple[int, ...] = ()
    high_knee_steps: tuple[int, ...] = ()
    high_knee_lift: float = 20.0

    def all_obstacle_steps(self) -> tuple[int, ...]:
        """Every obstacle step, sorted (``obstacle_step`` and ``obstacle_steps``)."""
        extra = () if self.obstacle_step is None else (int(self.obstacle_step),)
        return tuple(sorted(set(extra) | {int(k) for k in self.obstacle_steps}))

    def all_jump_steps(self) -> tuple[int, ...]:
        """Every jump's step, sorted (``jump_step`` and ``jump_steps``)."""
        extra = () if self.jump_step is None else (int(self.jump_step),)
        return tuple(sorted(set(extra) | {int(k) for k in self.jump_steps}))

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first unusable parameter."""
        if int(self.n_steps) != self.n_steps or self.n_steps < 2:
            raise InputError(f"n_steps must be an integer >= 2, got {self.n_steps}")
        for name in ("cadence", "stride_length", "scale", "fps"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be positive, got {v}")
        if not 0.0 <= self.limp <= 1.0:
            raise InputError(f"limp must be in [0, 1], got {self.limp}")
        if self.limp_side not in ("left", "right"):
            raise InputError(f"limp_side must be 'left' or 'right', got {self.limp_side!r}")
        if self.obstacle_step is not None and not 0 <= self.obstacle_step < self.n_steps:
            raise InputError(f"obstacle_step must be in [0, {self.n_steps - 1}] or None, got {self.obstacle_step}")
        if self.start_frames < 0 or self.stop_frames < 0:
            raise InputError("start_frames and stop_frames must be >= 0")
        if self.jitter_deg < 0:
            raise InputError(f"jitter_deg must be >= 0, got {self.jitter_deg}")
        if self.turn_step is not None and not 0 <= self.turn_step < self.n_steps:
            raise InputError(f"turn_step must be in [0, {self.n_steps - 1}] or None, got {self.turn_step}")
        if abs(self.turn_deg) > 180:
            raise InputError(f"turn_deg must be within +-180, got {self.turn_deg}")
        for name in ("jump_step", "spot_turn_step"):
            k = getattr(self, name)
            if k is not None and (int(k) != k or not 2 <= k <= self.n_steps - 2):
                raise InputError(f"{name} must be an integer in [2, n_steps - 2] = [2, {self.n_steps - 2}] or None, "
                                 f"got {k}")
        if self.jump_step is not None and self.spot_turn_step is not None and \
                abs(self.jump_step - self.spot_turn_step) < 2:
            raise InputError("jump_step and spot_turn_step must be at least 2 steps apart (a walk between two pauses "
                             f"needs two steps), got {self.jump_step} and {self.spot_turn_step}")
        for name in ("obstacle_steps", "high_knee_steps"):
            for k in getattr(self, name):
                if int(k) != k or not 0 <= k < self.n_steps:
                    raise InputError(f"{name} must hold integers in [0, {self.n_steps - 1}], got {k}")
        for k in self.jump_steps:
            if int(k) != k or not 2 <= k <= self.n_steps - 2:
                raise InputError(f"jump_steps must hold integers in [2, {self.n_steps - 2}], got {k}")
        pauses = sorted(list(self.all_jump_steps()) + ([self.spot_turn_step] if self.spot_turn_step is not None
                                                       else []))
        if any(b - a < 2 for a, b in zip(pauses[:-1], pauses[1:], strict=True)):
            raise InputError(f"the pauses (jumps, the turn on the spot) must be at least 2 steps apart, got steps "
                             f"{pauses}")
        if set(self.high_knee_steps) & set(self.all_obstacle_steps()):
            raise InputError("a step cannot be both a high-knee step and an obstacle step")
        if not (math.isfinite(self.high_knee_lift) and 0 < self.high_knee_lift <= 60):
            raise InputError(f"high_knee_lift must be in (0, 60] cm, got {self.high_knee_lift}")
        if not (math.isfinite(self.jump_height) and 0 < self.jump_height <= 60):
            raise InputError(f"jump_height must be in (0, 60] cm, got {self.jump_height}")
        if abs(self.spot_turn_deg) > 180:
            raise InputError(f"spot_turn_deg must be within +-180, got {self.spot_turn_deg}")
        if abs(self.turn_rate_deg_per_step) > 45:
            raise InputError(f"turn_rate_deg_per_step must be within +-45, got {self.turn_rate_deg_per_step}")
        if self.stride_length / 2 > 0.95 * (_THIGH + _SHANK):
            raise InputError(f"stride_length {self.stride_length} cm is too long for the legs (max about 160)")
        if self.gimbal_joint is not None:
            names = {j.name for j in build_skeleton(1.0).joints}
            if self.gimbal_joint not in names or self.gimbal_joint in LEG_JOINTS or self.gimbal_joint == "Hips":
                raise InputError(f"gimbal_joint must be an upper-body joint name, got {self.gimbal_joint!r}")


def build_skeleton(scale: float = 1.0) -> Skeleton:
    """The 21-joint CMU/MotionBuilder-style skeleton, Y up, facing +Z, left = +X, centimetres times ``scale``."""
    s = float(scale)

    def off(x: float, y: float, z: float) -> tuple[float, float, float]:
        return (x * s, y * s, z * s)

    joints: list[Joint] = [Joint("Hips", -1, (0.0, 0.0, 0.0), _ROOT_CHANNELS)]

    def add(name: str, parent: str, offset, end: tuple[float, float, float] | None = None) -> None:
        pidx = [j.name for j in joints].index(parent)
        ends = (EndSite(off(*end)),) if end is not None else ()
        joints.append(Joint(name, pidx, off(*offset), _ZXY, end_sites=ends))

    for side, sx in (("Left", 1.0), ("Right", -1.0)):
        add(f"{side}UpLeg", "Hips", (sx * _HIP_HALF_WIDTH, -_HIP_DROP, 0.0))
        add(f"{side}Leg", f"{side}UpLeg", (0.0, -_THIGH, 0.0))
        add(f"{side}Foot", f"{side}Leg", (0.0, -_SHANK, 0.0))
        add(f"{side}ToeBase", f"{side}Foot", (0.0, -_ANKLE_H, _TOE_FWD), end=(0.0, 0.0, _TOE_TIP))
    add("Spine", "Hips", (0.0, 8.0, 0.0))
    add("Spine1", "Spine", (0.0, 18.0, 0.0))
    add("Neck", "Spine1", (0.0, 22.0, 0.0))
    add("Head", "Neck", (0.0, 10.0, 0.0), end=(0.0, 18.0, 0.0))
    for side, sx in (("Left", 1.0), ("Right", -1.0)):
        add(f"{side}Shoulder", "Spine1", (sx * 4.0, 17.0, 0.0))
        add(f"{side}Arm", f"{side}Shoulder", (sx * 14.0, 0.0, 0.0))
        add(f"{side}ForeArm", f"{side}Arm", (sx * 28.0, 0.0, 0.0))
        add(f"{side}Hand", f"{side}ForeArm", (sx * 25.0, 0.0, 0.0), end=(sx * 15.0, 0.0, 0.0))
    return Skeleton(tuple(joints))


# ---------------------------------------------------------------------------------------------------------------
# Channels


def _euler_unwrapped(R: np.ndarray) -> np.ndarray:
    """ZXY angles (degrees) of ``R (F,3,3)``, each channel unwrapped over frames (adding 360 keeps R)."""
    return np.unwrap(matrix_to_euler(R, "ZXY"), period=360.0, axis=0)


def generate(params: GaitParams) -> tuple[Motion, dict]:
    """Generate a synthetic walk and its ground truth.

    Parameters
    ----------
    params : GaitParams

    Returns
    -------
    motion : Motion
        Channels in centimetres (times ``scale``) and degrees at ``params.fps``.
    truth : dict
        JSON-ready: ``knee_crossings_s`` / ``knee_crossings_frame`` (subframe, ``t = frame * frame_time_s``,
        frame 0 the first written), ``knee_crossings_phase``, ``foot_contacts`` ({"left", "right"}: lists of
        ``[start_frame, end_frame]``, subframe, clipped to the animated frames; the toe joint planted),
        ``ankle_contacts`` (the same, the ankle planted too: each ends where the heel rise begins),
        ``walk_start_frame``,
        ``walk_end_frame``, ``frame_time_s``, ``n_frames``, ``tpose_frame``, ``units``, ``up_axis``,
        ``facing_at_heading_0``, ``params``. With ``jump_step``: ``jump`` (``step``, ``span_frame`` of the pause,
        ``takeoff_frame`` / ``landing_frame`` and their ``_s`` times, ``height``; the flight is also a gap in both
        feet's contacts). With ``spot_turn_step``: ``spot_turn`` (``step``, ``span_frame`` / ``span_s`` of the
        pause, ``deg``; its shuffles are gaps in the contacts). See the module docstring for how they are
        computed.
    """
    params.validate()
    m = _Model(params)
    dt = 1.0 / params.fps
    n_anim = params.start_frames + int(math.ceil(m.t_walk / dt - 1e-9)) + params.stop_frames + 1
    tau = np.arange(n_anim) * dt
    ev = m.evaluate(tau)
    sk = build_skeleton(params.scale)
    vals = np.zeros((n_anim, sk.n_channels))
    R_root = m.root_rotation(ev)
    vals[:, 0] = ev["px"]
    vals[:, 1] = ev["hip_y"]
    vals[:, 2] = ev["pz"]
    vals[:, 3:6] = _euler_unwrapped(R_root)
    phis = _put_legs(vals, sk, m, ev, R_root)
    _put_upper_body(vals, sk, params, ev, phis)
    if params.gimbal_joint is not None:
        t = tau
        _put(vals, sk, params.gimbal_joint, np.stack([25.0 * np.sin(2 * math.pi * t / 1.7),
                                                      89.0 + 0.9 * np.sin(2 * math.pi * t / 1.1),
                                                      25.0 * np.cos(2 * math.pi * t / 1.3)], axis=1))
    if params.jitter_deg > 0:
        _add_jitter(vals, sk, params)
    offset = 0
    if params.tpose_frame:
        vals = np.concatenate([_tpose_row(vals, sk, m), vals], axis=0)
        offset = 1
    motion = Motion(sk, vals, dt, None, source="pipeline.synth", metadata={"synth": dataclasses.asdict(params)})
    truth = _truth(m, params, offset, n_anim)
    return motion, truth


def _put(vals: np.ndarray, sk: Skeleton, name: str, zxy: np.ndarray) -> None:
    """Write joint ``name``'s ZXY rotation channels (its last three) into ``vals`` (frames, channels)."""
    j = sk.index(name)
    sl = sk.channel_slice(j)
    vals[:, sl.stop - 3:sl.stop] = zxy


def _put_legs(vals: np.ndarray, sk: Skeleton, m: _Model, ev: dict[str, np.ndarray],
              R_root: np.ndarray) -> list[np.ndarray]:
    """The legs' channels from the model's leg IK (hip, knee, ankle per side); returns the thighs' swing angles
    ``phi`` (left, right), which drive the upper body."""
    F = vals.shape[0]
    phis = []
    for foot, side in ((0, "Left"), (1, "Right")):
        ab, phi, kappa, psi = m.leg_ik(ev, foot)
        phis.append(phi)
        _put(vals, sk, f"{side}UpLeg", np.stack([np.rad2deg(ab), -np.rad2deg(phi), np.zeros(F)], axis=1))
        _put(vals, sk, f"{side}Leg", np.stack([np.zeros(F), np.rad2deg(kappa), np.zeros(F)], axis=1))
        # Ankle: undo the shank's world orientation, then face the foot's own heading and pitch it heel up about
        # its lateral axis (level outside the heel rise and the start of a swing): the foot's world rotation is
        # R_y(heading) R_x(pitch), which keeps the toe joint where the model puts it.
        pitch = np.rad2deg(ev["foot_pitch"][foot])
        R_shank = R_root @ axis_rotation("Z", np.rad2deg(ab)) @ axis_rotation("X", -np.rad2deg(psi))
        R_ankle = (np.swapaxes(R_shank, 1, 2) @ axis_rotation("Y", np.rad2deg(ev["foot_h"][foot]))
                   @ axis_rotation("X", pitch))
        _put(vals, sk, f"{side}Foot", _euler_unwrapped(R_ankle))
    return phis


def _put_upper_body(vals: np.ndarray, sk: Skeleton, params: GaitParams, ev: dict[str, np.ndarray],
                    phis: list[np.ndarray]) -> None:
    """Upper body: counter-swing of the arms, a little lean and twist (no effect on legs or feet)."""
    F = vals.shape[0]
    swing = (np.sin(phis[1]) - np.sin(phis[0])) / (2.0 * math.sin(math.radians(25.0)))  # ~ +-1 in full stride
    _put(vals, sk, "Spine", np.stack([np.zeros(F), 3.0 * ev["walking"], 4.0 * swing], axis=1))
    _put(vals, sk, "Spine1", np.stack([np.zeros(F), 1.0 * ev["walking"], 2.0 * swing], axis=1))
    _put(vals, sk, "Neck", np.stack([np.zeros(F), -2.0 * ev["walking"], -3.0 * swing], axis=1))
    _put(vals, sk, "Head", np.stack([np.zeros(F), -2.0 * ev["walking"], -3.0 * swing], axis=1))
    for side, sx, sgn in (("Left", 1.0, 1.0), ("Right", -1.0, -1.0)):
        arm_fwd = params.arm_swing * swing * sgn  # left arm forward when the right leg is forward
        R_arm = axis_rotation("X", -arm_fwd) @ axis_rotation("Z", np.full(F, -80.0 * sx))
        _put(vals, sk, f"{side}Arm", _euler_unwrapped(R_arm))
        elbow = 15.0 + 10.0 * np.clip(arm_fwd / max(params.arm_swing, 1e-9), 0.0, 1.0)
        _put(vals, sk, f"{side}ForeArm", np.stack([np.zeros(F), np.zeros(F), -sx * elbow], axis=1))


def _add_jitter(vals: np.ndarray, sk: Skeleton, params: GaitParams) -> None:
    """Seeded Gaussian noise of ``jitter_deg`` on every channel but the root's and the legs' (the contacts and
    knee crossings of the truth stay exact)."""
    rng = np.random.default_rng(params.seed)
    noise = rng.normal(0.0, params.jitter_deg, size=vals.shape)
    for jn, joint in enumerate(sk.joints):
        if jn == 0 or joint.name in LEG_JOINTS:
            continue
        sl = sk.channel_slice(jn)
        vals[:, sl] += noise[:, sl]


def _tpose_row(vals: np.ndarray, sk: Skeleton, m: _Model) -> np.ndarray:
    """The T-pose frame put before the walk: rotations zero except the heading; legs straight, so the feet stand
    on the ground at the start."""
    tp = np.zeros((1, sk.n_channels))
    tp[0, 0], tp[0, 2] = vals[0, 0], vals[0, 2]
    tp[0, 1] = m.ankle_h + m.drop + m.L1 + m.L2
    tp[0, 3:6] = matrix_to_euler(axis_rotation("Y", np.rad2deg(m.h0))[None], "ZXY")[0]
    return tp


#: Parameters added after the committed samples, with their defaults (left out of the truth when at them).
_LATER_PARAMS = {"turn_step": None, "turn_deg": 90.0, "jump_step": None, "jump_height": 30.0, "spot_turn_step": None,
                 "obstacle_steps": (), "jump_steps": (), "high_knee_steps": (), "high_knee_lift": 20.0,
                 "spot_turn_deg": 180.0}


def _truth(m: _Model, params: GaitParams, offset: int, n_anim: int) -> dict:
    """Ground truth from the closed-form model (no forward kinematics of the written channels)."""
    dt = 1.0 / params.fps
    t0, t1 = m.t_start, m.t_start + m.t_walk
    grid = np.linspace(t0, t1, int(math.ceil((t1 - t0) / dt)) * 16 + 1)
    f = m.knee_difference(grid)
    cross_tau = []
    for i in np.nonzero((f[:-1] < 0) & (f[1:] >= 0))[0]:
        a, b = grid[i], grid[i + 1]
        if f[i + 1] == 0.0:  # a root exactly on the grid: accept it only if f is positive just after it
            if i + 2 >= len(f) or f[i + 2] <= 0:
                continue
            cross_tau.append(float(b))
            continue
        cross_tau.append(brentq(lambda x: float(m.knee_difference(np.array([x]))[0]), a, b, xtol=1e-12,
                                rtol=4 * np.finfo(float).eps))
    # A pause (a jump, a turn on the spot) is not a step: sign changes of the knee difference inside one (the
    # shuffles of a turn) are not knee crossings.
    spans = [(m.t_start + s0, m.t_start + s0 + dur) for _, _, dur, s0, _ in m.pauses]
    cross_tau = [t for t in cross_tau if not any(a <= t <= b for a, b in spans)]
    cross_frame = [offset + t / dt for t in cross_tau]
    last = float(offset + n_anim - 1)
    contacts: dict[str, Any] = {}
    ankle_contacts: dict[str, Any] = {}
    for foot, name in ((0, "left"), (1, "right")):
        for out, phases in ((contacts, m.contacts_phase(foot)), (ankle_contacts, m.ankle_contacts_phase(foot))):
            ivs = []
            for a, b in phases:
                fa = float(offset) if a == -math.inf else offset + m.tau_of_phase(a) / dt
                fb = last if b == math.inf else offset + m.tau_of_phase(b) / dt
                ivs.append([fa, fb])
            out[name] = ivs
    extra: dict = {}
    jumps = []
    for k, kind, dur, s0, qs in m.pauses:
        span = [offset + (m.t_start + s0) / dt, offset + (m.t_start + s0 + dur) / dt]
        if kind == "jump":
            up, down = (offset + m.tau_of_phase(qs + u) / dt for u in JUMP_FLIGHT)
            jumps.append({"step": k, "span_frame": span, "takeoff_frame": up, "landing_frame": down,
                          "takeoff_s": up * dt, "landing_s": down * dt, "height": params.jump_height * params.scale})
            extra["jump"] = jumps[0]  # the first jump (one-jump clips' key, as before)
            if len(jumps) > 1:
                extra["jumps"] = list(jumps)
        else:
            extra["spot_turn"] = {"step": k, "span_frame": span, "span_s": [span[0] * dt, span[1] * dt],
                                  "deg": float(params.spot_turn_deg)}
    return extra | {
        "generator": "pipeline.synth",
        "units": "cm",
        "up_axis": "Y",
        "facing_at_heading_0": "+Z",
        "left_axis_at_heading_0": "+X",
        "frame_time_s": dt,
        "fps": float(params.fps),
        "n_frames": int(n_anim + offset),
        "tpose_frame": bool(params.tpose_frame),
        "walk_start_frame": offset + t0 / dt,
        "walk_end_frame": offset + t1 / dt,
        "knee_crossings_s": [fr * dt for fr in cross_frame],
        "knee_crossings_frame": cross_frame,
        "knee_crossings_phase": [float(m.phase(np.array([t]))[0]) for t in cross_tau],
        "foot_contacts": contacts,
        "ankle_contacts": ankle_contacts,
        # Parameters added later appear only when set, so that the committed samples' truth files stay as they were.
        "params": {k: v for k, v in dataclasses.asdict(params).items()
                   if k not in _LATER_PARAMS or v != _LATER_PARAMS[k]},
    }


# ---------------------------------------------------------------------------------------------------------------
# Output


def _stable(obj, digits: int):
    """Round every float to ``digits`` decimals (so that reruns and platforms print the same text)."""
    if isinstance(obj, float):
        r = round(obj, digits)
        return 0.0 if r == 0 else r
    if isinstance(obj, dict):
        return {k: _stable(v, digits) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_stable(v, digits) for v in obj]
    return obj


def format_truth(truth: dict, digits: int = 12) -> str:
    """The JSON text of a truth dict: sorted keys, indent 2, floats rounded to ``digits`` decimals."""
    return json.dumps(_stable(truth, digits), sort_keys=True, indent=2, allow_nan=False) + "\n"


def write_clip(path_bvh: str | os.PathLike, motion: Motion, truth: dict, precision: int = 4,
               inputs: Iterable[str | os.PathLike | None] = ()) -> tuple[Path, Path]:
    """Write ``motion`` as BVH (``bvh.format_bvh``) and ``truth`` as the sidecar ``<path_bvh>.json``.

    Both paths are checked first (:func:`pipeline.io.safe_paths.check_outputs`: a ``.bvh`` name, a writable folder,
    neither one of ``inputs``), then written together, all-or-nothing (:func:`pipeline.io.atomic.write_files_atomic`).
    Returns the two paths. Both files are deterministic: rerunning gives byte-identical output.
    """
    from pipeline.io.atomic import write_files_atomic
    from pipeline.io.bvh import format_bvh
    from pipeline.io.safe_paths import check_outputs

    path_bvh = Path(path_bvh)
    side = path_bvh.with_name(path_bvh.name + ".json")
    check_outputs([(path_bvh, (".bvh",), "the BVH output"), (side, None, "the ground truth")], inputs)
    write_files_atomic([(path_bvh, format_bvh(motion, precision).encode("utf-8")),
                        (side, format_truth(truth).encode("utf-8"))])
    return path_bvh, side
