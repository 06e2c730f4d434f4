"""The body's semantics, shared by stages 2 and 3 and the metrics (docs/design.md sections 5 and 6).

Which joints are what, by name and hierarchy:

* the **knees** (:func:`find_knees`; their parents are the **hips** of the facing direction, :func:`facing_hips`),
  and the metrics' legs by name, hips, knees, **ankles**, **toes** and the neck (:func:`find_leg_joints`);
* the **locomotion joint** (:func:`locomotion_joint`: the first joint, depth first, with moving horizontal
  position channels);
* the channel presets' joint sets: the ``body`` preset (:func:`body_joints`: no fingers, thumbs, hand or toe end
  joints) and the pelvis and legs of ``lower_body`` (:func:`lower_body_joints`).

What the body does, from world joint positions (:func:`pipeline.body.kinematics.forward_kinematics`):

* the **leg length** (:func:`leg_length`; the metrics' own variant is :meth:`LegJoints.leg_length`), the unit of
  the landmark thresholds;
* the **facing direction** ``forward = (p_lefthip - p_righthip) x up`` made horizontal, its heading smoothed
  (:func:`facing_directions`, :func:`smooth_angle`, :func:`heading_angles`) and the direction of **travel**
  (:func:`travel_directions`), the two ways to find the heading ``h`` of ``R_root = R_up(h) R_local``;
* the **knee signal** ``f(t) = <p_leftknee - p_rightknee, forward(t)>`` (:func:`knee_signal`), whose - to + sign
  changes are the knee-crossing landmarks;
* a leading **T-pose** frame (:func:`detect_tpose`: frame 0's pose step far above the median step).

This module sits below :mod:`pipeline.unroll.curve` and the landmark modules and imports only the data model,
:mod:`pipeline.body.kinematics` and :mod:`pipeline.median`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.body.kinematics import forward_kinematics, pose_steps_deg
from pipeline.body.motion import POSITION_CHANNELS, Motion, Skeleton
from pipeline.errors import InputError, MocapError

__all__ = [
    "KNEE_NAME_EXAMPLES",
    "SIDES",
    "LandmarkError",
    "LegJoints",
    "NoKneesError",
    "ancestors",
    "body_joints",
    "detect_tpose",
    "facing_directions",
    "facing_hips",
    "find_knees",
    "find_leg_joints",
    "heading_angles",
    "knee_signal",
    "leg_length",
    "locomotion_joint",
    "lower_body_joints",
    "smooth_angle",
    "travel_directions",
]

_AXIS = {"X": 0, "Y": 1, "Z": 2}

#: The two sides of the legs, in the order every per-side figure is listed.
SIDES = ("left", "right")


class LandmarkError(MocapError):
    """A landmark problem the user can fix (no knees, clip too short, bad landmark file, counts differ).

    Defined here, with the body, because the first of them (no knees, :class:`NoKneesError`) is found here; the
    landmark modules add the others.
    """


class NoKneesError(LandmarkError):
    """No (or only one) knee joint could be found, or a named knee does not exist."""


# ---------------------------------------------------------------------------------------------------------------
# Joint names


def _bare_name(name: str, namespace_marks: str = ":|") -> str:
    """Lower-case name without namespace (``mixamorig:``, ``rig|``) and without separators."""
    base = re.split("[" + re.escape(namespace_marks) + "]", name)[-1]
    return re.sub(r"[^a-z0-9]", "", base.lower())


#: Names the knee finder recognises (examples of its patterns; left side, the right side alike).
KNEE_NAME_EXAMPLES = (
    "LeftKnee", "LeftLeg", "mixamorig:LeftLeg", "LowerLeg_L", "L_Knee", "LeftLowerLeg", "LeftShin",
    "Bip01 L Calf", "shin.L", "knee_left",
)

_KNEE_PARTS = ("knee", "lowerleg", "lowleg", "shin", "calf", "leg")
_LEFT = re.compile(r"^(?:left|l)(" + "|".join(_KNEE_PARTS) + r")$|^(" + "|".join(_KNEE_PARTS) + r")(?:left|l)$")
_RIGHT = re.compile(r"^(?:right|r)(" + "|".join(_KNEE_PARTS) + r")$|^(" + "|".join(_KNEE_PARTS) + r")(?:right|r)$")


def _knee_name(name: str) -> str:
    # Drop a rig prefix such as 3ds Max's "Bip01" ("Bip01 L Calf" -> "lcalf").
    return re.sub(r"^[a-z]*\d+", "", _bare_name(name))


def _side_match(name: str, pattern: re.Pattern) -> int | None:
    """Rank of the matched part (lower is better: knee before lowerleg ... before leg), None if no match."""
    m = pattern.match(_knee_name(name))
    if not m:
        return None
    part = m.group(1) or m.group(2)
    return _KNEE_PARTS.index(part)


def find_knees(skeleton: Skeleton, left: str | None = None, right: str | None = None,
               source: str | None = None) -> tuple[int, int]:
    """Indices of the left and right knee joints.

    Names are compared without namespace (``mixamorig:``), case and separators, and without a rig prefix such as
    ``Bip01``: ``left``/``l`` (or a trailing ``left``/``l``) with ``knee``, ``lowerleg``, ``lowleg``, ``shin``,
    ``calf`` or ``leg`` (``LeftLeg`` is the shin in Mixamo and HumanIK skeletons; ``LeftUpLeg`` is not matched).
    Where several joints match one side, the more specific part wins (``knee`` before ... ``leg``), then the first
    in skeleton order. ``left``/``right`` name the joints explicitly.

    Raises
    ------
    NoKneesError
        Naming the patterns it looked for and the clip's joints.
    """
    clip = source or "clip"
    out = []
    for side, given, pat in (("left", left, _LEFT), ("right", right, _RIGHT)):
        if given is not None:
            try:
                out.append(skeleton.index(given))
            except KeyError:
                raise NoKneesError(f"{clip}: no joint named {given!r} ({side} knee); joints: "
                                   f"{', '.join(skeleton.names)}") from None
            continue
        ranked = [(r, i) for i, j in enumerate(skeleton.joints) if (r := _side_match(j.name, pat)) is not None]
        if not ranked:
            examples = ", ".join(KNEE_NAME_EXAMPLES)
            raise NoKneesError(
                f"{clip}: no {side} knee joint found (looked for names like {examples}, and the right-side "
                f"equivalents); joints: {', '.join(skeleton.names)}; name the knees with left_knee/right_knee"
            )
        out.append(min(ranked)[1])
    if out[0] == out[1]:
        raise NoKneesError(f"{clip}: left and right knee are the same joint {skeleton.joints[out[0]].name!r}")
    return out[0], out[1]


def facing_hips(skeleton: Skeleton, knees: tuple[int, int]) -> tuple[int, int] | None:
    """The hips of the facing direction: the knees' parents, or None if they are not two separate joints."""
    lh, rh = skeleton.joints[knees[0]].parent, skeleton.joints[knees[1]].parent
    if lh < 0 or rh < 0 or lh == rh:
        return None
    return lh, rh


