"""``elastic-mocap compare``: the paper's four methods at tau in {0.25, 0.5, 0.75} (or the methods and weights
chosen, :func:`check_choice`), with metrics and figures.

For each method and tau it writes ``<method>_tau<tau>.bvh``, its ``.bvh.json`` sidecar and ``.usda``; then
``metrics.json`` (docs/design.md section 6 metrics of every output against the inputs, plus the tau = 0 and tau = 1
checks), ``table.txt`` (the printed table) and figures in the spirit of the paper's Figs. 6.8-6.11: the warps
with the landmarks, stick-figure strips and foot trajectories per method (at the chosen tau nearest 0.5), and a
comparison grid of the metrics with the inputs' own values; and ``index.html``, the player page
(:mod:`pipeline.viz.player`) of A, B and every result with the metrics table.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from pipeline.blend.curves import METHODS
from pipeline.blend.retime import retime
from pipeline.body.kinematics import forward_kinematics, skeleton_height
from pipeline.body.motion import Motion
from pipeline.body.semantics import LandmarkError, locomotion_joint
from pipeline.config import Config
from pipeline.errors import InputError
from pipeline.io.atomic import write_files_atomic
from pipeline.io.load import loaded
from pipeline.io.outputs import output_checks
from pipeline.io.safe_paths import check_outputs
from pipeline.jobs.options import StageOptions, clip_events, stage_options
from pipeline.jobs.pair import Progress, check_pair, prepare_pair, span_cut
from pipeline.jobs.retime_blend import blend_job, output_plan
from pipeline.metrics.clip import compare_metrics

TAUS = (0.25, 0.5, 0.75)
#: The figures :func:`compare_job` writes into its folder (``warp.png`` only when an elastic warp ran: that of
#: elastic-landmarks, else of elastic-reparam).
FIGURE_NAMES = ("warp.png", "stick_strips.png", "feet.png", "metrics.png")
#: ``sliding_m_s`` and ``sliding_ratio`` (to the worse input): where a viewer expects a planted foot
#: (pipeline.metrics.sliding, issue 25); ``detected_sliding_m_s``: on the clip's own detected contacts.
TABLE_METRICS = ("foot_sliding_m_s", "steps", "sub_threshold_steps", "hop_frames", "lean_excess_deg", "drift_max_deg",
                 "sliding_m_s", "sliding_ratio", "detected_sliding_m_s", "planted_height_cm", "penetration_cm",
                 "max_ang_speed_deg_s", "jerk_ratio")
#: The inputs' rows of the table (the same per-clip measures; blend-relative ones, lean excess and drift, n/a).
INPUT_ROWS = {"A": "a", "B": "b"}


def tau_label(tau: float) -> str:
    return f"{tau:g}"


def _events(motion: Motion, options: StageOptions) -> list[float] | None:
    """The gated knee crossings of ``motion`` with the job's options (``None`` where it has none)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return [float(x) for x in clip_events(motion, options).knees.events_frame]
    except LandmarkError:
        return None


def _local_positions(m: Motion) -> np.ndarray:
    """Joint positions relative to the locomotion joint (a static dummy root would not move with the figure), so
    that checks ignore where a clip is placed in the world."""
    p = forward_kinematics(m).positions
    j = max(locomotion_joint(m), 0)
    return p - p[:, j : j + 1]


def _check(out: Motion, ref: Motion) -> float | None:
    """Max joint-position difference (fraction of the skeleton height) of two clips of equal frame count."""
    if out.n_frames != ref.n_frames:
        return None
    return float(np.max(np.abs(_local_positions(out) - _local_positions(ref))) / skeleton_height(ref))


