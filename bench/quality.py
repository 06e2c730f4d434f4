"""Quality benchmark on real Bandai-Namco pairs (docs/design.md section 7, "Real pairs"), printed as tables in one run.

    python bench/quality.py            all five pairs, four methods, the landmark-weight sweep, unroll variants
    python bench/quality.py --quick    one pair, fewer settings (used by the test suite)
    python bench/quality.py --spans partial    only the given spans (whole, cropped, partial; see "Spans")
    python bench/quality.py --events-only      only the whole-clip events section

The last section (:func:`whole_clip_events`, issue #16) matches whole clips with every event (``select:
matched``): residual per event kind for uniform, DTW and the configurations of :data:`EVENT_CONFIGS` (the paper's
first:3, fixed and free ends, ``match.turn_weight`` 0 / 0.5 / 1 / 2, ``match.space: positions``, the knee
signal), on the Bandai whole takes and the generator's obstacle, turn, turn-on-the-spot and jump pairs
(:data:`SYNTH_PAIRS`), pooled per set; events matched and unmatched; and the added cost of events and
correspondence as a share of a retime.

Pairs (clip B retimed onto reference A, same dataset): B = ``walk_normal_001`` onto A = dataset-1 ``walk_tired_001``,
``walk_old_001``; dataset-2 ``walk_elderly_001``, ``walk_exhausted_001``, ``walk_youthful_001``.

Measure. Knee crossings of A and B are detected by :mod:`pipeline.landmarks` and expressed in curve frames as
:func:`pipeline.jobs.retime_blend.pair_landmarks` does (select ``common-prefix``: the first min(nA, nB) of each). The
first K = 3
drive the elastic-landmarks match; crossings 4 onwards are **held out**. A warp phi maps A's time to B's; a held-out
B crossing theta_b_i shows in the retimed output at A-time phi^{-1}(theta_b_i), and its error is
phi^{-1}(theta_b_i) - theta_a_i in milliseconds of A's timeline. Methods: ``uniform`` (phi = id in normalised
time), ``dtw`` (:func:`pipeline.match.dtw.dtw_warp` on joint-angle velocities of the same curves), ``elastic-reparam``
(:func:`pipeline.match.pair.match_curves` with ``use_landmarks=False``) and ``elastic-landmarks`` (K = 3). The
target (docs/design.md section 7) compares elastic-landmarks with the two baselines, ``uniform`` and ``dtw``;
elastic-reparam is printed beside them for information (is it the landmarks or the elastic data term that places
the crossings?).

Spans. ``whole``: the clips as they are (phi is pinned at both ends although A and B may hold different numbers of
gait cycles, so every method can be a whole cycle off). ``cropped``: both cut to the common crossings plus the same
margin *in gait phase* on both sides (:func:`crop_to_common_cycles`). ``partial``: the batch's ``--partial`` cut
(:func:`pipeline.batch.worker.crop_spans`): both keep their start and end after their last common crossing plus a common
tail. Both crops place the cut with the last common crossing, a held-out one; for ``cropped`` this hands the
uniform stretch both ends of the held-out span at the same phase (it becomes linear interpolation between crossing
1 and crossing n), for ``partial`` only the end.

Licence: Bandai-Namco motion may not be redistributed; nothing derived from it is written by this script (all in
memory).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO / ".numba_cache"))
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from pipeline.batch.worker import crop_spans  # noqa: E402
from pipeline.config import Config, load_config  # noqa: E402
from pipeline.elastic.curves import invert_warp  # noqa: E402
from pipeline.io.load import load_clip  # noqa: E402
from pipeline.jobs.options import unroll_options  # noqa: E402
from pipeline.jobs.pair import landmark_stage  # noqa: E402
from pipeline.landmarks import LandmarkWarning  # noqa: E402
from pipeline.match.dtw import dtw_warp  # noqa: E402
from pipeline.match.pair import match_curves  # noqa: E402
from pipeline.unroll.diagnostics import joint_energy_shares  # noqa: E402
from pipeline.unroll.pair_lift import unroll_pair  # noqa: E402

DATA = REPO.parent / "shared" / "data" / "bvh" / "bandai-namco"
#: (dataset, reference A style); clip B is always that dataset's walk_normal_001.
PAIRS = (
    ("dataset-1", "tired"), ("dataset-1", "old"),
    ("dataset-2", "elderly"), ("dataset-2", "exhausted"), ("dataset-2", "youthful"),
)
K = 3
METHODS = ("uniform", "dtw", "elastic-reparam", "elastic-landmarks")
#: What elastic-landmarks must beat (docs/design.md section 7): a uniform stretch and DTW on joint-angle velocities.
BASELINES = ("uniform", "dtw")
SWEEP = (1e3, 1e4, 1e5, 1e6, 1e7)
#: The knee-signal weight of the variant that uses it (matching curves are radians; the signal is in leg lengths).
KNEE_SIGNAL_WEIGHT = 30.0
#: Unroll variants tried when elastic-landmarks is not closest everywhere (Bandai's Spine sits near gimbal lock).
VARIANTS = (
    ("euler/body (default)", {}),
    ("expmap/body", {"unroll": {"rotation": "expmap"}}),
    ("euler/lower_body", {"unroll": {"channels": "lower_body"}}),
    ("expmap/lower_body", {"unroll": {"rotation": "expmap", "channels": "lower_body"}}),
    # Knee crossings are where the two hips' flexions pass each other: weighting the hip joints (UpperLeg_*) makes
    # the data term follow what defines the landmark; `all` keeps the hands and toes, which carry step timing too.
    ("euler/all, UpperLeg x5", {"unroll": {"channels": "all", "weights": {"UpperLeg_L": 5.0, "UpperLeg_R": 5.0}}}),
    # The knee signal itself as one more matched channel (match.knee_signal_weight,
    # pipeline.jobs.pair.with_knee_signal):
    # the data term then aligns the quantity whose zeros are the crossings, also where a shuffling step crosses the
    # knees frames away from where the joint angles put it (dataset-1 'old', 4th crossing).
    ("euler/body + knee signal x30", {"match": {"knee_signal_weight": KNEE_SIGNAL_WEIGHT}}),
)
#: Knee-signal weights of the sweep printed for the first pair of each span (0 = off).
KNEE_SWEEP = (0.0, 3.0, 10.0, 30.0, 100.0)
#: See the module docstring ("Spans"); the cuts use the last common crossing, the same for every method.
SPANS = ("whole", "cropped", "partial")


@dataclass
class PairData:
    """One pair prepared once per unroll variant: curves and all common landmarks (curve frames)."""

    name: str
    values_a: np.ndarray
    values_b: np.ndarray
    frame_time_a_s: float
    frame_time_b_s: float
    la: np.ndarray  # all common crossings of A, curve frames
    lb: np.ndarray
    found: tuple[int, int]
    shares: dict

    @property
    def n_a(self) -> int:
        return self.values_a.shape[0]

    @property
    def n_b(self) -> int:
        return self.values_b.shape[0]


def pair_paths(dataset: str, style: str) -> tuple[Path, Path]:
    """(reference A, clip B) of one pair."""
    return DATA / f"{dataset}_walk_{style}_001.bvh", DATA / f"{dataset}_walk_normal_001.bvh"


def prepare(dataset: str, style: str, cfg: Config, clips: dict) -> PairData:
    path_a, path_b = pair_paths(dataset, style)
    for path in (path_a, path_b):
        if path not in clips:  # parse each file once (setdefault would parse it on every call)
            clips[path] = load_clip(path, cfg)
    a, b = clips[path_a], clips[path_b]
    ca, cb = unroll_pair(a, b, unroll_options(cfg))
    c2 = cfg.model_copy(update={"landmarks": cfg.landmarks.model_copy(update={"select": "common-prefix"})})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LandmarkWarning)
        s = landmark_stage(a, b, ca, cb, c2)
        ca, cb, la, lb, rec = s.curve_a, s.curve_b, s.frames_a, s.frames_b, s.record
    return PairData(f"{dataset} normal->{style}", ca.matching_values, cb.matching_values, ca.frame_time_s,
                    cb.frame_time_s, la, lb, tuple(rec["found"]), joint_energy_shares(ca))


def _cut(p: PairData, sa: int, ea: int, sb: int, eb: int) -> PairData:
    """Frames sa..ea of A and sb..eb of B (inclusive), landmarks shifted into the cut frames."""
    return PairData(p.name, p.values_a[sa:ea + 1], p.values_b[sb:eb + 1], p.frame_time_a_s, p.frame_time_b_s,
                    p.la - sa, p.lb - sb, p.found, p.shares)


def crop_to_common_cycles(p: PairData) -> PairData:
    """Both clips cut to the same gait content: from the first to the last common crossing plus the same margin in
    gait phase on either side, half a cycle of A where both clips have that much (else what both have), so that
    phi's pinned ends join the same phases and neither clip keeps cycles the other lacks.

    The margin in B is the margin in A divided by the pair's rate r = (la_n - la_1) dt_a / ((lb_n - lb_1) dt_b)
    (seconds of A per second of B). Cutting each clip to half of its own cycle independently, clipped to the clip
    (an earlier version), left the ends at different phases whenever one clip lacked the room (A 'tired' starts
    0.27 cycles before its first crossing, B 0.52; B ends 0.14 cycles after its 8th crossing in dataset-2): the
    uniform stretch was then up to 0.4 s off and the elastic warps had to absorb the mismatch at the ends.
    """
    dt_a, dt_b = p.frame_time_a_s, p.frame_time_b_s
    rate = ((p.la[-1] - p.la[0]) * dt_a) / ((p.lb[-1] - p.lb[0]) * dt_b)
    half_s = 0.5 * float(np.median(np.diff(p.la))) * dt_a
    head_s = min(half_s, p.la[0] * dt_a, p.lb[0] * dt_b * rate)
    tail_s = min(half_s, (p.n_a - 1 - p.la[-1]) * dt_a, (p.n_b - 1 - p.lb[-1]) * dt_b * rate)

    def span(first: float, last: float, dt: float, scale: float, n: int) -> tuple[int, int]:
        lo = int(round(first - head_s / (scale * dt)))
        hi = int(round(last + tail_s / (scale * dt)))
        return max(lo, 0), min(hi, n - 1)

    sa, ea = span(p.la[0], p.la[-1], dt_a, 1.0, p.n_a)
    sb, eb = span(p.lb[0], p.lb[-1], dt_b, rate, p.n_b)
    return _cut(p, sa, ea, sb, eb)


def crop_partial(p: PairData) -> PairData:
    """The batch's ``--partial`` cut (:func:`pipeline.batch.worker.crop_spans`, docs/design.md section 6
    "Batch"): both clips keep their start and end after their last common crossing plus a common tail (in
    reference time)."""
    (sa, ea), (sb, eb) = crop_spans(p.la, p.lb, p.n_a, p.n_b, p.frame_time_a_s, p.frame_time_b_s, "partial")
    return _cut(p, sa, ea, sb, eb)


CROPS = {"whole": lambda p: p, "cropped": crop_to_common_cycles, "partial": crop_partial}


def inverse_uniform(p: PairData, frames_b: np.ndarray) -> np.ndarray:
    """phi = id in normalised time: B frame f shows at A frame f (n_a - 1)/(n_b - 1)."""
    return frames_b * (p.n_a - 1) / (p.n_b - 1)


def inverse_match(p: PairData, m) -> callable:
    def inv(frames_b: np.ndarray) -> np.ndarray:
        return invert_warp(m.grid, m.phi, frames_b / (p.n_b - 1)) * (p.n_a - 1)

    return inv


def elastic(p: PairData, cfg: Config, use_landmarks: bool, weight: float | None = None):
    # The weight sweep is about the landmark energy's optimum: the smooth warp would pass through the landmarks
    # whatever the weight (issue #23).
    mc = cfg.match if weight is None else cfg.match.model_copy(update={"landmark_weight": weight, "smoothing": "off"})
    return match_curves(p.values_a, p.values_b, p.la[:K], p.lb[:K], mc, frame_time_a_s=p.frame_time_a_s,
                        frame_time_b_s=p.frame_time_b_s, use_landmarks=use_landmarks)


def held_out_errors_ms(p: PairData, inverse) -> np.ndarray:
    """phi^{-1}(theta_b_i) - theta_a_i for the held-out crossings i >= K, ms of A's timeline."""
    return (inverse(p.lb[K:]) - p.la[K:]) * p.frame_time_a_s * 1000.0


