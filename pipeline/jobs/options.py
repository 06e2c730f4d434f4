"""The stages' options, built once from the config at the edge of a job (docs/design.md section 2; issue #27).

A job turns its :class:`~pipeline.config.Config` into one :class:`StageOptions` and hands each stage its own
options object: the stages never see the whole config. Light on purpose (no matcher, no numba), as
:mod:`pipeline.io.load` is: ``inspect``, ``loop`` and ``mean`` take their options from here too.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from pipeline.body.kinematics import ClipKinematics
from pipeline.body.motion import Motion
from pipeline.config import Config
from pipeline.contacts.detect import ContactOptions
from pipeline.landmarks.correspondence import CorrespondenceOptions
from pipeline.landmarks.events import ClipEvents, EventOptions, detect_events
from pipeline.landmarks.knee_crossings import LandmarkOptions
from pipeline.unroll.curve import UnrollOptions

__all__ = ["StageOptions", "clip_events", "stage_options", "unroll_options"]


@dataclass(frozen=True)
class StageOptions:
    """Every stage's options of one job, from its config (:func:`stage_options`).

    Attributes
    ----------
    unroll : UnrollOptions
        Stage 2 (``unroll`` section, with the landmark section's axes, heading and knees).
    landmarks : LandmarkOptions
        Stage 3's knee crossings (``landmarks`` section, with unroll's locomotion joint and T-pose rule).
    events : EventOptions
        Stage 3's other events (``events`` section).
    correspondence : CorrespondenceOptions
        Stage 3's pairing of A's and B's events, ``select: matched`` (``correspondence`` section).
    contacts : ContactOptions
        Foot contacts (``contacts`` section): their preservation and the viewer's strips.
    """

    unroll: UnrollOptions
    landmarks: LandmarkOptions
    events: EventOptions
    correspondence: CorrespondenceOptions
    contacts: ContactOptions

    @property
    def up_axis(self) -> str:
        """The clips' up axis (``landmarks.up_axis``): one value for every stage."""
        return self.landmarks.up_axis


def unroll_options(cfg: Config) -> UnrollOptions:
    """The unroll stage's options from its config section (and the landmark section's axes and knees)."""
    u, lm = cfg.unroll, cfg.landmarks
    return UnrollOptions(
        rotation=u.rotation, channels=u.channels, weights=dict(u.weights), tpose=u.tpose, smooth_hz=u.smooth_hz,
        locomotion_joint=u.locomotion_joint, moving_tolerance_deg=u.moving_tolerance_deg, heading=lm.heading,
        up_axis=lm.up_axis, left_knee=lm.left_knee, right_knee=lm.right_knee,
    )


def _from_section(cls, section):
    """A frozen options dataclass from the config section of the same field names (tuples stay tuples)."""
    return cls(**{f.name: getattr(section, f.name) for f in fields(cls)})


def stage_options(cfg: Config, **landmark_overrides) -> StageOptions:
    """Every stage's options from ``cfg``, once per job; ``landmark_overrides`` replace fields of the knee
    crossings' options (``compare`` detects on the trimmed clips with ``tpose="keep"``)."""
    return StageOptions(
        unroll=unroll_options(cfg),
        landmarks=LandmarkOptions.from_config(cfg.landmarks, cfg.unroll, **landmark_overrides),
        events=_from_section(EventOptions, cfg.events),
        correspondence=_from_section(CorrespondenceOptions, cfg.correspondence),
        contacts=_from_section(ContactOptions, cfg.contacts),
    )


def clip_events(motion: Motion, options: StageOptions, kinematics: ClipKinematics | None = None) -> ClipEvents:
    """A clip's events (:func:`pipeline.landmarks.events.detect_events`) with the job's options: the knee
    crossings', the events' and the foot contacts' (``contacts``, which gate the crossings and find the swings)."""
    return detect_events(motion, options.landmarks, options.events, kinematics, contact_options=options.contacts)