def flat_metrics(m: dict, who: str = "out") -> dict[str, float | None]:
    """The headline figures of :func:`pipeline.metrics.clip.compare_metrics` for the table and the grid: of the blend
    (``who="out"``) or of an input (``"a"``, ``"b"``, measured the same way; lean excess and drift are the
    blend's, against its inputs, so n/a for them)."""
    clip = m[who]
    steps = clip.get("steps") or {}
    drift = m.get("drift") or {}
    cq = (m.get("contacts") or {}).get(who) or {}
    own = who == "out"
    sl = m.get("sliding") or {}
    viewer = sl.get("output_m_s") if own else ((sl.get("inputs") or [{}, {}])[0 if who == "a" else 1] or {}).get("m_s")
    return {
        "foot_sliding_m_s": clip.get("foot_sliding_m_s"),
        "steps": steps.get("count"),
        "sub_threshold_steps": len(steps.get("sub_threshold_events") or []) if steps else None,
        "hop_frames": (clip.get("hop") or {}).get("frames"),
        "lean_excess_deg": (m.get("lean") or {}).get("excess_deg") if own else None,
        "drift_max_deg": drift.get("max_abs_deg") if own and isinstance(drift, dict) else None,
        "sliding_m_s": viewer,
        "sliding_ratio": sl.get("ratio") if own else None,
        "detected_sliding_m_s": cq.get("foot_sliding_m_s"),
        "planted_height_cm": cq.get("planted_height_cm"),
        "penetration_cm": cq.get("penetration_cm"),
        "max_ang_speed_deg_s": cq.get("max_angular_speed_deg_s"),
        # the joints' median jerk against the jerkier input's at the blend's tempo (pipeline.metrics.smoothness)
        "jerk_ratio": (m.get("motion_quality") or {}).get("jerk_ratio") if own else None,
    }


def format_table(rows: dict[str, dict[float, dict[str, float | None]]],
                 inputs: dict[str, dict[str, float | None]] | None = None) -> str:
    """The table: one row per method and tau, after the inputs' rows (``inputs``: ``{"A": figures, "B": ...}``,
    shown with tau 0 and 1)."""
    head = f"{'method':<18} {'tau':>5} " + " ".join(f"{k:>19}" for k in TABLE_METRICS)
    lines = [head, "-" * len(head)]
    every = {name: {tau: vals} for (name, vals), tau in zip((inputs or {}).items(), (0.0, 1.0), strict=False)}
    every.update(rows)
    for method, per_tau in every.items():
        for tau, vals in per_tau.items():
            cells = []
            for k in TABLE_METRICS:
                v = vals.get(k)
                cells.append(f"{'n/a':>19}" if v is None else f"{v:>19.4g}")
            lines.append(f"{method:<18} {tau_label(tau):>5} " + " ".join(cells))
    return "\n".join(lines)


def compare_outputs(out_dir: str | Path, taus: tuple[float, ...] = TAUS, methods: tuple[str, ...] = METHODS,
                    figures: bool = True) -> list[tuple[Path, tuple[str, ...] | None, str]]:
    """Every file :func:`compare_job` would write into ``out_dir``, as :func:`check_outputs` takes them."""
    out_dir = Path(out_dir)
    outs = []
    for method in methods:
        for tau in taus:
            stem = f"{method}_tau{tau_label(tau)}"
            outs += output_checks(out_dir / f"{stem}.bvh", usd_path=out_dir / f"{stem}.usda")
    outs += [(out_dir / "table.txt", None, "the table"), (out_dir / "metrics.json", None, "the metrics")]
    if figures:
        outs += [(out_dir / n, None, "the figure") for n in FIGURE_NAMES]
    outs.append((out_dir / "index.html", (".html",), "the page"))
    return outs


#: The paper's landmarks (its K = 3 knee crossings): compare reproduces the paper's comparison unless the config
#: chooses a selection itself (the retime and blend default, ``matched``, pairs every event instead).
PAPER_SELECT = "first:3"


def paper_config(cfg: Config) -> Config:
    """``cfg`` with ``landmarks.select: first:3`` where the config leaves the selection at its default."""
    if "select" in cfg.landmarks.model_fields_set:
        return cfg
    return cfg.model_copy(update={"landmarks": cfg.landmarks.model_copy(update={"select": PAPER_SELECT})})