def evaluate(p: PairData, cfg: Config) -> dict[str, dict]:
    """Errors and timings of the four methods on one pair."""
    out = {}
    t = time.perf_counter()
    out["uniform"] = {"err": held_out_errors_ms(p, lambda fb: inverse_uniform(p, fb)), "s": time.perf_counter() - t}
    t = time.perf_counter()
    d = dtw_warp(p.values_a, p.values_b, p.frame_time_a_s, p.frame_time_b_s)
    out["dtw"] = {"err": held_out_errors_ms(p, d.inverse), "s": time.perf_counter() - t}
    for name, use in (("elastic-reparam", False), ("elastic-landmarks", True)):
        t = time.perf_counter()
        m = elastic(p, cfg, use)
        out[name] = {"err": held_out_errors_ms(p, inverse_match(p, m)), "s": time.perf_counter() - t, "match": m}
    return out


def fmt_row(cells, widths) -> str:
    pairs = enumerate(zip(cells, widths, strict=True))
    return "  ".join(str(c).rjust(w) if i else str(c).ljust(w) for i, (c, w) in pairs)


def print_method_table(rows: list[tuple[PairData, dict]], title: str) -> dict[str, tuple[bool, float, float]]:
    """Mean and max |error| per pair and method; returns pair -> (elastic-landmarks closer than both baselines by
    mean |error|, its mean |error| in ms, half of A's median crossing interval in ms); "vs ER" says whether it also
    beats elastic-reparam (information only)."""
    print(f"\n{title}")
    print("held-out knee crossings (4th onwards of the common count), |phi^-1(theta_b) - theta_a| in ms of A's "
          "timeline: mean / max")
    widths = [30, 7, 17, 17, 17, 17, 9, 8, 6]
    print(fmt_row(["pair (B onto A)", "held", *METHODS, "EL best", "EL/base", "vs ER"], widths))
    verdict = {}
    for p, res in rows:
        means = {k: float(np.mean(np.abs(res[k]["err"]))) for k in METHODS}
        maxes = {k: float(np.max(np.abs(res[k]["err"]))) for k in METHODS}
        others = min(means[k] for k in BASELINES)
        best = means["elastic-landmarks"] < others
        half_cycle_ms = 0.5 * float(np.median(np.diff(p.la))) * p.frame_time_a_s * 1000.0
        verdict[p.name] = (best, means["elastic-landmarks"], half_cycle_ms)
        ratio = means["elastic-landmarks"] / others if others > 0 else float("inf")
        cells = [p.name, str(p.la.size - K)] + [f"{means[k]:7.1f} / {maxes[k]:6.1f}" for k in METHODS]
        vs_er = "<" if means["elastic-landmarks"] < means["elastic-reparam"] else ">="
        print(fmt_row(cells + ["yes" if best else "NO", f"{ratio:.2f}x", vs_er], widths))
    n_ok = sum(v[0] for v in verdict.values())
    print(f"elastic-landmarks closer than uniform and dtw (mean |error|) on {n_ok}/{len(verdict)} pairs; "
          f"EL/base = its mean over the better baseline's; vs ER: below (<) elastic-reparam's mean or not")
    return verdict