#: Body-part spellings of :func:`find_leg_joints` (normalised: lower case, letters and digits only), in order of
#: preference.
_LEG_PARTS = {
    "hip": ("upleg", "upperleg", "thigh", "hip", "femur"),
    "knee": ("leg", "lowerleg", "knee", "calf", "shin", "tibia"),
    "ankle": ("foot", "ankle"),
    "toe": ("toebase", "toe", "toes", "toe0", "ball"),
}
_SIDE_SPELLINGS = {"left": ("left", "l"), "right": ("right", "r")}


def _metrics_name(name: str) -> str:
    # "mixamorig:LeftFoot" -> "leftfoot", "Foot_L" -> "footl", "Bip01 L Foot" -> "bip01lfoot"
    return _bare_name(name, ":")


def _side_part(name: str, side: str, part: str) -> bool:
    n = _metrics_name(name)
    n = re.sub(r"^bip0*1", "", n)  # 3ds Max biped prefix
    return any(n in (f"{s}{part}", f"{part}{s}") for s in _SIDE_SPELLINGS[side])


@dataclass(frozen=True)
class LegJoints:
    """Joint indices used by the metrics: per side (``"left"``, ``"right"``) hip, knee, ankle, toe (toe or
    ankle may be ``None`` but not both), and the torso's top joint (neck, else head, else the highest spine)."""

    hip: dict[str, int]
    knee: dict[str, int]
    ankle: dict[str, int | None]
    toe: dict[str, int | None]
    neck: int

    def foot(self, side: str) -> list[int]:
        return [j for j in (self.toe[side], self.ankle[side]) if j is not None]

    def names(self, motion: Motion) -> dict[str, Any]:
        names = motion.skeleton.names

        def nm(j):
            return None if j is None else names[j]

        out: dict[str, Any] = {role: {s: nm(getattr(self, role)[s]) for s in SIDES}
                               for role in ("hip", "knee", "ankle", "toe")}
        out["neck"] = names[self.neck]
        return out

    def leg_length(self, positions: np.ndarray) -> float:
        """Mean over both legs of the median over frames of |hip - knee| + |knee - ankle| (the toe where there is
        no ankle), in the units of ``positions (F, J, 3)``.

        The metrics' leg length: it takes the median of the sum per frame and the named ankle, where
        :func:`leg_length` (the landmarks') sums the medians of the two segments down to the knee's first child;
        on a walk the two agree closely, not exactly.
        """
        pos = positions
        return float(np.mean([
            np.median(np.linalg.norm(pos[:, self.hip[s]] - pos[:, self.knee[s]], axis=-1)
                      + np.linalg.norm(pos[:, self.knee[s]] - pos[:, self.foot(s)[-1]], axis=-1))
            for s in SIDES
        ]))