def check_choice(taus: tuple[float, ...], methods: tuple[str, ...]) -> None:
    """Raise ValueError unless ``taus`` are distinct weights in [0, 1] and ``methods`` distinct known methods (at
    least one of each)."""
    if not taus:
        raise InputError("compare: give at least one tau")
    if not methods:
        raise InputError("compare: give at least one method")
    for tau in taus:
        if not (0.0 <= float(tau) <= 1.0):
            raise InputError(f"compare: tau must lie in [0, 1], got {tau:g}")
    if len({float(t) for t in taus}) != len(taus):
        raise InputError(f"compare: a tau is given twice ({', '.join(tau_label(t) for t in taus)})")
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise InputError(f"compare: unknown method {unknown[0]!r} (known: {', '.join(METHODS)})")
    if len(set(methods)) != len(methods):
        raise InputError(f"compare: a method is given twice ({', '.join(methods)})")


def compare_steps(taus: tuple[float, ...] = TAUS, methods: tuple[str, ...] = METHODS, figures: bool = True) -> int:
    """How many steps :func:`compare_job` reports to its ``step`` callback: the pair's preparation, one blend per
    method and tau (the tau = 0 and 1 checks included), and the figures."""
    return 1 + len(methods) * len(_blend_taus(taus)) + int(figures)


def _blend_taus(taus: tuple[float, ...]) -> tuple[float, ...]:
    """The weights each method is blended at: 0 (the check that it gives A), the chosen ones, 1 (gives B)."""
    return tuple(dict.fromkeys((0.0, *(float(t) for t in taus), 1.0)))


def middle_tau(taus: tuple[float, ...]) -> float:
    """The chosen weight nearest 0.5 (the stick-figure strip shows the methods there)."""
    return min((float(t) for t in taus), key=lambda t: (abs(t - 0.5), t))


def compare_job(clip_a, clip_b, out_dir: str | Path, cfg: Config | None = None, *,
                progress: Progress | None = None, taus: tuple[float, ...] = TAUS,
                methods: tuple[str, ...] = METHODS, figures: bool = True, inputs=(),
                step: Progress | None = None) -> list[Path]:
    """Run the methods at each tau on one pair and write outputs, metrics and figures into ``out_dir``.

    The landmarks are the paper's (:func:`paper_config`: the first three knee crossings) unless ``cfg`` sets
    ``landmarks.select``. ``taus`` (distinct, in [0, 1]) and ``methods`` (distinct names of
    :data:`pipeline.blend.curves.METHODS`) choose what runs (:func:`check_choice`); every method is also run at
    tau = 0 and 1 as checks. ``progress`` gets the messages, ``step`` the label of each finished step
    (:func:`compare_steps` of them; for a progress bar).

    Before any work, every file it would write is checked (:func:`check_outputs`: none is a clip or one of
    ``inputs``, e.g. the config, and each can be written). The BVH, sidecar, USD, table and metrics files are
    written together, all-or-nothing (:func:`write_files_atomic`); the figures (made from them) follow.
    """
    taus, methods = tuple(float(t) for t in taus), tuple(methods)
    check_choice(taus, methods)
    cfg = paper_config(cfg or Config())
    say = progress or (lambda _msg: None)
    done = step or (lambda _label: None)
    out_dir = Path(out_dir)
    clip_paths = [c.source if isinstance(c, Motion) else c for c in (clip_a, clip_b)]
    check_outputs(compare_outputs(out_dir, taus, methods, figures), [*clip_paths, *inputs])
    a, b = loaded(clip_a, cfg), loaded(clip_b, cfg)
    check_pair(a.motion, b.motion, a.up_axis)
    options = stage_options(cfg)
    pair = prepare_pair(a, b, cfg, say, options)
    done("pair prepared")
    # Every blend of the pair shares one cut to the matched span (match.ends: free), computed here once.
    span = span_cut(pair, cfg.match) if cfg.match.ends == "free" and pair.la.size else None
    got = _blend_all(a, b, cfg, pair, span, options, methods, taus, out_dir, say, done)
    a_t, b_t, mpu = pair.a_trimmed, pair.b_trimmed, cfg.export.meters_per_unit
    table = format_table(got.rows, got.input_rows)
    plan = [*got.plan, (out_dir / "table.txt", (table + "\n").encode()),
            (out_dir / "metrics.json",
             (json.dumps(got.metrics, indent=1, sort_keys=True, default=_json) + "\n").encode())]
    written = write_files_atomic(plan)
    if figures:
        say("figures")
        written += _figures(out_dir, a_t, b_t, got.mid, got.matches, got.rows, options.up_axis, got.input_rows,
                            middle_tau(taus))
        done("figures")
    from pipeline.viz.player.scenes import scene_options, write_compare_page

    written.append(write_compare_page(
        out_dir, a_t, b_t, scene_options(cfg, options.landmarks, options.events, options.contacts),
        inputs=[*clip_paths, *inputs],
        matches=got.matches, rows=got.rows, input_rows=got.input_rows,
        stems=[(m, t, f"{m}_tau{tau_label(t)}") for m in methods for t in taus], results=got.results,
        lm_record=pair.record, columns=TABLE_METRICS, meters_per_unit=mpu))
    return written


