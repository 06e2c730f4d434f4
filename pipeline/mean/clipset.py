"""Mean, the clip set: the clips of a folder, the skeleton check, the starting clip, and one curve per clip.

Every ``*.bvh`` under the folder (recursive, sorted by relative path, links to folders not followed) is parsed
(stage 1). A clip that cannot be read, whose values make no sense (:func:`pipeline.jobs.validate.check_clip`) or whose
skeleton differs from the family's (joint names, hierarchy, channel layout:
:func:`pipeline.jobs.validate.skeleton_difference`, as a pair's check) is *left out* with its reason; the others are
averaged. The family's skeleton is the reference's if one is given, else the one most clips share (ties: the
first clip's in name order).

The starting clip (:func:`choose_reference`), when none is given: the clip whose duration is closest to the
median duration of the set (ties: the first in name order). Why not the medoid: the medoid needs n(n - 1)/2
elastic alignments before the first step, while the start only seeds the iteration (the Karcher step re-centres
the estimate's timing on the family's mean timing from the first iteration on); a clip of median length starts
the iteration near the family's mean duration, so the first estimate is already of the right length.

With ``common_steps`` (:func:`crop_to_common_steps`) every clip is first cut to the same number of gait cycles:
from its first knee crossing to its K-th, K the smallest count in the set, with a margin of
:data:`CROP_MARGIN_S` on either side (what the clip has). Without it the mean averages whole clips, and a clip of
another step count is squeezed onto the others' steps (the summary flags its warp).

The curves (stage 2, :func:`family_curves`): every clip unrolled on one channel set (the joints of the
``unroll.channels`` preset with a rotation channel moving in *any* clip, and every position channel moving in
any clip), each clip's curve lifted onto the starting clip's Euler branches (:func:`pipeline.unroll.pair_lift.lift`),
as a pair's curves are, so that averaging angles averages rotations and not branch choices.
"""

from __future__ import annotations

import os
import warnings
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.body.kinematics import ClipKinematics
from pipeline.body.motion import Motion
from pipeline.body.semantics import LandmarkError
from pipeline.config import Config
from pipeline.errors import MocapError
from pipeline.io.load import load_clip
from pipeline.jobs.options import clip_events, stage_options, unroll_options
from pipeline.jobs.validate import check_clip, skeleton_difference
from pipeline.unroll.curve import JointCurve, assemble_curve, moving_joints, prepare_clip, preset_joints
from pipeline.unroll.pair_lift import lift

#: Seconds kept before the first and after the K-th knee crossing when clips are cut to their common steps.
CROP_MARGIN_S = 0.25


class MeanError(MocapError):
    """A clip set whose mean cannot be taken (no clips, one clip, an unknown reference)."""


@dataclass
class ClipEntry:
    """One clip of the folder: its name (path relative to the folder, POSIX), path, parsed motion (None when it
    is left out before parsing succeeded), and why it is left out (empty when it is used)."""

    name: str
    path: Path
    motion: Motion | None = None
    reason: str = ""
    crop: tuple[int, int] | None = None

    @property
    def parsed(self) -> Motion:
        """The parsed motion of an entry that has one (every clip in use)."""
        if self.motion is None:
            raise MeanError(f"{self.name}: not parsed")
        return self.motion


@dataclass
class ClipSet:
    """The clips to average (``clips``, in name order) and those left out, with the starting clip."""

    folder: Path
    clips: list[ClipEntry]
    left_out: list[ClipEntry]
    reference: int
    reference_reason: str

    @property
    def motions(self) -> list[Motion]:
        return [c.parsed for c in self.clips]


def scan_folder(folder: Path, exclude: tuple[Path, ...] = ()) -> list[tuple[str, Path]]:
    """``(relative name, path)`` of every ``*.bvh`` under ``folder``, sorted by name; files in ``exclude`` (the
    job's own outputs) are not clips."""
    root = Path(folder)
    skip = {os.path.realpath(p) for p in exclude}
    found = []
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        dirnames.sort()
        for fn in filenames:
            path = Path(dirpath) / fn
            if fn.lower().endswith(".bvh") and os.path.realpath(path) not in skip:
                found.append((path.relative_to(root).as_posix(), path))
    return sorted(found)


def _reference_name(folder: Path, reference: str | Path, names: list[str]) -> str:
    """The clip name that ``reference`` (a path, or a name relative to the folder) stands for."""
    ref = Path(reference)
    for candidate in (ref, Path(folder) / ref):
        if candidate.exists():
            real = os.path.realpath(candidate)
            for name in names:
                if os.path.realpath(Path(folder) / name) == real:
                    return name
    raise MeanError(f"--reference {reference}: not one of the clips of {folder}")


def choose_reference(motions: list[Motion]) -> tuple[int, str]:
    """The starting clip when none is given: the one whose duration is closest to the set's median duration
    (first in order on a tie), and the reason in words (module docstring: why not the medoid)."""
    durations = np.array([m.duration_s for m in motions])
    median = float(np.median(durations))
    k = int(np.argmin(np.abs(durations - median)))
    return k, (f"duration {durations[k]:.3f} s closest to the median duration {median:.3f} s of the "
               f"{len(motions)} clips")