def find_leg_joints(motion: Motion, overrides: Mapping[str, str] | None = None) -> LegJoints:
    """Find hips, knees, ankles, toes and the neck by name patterns (the metrics' joints).

    Recognised spellings include ``LeftUpLeg/LeftLeg/LeftFoot/LeftToeBase`` (Mixamo, any ``prefix:``),
    ``LeftHip/LeftKnee/LeftAnkle/LeftToe`` (CMU, mocapbank), ``UpperLeg_L/LowerLeg_L/Foot_L/Toes_L`` (Bandai),
    ``Bip01 L Thigh/Calf/Foot/Toe0``. ``overrides`` maps ``"left_knee"``-style keys (sides ``left``/``right``,
    roles ``hip``/``knee``/``ankle``/``toe``) or ``"neck"`` to joint names.

    Unlike :func:`find_knees` the hip is found by name, not as the knee's parent, and ASF-style names
    (``lfemur``, ``ltibia``) are recognised.

    Raises
    ------
    ValueError
        Naming what could not be found (the message suggests ``overrides``).
    """
    sk = motion.skeleton
    overrides = dict(overrides or {})
    found: dict[str, dict[str, int | None]] = {role: {} for role in _LEG_PARTS}
    for role, parts in _LEG_PARTS.items():
        for side in SIDES:
            key = f"{side}_{role}"
            if key in overrides:
                found[role][side] = sk.index(overrides.pop(key))
                continue
            hit = None
            for part in parts:
                for i, j in enumerate(sk.joints):
                    if _side_part(j.name, side, part):
                        hit = i
                        break
                if hit is not None:
                    break
            found[role][side] = hit
    missing = [f"{s}_{r}" for r in ("hip", "knee") for s in SIDES if found[r][s] is None]
    missing += [f"{s}_ankle/toe" for s in SIDES if found["ankle"][s] is None and found["toe"][s] is None]
    if missing:  # the legs first: they are what a user has to name
        raise InputError(
            f"{motion.source or 'clip'}: could not find joints {missing} by name; pass them as overrides"
        )
    if "neck" in overrides:
        neck = sk.index(overrides.pop("neck"))
    else:
        neck = _find_neck(motion)
    if overrides:
        raise InputError(f"unknown joint override keys {sorted(overrides)}")
    return LegJoints(hip=found["hip"], knee=found["knee"], ankle=found["ankle"], toe=found["toe"],  # type: ignore[arg-type]
                     neck=neck)


