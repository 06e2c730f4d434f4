"""Pydantic models of every stage's config section, and YAML loading with errors that name file and line.

One YAML file holds one section per stage (``parse``, ``unroll``, ``landmarks``, ``match`` with ``dp`` and
``refine``, ``blend``, ``export``) plus an optional ``job`` section for ``elastic-mocap run``. Every model forbids
extra keys, so a misspelt key is an error naming the key, the file and its line. ``configs/default.yaml`` documents
every key; :func:`default_config` gives the same values without a file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, field_validator

from pipeline.errors import MocapError


class ConfigError(MocapError):
    """A config file that cannot be used: ``file:line: key: message``."""


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True)


#: ``blend/loop/mean.contacts``; YAML 1.1 reads a bare ``off`` as false, so false means off.
ContactsMode = Annotated[Literal["preserve", "off"], BeforeValidator(lambda v: "off" if v is False else v)]


class ParseConfig(_Section):
    strict_frames: bool = Field(False, description="error (not a warning) when 'Frames:' disagrees with the rows")


class UnrollConfig(_Section):
    rotation: Literal["euler", "expmap"] = "euler"
    channels: Literal["body", "all", "lower_body"] = "body"
    weights: dict[str, float] = Field(default_factory=dict, description="joint name -> channel weight")
    tpose: Literal["auto", "keep", "drop"] = "auto"
    smooth_hz: float | None = Field(None, gt=0)
    locomotion_joint: str | None = None
    moving_tolerance_deg: float = Field(1e-6, ge=0)


class LandmarksConfig(_Section):
    source: Literal["knees", "manual", "none"] = "knees"
    manual_file: Path | None = None
    select: str = Field("matched", description="matched (event correspondence) | first:K | all | common-prefix")
    up_axis: Literal["X", "Y", "Z"] = "Y"
    heading: Literal["facing", "travel"] = "facing"
    left_knee: str | None = None
    right_knee: str | None = None
    min_speed_leg_per_s: float = Field(0.1, ge=0)
    hysteresis_leg: float = Field(0.02, ge=0)

    @field_validator("select")
    @classmethod
    def _check_select(cls, v: str) -> str:
        if v in ("all", "common-prefix", "matched"):
            return v
        if v.startswith("first:") and v[6:].isdigit() and int(v[6:]) >= 1:
            return v
        raise ValueError("expected 'matched', 'first:K' (K >= 1), 'all' or 'common-prefix'")


class DPConfig(_Section):
    stencil: int = Field(6, ge=1, le=12, description="stencil order M: moves (a, b) coprime, 1 <= a, b <= M")
    band: Literal["auto", "full"] | int = "auto"


class RefineConfig(_Section):
    enabled: bool = True
    max_iter: int = Field(300, ge=0)
    min_slope: float = Field(1e-3, gt=0)
    memory: int = Field(30, ge=1)
    rtol: float = Field(2e-4, ge=0, description="windowed stop: energy fall over the last `window` steps, relative")
    window: int = Field(30, ge=0, description="steps of the windowed stop (0: off)")
    judge: Literal["smoothed", "exact"] = Field(
        "smoothed", description="energy that picks the DP or the refined warp (reported energies are exact)")


class MatchConfig(_Section):
    grid: Literal["common", "native"] = "common"
    resample: Literal["cubic", "linear"] = Field("cubic", description="how curves are brought to the working grid")
    max_nodes: int = Field(2000, ge=8)
    landmark_weight: float | None = Field(None, ge=0, description="None: the elastic core's default")
    exact_landmarks: bool = False
    symmetric: bool = False
    knee_signal_weight: float = Field(0.0, ge=0, description="0: off; else the knee signal joins the matched curves")
    ends: Literal["fixed", "free"] = Field(
        "free", description="free: retime cuts B's (or A's) material beyond the matched events; fixed: whole clips")
    max_speed_ratio: float = Field(2.5, gt=1, description="warn when B plays faster than this, or slower than 1/it")
    smoothing: Literal["rate", "off"] = Field("rate", description=(
        "rate: the warp nearest the elastic optimum whose speed ratio changes at most max_speed_rate per second, "
        "through the landmarks (issue #23); off: the exact optimum of the landmark energy (the paper's)"))
    max_speed_rate: float = Field(3.0, gt=0, description=(
        "largest rate of change of the smooth warp's speed ratio, per second of A (3: 1x to 2x in a third of a "
        "second at the quickest)"))
    turn_weight: float = Field(0.0, ge=0, description=(
        "0: off; else the heading rate joins the matched curves. Measured (bench/quality.py, data term alone, "
        "Bandai knee crossings, median/max ms): 0: 39/2366, 0.5: 38/2372, 1: 28/2234, 2: 48/3751; with matched "
        "landmarks all pin every pair; no clear gain, so 0"))
    space: Literal["angles", "positions", "landmarks"] = Field("angles", description=(
        "the matched curve: joint angles, or joint positions in the walker's own frame (root-relative, heading "
        "removed, leg lengths). Measured (bench/quality.py, data term alone, Bandai knee crossings, median/max "
        "ms): angles 39/2366, positions 212/3795; generator turns 1.3/2.4 both; so angles. landmarks: the body "
        "landmarks every rig has (hips, knees, ankles, toes, wrists, head), what a retime across skeletons uses"))
    no_steps: Literal["refuse", "uniform"] = Field("refuse", description=(
        "a clip without knee crossings or clearances (a standing take): refuse the job, or retime uniformly "
        "(B stretched evenly over A; blend: the elastic method's identity warp)"))
    dp: DPConfig = Field(default_factory=DPConfig)
    refine: RefineConfig = Field(default_factory=RefineConfig)

    @field_validator("smoothing", mode="before")
    @classmethod
    def _smoothing_off(cls, v: object) -> object:
        # YAML 1.1 reads a bare `off` as false (and `on` as true): take them as the words they were.
        return {False: "off", True: "rate"}.get(v, v) if isinstance(v, bool) else v


class BlendConfig(_Section):
    method: Literal["linear", "elastic", "elastic-reparam", "elastic-landmarks"] = "elastic-landmarks"
    tau: float = Field(0.5, ge=0, le=1)
    timing: Literal["interpolated", "reference"] = "interpolated"
    anchoring: bool = True
    contacts: ContactsMode = Field(
        "preserve", description="preserve: planted feet pinned by leg IK (not for linear, the raw baseline)")


class ExportConfig(_Section):
    precision: int = Field(6, ge=1, le=12)
    usd: bool = False
    meters_per_unit: float | None = Field(None, gt=0)

    def usd_path(self, output: Path, given: Path | None = None) -> Path | None:
        """Where a job's USD goes: the path given (``--usd``), else ``OUTPUT.usda`` when ``usd`` is on, else None."""
        if given is not None:
            return given
        return Path(output).with_suffix(".usda") if self.usd else None


