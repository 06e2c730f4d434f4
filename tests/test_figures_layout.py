"""The PNG figures as an animator reads them (issue #18), checked on matplotlib's objects, not on pixels: legends
off the data, every text inside the figure, titles apart, labels apart, kept events numbered, the other direction
marked, the stick strip's x-axis true distance or none, empty metric panels gone and the inputs shown, the warp
figures naming their method."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from figure_checks import (
    assert_apart,
    assert_layout,
    assert_legends_off_data,
    assert_texts_inside,
    assert_titles_apart,
    drawn,
)
from hand_walker import walker
from shared_data import SAMPLES

from pipeline.contacts.detect import detect_contacts
from pipeline.io.bvh import read_bvh
from pipeline.landmarks import RejectedEvent
from pipeline.landmarks.events import detect_events
from pipeline.landmarks.knee_crossings import detect_knee_crossings
from pipeline.viz.comparison_grid import comparison_grid_figure
from pipeline.viz.contacts import contacts_figure
from pipeline.viz.events import events_figure
from pipeline.viz.foot_trajectories import foot_trajectories_figure
from pipeline.viz.knee_crossings import landmarks_figure, other_way_crossings
from pipeline.viz.retime_warp import retime_warp_figure, speed_ratio
from pipeline.viz.stick_strip import stick_strip_figure
from pipeline.viz.warp import warp_figure

LONG_REASON = ("hysteresis: f does not reach +0.02 leg lengths after the sign change within the window, so the "
               "candidate is not a crossing but a wobble of the knee signal near zero; see landmarks.hysteresis_leg "
               "and landmarks.min_speed_leg_per_s in configs/default.yaml")


@pytest.fixture(scope="module")
def walk():
    return read_bvh(SAMPLES / "walk_6steps.bvh")


@pytest.fixture(scope="module")
def obstacle():
    return read_bvh(SAMPLES / "walk_obstacle.bvh")


def numbers(fig):
    return [t for ax in fig.axes for t in ax.texts if t.get_gid() == "event-number"]


def test_landmark_plot_numbers_kept_events_marks_the_other_direction_and_keeps_notes_whole(walk):
    r = detect_knee_crossings(walk)
    assert r.n_events >= 2
    # Two rejected candidates with long reasons: the notes under the panels must wrap, not run off the figure.
    r = replace(r, rejected=[RejectedEvent(10.0, 10.0 * walk.frame_time_s, LONG_REASON),
                             RejectedEvent(20.0, 20.0 * walk.frame_time_s, "example")])
    fig = landmarks_figure(r)
    nums = numbers(fig)
    assert [t.get_text() for t in nums] == [str(k + 1) for k in range(r.n_events)]
    np.testing.assert_allclose([t.get_position()[0] for t in nums], r.events_s)
    # The + to - crossings of f (the right knee passing the left), marked, and none of them a kept event.
    f = r.f[np.isfinite(r.f)]
    n_other = int(np.sum((f[:-1] > 0) & (f[1:] <= 0)))
    assert n_other >= 2
    marks = [ln for ax in fig.axes for ln in ax.lines if ln.get_gid() == "other-direction"]
    assert len(marks) == 1 and len(marks[0].get_xdata()) == n_other
    np.testing.assert_allclose(marks[0].get_xdata(), other_way_crossings(r.f, r.first_frame) * r.frame_time_s)
    assert min(abs(x - e) for x in marks[0].get_xdata() for e in r.events_s) > 0.1
    assert any(LONG_REASON[-20:] in t.get_text().replace("\n", " ") for ax in fig.axes for t in ax.texts)
    assert_layout(fig)


def test_event_plot_numbers_every_kept_knee_crossing_of_both_directions(obstacle):
    ev = detect_events(obstacle)
    knees = ev.of_kind("knee")
    assert {e.side for e in knees} == {"left", "right"}
    fig = events_figure(ev)
    nums = numbers(fig)
    by_time = sorted(nums, key=lambda t: t.get_position()[0])
    assert [t.get_text() for t in by_time] == [str(k + 1) for k in range(len(knees))]
    np.testing.assert_allclose([t.get_position()[0] for t in by_time], [e.time_s for e in knees])
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any("other direction" in x for x in labels) and any("left knee passes right" in x for x in labels)
    assert_layout(fig)


def test_event_plot_lists_rejected_crossings_whole(obstacle):
    ev = detect_events(obstacle)
    ev = replace(ev, rejected=[("left", RejectedEvent(30.0, 30.0 * obstacle.frame_time_s, LONG_REASON))])
    fig = events_figure(ev)
    assert any("configs/default.yaml" in t.get_text().replace("\n", " ") for ax in fig.axes for t in ax.texts)
    assert_layout(fig)


def test_contacts_plot_names_its_toe_and_ankle_lines(walk):
    fig = contacts_figure(detect_contacts(walk, "Y"), title="contacts of walk_6steps.bvh")
    labels = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
    assert "toe" in labels and "ankle" in labels and "planted (shaded)" in labels
    colours = {ln.get_label(): ln.get_color() for ax in fig.axes for ln in ax.lines}
    assert colours["toe"] != colours["ankle"]
    assert_layout(fig)


def _time_labels(ax):
    return [t for t in ax.texts if t.get_gid() == "time-label"]


@pytest.mark.parametrize("n_poses", [8, 24])
def test_stick_strip_time_labels_apart_and_x_axis_true_distance_or_none(walk, n_poses):
    a = walk
    b = walker(n_frames=90, speed_m_s=1.4)
    fig = stick_strip_figure({"A": a, "B walker": b}, n_poses=n_poses)
    for ax in fig.axes:
        labels = _time_labels(ax)
        assert len(labels) == n_poses
        assert_apart(fig, labels, "time labels")
    bottom = fig.axes[-1]
    if fig.strip_layout == "distance":
        assert "(m)" in bottom.get_xlabel() and len(bottom.get_xticks()) > 0
        # True distance only where the poses stand apart: hips at least 0.35 of the figure's height apart.
        body = max(float(np.max(ln.get_ydata())) for ax in fig.axes for ln in ax.lines if ln.get_marker() == "o")
        for ax in fig.axes:
            hips = [ln.get_xdata()[0] for ln in ax.lines if ln.get_marker() == "o"]
            assert np.diff(hips).min() >= 0.35 * body * 0.99
    else:
        assert fig.strip_layout == "slots"
        assert all(len(ax.get_xticks()) == 0 for ax in fig.axes)
        assert "no distance" in bottom.get_xlabel() and "(m)" not in bottom.get_xlabel()
    assert_texts_inside(fig)


def test_stick_strip_in_true_distance_puts_each_pose_where_it_stands():
    # A brisk walker seen at few poses: its poses stand apart, so the axis is distance and each pose's hips sit
    # at the hips' actual travel from the start.
    m = walker(n_frames=120, speed_m_s=1.5)
    fig = stick_strip_figure({"A": m}, n_poses=4)
    assert fig.strip_layout == "distance"
    frames = np.unique(np.round(np.linspace(0, m.n_frames - 1, 4)).astype(int))
    travel = m.values[frames, 2] - m.values[0, 2]  # Zposition of the root: the walker goes along +Z
    dots = [ln for ln in fig.axes[0].lines if ln.get_marker() == "o"]
    hips = [ln.get_xdata()[0] for ln in dots]  # joint 0 (the hips) first in every pose's dots
    np.testing.assert_allclose(hips, travel, atol=1e-9)
    # In place (no travel), the poses must not claim a distance.
    still = m.with_values(np.where(np.arange(m.values.shape[1]) == 2, 0.0, m.values))
    assert stick_strip_figure({"still": still}, n_poses=4).strip_layout == "slots"


def test_foot_trajectory_titles_do_not_collide(walk):
    b = walker(n_frames=90)
    fig = foot_trajectories_figure({"elastic-landmarks (tau 0.5), a long row name": walk,
                                    "elastic-reparam (tau 0.5)": walk, "B": b})
    assert_titles_apart(fig)
    assert_texts_inside(fig)


def test_metrics_figure_drops_empty_panels_and_shows_the_inputs():
    names = ["foot_sliding_m_s", "steps", "penetration_cm", "lean_excess_deg"]
    rows = {m: {t: {"foot_sliding_m_s": 0.1 * (i + 1) + t, "steps": 4, "penetration_cm": None,
                    "lean_excess_deg": 0.5}
                for t in (0.25, 0.5, 0.75)} for i, m in enumerate(("linear", "elastic-landmarks"))}
    inputs = {"A": {"foot_sliding_m_s": 0.05, "steps": 4, "penetration_cm": None, "lean_excess_deg": None},
              "B": {"foot_sliding_m_s": 0.07, "steps": 5, "penetration_cm": None, "lean_excess_deg": None}}
    fig = comparison_grid_figure(rows, names, inputs=inputs)
    titled = {ax.get_title(): ax for ax in fig.axes if ax.get_title()}
    assert set(titled) == {"foot sliding", "steps", "lean excess"}  # penetration has no value anywhere: gone
    sliding = titled["foot sliding"]
    bars = {(round(p.get_x() + p.get_width() / 2, 6)): p.get_height() for p in sliding.patches}
    ticks = [t.get_text() for t in sliding.get_xticklabels()]
    assert ticks[0] == "A" and ticks[-1] == "B"
    assert bars[0.0] == pytest.approx(0.05) and bars[float(len(ticks) - 1)] == pytest.approx(0.07)
    # Lean excess is the blend's, against its inputs: no A or B group there.
    assert "A" not in [t.get_text() for t in titled["lean excess"].get_xticklabels()]
    labels = [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]
    labels += [t.get_text() for lg in fig.legends for t in lg.get_texts()]
    assert {"linear", "elastic-landmarks", "A (input)", "B (input)"} <= set(labels)
    assert titled["steps"].get_ylabel() == "count"
    assert_layout(fig)


def test_metrics_figure_units():
    rows = {"linear": {0.5: {"planted_height_cm": 1.0, "max_ang_speed_deg_s": 500.0, "sub_threshold_steps": 1}}}
    fig = comparison_grid_figure(rows, ["planted_height_cm", "max_ang_speed_deg_s", "sub_threshold_steps"])
    units = {ax.get_title(): ax.get_ylabel() for ax in fig.axes if ax.get_title()}
    assert units == {"planted height": "cm", "max ang speed": "deg/s", "sub threshold steps": "count"}


def _early_warp():
    g = np.linspace(0, 1, 200)
    return g, np.sqrt(g)  # B runs ahead early: the curve passes through the panel's upper left


def test_warp_figure_names_its_method_and_keeps_its_legend_off_the_curves():
    g, phi = _early_warp()
    kw = dict(n_frames_a=200, n_frames_b=240, frame_time_a_s=1 / 60, frame_time_b_s=1 / 60)
    fig = warp_figure(g, phi, [0.2, 0.5], [np.sqrt(0.2), np.sqrt(0.5)], method="elastic-landmarks",
                      other_warps={"elastic-reparam": (g, g ** 0.6)}, **kw)
    assert "elastic-landmarks" in fig.axes[0].get_title()
    labels = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
    assert any("elastic-landmarks" in x for x in labels) and "elastic-reparam" in labels
    assert_layout(fig)


def test_retime_warp_figure_draws_phi_prime_with_the_speed_limits():
    g, phi = _early_warp()
    kw = dict(n_frames_a=200, n_frames_b=240, frame_time_a_s=1 / 60, frame_time_b_s=1 / 30)
    fig = retime_warp_figure(g, phi, [0.5], [np.sqrt(0.5)], method="elastic-landmarks", max_speed_ratio=2.5,
                             a_start_s=1.0, b_start_s=0.5, title="B onto A: elastic-landmarks warp", **kw)
    assert "elastic-landmarks" in fig._suptitle.get_text()
    top, speed = fig.axes[:2]
    assert speed.get_yscale() == "log"
    limits = sorted(ln.get_ydata()[0] for ln in speed.lines if ln.get_transform() is not speed.transData)
    assert limits[0] == pytest.approx(0.4) and limits[-1] == pytest.approx(2.5)
    ratio = speed_ratio(g, phi, **kw)
    curve = next(ln for ln in speed.lines if "speed ratio" in ln.get_label())
    shown = np.asarray(curve.get_ydata())
    np.testing.assert_allclose(shown, np.clip(ratio, 0.1, 10.0))
    np.testing.assert_allclose(curve.get_xdata()[0], 1.0 + 0.5 / 60)  # A's own seconds (the span starts at 1 s)
    # The identity drawn against the warp, from the span's start to its end.
    ident = next(ln for ln in top.lines if "identity" in ln.get_label())
    np.testing.assert_allclose(ident.get_xydata(), [[1.0, 0.5], [1.0 + 199 / 60, 0.5 + 239 / 30]])
    assert ratio.max() > 2.5  # sqrt's start runs faster than the limit: marked
    assert any("beyond the limits" in ln.get_label() for ln in speed.lines)
    assert_layout(fig)


def test_long_titles_wrap_inside_the_figure(walk):
    long = "stick figures: " + ", ".join(f"method number {k} at tau = 0.5" for k in range(12))
    fig = stick_strip_figure({"A": walk}, n_poses=4, title=long)
    assert "\n" in fig._suptitle.get_text()
    assert_texts_inside(fig)
    drawn(fig)
    assert_legends_off_data(fig)


def test_manual_landmarks_plot_numbers_them_and_claims_no_signal(walk, tmp_path):
    from pipeline.landmarks.manual import load_manual_landmarks, manual_result

    p = tmp_path / "lm.yaml"
    p.write_text("walk_6steps.bvh: {frames: [20, 90, 160]}\n")
    r = manual_result(load_manual_landmarks(p), walk)
    fig = landmarks_figure(r)
    assert [t.get_text() for t in numbers(fig)] == ["1", "2", "3"]
    assert "3 manual landmark(s)" in fig.axes[0].get_title()
    assert not [ln for ax in fig.axes for ln in ax.lines if ln.get_gid() == "other-direction"]
    assert_texts_inside(fig)