def _find_neck(motion: Motion) -> int:
    names = [_metrics_name(n) for n in motion.skeleton.names]
    for want in ("neck", "neck1", "lowerneck", "head"):
        if want in names:
            return names.index(want)
    spine = [i for i, n in enumerate(names) if n.startswith(("spine", "chest"))]
    if spine:
        return spine[-1]
    raise InputError(f"{motion.source or 'clip'}: no neck, head, spine or chest joint found; pass 'neck'")


# ---------------------------------------------------------------------------------------------------------------
# Joint sets of the channel presets


_FINGER = re.compile(r"finger|thumb|index|middle|ring|pinky|little|carpal")
_END_MARK = re.compile(r"(end|nub|site|tip)$")
_HAND_TOE = re.compile(r"hand|toe")


def body_joints(skeleton: Skeleton) -> list[int]:
    """Joints of the ``body`` preset: all but fingers, thumbs and hand/toe end joints.

    A joint is dropped if its name mentions a finger (``finger``, ``thumb``, ``index``, ``middle``, ``ring``,
    ``pinky``, ``little``) or it descends from such a joint, or it is an end marker (name ending in ``end``,
    ``nub``, ``site`` or ``tip``, without kept children), or it is an end joint (no kept child joints) whose name
    mentions ``hand`` or ``toe`` (CMU ``lhand`` once its fingers are gone, Bandai ``Hand_L`` and ``Toes_L``,
    Mixamo ``LeftHand``).
    """
    n = len(skeleton)
    names = [_bare_name(j.name) for j in skeleton.joints]
    keep = np.ones(n, dtype=bool)
    for i, j in enumerate(skeleton.joints):
        if _FINGER.search(names[i]) or (j.parent >= 0 and not keep[j.parent]):
            keep[i] = False
    # Children come after parents: a reverse sweep sees every joint's children before the joint itself.
    for i in range(n - 1, -1, -1):
        if not keep[i]:
            continue
        has_kept_child = any(keep[c] for c in skeleton.children(i))
        if not has_kept_child and (_END_MARK.search(names[i]) or _HAND_TOE.search(names[i])):
            keep[i] = False
    return [i for i in range(n) if keep[i]]


def ancestors(skeleton: Skeleton, joint: int) -> list[int]:
    """The joint's parent, grandparent, ... up to its root (nearest first)."""
    out = []
    p = skeleton.joints[joint].parent
    while p >= 0:
        out.append(p)
        p = skeleton.joints[p].parent
    return out


def lower_body_joints(skeleton: Skeleton, left_knee: str | None, right_knee: str | None, source) -> list[int]:
    """Pelvis (the nearest common ancestor of the knees) and the legs: everything from it down to the knees' chains."""
    lk, rk = find_knees(skeleton, left_knee, right_knee, source=source)
    al = [lk] + ancestors(skeleton, lk)
    ar = [rk] + ancestors(skeleton, rk)
    common = [a for a in al if a in ar]
    if not common:
        raise InputError(f"{source or 'clip'}: the knees have no common ancestor (no pelvis for lower_body)")
    pelvis = common[0]
    keep = {pelvis}
    # The chains from the pelvis down to each knee (hips, and e.g. CMU's LHipJoint), then the whole leg
    # subtrees below the hips (parents come before children, so one depth-first sweep collects them).
    for chain in (al, ar):
        keep.update(chain[: chain.index(pelvis)])
    legs = {skeleton.joints[lk].parent, skeleton.joints[rk].parent} - {pelvis}
    for i, j in enumerate(skeleton.joints):
        if j.parent in legs:
            legs.add(i)
    keep.update(legs)
    return sorted(keep)


# ---------------------------------------------------------------------------------------------------------------
# Locomotion joint and leg length


