"""Stage 3's manual landmarks: landmark files (YAML or JSON, frames or seconds per clip), and
:func:`landmarks_for`, which takes them in place of the detected knee crossings (docs/design.md section 6: "Manual
landmarks take the same path").
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.body.kinematics import ClipKinematics
from pipeline.body.motion import Motion
from pipeline.body.semantics import LandmarkError
from pipeline.landmarks import LandmarkResult
from pipeline.landmarks.knee_crossings import LandmarkOptions

__all__ = ["ManualLandmarks", "landmarks_for", "load_manual_landmarks", "manual_result"]


@dataclass(frozen=True)
class ManualLandmarks:
    """Landmarks read from a file: clip key -> (values, unit ``"frames"`` or ``"seconds"``)."""

    path: str
    clips: dict[str, tuple[tuple[float, ...], str]]

    def entry_for(self, motion_or_name: Motion | str) -> tuple[str, tuple[float, ...], str]:
        """The entry of a clip, looked up by its key, its path, file name or stem."""
        if isinstance(motion_or_name, Motion):
            name = motion_or_name.source or ""
        else:
            name = str(motion_or_name)
        p = Path(name)
        for key in (name, p.as_posix(), p.name, p.stem):
            if key in self.clips:
                vals, unit = self.clips[key]
                return key, vals, unit
        # Keys given as paths relative to the landmark file.
        for key, (vals, unit) in self.clips.items():
            kp = Path(key)
            if kp.name == p.name and (kp.stem == p.stem):
                return key, vals, unit
        raise LandmarkError(f"{self.path}: no landmarks for {name or 'this clip'}; the file has "
                            f"{', '.join(sorted(self.clips)) or 'no clips'}")


def load_manual_landmarks(path: str | Path) -> ManualLandmarks:
    """Read a manual landmark file (YAML or JSON; a safe loader).

    Format (``clips:`` may be left out, the clip keys then sit at the top level)::

        clips:
          walk_a.bvh: {frames: [12.5, 40, 71.25]}     # subframe allowed
          walk_b:     {seconds: [0.41, 1.30, 2.22]}   # or seconds (t = frame * frame_time_s)

    Each clip gives exactly one of ``frames`` / ``seconds``: a list of numbers >= 0, strictly increasing.

    Raises
    ------
    LandmarkError
        Naming the file and the offending key.
    OSError
        If the file cannot be read.
    """
    p = Path(path)
    text = p.read_text(encoding="utf-8")
    try:
        if p.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            import yaml

            data = yaml.safe_load(text)
    except (json.JSONDecodeError, ValueError) as exc:
        raise LandmarkError(f"{p}: not valid JSON: {exc}") from None
    except Exception as exc:  # yaml.YAMLError and its many subclasses
        raise LandmarkError(f"{p}: not valid YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise LandmarkError(f"{p}: expected a mapping of clip -> {{frames: [...]}} or {{seconds: [...]}}")
    if "clips" in data:
        extra = sorted(set(data) - {"clips"})
        if extra:
            raise LandmarkError(f"{p}: unknown top-level key(s) {extra}; expected only 'clips'")
        data = data["clips"]
        if not isinstance(data, dict):
            raise LandmarkError(f"{p}: 'clips' must be a mapping of clip -> {{frames: [...]}}")
    clips: dict[str, tuple[tuple[float, ...], str]] = {}
    for key, entry in data.items():
        where = f"{p}: clip {key!r}"
        if not isinstance(entry, dict):
            raise LandmarkError(f"{where}: expected {{frames: [...]}} or {{seconds: [...]}}, got {entry!r}")
        keys = set(entry)
        unknown = sorted(keys - {"frames", "seconds"})
        if unknown:
            raise LandmarkError(f"{where}: unknown key(s) {unknown}; expected 'frames' or 'seconds'")
        if len(keys) != 1:
            raise LandmarkError(f"{where}: give exactly one of 'frames' or 'seconds'")
        unit = keys.pop()
        vals = entry[unit]
        if not isinstance(vals, list) or not all(isinstance(v, int | float) and not isinstance(v, bool)
                                                 for v in vals):
            raise LandmarkError(f"{where}: {unit} must be a list of numbers, got {vals!r}")
        arr = np.asarray(vals, dtype=np.float64)
        if not np.all(np.isfinite(arr)) or np.any(arr < 0):
            raise LandmarkError(f"{where}: {unit} must be finite and >= 0")
        if np.any(np.diff(arr) <= 0):
            raise LandmarkError(f"{where}: {unit} must be strictly increasing, got {vals}")
        clips[str(key)] = (tuple(float(v) for v in arr), unit)
    return ManualLandmarks(str(p), clips)


def manual_result(manual: ManualLandmarks, motion: Motion, name: str | None = None) -> LandmarkResult:
    """A clip's manual landmarks as a :class:`LandmarkResult` (frames), for the same selection path.

    Raises
    ------
    LandmarkError
        If the file has no entry for the clip or a landmark lies outside it.
    """
    key, vals, unit = manual.entry_for(name if name is not None else motion)
    dt = motion.frame_time_s
    arr = np.asarray(vals, dtype=np.float64)
    frames = arr if unit == "frames" else arr / dt
    last = motion.n_frames - 1
    if frames.size and frames[-1] > last + 1e-9:
        raise LandmarkError(f"{manual.path}: clip {key!r}: landmark at frame {frames[-1]:g} is past the clip's "
                            f"last frame {last}")
    F = motion.n_frames
    return LandmarkResult(
        events_frame=frames,
        events_s=frames * dt,
        rejected=[],
        f=np.full(F, np.nan),
        speed=np.full(F, np.nan),
        gate=np.zeros(F, dtype=bool),
        leg_length=float("nan"),
        frame_time_s=dt,
        n_frames=F,
        source=motion.source,
        method="manual",
        options={"file": manual.path, "key": key, "unit": unit},
    )


def landmarks_for(motion: Motion, options: LandmarkOptions | None = None,
                  manual: ManualLandmarks | str | Path | None = None,
                  kinematics: ClipKinematics | None = None, event_options=None, *,
                  contact_options=None) -> LandmarkResult:
    """Knee crossings (the gated ones, :func:`pipeline.landmarks.events.gated_knee_crossings`: the one list the CLI,
    every selection and ``compare`` use; issue #24), or the manual landmarks of ``manual`` (a loaded file or its
    path) when given.

    ``kinematics``: the motion's :func:`~pipeline.body.kinematics.clip_kinematics` for the detector, if the caller has
    them (manual landmarks need none); ``event_options``: the gate's
    :class:`~pipeline.landmarks.events.EventOptions` (the ``events`` section; default: its defaults);
    ``contact_options``: the foot contacts' :class:`~pipeline.contacts.detect.ContactOptions` (``contacts``).
    """
    if manual is None:
        from pipeline.landmarks.events import gated_knee_crossings

        return gated_knee_crossings(motion, options, kinematics, event_options, contact_options=contact_options)
    if not isinstance(manual, ManualLandmarks):
        manual = load_manual_landmarks(manual)
    return manual_result(manual, motion)