@dataclass
class _Blends:
    """What ``compare`` gathers over its blends: the warps by method, the files to write (``plan``), the metrics
    (``metrics.json``), the table's rows (``rows``: method -> tau -> figures; ``input_rows``: A and B), the
    results at the middle tau (the figures) and each result as written with its record (the page)."""

    metrics: dict
    matches: dict = field(default_factory=dict)
    plan: list[tuple[Path, bytes]] = field(default_factory=list)
    rows: dict[str, dict[float, dict]] = field(default_factory=dict)
    input_rows: dict[str, dict] = field(default_factory=dict)
    mid: dict[str, Motion] = field(default_factory=dict)
    results: dict[str, tuple[Motion, dict]] = field(default_factory=dict)

    def add(self, method: str, tau: float, metrics: dict) -> None:
        """One chosen result's metrics: in ``metrics.json`` and the table (the inputs' rows from the first)."""
        self.metrics["methods"][method][tau_label(tau)] = metrics
        self.rows[method][tau] = flat_metrics(metrics)
        if not self.input_rows:
            self.input_rows = {row: flat_metrics(metrics, who) for row, who in INPUT_ROWS.items()}
            self.metrics["inputs"] = {row: {"clip": metrics[who], "contacts": metrics["contacts"][who]}
                                      for row, who in INPUT_ROWS.items()}


def _blend_all(a, b, cfg: Config, pair, span, options: StageOptions, methods: tuple[str, ...],
               taus: tuple[float, ...], out_dir: Path, say: Progress, done: Progress) -> _Blends:
    """Every method at every tau (and at the checks' 0 and 1) on the prepared ``pair``, with each chosen
    result's files and metrics (:class:`_Blends`)."""
    a_t, b_t, mpu = pair.a_trimmed, pair.b_trimmed, cfg.export.meters_per_unit
    # the metrics' steps: on the clips the methods saw
    lm_opts = replace(options, landmarks=replace(options.landmarks, tpose="keep"))
    ev_a, ev_b = _events(a_t, lm_opts), _events(b_t, lm_opts)
    got = _Blends({"landmarks": pair.record, "methods": {}, "checks": {}})
    for method in methods:
        got.rows[method] = {}
        got.metrics["methods"][method] = {}
        for tau in _blend_taus(taus):
            say(f"{method} tau={tau_label(tau)}")
            check, chosen = tau in (0.0, 1.0), tau in taus
            res = blend_job(a, b, cfg, tau=tau, method=method, usd=chosen, pair=pair, matches=got.matches,
                            span=span)
            done(f"{method} tau={tau_label(tau)}")
            if check:
                got.metrics["checks"].setdefault(method, {})[tau_label(tau)] = _end_check(res.motion, a_t, b_t, tau)
            if not chosen:
                continue
            stem = f"{method}_tau{tau_label(tau)}"
            got.plan += output_plan(res, out_dir / f"{stem}.bvh", usd_path=out_dir / f"{stem}.usda")
            # The page shows each result as its file holds it, named by its path (as reading it back would).
            assert res.written is not None  # a job's output is always written
            got.results[stem] = replace(res.written, source=str(out_dir / f"{stem}.bvh")), res.record
            got.add(method, tau, _result_metrics(res, a_t, b_t, tau, mpu, lm_opts, (ev_a, ev_b), options.up_axis))
            if tau == middle_tau(taus):
                got.mid[method] = res.motion
    return got