def horizontal_axes(up_axis: str) -> list[int]:
    """The two axes other than ``up_axis``, in increasing order (for speeds and distances, where order is moot)."""
    u = _AXIS[up_axis.upper()]
    return [a for a in range(3) if a != u]


def heading_plane_axes(up_axis: str) -> list[int]:
    """The two horizontal axes in the cyclic order after the up axis (Y up: Z then X), so that a positive heading
    turns the first towards the second as a right-handed rotation about the up axis does (root motion in blend,
    loop and mean)."""
    u = _AXIS[up_axis.upper()]
    return [(u + 1) % 3, (u + 2) % 3]


def locomotion_joint(motion: Motion, override: str | None = None, up_axis: str = "Y",
                     tolerance: float = 1e-6) -> int:
    """The joint that carries the travel (docs/design.md section 5), -1 if no joint moves horizontally.

    The first joint, depth first, with non-constant horizontal position channels (range above ``tolerance``, file
    units): Bandai's ``Hips``, not the static ``joint_Root``. If a descendant of that joint also has moving
    horizontal position channels, the deepest such joint on that chain is taken: in Bandai's short
    ``dataset-1_walk_normal_002`` the travel sits on ``joint_Root`` and ``Hips`` moves as well; ``Hips`` (the
    pelvis) is the joint whose world motion is the walk. ``override`` names the joint explicitly.
    """
    sk = motion.skeleton
    if override is not None:
        try:
            joint = sk.index(override)
        except KeyError:
            raise InputError(f"{motion.source or 'clip'}: unroll.locomotion_joint {override!r} is not a joint of this "
                             f"clip (joints: {', '.join(sk.names)})") from None
        if not sk.joints[joint].position_channels:
            raise InputError(f"{motion.source or 'clip'}: unroll.locomotion_joint {override!r} has no position "
                             "channels, so it cannot carry the travel")
        return joint
    horiz = {POSITION_CHANNELS[a] for a in horizontal_axes(up_axis)}
    moving = []
    for i, j in enumerate(sk.joints):
        cols = [sk.channel_index(i, c) for c in j.channels if c in horiz]
        if cols and motion.n_frames and np.any(np.ptp(motion.values[:, cols], axis=0) > tolerance):
            moving.append(i)
    if not moving:
        return -1
    cur = moving[0]
    while True:
        below = [m for m in moving if cur in ancestors(sk, m)]
        if not below:
            return cur
        cur = below[0]


def _ankle_offset(skeleton: Skeleton, knee: int) -> np.ndarray:
    """Rest offset from the knee to the next joint down the leg (its first child, else its first End Site)."""
    kids = skeleton.children(knee)
    if kids:
        return np.asarray(skeleton.joints[kids[0]].offset, dtype=np.float64)
    sites = skeleton.joints[knee].end_sites
    if sites:
        return np.asarray(sites[0].offset, dtype=np.float64)
    return np.zeros(3)


def leg_length(motion: Motion, knees: tuple[int, int] | None = None, positions: np.ndarray | None = None) -> float:
    """Mean over both legs of |hip - knee| + |knee - ankle| (file units), median over frames.

    The hip is the knee's parent; the ankle its first child joint (else its first End Site, at the rest offset).
    ``positions`` are the motion's world joint positions ``(F, J, 3)`` if the caller has them.
    """
    sk = motion.skeleton
    lk, rk = knees if knees is not None else find_knees(sk, source=motion.source)
    if positions is None:
        positions = forward_kinematics(motion).positions
    total = []
    for k in (lk, rk):
        hip = sk.joints[k].parent
        thigh = np.linalg.norm(positions[:, k] - positions[:, hip], axis=1) if hip >= 0 else np.zeros(1)
        kids = sk.children(k)
        if kids:
            shank = np.linalg.norm(positions[:, kids[0]] - positions[:, k], axis=1)
        else:
            shank = np.full(1, np.linalg.norm(_ankle_offset(sk, k)))
        total.append(float(np.median(thigh)) + float(np.median(shank)))
    return float(np.mean(total))