class EventsConfig(_Section):
    """:class:`pipeline.landmarks.events.EventOptions` (the events beyond the knee crossings)."""

    clearance_ratio: float = Field(3.0, gt=0, description="clearance: peak above this many times the median swing")
    clearance_min_leg: float = Field(0.2, ge=0, description="clearance: at least this height (leg lengths)")
    clearance_fallback_leg: float = Field(0.35, ge=0, description="clearance without swings: this height")
    clearance_straightness: float = Field(0.5, ge=0, le=1, description="clearance: the lifted leg this straight")
    clearance_peak_fraction: float = Field(0.95, gt=0, le=1,
                                           description="clearance: timed at the centre of the run above this "
                                                       "fraction of its peak")
    flight_min_s: float = Field(0.1, ge=0, description="both feet airborne this long: a jump")
    knee_hysteresis: float = Field(0.1, ge=0, description="knee hysteresis, fraction of the knee amplitude")
    turn_gate_deg_s: float = Field(100.0, gt=0, description="no knee crossing while turning faster")
    turn_deg_per_s: float = Field(45.0, gt=0, description="a turn: heading rate above this")
    turn_min_s: float = Field(0.2, ge=0, description="a turn lasts at least this")
    gate_min_s: float = Field(0.3, ge=0, description="starts and stops: the state before and after this long")
    facing_smooth_s: float = Field(0.15, ge=0, description="heading smoothing for turns")