def _end_check(out: Motion, a: Motion, b: Motion, tau: float) -> dict:
    """The tau = 0 and 1 checks: tau = 0 must give A; tau = 1 must give B (at A's frame rate, on A's skeleton)."""
    ref = a if tau == 0.0 else retime(b, np.linspace(0, b.n_frames - 1, out.n_frames), a.frame_time_s)
    return {"frames": out.n_frames, "max_joint_deviation_of_height": _check(out, ref)}


def _result_metrics(res, a: Motion, b: Motion, tau: float, mpu: float | None, lm_opts: StageOptions,
                    events: tuple, up_axis: str) -> dict:
    """One result's metrics against the inputs (:func:`pipeline.metrics.clip.compare_metrics`; the steps on
    each clip's own gated knee crossings), with the blend job's motion quality and sliding (measured where a
    viewer expects a planted foot: the job has the warps)."""
    m = res.match
    metrics = compare_metrics(
        res.motion, a, b, tau, meters_per_unit=mpu,
        events={"out": _events(res.motion, lm_opts), "a": events[0], "b": events[1]},
        phi=m.phi if m is not None else None,
        theta0=m.theta_a if m is not None else (), theta1=m.theta_b if m is not None else (),
        up_axis=up_axis,
    )
    metrics["motion_quality"] = res.record["motion_quality"]
    metrics["sliding"] = res.record.get("sliding")
    return metrics


def _json(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(type(x).__name__)


def _figures(out_dir: Path, a: Motion, b: Motion, mid: dict[str, Motion], matches: dict, rows: dict,
             up: str, input_rows: dict, tau_mid: float) -> list[Path]:
    from pipeline import viz

    paths = []
    # The warp of the landmark method, else of the landmark-free elastic warp (linear and elastic have none).
    shown = next((k for k in ("elastic-landmarks", "elastic-reparam") if k in matches), None)
    if shown is not None:
        lm = matches[shown]
        others = {k: (v.grid, v.phi) for k, v in matches.items() if k != shown}
        paths.append(viz.plot_warp(
            out_dir / "warp.png", lm.grid, lm.phi, lm.theta_a, lm.theta_b, n_frames_a=lm.n_frames_a,
            n_frames_b=lm.n_frames_b, frame_time_a_s=lm.frame_time_a_s, frame_time_b_s=lm.frame_time_b_s,
            method=shown, title=f"warp of {shown}: B's time shown at A's time", other_warps=others,
        ))
    t = tau_label(tau_mid)
    motions = {"A": a, **{f"{k} (tau {t})": v for k, v in mid.items()}, "B": b}
    which = "the four methods" if len(mid) == 4 else ", ".join(mid)
    paths.append(viz.plot_stick_strip(out_dir / "stick_strips.png", motions, up_axis=up,
                                      title=f"stick figures: A, {which} at tau = {t}, B"))
    paths.append(viz.plot_foot_trajectories(out_dir / "feet.png", motions, up_axis=up,
                                            title="foot trajectories"))
    paths.append(viz.plot_comparison_grid(out_dir / "metrics.png", rows, list(TABLE_METRICS),
                                          title="metrics per method and tau, beside the inputs A and B",
                                          inputs=input_rows))
    return paths