# ---------------------------------------------------------------------------------------------------------------
# Facing and travel directions, the knee signal


def facing_directions(
    positions: np.ndarray,
    left_hip: int,
    right_hip: int,
    frame_time_s: float,
    up_axis: str = "Y",
    smooth_s: float = 0.5,
) -> np.ndarray:
    """Unit horizontal facing directions ``(F, 3)`` from the hip joints (docs/design.md section 6).

    ``forward = (p_left - p_right) x up`` made horizontal, its heading angle smoothed (``smooth_s``: see
    :func:`smooth_angle`). In a right-handed frame this points where the figure faces: Y up, left hip at +X gives
    +Z. (the first design wrote ``up x (p_left - p_right)``, which is the opposite direction; checked on every shared
    real clip, where ``(p_left - p_right) x up`` agrees with the direction of travel.)
    """
    hip = positions[:, left_hip] - positions[:, right_hip]
    up = np.zeros(3)
    up[_AXIS[up_axis.upper()]] = 1.0
    return _directions_from(np.cross(hip, up), frame_time_s, up_axis, smooth_s)


def travel_directions(loc: np.ndarray, frame_time_s: float, up_axis: str, smooth_s: float) -> np.ndarray:
    """Unit horizontal direction of travel ``(F, 3)``; where the joint (almost) stands, the nearest valid one."""
    F = loc.shape[0]
    v = np.gradient(loc, axis=0) if F > 1 else np.zeros_like(loc)
    hv = v.copy()
    hv[:, _AXIS[up_axis.upper()]] = 0.0
    speed = np.linalg.norm(hv, axis=1)
    valid = speed > 0.05 * max(float(np.median(speed)) if F else 0.0, 1e-300)
    return _directions_from(v, frame_time_s, up_axis, smooth_s, valid)


def _directions_from(vectors: np.ndarray, frame_time_s: float, up_axis: str, smooth_s: float,
                     valid: np.ndarray | None = None) -> np.ndarray:
    """Horizontal unit directions of ``vectors (F, 3)`` with a smoothed heading angle."""
    F = vectors.shape[0]
    v = vectors.copy()
    u = _AXIS[up_axis.upper()]
    v[:, u] = 0.0
    norm = np.linalg.norm(v, axis=1)
    ok = norm > 0 if valid is None else valid & (norm > 0)
    if not np.any(ok):
        out = np.zeros((F, 3))
        out[:, (u + 1) % 3] = 1.0
        return out
    idx = np.flatnonzero(ok)
    # Frames without a direction (no hip separation, standing still for 'travel') take the nearest valid one.
    nearest = idx[np.clip(np.searchsorted(idx, np.arange(F)), 0, idx.size - 1)]
    prev = idx[np.clip(np.searchsorted(idx, np.arange(F)) - 1, 0, idx.size - 1)]
    pick = np.where(np.abs(prev - np.arange(F)) < np.abs(nearest - np.arange(F)), prev, nearest)
    h = heading_angles(v[pick] / norm[pick, None], up_axis)
    h = smooth_angle(h, smooth_s / frame_time_s)
    ref, side = _heading_frame(up_axis)
    return np.cos(h)[:, None] * ref[None, :] + np.sin(h)[:, None] * side[None, :]