def load_clip_set(folder: str | Path, cfg: Config, reference: str | Path | None = None,
                  exclude: tuple[Path, ...] = (), common_steps: bool = False) -> ClipSet:
    """Read the folder's clips, leave out the unreadable, the unusable and those of another skeleton, cut them to
    their common steps if asked (:func:`crop_to_common_steps`), and choose the starting clip (``reference``,
    else :func:`choose_reference`).

    Raises
    ------
    MeanError
        If the folder is missing or holds no ``*.bvh``, if fewer than two clips can be averaged, or if the
        reference is not one of the clips or is itself left out.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise MeanError(f"{folder}: not a folder")
    found = scan_folder(folder, exclude)
    if not found:
        raise MeanError(f"{folder}: no *.bvh clips to average")
    names = [n for n, _ in found]
    ref_name = _reference_name(folder, reference, names) if reference is not None else None
    entries: list[ClipEntry] = []
    up_axis = stage_options(cfg).up_axis
    for name, path in found:
        entry = ClipEntry(name, path)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                entry.motion = load_clip(path, cfg)
            entry.motion.source = name
            check_clip(entry.motion, up_axis, name)
        except (ValueError, OSError) as exc:
            entry.reason = f"unreadable: {str(exc).splitlines()[0]}" if entry.motion is None else str(exc)
        entries.append(entry)
    readable = [e for e in entries if e.motion is not None and not e.reason]
    if ref_name is not None:
        ref_entry = next(e for e in entries if e.name == ref_name)
        if ref_entry.reason:
            raise MeanError(f"the reference {ref_name} is left out: {ref_entry.reason}")
        family = ref_entry
    elif readable:
        counts = Counter(_layout_key(e.parsed) for e in readable)
        best = max(counts.values())
        family = next(e for e in readable if counts[_layout_key(e.parsed)] == best)
    else:
        family = None
    for e in readable:
        assert family is not None  # some clip is readable, so a family was chosen
        diff = skeleton_difference(family.parsed, e.parsed)
        if diff is not None:
            e.reason = f"another skeleton than {family.name}'s: {diff}"
    used = [e for e in entries if not e.reason]
    left_out = [e for e in entries if e.reason]
    if len(used) < 2:
        why = "; ".join(f"{e.name}: {e.reason}" for e in left_out[:3])
        raise MeanError(f"{folder}: a mean needs at least 2 clips of one skeleton, got {len(used)}"
                        + (f" (left out: {why})" if why else ""))
    clip_set = ClipSet(folder, used, left_out, 0, "")
    if common_steps:
        crop_to_common_steps(clip_set, cfg)
    if ref_name is not None:
        k, why = next(i for i, e in enumerate(used) if e.name == ref_name), "given (--reference)"
    else:
        k, why = choose_reference([e.parsed for e in used])
    clip_set.reference, clip_set.reference_reason = k, why
    return clip_set


def crop_to_common_steps(clip_set: ClipSet, cfg: Config, margin_s: float = CROP_MARGIN_S) -> ClipSet:
    """Every clip cut to the same number of gait cycles (module docstring); each entry's ``crop`` records the
    kept frames ``(first, last)`` of its file. Raises :class:`MeanError` if some clip has fewer than 2 knee
    crossings (no whole cycle)."""
    options = stage_options(cfg)
    events = []
    for c in clip_set.clips:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                events.append(np.asarray(clip_events(c.parsed, options).knees.events_frame))
        except LandmarkError as exc:
            raise MeanError(f"{c.name}: cannot cut to the common steps: {exc}") from None
    k = min(e.size for e in events)
    if k < 2:
        worst = clip_set.clips[int(np.argmin([e.size for e in events]))].name
        raise MeanError(f"{worst}: fewer than 2 knee crossings, no whole gait cycle to cut the clips to")
    for c, e in zip(clip_set.clips, events, strict=True):
        motion = c.parsed
        pad = margin_s / motion.frame_time_s
        first = max(0, int(np.floor(e[0] - pad)))
        last = min(motion.n_frames - 1, int(np.ceil(e[k - 1] + pad)))
        c.crop = (first, last)
        c.motion = motion.with_values(motion.values[first:last + 1])
    return clip_set


def _layout_key(m: Motion) -> tuple:
    return tuple((j.name, j.parent, tuple(j.channels)) for j in m.skeleton.joints)


def family_curves(clip_set: ClipSet, cfg: Config, kinematics: list[ClipKinematics] | None = None
                  ) -> list[JointCurve]:
    """One curve per clip of the set, on one channel set, lifted onto the starting clip's branches (module
    docstring); in the set's order. ``kinematics``: the clips' :func:`~pipeline.body.kinematics.clip_kinematics`
    (set order) if the caller has them, else computed here."""
    options = unroll_options(cfg)
    motions = clip_set.motions
    k = clip_set.reference
    kin = kinematics if kinematics is not None else [None] * len(motions)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a dropped T-pose frame is recorded by the curve's first_frame
        ref = prepare_clip(motions[k], options, kinematics=kin[k])
        means = ref.means if options.rotation == "expmap" else None
        prepared = [ref if i == k else prepare_clip(m, options, means, kin[i]) for i, m in enumerate(motions)]
    preset = preset_joints(ref.motion, options)
    joints = sorted(set().union(*(moving_joints(p, preset) for p in prepared)))
    tcols = sorted(set().union(*(p.trans_cols for p in prepared)))
    curves = [assemble_curve(p, joints, options, tcols) for p in prepared]
    return [c if i == k else lift(c, curves[k]) for i, c in enumerate(curves)]