def print_details(rows: list[tuple[PairData, dict]]) -> None:
    print("\nper-pair detail: crossings found (A, B), common count, frames, signed held-out errors (ms) of "
          "elastic-landmarks, its residuals at the K used landmarks (B frames) and match time")
    for p, res in rows:
        m = res["elastic-landmarks"]["match"]
        print(f"  {p.name:30s} found A={p.found[0]} B={p.found[1]} common={p.la.size} frames A={p.n_a} B={p.n_b}"
              f" | EL err {np.array2string(res['elastic-landmarks']['err'], precision=0, separator=' ')}"
              f" | resid {np.array2string(m.residual_frames, precision=2, separator=' ')}"
              f" | {res['elastic-landmarks']['s'] * 1e3:.0f} ms, dtw {res['dtw']['s'] * 1e3:.0f} ms")
        top = sorted(p.shares.items(), key=lambda kv: -kv[1])[:3]
        print(f"  {'':30s} top energy shares of A's curve: " + ", ".join(f"{k} {v:.0%}" for k, v in top))


def sweep(p: PairData, cfg: Config, weights) -> None:
    print(f"\nlandmark_weight sweep, elastic-landmarks on {p.name} (K = {K}; residual = phi(theta_a) - theta_b at the"
          " used landmarks, B frames; held-out error in ms of A's timeline)")
    widths = [10, 28, 12, 22, 10, 9]
    print(fmt_row(["weight", "residuals at K (frames)", "max |res|", "held-out mean / max", "winner", "time"],
                  widths))
    for w in weights:
        t = time.perf_counter()
        m = elastic(p, cfg, True, w)
        s = time.perf_counter() - t
        err = np.abs(held_out_errors_ms(p, inverse_match(p, m)))
        res = " ".join(f"{x:+.3f}" for x in m.residual_frames)
        print(fmt_row([f"{w:.0e}", res, f"{np.max(np.abs(m.residual_frames)):.3f}",
                       f"{err.mean():7.1f} / {err.max():6.1f}", m.winner, f"{s * 1e3:.0f} ms"], widths))