class ContactsConfig(_Section):
    """:class:`pipeline.contacts.detect.ContactOptions` (foot contacts; lengths in leg lengths, speeds in leg
    lengths per second)."""

    height_on_leg: float = Field(0.05, ge=0)
    height_off_leg: float = Field(0.12, ge=0)
    speed_on_leg_s: float = Field(0.1, ge=0)
    speed_off_leg_s: float = Field(0.1, ge=0)
    edge_speed_leg_s: float = Field(0.025, ge=0)
    min_duration_s: float = Field(0.05, ge=0)
    speed_window_s: float = Field(1.0 / 60.0, gt=0)
    ground_percentile: float = Field(5.0, ge=0, le=100)
    relative: bool = True
    speed_on_swing: float = Field(0.08, ge=0)
    speed_off_swing: float = Field(0.12, ge=0)
    speed_min_leg_s: float = Field(0.1, ge=0)
    speed_max_leg_s: float = Field(0.6, ge=0)
    airborne_leg: float = Field(0.05, ge=0)
    floor_percentile: float = Field(10.0, ge=0, le=100)
    landing_edge: float = Field(1.0, ge=0)


class CorrespondenceConfig(_Section):
    """:class:`pipeline.landmarks.correspondence.CorrespondenceOptions` (the costs of ``select: matched``)."""

    time_scale_s: float = Field(0.15, gt=0)
    unmatched_cost: float = Field(1.0, ge=0)
    feature_weight: float = Field(0.5, ge=0)
    kinds: tuple[str, ...] = ("knee", "clearance", "lift", "jump", "turn", "start", "stop")
    landmark_kinds: tuple[str, ...] = ("knee", "clearance", "lift", "jump", "turn")
    tie_cost: float = Field(0.05, ge=0)
    salient_unmatched_cost: float = Field(10.0, ge=0)
    salient_time_scale_periods: float = Field(1.0, gt=0)
    salient_time_scale_min_s: float = Field(0.5, gt=0)
    flight_mismatch_cost: float = Field(0.5, ge=0)
    side_mismatch_cost: float = Field(0.25, ge=0)
    segment_window: float = Field(0.1, ge=0)
    max_window_periods: float = Field(0.45, ge=0)
    end_events: int = Field(3, ge=1)
    max_clocks: int = Field(6, ge=1)
    salient_turn_deg: float = Field(40.0, ge=0)
    side_swap_cost: float = Field(0.3, ge=0)


#: Sections of the stages' finer options: in a sidecar's config only where one differs from its default, so that
#: the sidecars of runs that leave them alone stay as they were before the sections existed (issue #27).
TUNING_SECTIONS = ("events", "contacts", "correspondence")


class LoopConfig(_Section):
    cycles: int = Field(1, ge=1, description="consecutive gait cycles in the loop")
    root: Literal["travel", "in-place"] = Field("travel", description="travel: walk on per cycle; in-place: treadmill")
    origin: bool = Field(True, description="in-place: the root starts at the ground plane's origin (false: where "
                                          "the cycle starts in the clip)")
    margin_s: float = Field(0.2, ge=0, description="distance of the cycle from starts, stops, turns and lifts")
    contacts: ContactsMode = Field("preserve", description="preserve: planted feet pinned by leg IK")


class MeanConfig(_Section):
    max_iter: int = Field(10, ge=1, description="most Karcher steps")
    tol: float = Field(5e-3, gt=0, description="stop when a step moves the mean less (relative L2 change of its curve)")
    reference: Path | None = Field(None, description="starting clip; None: the one of median duration")
    workers: int | None = Field(None, ge=1, description="process-pool size for the alignments; None: cores")
    common_steps: bool = Field(False, description="cut every clip to the same number of gait cycles first")
    contacts: ContactsMode = Field("off", description="preserve: the clips' planted feet pinned")


class JobConfig(_Section):
    kind: Literal["retime", "blend", "compare", "loop", "mean"] = "retime"
    reference: Path | None = None
    clip: Path | None = None
    output: Path | None = None


class Config(_Section):
    parse: ParseConfig = Field(default_factory=ParseConfig)
    unroll: UnrollConfig = Field(default_factory=UnrollConfig)
    landmarks: LandmarksConfig = Field(default_factory=LandmarksConfig)
    match: MatchConfig = Field(default_factory=MatchConfig)
    blend: BlendConfig = Field(default_factory=BlendConfig)
    export: ExportConfig = Field(default_factory=ExportConfig)
    events: EventsConfig = Field(default_factory=EventsConfig)
    contacts: ContactsConfig = Field(default_factory=ContactsConfig)
    correspondence: CorrespondenceConfig = Field(default_factory=CorrespondenceConfig)
    # Not in model_dump: the other jobs' sidecars stay as they were; the loop's sidecar adds it.
    loop: LoopConfig = Field(default_factory=LoopConfig, exclude=True)
    # Left out of dumps (exclude): other jobs' sidecars and batch hashes stay as they were; a mean's sidecar
    # records the section itself.
    mean: MeanConfig = Field(default_factory=MeanConfig, exclude=True)
    job: JobConfig = Field(default_factory=JobConfig)


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing a key given twice in one mapping (plain YAML keeps the last silently)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False):
        seen: set = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"key {key!r} is given twice in one section", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def default_config() -> Config:
    return Config()


