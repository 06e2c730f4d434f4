"""The player's data for one clip: the drawn points from the package's forward kinematics (metres, Y up), the
bones between them, the landmark markers and the foot contacts (issue #18).

Points are the joints a viewer sees: every joint and End Site except fingers and thumbs (and what hangs below
them), joints that sit on their parent (zero OFFSET, no position channels: CMU's ``LHipJoint``, ``lhand``),
End Sites of zero length, and the placement dummies above the locomotion joint (Bandai's static
``joint_Root`` at the origin, which would draw a bone from the floor to the pelvis). A dropped joint's children
hang from its nearest kept ancestor. Positions are :func:`pipeline.body.kinematics.forward_kinematics` (and
:func:`~pipeline.body.kinematics.end_site_positions`) times the clip's metres per unit, turned so that the clip's up
axis is +Y, as float32 (:mod:`pipeline.viz.player.encoding`), laid out point by point, axis by axis, frame by
frame: value ``(p * 3 + k) * n_frames + f``.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.body.kinematics import end_site_positions, forward_kinematics
from pipeline.body.motion import Motion
from pipeline.body.semantics import LandmarkError, locomotion_joint
from pipeline.errors import InputError
from pipeline.viz.joints import limb_side
from pipeline.viz.player.encoding import encode_f32

if TYPE_CHECKING:
    from pipeline.contacts.detect import ContactOptions
    from pipeline.landmarks.events import EventOptions

__all__ = ["DrawnPoints", "clip_data", "contact_intervals", "drawn_points", "landmark_marks", "y_up_metres"]

_FINGER = re.compile(r"finger|thumb|index|middle|ring|pinky|little|carpal", re.IGNORECASE)
_TINY = 1e-9


@dataclass(frozen=True)
class DrawnPoints:
    """Which joints and End Sites a clip draws.

    Attributes
    ----------
    sources : list of (str, int, int)
        ``("joint", j, -1)`` or ``("end", j, s)`` (End Site ``s`` of joint ``j``, in skeleton order).
    parents : list of int
        Each point's parent point (-1: none); the bones are ``(parents[p], p)``.
    names : list of str
    sides : list of str
        ``left``, ``right`` or ``centre`` (a joint without a side takes its parent's).
    """

    sources: list[tuple[str, int, int]]
    parents: list[int]
    names: list[str]
    sides: list[str]


def drawn_points(motion: Motion, up_axis: str = "Y") -> DrawnPoints:
    """The points :func:`clip_data` embeds (see the module docstring)."""
    sk = motion.skeleton
    try:
        loco = locomotion_joint(motion, up_axis=up_axis)
    except ValueError:
        loco = -1
    above = set()
    p = sk.joints[loco].parent if loco >= 0 else -1
    while p >= 0:
        above.add(p)
        p = sk.joints[p].parent
    point_of: dict[int, int] = {}  # joint -> the point that stands for it (itself or its nearest kept ancestor)
    dropped_branch: set[int] = set()
    sources: list[tuple[str, int, int]] = []
    parents: list[int] = []
    names: list[str] = []
    sides: list[str] = []

    def add(src: tuple[str, int, int], parent: int, name: str, side: str) -> int:
        sources.append(src)
        parents.append(parent)
        names.append(name)
        sides.append(side)
        return len(sources) - 1

    for j, joint in enumerate(sk.joints):
        par = joint.parent
        if _FINGER.search(joint.name) or par in dropped_branch:
            dropped_branch.add(j)
            continue
        parent_point = point_of.get(par, -1) if par >= 0 else -1
        side = limb_side(joint.name)
        if side == "centre" and parent_point >= 0 and par not in above:
            side = sides[parent_point]
        on_parent = par >= 0 and not joint.position_channels and np.linalg.norm(joint.offset) < _TINY
        if j in above or (on_parent and parent_point >= 0):
            point_of[j] = parent_point
        else:
            point_of[j] = add(("joint", j, -1), parent_point, joint.name, side)
        for s, site in enumerate(joint.end_sites):
            if point_of[j] >= 0 and np.linalg.norm(site.offset) >= _TINY:
                add(("end", j, s), point_of[j], f"{joint.name} end", side)
    return DrawnPoints(sources, parents, names, sides)


def y_up_metres(points: np.ndarray, up_axis: str, meters_per_unit: float) -> np.ndarray:
    """World points (..., 3) in file units and ``up_axis`` turned into metres with +Y up (a proper rotation)."""
    p = np.asarray(points, dtype=np.float64) * meters_per_unit
    up = up_axis.upper()
    if up == "Y":
        return p
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    if up == "Z":
        return np.stack([x, z, -y], axis=-1)
    if up == "X":
        return np.stack([-y, x, z], axis=-1)
    raise ValueError(f"up axis must be X, Y or Z, got {up_axis!r}")


def point_positions(motion: Motion, points: DrawnPoints, up_axis: str, meters_per_unit: float) -> np.ndarray:
    """``(F, P, 3)`` float64 positions of the drawn points, metres, Y up (before the float32 rounding)."""
    pose = forward_kinematics(motion)
    ends = end_site_positions(motion, pose)
    site_col: dict[tuple[int, int], int] = {}
    col = 0
    for j, joint in enumerate(motion.skeleton.joints):
        for s in range(len(joint.end_sites)):
            site_col[(j, s)] = col
            col += 1
    cols = [pose.positions[:, j] if kind == "joint" else ends[:, site_col[(j, s)]] for kind, j, s in points.sources]
    stacked = np.stack(cols, axis=1) if cols else np.zeros((motion.n_frames, 0, 3))
    return y_up_metres(stacked, up_axis, meters_per_unit)


def contact_intervals(motion: Motion, up_axis: str, options: ContactOptions | None = None
                      ) -> dict[str, list[list[float]]] | None:
    """Each foot's planted intervals in seconds of the clip (:func:`pipeline.contacts.detect.detect_contacts`
    with ``options``, the ``contacts`` section), None where the clip has no feet to find."""
    from pipeline.contacts.detect import detect_contacts

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = detect_contacts(motion, up_axis, options)
    except (LandmarkError, ValueError, KeyError):
        return None
    dt = motion.frame_time_s
    return {side: [[a * dt, b * dt] for a, b in res.intervals(side)] for side in ("left", "right")}


def landmark_marks(motion: Motion, options, landmark_frames=(), first_frame: int | None = None,
                   mode: str = "events", events=None, event_options: EventOptions | None = None,
                   contact_options: ContactOptions | None = None) -> list[dict]:
    """The strip's markers of one clip: every detected event and every rejected knee crossing.

    ``mode``: ``events`` (:func:`pipeline.landmarks.events.detect_events`, what ``select: matched`` pairs) or
    ``knees`` (:func:`~pipeline.landmarks.events.gated_knee_crossings`, what ``first:K`` pairs).
    ``landmark_frames`` are the landmarks the match used, in the frames of the clip's curve (a dropped T-pose
    frame shifts them by ``first_frame``; None: try 0 and 1); an event there is ``state: landmark`` (numbered in
    order), another detected event ``event``, a rejected crossing ``rejected`` (with its reason). Each marker:
    ``t`` (seconds of the clip), ``kind``, ``side``, ``state``, ``n`` (landmark number or null), ``why``.
    ``events``: the clip's :class:`~pipeline.landmarks.events.ClipEvents` where the job has them (``mode``
    ``events``), used instead of a second detection. ``event_options``, ``contact_options``: the ``events`` and
    ``contacts`` sections, for a detection here.
    """
    from pipeline.landmarks.events import detect_events, gated_knee_crossings

    dt = motion.frame_time_s
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if mode == "knees":
                res = gated_knee_crossings(motion, options, event_options=event_options,
                                           contact_options=contact_options)
                found: list[tuple[float, str, str | None]] = [(float(f), "knee", "left") for f in res.events_frame]
                rejected = [("left", r) for r in res.rejected]
            else:
                ev = events if events is not None else detect_events(motion, options, event_options,
                                                                     contact_options=contact_options)
                found = [(e.frame, e.kind, e.side) for e in ev.events]
                rejected = ev.rejected
    except (LandmarkError, ValueError):
        return []
    lms = np.asarray(list(landmark_frames), dtype=np.float64)
    shifts = (0, 1) if first_frame is None else (first_frame,)
    marks: list[dict[str, Any]] = []
    for frame, kind, side in found:
        hit = lms.size > 0 and any(np.min(np.abs(lms + s - frame)) < 1e-6 for s in shifts)
        marks.append({"t": frame * dt, "kind": kind, "side": side, "state": "landmark" if hit else "event",
                      "n": None, "why": "used as a landmark" if hit else "detected, not a landmark of the match"})
    for side, r in rejected:
        marks.append({"t": r.frame * dt, "kind": "knee", "side": side, "state": "rejected", "n": None,
                      "why": r.reason})
    marks.sort(key=lambda m: m["t"])
    n = 0
    for m in marks:
        if m["state"] == "landmark":
            n += 1
            m["n"] = n
    return marks


def clip_data(motion: Motion, *, name: str, label: str, up_axis: str = "Y", meters_per_unit: float | None = None,
              role: str = "input", t0_s: float = 0.0, marks: list[dict] | None = None,
              targets_s: list[float] | None = None, contacts: bool = True, method: str | None = None,
              tau: float | None = None, contact_options: ContactOptions | None = None) -> dict:
    """The JSON-ready description of one clip for the page (positions encoded, see the module docstring).

    ``meters_per_unit`` defaults to :func:`pipeline.body.units.guess_unit`. ``t0_s``: where the clip's frame 0 sits
    on the page's shared timeline. ``targets_s``: landmark times the clip should meet (a result's), seconds of
    the clip. ``contact_options``: the drawn planted feet's detection (the ``contacts`` section).
    """
    from pipeline.body.units import guess_unit

    if motion.n_frames < 1:
        raise InputError(f"{motion.source or name}: the clip has no frames to show")
    if meters_per_unit is None:
        meters_per_unit = guess_unit(motion, up_axis)[1]
    points = drawn_points(motion, up_axis)
    if not points.sources:
        raise InputError(f"{motion.source or name}: no joint to draw")
    pos = point_positions(motion, points, up_axis, meters_per_unit)
    low = np.min(pos[..., 1], axis=1)
    ground = float(np.percentile(low, 5.0))
    return {
        "name": name, "label": label, "role": role, "source": str(motion.source or ""),
        "n_frames": int(motion.n_frames), "frame_time_s": float(motion.frame_time_s), "t0_s": float(t0_s),
        "n_points": len(points.sources), "parents": points.parents, "point_names": points.names,
        "sides": points.sides, "ground_y": ground, "meters_per_unit": float(meters_per_unit),
        "positions": encode_f32(np.moveaxis(pos, 0, -1)),  # (P, 3, F)
        "marks": marks or [], "targets_s": [float(x) for x in (targets_s or [])],
        "contacts": contact_intervals(motion, up_axis, contact_options) if contacts else None,
        "method": method, "tau": tau,
    }