def knee_sweep(span: str, cfg: Config, clips: dict, weights) -> None:
    """Held-out errors of elastic-landmarks and the baselines on every pair for each knee-signal weight."""
    print(f"\nknee_signal_weight sweep ({span} clips; mean |held-out error| in ms: elastic-landmarks, and the better"
          " of uniform / dtw on the same curves)")
    for w in weights:
        c = cfg.model_copy(update={"match": cfg.match.model_copy(update={"knee_signal_weight": w})})
        cells, wins = [], 0
        for ds, st in PAIRS:
            p = CROPS[span](prepare(ds, st, c, clips))
            res = evaluate(p, c)
            el = float(np.mean(np.abs(res["elastic-landmarks"]["err"])))
            base = min(float(np.mean(np.abs(res[k]["err"]))) for k in BASELINES)
            wins += el < base
            cells.append(f"{st} {el:5.1f} vs {base:5.1f}")
        print(f"  weight {w:5g}: closest on {wins}/{len(PAIRS)} | " + " | ".join(cells))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="one pair, fewer settings (for the test suite)")
    ap.add_argument("--spans", default=",".join(SPANS), help=f"comma-separated subset of {','.join(SPANS)}")
    ap.add_argument("--events-only", action="store_true", help="only the whole-clip events section (issue #16)")
    args = ap.parse_args(argv)
    spans = tuple(s for s in args.spans.split(",") if s)
    if not spans or any(s not in CROPS for s in spans):
        ap.error(f"--spans takes a comma-separated subset of {','.join(SPANS)}, got {args.spans!r}")
    if not DATA.is_dir():
        print(f"SKIP: {DATA} is absent (the shared Bandai-Namco clips)")
        return 0
    pairs = PAIRS[:1] if args.quick else PAIRS
    variants = VARIANTS[:1] if args.quick else VARIANTS
    weights = (1e4, 1e6) if args.quick else SWEEP
    print(f"bench/quality.py{' --quick' if args.quick else ''}: B = walk_normal_001 retimed onto A, same dataset; "
          f"K = {K} landmarks (select first:{K}); one BLAS thread; NUMBA_CACHE_DIR={os.environ['NUMBA_CACHE_DIR']}")
    print("pairs: " + "; ".join(f"{ds}_walk_normal_001 onto {ds}_walk_{st}_001" for ds, st in pairs))
    clips: dict = {}
    summary = {}
    t_all = time.perf_counter()
    with threadpool_limits(1):
        for span in () if args.events_only else spans:
            for label, over in variants:
                cfg = load_config(None, {"landmarks": {"select": f"first:{K}"}, **over})
                rows = []
                for ds, st in pairs:
                    p = CROPS[span](prepare(ds, st, cfg, clips))
                    rows.append((p, evaluate(p, cfg)))
                key = f"{span}, {label}"
                summary[key] = print_method_table(rows, f"== {span} clips, unroll {label} ==")
                print_details(rows)
                if label == variants[0][0]:
                    sweep(rows[0][0], cfg, weights)
                    if not args.quick:
                        knee_sweep(span, cfg, clips, KNEE_SWEEP)
    if summary:
        print("\nsummary: elastic-landmarks closest on every pair? (closer than uniform and dtw; worst = its largest "
              "mean |error| over the pairs; a win with errors above half a gait cycle is a win between wrong cycles)")
    for label, verdict in summary.items():
        bad = [k for k, v in verdict.items() if not v[0]]
        worst = max(v[1] for v in verdict.values())
        off = sum(v[1] > v[2] for v in verdict.values())
        note = f"worst {worst:.0f} ms" + (f", {off} pair(s) over half a cycle" if off else "")
        print(f"  {label:38s} {'YES' if not bad else 'no (' + ', '.join(bad) + ')'}  [{note}]")
    with threadpool_limits(1):
        whole_clip_events(pairs, clips, repeats=1 if args.quick else 3, quick=args.quick)
    print(f"total {time.perf_counter() - t_all:.1f} s")
    return 0


