"""The stages' typed results reach their consumers, which use them instead of reading or detecting again (#27).

* a retime's ``JobOutput`` carries its matched span (``MatchedSpan``), the clips it read and its stage 3;
* the ``--view`` page of a retime is made from those: it needs no input file any more;
* the player strips use the events they are given, not a second detection;
* a blend uses the span cut it is handed (``SpanCut``: ``compare`` cuts a pair once for all its blends);
* ``compare``'s page shows the results it is handed, without reading their files back;
* what the CLI prints and the batch table lists is the job's ``JobSummary`` (a loop's ``LoopSummary``), typed, and
  agrees with the sidecar the job wrote.
"""

from __future__ import annotations

import dataclasses
import shutil
import warnings

import numpy as np
import pytest
from shared_data import SAMPLES

from pipeline.config import Config
from pipeline.io.load import LoadedClip, loaded
from pipeline.jobs.pair import prepare_pair, span_cut
from pipeline.jobs.results import JobSummary, MatchedSpan, PairLandmarks, PreparedPair
from pipeline.jobs.retime_blend import blend_job, retime_job


@pytest.fixture(scope="module")
def retimed(tmp_path_factory):
    """A retime of copies of two sample clips, the copies deleted afterwards."""
    tmp = tmp_path_factory.mktemp("typed")
    a, b = tmp / "a.bvh", tmp / "b.bvh"
    shutil.copy(SAMPLES / "walk_6steps.bvh", a)
    shutil.copy(SAMPLES / "walk_limp_late.bvh", b)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = retime_job(a, b, Config())
    a.unlink()
    b.unlink()
    return res


def test_results_are_frozen(retimed) -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        retimed.span = None
    with pytest.raises(dataclasses.FrozenInstanceError):
        retimed.landmarks.frames_a = np.empty(0)


def test_a_retime_carries_its_span_clips_and_landmarks(retimed) -> None:
    span, rec = retimed.span, retimed.record
    assert isinstance(span, MatchedSpan) and isinstance(retimed.landmarks, PairLandmarks)
    # The typed span is the sidecar's, and its seconds are its frames at each clip's frame time.
    assert span.record() == rec["span"]
    a, b = retimed.clips
    assert span.a_s == pytest.approx(tuple(f * a.frame_time_s for f in span.a_frames))
    assert span.b_s == pytest.approx(tuple(f * b.frame_time_s for f in span.b_frames))
    assert retimed.landmarks.record == rec["landmarks"]
    assert retimed.landmarks.events is not None and retimed.landmarks.events[0].knees.n_events >= 3
    assert retimed.written.n_frames == retimed.motion.n_frames


def test_the_retime_page_needs_no_input_file(retimed) -> None:
    from pipeline.viz.player.scenes import pair_page_bytes, scene_options

    # The fixture deleted the clips: the page is made from the job's own clips and events.
    page = pair_page_bytes("retime", retimed, scene_options(Config()))
    assert b"B retimed onto A" in page and b"b.bvh" in page


def test_the_strips_use_the_events_they_are_given(retimed) -> None:
    from pipeline.config import Config as C
    from pipeline.jobs.options import stage_options
    from pipeline.viz.player.clip_data import landmark_marks

    a = retimed.clips[0]
    ev = retimed.landmarks.events[0]
    options = stage_options(C()).landmarks
    detected = landmark_marks(a, options, mode="events")
    given = landmark_marks(a, options, mode="events", events=ev)
    assert given == detected and any(m["state"] == "event" for m in given)
    # Events emptied: no event marker is left, so the strip did not detect them again.
    none = landmark_marks(a, options, mode="events", events=dataclasses.replace(ev, events=[]))
    assert not any(m["state"] in ("event", "landmark") for m in none)


def test_a_loaded_clip_computes_its_kinematics_once() -> None:
    clip = loaded(SAMPLES / "walk_6steps.bvh", Config())
    assert isinstance(clip, LoadedClip) and clip.up_axis == "Y"
    assert clip.kinematics is clip.kinematics
    assert loaded(clip, Config()) is clip
    assert clip.unit[1] > 0


@pytest.fixture(scope="module")
def pair() -> PreparedPair:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return prepare_pair(SAMPLES / "walk_6steps.bvh", SAMPLES / "walk_obstacle.bvh", Config())


def test_a_blend_uses_the_span_cut_it_is_given(pair) -> None:
    cfg = Config()
    assert cfg.match.ends == "free" and pair.la.size  # the default cuts a pair to its matched span
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cut = span_cut(pair, cfg.match)
        own = blend_job(pair.a, pair.b, cfg, pair=pair)
        given = blend_job(pair.a, pair.b, cfg, pair=pair, span=cut)
        assert given.files["bvh"] == own.files["bvh"] and given.files["sidecar"] == own.files["sidecar"]
        marked = dataclasses.replace(cut, record={**cut.record, "ends": "given"})
        used = blend_job(pair.a, pair.b, cfg, pair=pair, span=marked)
    assert used.record["matched_span"]["ends"] == "given"


