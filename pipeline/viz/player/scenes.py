"""The data of each kind of player page (issue #18): ``view`` (clips side by side), ``retime --view`` (A, B and B
retimed, with the warp), ``blend --view`` (A, B and the blend, with the warp) and ``compare``'s ``index.html``
(A, B, every method and tau, the warps and the metrics table).

A scene is a JSON-ready dict: ``title``, ``kind``, ``clips`` (:func:`pipeline.viz.player.clip_data.clip_data`),
``warps`` (``t_a``, ``t_b``: B's time shown at A's time, seconds of the clips' files; ``pairs``: the matched
landmarks), ``metrics`` (compare's table) and ``current`` (the clip the page opens on, for compare).

Every scene takes its settings as one :class:`SceneOptions`, built once at the command's edge from the config and
the job's landmark options (issue #27): no scene reads the config or builds options itself.

The strips' markers of A and B are the events the job's detection finds, with the job's landmarks (the
sidecar's ``landmarks`` record) marked as used; the sidecar counts them the same way: ``found`` events plus
``rejected`` crossings per clip. A result's markers are the events detected on the result itself, beside the
landmark times it was meant to meet (``targets_s``).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.body.motion import Motion
from pipeline.config import Config
from pipeline.contacts.detect import ContactOptions
from pipeline.io.bvh import read_bvh
from pipeline.landmarks.events import EventOptions
from pipeline.landmarks.knee_crossings import LandmarkOptions
from pipeline.viz.player.clip_data import clip_data, landmark_marks
from pipeline.viz.retime_warp import retime_method

__all__ = ["SceneOptions", "blend_scene", "compare_scene", "match_warp", "pair_page_bytes", "retime_scene",
           "scene_options", "view_scene", "write_compare_page"]


@dataclass(frozen=True)
class SceneOptions:
    """What a page reads of the config (:func:`scene_options`).

    Attributes
    ----------
    landmarks : LandmarkOptions
        The job's knee-crossing options: the strips' detection and the clips' up axis.
    mode : str or None
        The strips' markers: ``events`` (``select: matched``), ``knees`` (the other selections), ``manual``
        (hand-given landmarks) or None (``landmarks.source: none``).
    meters_per_unit : float or None
        ``export.meters_per_unit`` (None: each clip's own unit guess), for ``view``.
    events, contacts : EventOptions, ContactOptions
        The job's ``events`` and ``contacts`` sections: the strips' events and the drawn planted feet.
    """

    landmarks: LandmarkOptions
    mode: str | None = "events"
    meters_per_unit: float | None = None
    events: EventOptions = field(default_factory=EventOptions)
    contacts: ContactOptions = field(default_factory=ContactOptions)

    @property
    def up_axis(self) -> str:
        return self.landmarks.up_axis

    @property
    def uses_landmarks(self) -> bool:
        return self.mode is not None


def scene_options(cfg: Config | None = None, landmarks: LandmarkOptions | None = None,
                  events: EventOptions | None = None, contacts: ContactOptions | None = None) -> SceneOptions:
    """A page's settings from ``cfg`` (default :class:`~pipeline.config.Config`), with the job's landmark, event
    and contact options (:class:`pipeline.jobs.options.StageOptions`; the landmarks' built from ``cfg`` where not
    given, the others' defaults)."""
    cfg = cfg or Config()
    lm = cfg.landmarks
    mode = None if lm.source == "none" else "manual" if lm.source == "manual" else (
        "events" if lm.select == "matched" else "knees")
    return SceneOptions(landmarks or LandmarkOptions.from_config(lm, cfg.unroll), mode, cfg.export.meters_per_unit,
                        events or EventOptions(), contacts or ContactOptions())


def _marks(motion: Motion, options: SceneOptions, mode: str | None, landmark_frames=(),
           first_frame: int | None = None, events=None):
    if mode is None:
        return []
    if mode == "manual":  # hand-given landmarks: nothing detected, every landmark used
        dt = motion.frame_time_s
        ff = first_frame or 0
        return [{"t": (f + ff) * dt, "kind": "manual", "side": None, "state": "landmark", "n": i + 1,
                 "why": "manual landmark"} for i, f in enumerate(landmark_frames)]
    return landmark_marks(motion, options.landmarks, landmark_frames, first_frame, mode=mode,
                          events=events if mode == "events" else None, event_options=options.events,
                          contact_options=options.contacts)


def _result_marks(motion: Motion, options: SceneOptions) -> list[dict]:
    mode = options.mode
    return _marks(motion, options, "events" if mode in ("events", "manual") else mode)


def _sidecar(path: Path) -> dict | None:
    side = path.with_name(path.name + ".json")
    try:
        return json.loads(side.read_text())
    except (OSError, ValueError):
        return None


def _letter(i: int) -> str:
    return chr(ord("A") + i) if i < 26 else f"C{i + 1}"


def view_scene(paths: Sequence[str | Path], options: SceneOptions | None = None,
               motions: Sequence[Motion] | None = None) -> dict:
    """Clips side by side (``elastic-mocap view``): each with its detected events and contacts; a clip written
    by ``retime`` or ``blend`` (its ``.bvh.json`` sidecar beside it) is labelled with its method and tau."""
    options = options or scene_options()
    up = options.up_axis
    clips = []
    for i, path in enumerate(paths):
        path = Path(path)
        m = motions[i] if motions is not None else read_bvh(path)
        meta = _sidecar(path) or {}
        label = f"{_letter(i)}: {path.name}"
        if meta.get("kind") == "blend":
            tau = meta.get("tau")
            label += f" ({meta.get('method')}" + (f", tau {tau:g})" if isinstance(tau, int | float) else ")")
        elif meta.get("kind") == "retime":
            label += " (retimed)"
        clips.append(clip_data(m, name=_letter(i), label=label, up_axis=up, contact_options=options.contacts,
                               meters_per_unit=options.meters_per_unit, marks=_result_marks(m, options),
                               method=meta.get("method"), tau=meta.get("tau")))
    return {"title": "elastic-mocap: " + ", ".join(Path(p).name for p in paths), "kind": "view", "clips": clips,
            "warps": [], "metrics": None, "current": None}


def _pair_inputs(a: Motion, b: Motion, options: SceneOptions, record: dict, mpu: float | None, events=None
                 ) -> list[dict]:
    """The players of A and B; ``events``: the job's detection of each whole clip
    (:attr:`pipeline.jobs.results.PairLandmarks.events`), shown as it is instead of detected again."""
    lm = record.get("landmarks") or {}
    ff = record.get("first_frame") or {}
    mode, up = options.mode, options.up_axis
    out = []
    other_rig = "across_skeletons" in record  # A on its own rig and unit (issue #28): its own unit guess
    for i, (name, m, key, who) in enumerate((("A", a, "a_frames", "a"), ("B", b, "b_frames", "b"))):
        marks = _marks(m, options, mode, lm.get(key) or (), ff.get(who), events[i] if events is not None else None)
        out.append(clip_data(m, name=name, label=f"{name}: {Path(str(m.source)).name}", up_axis=up,
                             contact_options=options.contacts,
                             meters_per_unit=None if other_rig and who == "a" else mpu, marks=marks))
    return out


def match_warp(match, first_a: int = 0, first_b: int = 0, method: str = "elastic-landmarks") -> dict:
    """A :class:`pipeline.match.pair.MatchResult`'s warp sampled at A's frames, in seconds of the clips' files."""
    fa = np.arange(match.n_frames_a, dtype=np.float64)
    fb = match.warp_frames(fa)
    dta, dtb = match.frame_time_a_s, match.frame_time_b_s
    pairs = [[(float(x) * (match.n_frames_a - 1) + first_a) * dta, (float(y) * (match.n_frames_b - 1) + first_b) * dtb]
             for x, y in zip(match.theta_a, match.theta_b, strict=True)]
    return {"method": method, "t_a": [round(float(x), 6) for x in (fa + first_a) * dta],
            "t_b": [round(float(y), 6) for y in (fb + first_b) * dtb], "pairs": pairs,
            "duration_a_s": (match.n_frames_a - 1 + first_a) * dta,
            "duration_b_s": (match.n_frames_b - 1 + first_b) * dtb}


def retime_scene(a: Motion, b: Motion, result, options: SceneOptions | None = None) -> dict:
    """A, B and B retimed onto A's timeline (``result``: :func:`pipeline.jobs.retime_blend.retime_job`'s output), with
    the warp.

    The result starts on the shared timeline where its first frame sits on A's (a free end or ``--start`` crops
    it); its targets are A's landmark times."""
    options = options or scene_options()
    rec = result.record
    clips = _pair_inputs(a, b, options, rec, result.meters_per_unit, _job_events(result))
    table = result.warp_table
    t0 = float(table["a_time_s"][0])
    ffa = (rec.get("first_frame") or {}).get("a", 0)
    lm = rec.get("landmarks") or {}
    targets = [(f + ffa) * a.frame_time_s - t0 for f in lm.get("a_frames") or ()]
    out = result.motion
    clips.append(clip_data(out, name="B on A", label="B retimed onto A", up_axis=options.up_axis,
                           contact_options=options.contacts,
                           meters_per_unit=result.meters_per_unit, role="result", t0_s=t0,
                           marks=_result_marks(out, options), targets_s=[t for t in targets if t >= -1e-9],
                           method="retime"))
    ffb = (rec.get("first_frame") or {}).get("b", 0)
    warp = {"method": retime_method(result.match, options.uses_landmarks),
            "t_a": table["a_time_s"], "t_b": table["b_time_s"],
            "pairs": [[(x + ffa) * a.frame_time_s, (y + ffb) * b.frame_time_s]
                      for x, y in zip(lm.get("a_frames") or (), lm.get("b_frames") or (), strict=False)],
            "duration_a_s": (a.n_frames - 1) * a.frame_time_s, "duration_b_s": (b.n_frames - 1) * b.frame_time_s}
    clips[2]["warp"] = 0
    return {"title": f"retime: {Path(str(b.source)).name} onto {Path(str(a.source)).name}", "kind": "retime",
            "clips": clips, "warps": [warp], "metrics": None, "current": None}


def loop_scene(clip: Motion, result, options: SceneOptions | None = None) -> dict:
    """The clip and its walk cycle played three times with its travel (``result``:
    :func:`pipeline.loop.loop_job`'s output), so the seams show as they will in use."""
    options = options or scene_options()
    up = options.up_axis
    rec = result.record
    t0 = float(rec["span"]["s"][0])
    cycles = result.repeated if result.repeated is not None else result.motion
    clips = [clip_data(clip, name="input", label=f"input: {Path(str(clip.source)).name}", up_axis=up,
                       contact_options=options.contacts,
                       meters_per_unit=result.meters_per_unit, marks=_marks(clip, options, options.mode)),
             clip_data(cycles, name="cycle x3", label="the cycle, played three times", up_axis=up,
                       contact_options=options.contacts,
                       meters_per_unit=result.meters_per_unit, role="result", t0_s=t0, method="loop")]
    return {"title": f"loop: {Path(str(clip.source)).name}", "kind": "view", "clips": clips, "warps": [],
            "metrics": None, "current": None}


def loop_page_bytes(clip: Motion, result, options: SceneOptions) -> bytes:
    """The page of a loop (:func:`loop_scene`) of ``clip`` as the job read it, as HTML bytes for the job's writes."""
    from pipeline.viz.player.page import page_html

    return page_html(loop_scene(clip, result, options)).encode("utf-8")


def beats_scene(b: Motion, result, options: SceneOptions | None = None) -> dict:
    """B and B retimed onto beats or a tempo (``result``: :func:`pipeline.jobs.beats.retime_to_times_job`'s
    output), on the music's timeline, the beats as the result's targets, with the warp."""
    options = options or scene_options()
    rec = result.record
    up = options.up_axis
    table = result.warp_table
    t0 = float(table["a_time_s"][0])
    steps = [f * b.frame_time_s for f in rec["steps_b_frames"]]
    clips = [clip_data(b, name="B", label=f"B: {Path(str(b.source)).name}", up_axis=up,
                       contact_options=options.contacts,
                       meters_per_unit=result.meters_per_unit, marks=_marks(b, options, options.mode)),
             clip_data(result.motion, name="B on the beats", label=f"B on {rec['timing']}", up_axis=up,
                       contact_options=options.contacts,
                       meters_per_unit=result.meters_per_unit, role="result", t0_s=t0,
                       marks=_result_marks(result.motion, options), targets_s=[t - t0 for t in rec["beats_s"]],
                       method="retime")]
    warp = {"method": rec["timing"], "t_a": table["a_time_s"], "t_b": table["b_time_s"],
            "pairs": [[t, s] for t, s in zip(rec["beats_s"], steps, strict=True)],
            "duration_a_s": float(table["a_time_s"][-1]), "duration_b_s": (b.n_frames - 1) * b.frame_time_s}
    clips[1]["warp"] = 0
    return {"title": f"retime: {Path(str(b.source)).name} onto {rec['timing']}", "kind": "retime",
            "clips": clips, "warps": [warp], "metrics": None, "current": None}


def beats_page_bytes(clip: Motion, result, options: SceneOptions) -> bytes:
    """The page of a retime onto beats (:func:`beats_scene`) of ``clip`` as the job read it, as HTML bytes for
    the job's writes."""
    from pipeline.viz.player.page import page_html

    return page_html(beats_scene(clip, result, options)).encode("utf-8")


def blend_scene(a: Motion, b: Motion, result, options: SceneOptions | None = None) -> dict:
    """A, B and their blend (``result``: :func:`pipeline.jobs.retime_blend.blend_job`'s output), with the warp when the
    method has one."""
    options = options or scene_options()
    rec = result.record
    clips = _pair_inputs(a, b, options, rec, result.meters_per_unit, _job_events(result))
    out = result.motion
    method, tau = rec.get("method"), rec.get("tau")
    targets = [f * out.frame_time_s for f in rec.get("landmarks_out_frames") or ()]
    clips.append(clip_data(out, name="blend", label=f"{method}, tau {tau:g}", up_axis=options.up_axis,
                           contact_options=options.contacts,
                           meters_per_unit=result.meters_per_unit, role="result", marks=_result_marks(out, options),
                           targets_s=targets, method=method, tau=tau))
    warps = []
    if result.match is not None:
        warps.append(match_warp(result.match, method=method))
        clips[2]["warp"] = 0
    return {"title": f"blend: {Path(str(a.source)).name} and {Path(str(b.source)).name} at tau {tau:g}",
            "kind": "blend", "clips": clips, "warps": warps, "metrics": None, "current": None}


def compare_scene(out_dir: str | Path, a: Motion, b: Motion, options: SceneOptions, *,
                  stems: Sequence[tuple[str, float, str]], matches: dict, rows: dict, input_rows: dict,
                  lm_record: dict, columns: Sequence[str], meters_per_unit: float | None = None,
                  results: dict | None = None) -> dict:
    """``compare``'s page: A and B (the clips the methods saw, a leading T-pose dropped), every result BVH
    ``out_dir/<stem>.bvh`` as written (``stems``: ``(method, tau, stem)``), the warps of the methods that have
    one, and the metrics table (``rows``: method -> tau -> figures; ``input_rows``: ``A``/``B`` -> figures).

    ``results`` maps a stem to the job's ``(motion as written, record)``
    (:attr:`pipeline.jobs.results.JobOutput.written`); a stem without one is read from its file and sidecar."""
    out_dir = Path(out_dir)
    clips = _pair_inputs(a, b, options, {"landmarks": lm_record, "first_frame": {"a": 0, "b": 0}}, meters_per_unit)
    warps: list[dict] = []
    warp_of: dict[str, int] = {}
    for method, m in matches.items():
        warp_of[method] = len(warps)
        warps.append(match_warp(m, method=method))
    table_rows = [{"method": name, "tau": t, "values": [vals.get(c) for c in columns], "clip": i}
                  for i, ((name, vals), t) in enumerate(zip(input_rows.items(), (0.0, 1.0), strict=False))]
    current = None
    for method, tau, stem in stems:
        path = out_dir / f"{stem}.bvh"
        m, meta = (results or {}).get(stem) or (read_bvh(path), _sidecar(path) or {})
        targets = [f * m.frame_time_s for f in meta.get("landmarks_out_frames") or ()]
        clip = clip_data(m, name=f"{method} {tau:g}", label=f"{method}, tau {tau:g}", up_axis=options.up_axis,
                         contact_options=options.contacts,
                         meters_per_unit=meters_per_unit, role="result", marks=_result_marks(m, options),
                         targets_s=targets, method=method, tau=tau)
        if method in warp_of:
            clip["warp"] = warp_of[method]
        idx = len(clips)
        clips.append(clip)
        vals = rows.get(method, {}).get(tau, {})
        table_rows.append({"method": method, "tau": tau, "values": [vals.get(c) for c in columns], "clip": idx})
        if current is None or (method == "elastic-landmarks" and abs(tau - 0.5) < 1e-9):
            current = idx
    return {"title": f"compare: {Path(str(a.source)).name} and {Path(str(b.source)).name}", "kind": "compare",
            "clips": clips, "warps": warps, "current": current,
            "metrics": {"columns": list(columns), "rows": table_rows}}


def _job_events(result):
    """The job's events of its two whole clips (:class:`pipeline.jobs.results.PairLandmarks`), or None."""
    lms = getattr(result, "landmarks", None)
    return lms.events if lms is not None else None


def pair_page_bytes(kind: str, result, options: SceneOptions) -> bytes:
    """The page of a ``retime`` or ``blend`` job (``kind``): the two clips as the job read them
    (:attr:`pipeline.jobs.results.JobOutput.clips`: not read again) with the events it found, and its ``result``,
    as HTML bytes for the job's all-or-nothing writes (:func:`pipeline.jobs.retime_blend.write_outputs`)."""
    from pipeline.viz.player.page import page_html

    scene_of = {"retime": retime_scene, "blend": blend_scene}[kind]
    a, b = result.clips
    return page_html(scene_of(a, b, result, options)).encode("utf-8")


def write_compare_page(out_dir: str | Path, a: Motion, b: Motion, options: SceneOptions, *, inputs=(), **scene
                       ) -> Path:
    """Write ``compare``'s ``out_dir/index.html`` (:func:`compare_scene` with ``scene``'s keywords), atomically,
    after the result BVHs are written (it reads those whose job results ``results`` does not hold)."""
    from pipeline.viz.player.page import write_page

    return write_page(Path(out_dir) / "index.html", compare_scene(out_dir, a, b, options, **scene), inputs)