#: Configurations of the whole-clip event section: (label, config overrides). ``turn x0`` is the default.
EVENT_CONFIGS = (
    ("first:3, fixed ends (paper)", {"landmarks": {"select": "first:3"}, "match": {"ends": "fixed"}}),
    ("matched, fixed ends", {"match": {"ends": "fixed"}}),
    ("matched, free ends (default)", {}),
    ("turn x0.5", {"match": {"turn_weight": 0.5}}),
    ("turn x1", {"match": {"turn_weight": 1.0}}),
    ("turn x2", {"match": {"turn_weight": 2.0}}),
    ("space positions", {"match": {"space": "positions"}}),
    ("space positions, turn x1", {"match": {"space": "positions", "turn_weight": 1.0}}),
    ("knee signal x30", {"match": {"knee_signal_weight": KNEE_SIGNAL_WEIGHT}}),
)
#: The matched channels of the data term alone (``landmark_weight: 0``, fixed ends): with landmarks every matched
#: event is pinned and all configurations score about 0 at the pairs, so whether a channel helps the warp place
#: events shows where the landmarks do not pull.
CHANNELS = (("angles", {}), ("angles, turn x0.5", {"turn_weight": 0.5}), ("angles, turn x1", {"turn_weight": 1.0}),
            ("angles, turn x2", {"turn_weight": 2.0}), ("positions", {"space": "positions"}),
            ("positions, turn x1", {"space": "positions", "turn_weight": 1.0}))
