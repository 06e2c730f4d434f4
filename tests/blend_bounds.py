"""Issue 25's bounds of blends with preserved contacts, and the blends of a set of pairs measured by them: shared by
the generator pairs (tests/test_sliding.py) and the real ones (tests/test_contacts_real.py)."""

from __future__ import annotations

import warnings
from collections.abc import Callable

from pipeline.config import Config
from pipeline.jobs.pair import prepare_pair
from pipeline.jobs.retime_blend import blend_job
from pipeline.metrics.clip import max_angular_speed_deg_s


def bounds(record: dict, out, a, b) -> dict[str, bool]:
    """Issue 25's bounds of one output against its inputs: sliding <= 1.2x the worse input by the viewer's
    measure, planted height at most 0.5 % of the figure's height above the inputs' (blended by the weights), no
    foot deeper below the floor than the inputs', the largest joint angular speed within the inputs'."""
    s = record["sliding"]
    o = s["output"]
    deepest = max(p["penetration_cm"] for p in s["inputs"])
    return {
        "sliding": s["ratio"] <= 1.2,
        "height": o["planted_height_cm"] <= s["inputs_planted_height_cm"] + 0.005 * s["figure_height_cm"],
        "penetration": o["penetration_cm"] <= deepest + 1e-6,
        "angular": max_angular_speed_deg_s(out) <= max(max_angular_speed_deg_s(a), max_angular_speed_deg_s(b)),
    }


def measure_blends(pairs: dict, load: Callable, taus: tuple[float, ...]) -> dict:
    """``{(name, mode, tau): (bounds, sliding record)}`` of every pair's blends, contacts preserved at ``taus`` and
    off at 0.5 (the raw blend the bounds must catch); ``load(path_or_name, cfg)`` reads a clip."""
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name, (pa, pb) in pairs.items():
            cfg = Config()
            pair = prepare_pair(load(pa, cfg), load(pb, cfg), cfg, None)
            at, bt = pair.a_trimmed, pair.b_trimmed
            matches: dict = {}
            for mode, mode_taus in (("preserve", taus), ("off", (0.5,))):
                c = Config()
                c.blend.contacts = mode
                for tau in mode_taus:
                    res = blend_job(pair.a, pair.b, c, tau=tau, usd=False, pair=pair, matches=matches)
                    out[name, mode, tau] = bounds(res.record, res.motion, at, bt), res.record["sliding"]
    return out