def _node_line(node: yaml.Node | None, loc: tuple[Any, ...]) -> int | None:
    """1-based line of the YAML node at ``loc`` (or of its deepest existing ancestor)."""
    line = node.start_mark.line + 1 if node is not None else None
    for key in loc:
        if not isinstance(node, yaml.MappingNode):
            break
        for k, v in node.value:
            if k.value == str(key):
                # The key's own line is what a user looks for when the key is wrong or misspelt.
                line = k.start_mark.line + 1
                node = v
                break
        else:
            break
    return line


def load_config(path: str | Path | None = None, overrides: dict[str, Any] | None = None) -> Config:
    """Read and validate a YAML config; ``None`` gives the defaults. ``overrides`` are nested dicts on top.

    Raises
    ------
    ConfigError
        For a missing file, invalid YAML, an unknown key, a wrong type or an out-of-range value, with the file,
        the line and the dotted key.
    """
    data: dict[str, Any] = {}
    root: yaml.Node | None = None
    where = "<defaults>"
    if path is not None:
        where = str(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ConfigError(f"{where}: config file not found") from None
        except OSError as exc:
            raise ConfigError(f"{where}: cannot read config: {exc.strerror}") from None
        try:
            root = yaml.compose(text, Loader=yaml.SafeLoader)
            loaded = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            line = f":{mark.line + 1}" if mark is not None else ""
            problem = getattr(exc, "problem", None) or str(exc)
            raise ConfigError(f"{where}{line}: invalid YAML: {problem}") from None
        if loaded is None:
            loaded = {}
        if not isinstance(loaded, dict):
            raise ConfigError(f"{where}:1: expected a mapping of sections (parse, unroll, ...)")
        data = loaded
    if overrides:
        data = _merge(data, overrides)
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = tuple(err["loc"])
        key = ".".join(str(p) for p in loc) or "<root>"
        line_no = _node_line(root, loc)
        at = f"{where}:{line_no}" if line_no is not None else where
        if err["type"] == "extra_forbidden":
            msg = f"{at}: unknown key '{key}'" + _did_you_mean(loc)
        else:
            msg = f"{at}: {key}: {err['msg']} (got {err.get('input')!r})"
        more = len(exc.errors()) - 1
        if more:
            msg += f" (and {more} more problem{'s' if more > 1 else ''})"
        raise ConfigError(msg) from None


def _model_keys(cls: type[BaseModel], prefix: str = "") -> dict[str, type[BaseModel] | None]:
    """Every dotted key of a config model (``landmarks.min_speed_leg_per_s``), with its model where it is a
    section."""
    out: dict[str, type[BaseModel] | None] = {}
    for name, field in cls.model_fields.items():
        ann = field.annotation
        sub = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None
        out[prefix + name] = sub
        if sub is not None:
            out.update(_model_keys(sub, prefix + name + "."))
    return out


def _did_you_mean(loc: tuple) -> str:
    """`` (did you mean 'x'?)`` for an unknown key at ``loc`` (issue 26): the closest key of its own section
    (:func:`difflib.get_close_matches`), else the same name in another section; empty if nothing is close."""
    import difflib

    keys = _model_keys(Config)
    parent, name = ".".join(str(p) for p in loc[:-1]), str(loc[-1])
    siblings = [k.rsplit(".", 1)[-1] for k in keys if k.rpartition(".")[0] == parent]
    close = difflib.get_close_matches(name, siblings, n=1, cutoff=0.6)
    if close:
        return f" (did you mean '{parent + '.' if parent else ''}{close[0]}'?)"
    elsewhere = sorted(k for k in keys if k.rsplit(".", 1)[-1] == name)
    if elsewhere:
        return f" (did you mean '{elsewhere[0]}'?)"
    return ""


def _merge(base: dict[str, Any], top: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in top.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out