EVENT_CONFIGS = EVENT_CONFIGS + tuple(
    (f"data term: {name}", {"match": {"landmark_weight": 0.0, "ends": "fixed", **over}}) for name, over in CHANNELS)
#: The quick run's subset (the test suite): the default, a turn weight, the positions space, two data terms.
QUICK_EVENT_CONFIGS = ("matched, free ends (default)", "turn x1", "space positions", "data term: angles",
                       "data term: positions")
#: The generator's pairs of the section (issue #16): the same event at another step of a longer walk.
SYNTH_PAIRS = (
    ("obstacle 3/8 vs 5/10", {"obstacle_step": 3}, {"obstacle_step": 5}),
    ("turn 90 deg 3/8 vs 5/10", {"turn_step": 3, "turn_deg": 90.0}, {"turn_step": 5, "turn_deg": 90.0}),
    ("turn on the spot 3/8 vs 5/10", {"spot_turn_step": 3}, {"spot_turn_step": 5}),
    ("jump 3/8 vs 5/10", {"jump_step": 3}, {"jump_step": 5}),
)
DEFAULT_LABEL = "matched, free ends (default)"
SCORED_KINDS = ("knee", "clearance", "turn")


def synth_pair(over_a: dict, over_b: dict):
    """Clips A (8 steps) and B (10 steps) of the generator at 30 fps with the given parameters."""
    from pipeline.synth.gait import GaitParams, generate

    a, _ = generate(GaitParams(n_steps=8, fps=30.0, **over_a))
    b, _ = generate(GaitParams(n_steps=10, fps=30.0, **over_b))
    return a, b