def smooth_angle(h: np.ndarray, sigma_frames: float) -> np.ndarray:
    """Gaussian-weighted local quadratic regression of a (continuous) angle track ``(F,)``.

    At each frame ``i`` it fits ``a + b tau + c tau^2`` (``tau = j - i``) to the samples within 4 sigma, with
    weights ``exp(-tau^2 / (2 sigma^2))``, and returns ``a``. Unlike a plain Gaussian blur, this leaves linear and
    quadratic trends (a turn that speeds up or slows down) unbiased, while the gait's periodic pelvis yaw is
    damped: the equivalent kernel's gain at frequency ``w`` is ``(1 + (w sigma)^2 / 2) exp(-(w sigma)^2 / 2)``,
    4% at 1 Hz for sigma = 0.5 s. Near the ends the fit uses the samples that exist (no padding).
    """
    h = np.asarray(h, dtype=np.float64)
    F = h.size
    # Below half a frame the neighbours' weights underflow (exp(-2) at 0.5, 0 at 0.02) and the fit is singular:
    # there is nothing to smooth at that scale (issue 26: a 'Frame Time' of seconds made it 'Singular matrix').
    if not sigma_frames >= 0.5 or F < 4:
        return h.copy()
    r = int(np.ceil(4 * sigma_frames))
    tau = np.arange(-r, r + 1, dtype=np.float64)
    w = np.exp(-0.5 * (tau / sigma_frames) ** 2)
    ones = np.ones(F)
    # Moment sums over the window: S_k(i) = sum_j w(j - i) (j - i)^k, T_k(i) = sum_j w(j - i) (j - i)^k h_j.
    # np.convolve flips its kernel, so the kernel is reversed to correlate; of the full convolution (length
    # F + 2r) the centred F samples are the windows around each frame, whatever F and r are.
    S = [np.convolve(ones, (w * tau**k)[::-1])[r : r + F] for k in range(5)]
    T = [np.convolve(h, (w * tau**k)[::-1])[r : r + F] for k in range(3)]
    A = np.empty((F, 3, 3))
    for i in range(3):
        for j in range(3):
            A[:, i, j] = S[i + j]
    b = np.stack(T, axis=1)
    sol = np.linalg.solve(A, b[..., None])[..., 0]
    return sol[:, 0]


def _heading_frame(up_axis: str) -> tuple[np.ndarray, np.ndarray]:
    """Reference axis (heading 0) and side axis (heading 90 degrees) for an up axis."""
    u = _AXIS[up_axis.upper()]
    ref = np.eye(3)[(u + 1) % 3]
    return ref, np.cross(np.eye(3)[u], ref)


def heading_angles(forward: np.ndarray, up_axis: str = "Y") -> np.ndarray:
    """Continuous heading (radians) of horizontal directions ``(F, 3)``: the rotation about up taking the
    reference axis to ``forward`` (Y up: reference +Z, ``h = atan2(f_x, f_z)``; Z up: +X; X up: +Y), unwrapped."""
    ref, side = _heading_frame(up_axis)
    h = np.arctan2(forward @ side, forward @ ref)
    return np.unwrap(h) if h.size else h


def knee_signal(positions: np.ndarray, knees: tuple[int, int], forward: np.ndarray) -> np.ndarray:
    """The knee signal ``f(t) = <p_leftknee(t) - p_rightknee(t), forward(t)>`` (docs/design.md section 6), ``(F,)``.

    ``positions (F, J, 3)`` world joint positions, ``knees`` the (left, right) knee joints, ``forward (F, 3)``
    the facing (or travel) direction. Its - to + sign changes are the knee crossings.
    """
    return np.einsum("fc,fc->f", positions[:, knees[0]] - positions[:, knees[1]], forward)


# ---------------------------------------------------------------------------------------------------------------
# T-pose


def detect_tpose(motion: Motion, ratio: float = 10.0, steps_deg: np.ndarray | None = None) -> tuple[bool, float]:
    """Whether frame 0 looks like an added T-pose: ``(is_tpose, step0 / median step)``.

    The pose step between frames is the sum over joints of the geodesic angle between consecutive local rotations
    (branch-free; :func:`pipeline.body.kinematics.pose_steps_deg`, or ``steps_deg`` if the caller has them). Frame 0
    is a T-pose when its step to frame 1 exceeds ``ratio`` times the median step of the other frames and one
    degree.
    """
    steps = pose_steps_deg(motion) if steps_deg is None else steps_deg
    if steps.shape[0] < 2:
        return False, 0.0
    med = float(np.median(steps[1:]))
    r = float(steps[0] / med) if med > 0 else (np.inf if steps[0] > 0 else 0.0)
    return bool(steps[0] > ratio * med and steps[0] > 1.0), r