def test_compare_s_page_shows_the_results_it_is_given(pair, tmp_path) -> None:
    from pipeline.viz.player.scenes import compare_scene, scene_options

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = blend_job(pair.a, pair.b, Config(), pair=pair, method="elastic")
    written = dataclasses.replace(res.written, source=str(tmp_path / "elastic_tau0.5.bvh"))
    # No file is in tmp_path: the scene must take the result handed to it.
    scene = compare_scene(tmp_path, pair.a_trimmed, pair.b_trimmed, scene_options(), stems=[("elastic", 0.5,
                          "elastic_tau0.5")], matches={}, rows={}, input_rows={}, lm_record=pair.record,
                          columns=(), results={"elastic_tau0.5": (written, res.record)})
    shown = scene["clips"][-1]
    assert shown["method"] == "elastic" and shown["source"] == written.source
    assert len(shown["targets_s"]) == len(res.record["landmarks_out_frames"])


def test_a_retime_uses_the_events_it_is_given() -> None:
    # Batch counts B's steps first and hands the retime its events: the retime must use them as they are (the
    # same bytes as its own detection; an emptied list is a clip without steps), not detect them again.
    from pipeline.io.bvh import read_bvh
    from pipeline.jobs.options import stage_options
    from pipeline.landmarks.events import detect_events
    from pipeline.landmarks.steps import NoStepsError

    a, b = read_bvh(SAMPLES / "walk_6steps.bvh"), read_bvh(SAMPLES / "walk_limp_late.bvh")
    opts = stage_options(Config())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ev_b = detect_events(b, opts.landmarks, opts.events)
        own = retime_job(a, b, Config())
        given = retime_job(a, b, Config(), events=(None, ev_b))
        assert given.files["bvh"] == own.files["bvh"] and given.files["sidecar"] == own.files["sidecar"]
        with pytest.raises(NoStepsError):
            retime_job(a, b, Config(), events=(None, dataclasses.replace(ev_b, events=[])))


def test_first_k_landmarks_gate_with_the_yaml_event_options() -> None:
    # select first:K takes the gated knee crossings; their gate's thresholds (events section) come from the
    # config: a hysteresis of ten knee amplitudes leaves no crossing.
    from pipeline.io.bvh import read_bvh
    from pipeline.jobs.pair import detect_pair

    a, b = read_bvh(SAMPLES / "walk_6steps.bvh"), read_bvh(SAMPLES / "walk_limp_late.bvh")
    base = {"landmarks": {"select": "first:3"}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        kept = detect_pair(a, b, Config.model_validate(base))
        gated = detect_pair(a, b, Config.model_validate({**base, "events": {"knee_hysteresis": 10.0}}))
    assert kept[0].n_events >= 3
    assert gated[0].n_events < kept[0].n_events
    assert gated[0].options["knee_hysteresis_leg"] > kept[0].options["knee_hysteresis_leg"]


def test_a_retime_summary_is_its_sidecar_typed(retimed) -> None:
    """The CLI and batch read the summary's attributes; the sidecar (read back from the bytes written) must say
    the same, or the printed verdict would not be the file's."""
    import json

    s, side = retimed.summary, json.loads(retimed.files["sidecar"])
    assert isinstance(s, JobSummary) and dataclasses.is_dataclass(s)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.frames_out = 0
    assert (s.frames_in, s.frames_out) == (side["frames_in"], side["frames_out"])
    assert list(s.residual_ms) == side["match"]["residual_ms"] and s.energy == side["match"]["energy"]
    assert s.worst_residual_ms == max(abs(x) for x in side["match"]["residual_ms"])
    assert (s.speed.min, s.speed.max) == (side["speed"]["min"], side["speed"]["max"])
    q = side["motion_quality"]
    assert (s.quality.jerk_ratio, s.quality.accel_ratio, s.quality.speed_rate_max_per_s) == (
        q["jerk_ratio"], q["accel_ratio"], q["speed_rate_max_per_s"])
    assert s.sliding_ratio == side["sliding"]["ratio"]
    lm = side["landmarks"]
    assert lm["select"] == "matched" and s.events is not None
    assert (list(s.events.found), s.events.matched, list(s.events.unmatched)) == (
        lm["found"], lm["matched"], lm["unmatched"])
    assert s.across_landmarks == ()  # one rig


def test_a_blend_summary_carries_its_span_and_method() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = blend_job(SAMPLES / "walk_6steps.bvh", SAMPLES / "walk_limp_late.bvh", Config(), tau=0.3, usd=False)
    s, rec = res.summary, res.record
    assert (s.method, s.tau) == (rec["method"], rec["tau"]) == ("elastic-landmarks", 0.3)
    assert s.quality.mean_speed_ratio is None  # a blend has no speed ratio
    span = rec["matched_span"]["span"]
    assert s.blend_span is not None
    assert (list(s.blend_span.a_frames), list(s.blend_span.b_frames)) == (span["a_frames"], span["b_frames"])