def event_residuals(name: str, a, b, configs) -> dict:
    """One pair of the whole-clip section: per method (uniform, DTW, each configuration) the absolute residual
    (ms of B) per event kind at the default correspondence's pairs, and each configuration's matched / unmatched
    counts; prints the pair's rows and returns ``{label: {kind: errors}}``."""
    from pipeline.jobs.retime_blend import retime_job

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        runs = {label: retime_job(a, b, load_config(None, over)) for label, over in configs}
    ref = runs[DEFAULT_LABEL].record["landmarks"]
    pairs_ev = ref["correspondence"]["pairs"]
    kinds = [k for k in SCORED_KINDS if any(p["a"]["kind"] == k for p in pairs_ev)]
    print(f"{name}: events A {ref['events'][0]}, B {ref['events'][1]} (clock: {ref['correspondence']['clock']})")
    cfg = Config()
    ca, cb = unroll_pair(a, b, unroll_options(cfg))
    d = dtw_warp(ca.matching_values, cb.matching_values, ca.frame_time_s, cb.frame_time_s)
    # Each method's B frame for A's frames of the pairs (whole clips' frames).
    warps = {
        "uniform": lambda fa, na=a.n_frames, nb=b.n_frames: fa * (nb - 1) / (na - 1),
        "dtw": lambda fa, w=d.warp_frames, f0=ca.first_frame, g0=cb.first_frame:
            np.interp(fa - f0, np.arange(w.size), w) + g0,
    }
    counts = {}
    for label, res in runs.items():
        a0, b0 = res.record["span"]["a_frames"][0], res.record["span"]["b_frames"][0]
        warps[label] = lambda fa, m=res.match, a0=a0, b0=b0: m.warp_frames(np.asarray(fa) - a0) + b0
        lm = res.record["landmarks"]
        counts[label] = (f"matched {lm['matched']}, unmatched {lm['unmatched'][0]}/{lm['unmatched'][1]}"
                         if "unmatched" in lm else f"{len(lm['a_frames'])} landmarks")
    out: dict = {}
    for label, warp in warps.items():
        cells = []
        out[label] = {}
        for kind in kinds:
            fa = np.array([p["a"]["frame"] for p in pairs_ev if p["a"]["kind"] == kind])
            fb = np.array([p["b"]["frame"] for p in pairs_ev if p["a"]["kind"] == kind])
            # The pairs' frames are curve frames: the whole clips' frames are those plus the dropped T-pose.
            fa, fb = fa + ca.first_frame, fb + cb.first_frame
            err = np.abs(warp(fa) - fb) * b.frame_time_s * 1e3
            out[label][kind] = err
            cells.append(f"{kind} ({fa.size}) {np.median(err):6.1f} / {err.max():6.1f}")
        print(f"  {label:32s} " + " | ".join(cells) + (f" | {counts[label]}" if label in counts else ""))
    return out


def print_pooled(title: str, results: list[dict]) -> None:
    """Residuals pooled over pairs: median / max per kind and method."""
    if not results:
        return
    print(f"  pooled over {title} (ms of B, median / max per kind):")
    for label in results[0]:
        cells = []
        for kind in SCORED_KINDS:
            errs = [r[label][kind] for r in results if kind in r.get(label, {})]
            if errs:
                e = np.concatenate(errs)
                cells.append(f"{kind} ({e.size}) {np.median(e):6.1f} / {e.max():6.1f}")
        print(f"    {label:32s} " + " | ".join(cells))


def whole_clip_events(pairs, clips: dict, repeats: int = 3, quick: bool = False) -> None:
    """Whole clips, every matched event (issue #16): residual in ms of B per event kind (median / max) for a
    uniform stretch, DTW and each configuration of :data:`EVENT_CONFIGS`, at the pairs of the default
    correspondence (``select: matched``, free ends: the reference; the other methods are measured at the same
    pairs), on the Bandai whole takes and the generator's pairs of :data:`SYNTH_PAIRS`; events matched /
    unmatched per configuration; and the added cost of events and correspondence (the landmark stage of
    ``matched`` minus that of ``first:3``) against the whole retime (median of ``repeats`` runs)."""
    from pipeline.jobs.retime_blend import retime_job

    configs = [c for c in EVENT_CONFIGS if not quick or c[0] in QUICK_EVENT_CONFIGS]
    print("\n== matched events, whole clips (issue #16): residual at the default correspondence's pairs, ms of B "
          "(median / max per kind) ==")
    cost_share = []
    bandai = []
    for ds, st in pairs:
        path_a, path_b = pair_paths(ds, st)
        a, b = clips.get(path_a) or load_clip(path_a, Config()), clips.get(path_b) or load_clip(path_b, Config())
        bandai.append(event_residuals(f"{ds} normal->{st}", a, b, configs))
        times = {"matched": [], "first:3": []}
        for _ in range(repeats):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                for sel in times:
                    times[sel].append(retime_job(a, b, load_config(None, {"landmarks": {"select": sel}})).timings_s)
        lm = np.median([t["landmarks"] for t in times["matched"]])
        lm3 = np.median([t["landmarks"] for t in times["first:3"]])
        total = np.median([t["total"] for t in times["matched"]])
        cost_share.append((lm - lm3) / total)
        print(f"  cost: landmark stage {lm * 1e3:.1f} ms (matched) vs {lm3 * 1e3:.1f} ms (first:3); retime "
              f"{total * 1e3:.0f} ms: events and correspondence add {100 * cost_share[-1]:.1f} %")
    print_pooled(f"{len(bandai)} Bandai pair(s)", bandai)
    synth = []
    for name, over_a, over_b in SYNTH_PAIRS[:1] if quick else SYNTH_PAIRS:
        a, b = synth_pair(over_a, over_b)
        synth.append(event_residuals(f"generator {name}", a, b, configs))
    print_pooled(f"{len(synth)} generator pair(s)", synth)
    print(f"events and correspondence: median {100 * float(np.median(cost_share)):.1f} % of a retime "
          f"(target under 10 %)")


if __name__ == "__main__":
    sys.exit(main())
