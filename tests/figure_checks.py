"""Layout checks on matplotlib's objects (not pixels) for the figure tests: texts inside the figure, legends off
the data, titles apart, labels apart. Each figure is drawn once (``draw_without_rendering``) so that every
artist's window extent is final."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.text import Text
from matplotlib.transforms import Bbox


def drawn(fig: Figure):
    fig.draw_without_rendering()
    return fig.canvas.get_renderer()


def _shown(t: Text) -> bool:
    return t.get_visible() and bool(t.get_text().strip())


def _ticklabels_shown(ax) -> list[Text]:
    """Tick labels of ticks inside the view (matplotlib keeps labels of ticks beyond the limits, undrawn), on
    axes that show their axes."""
    if not ax.axison:
        return []
    lo, hi = sorted(ax.get_xlim())
    out = [t for t in ax.get_xticklabels() if lo - 1e-9 <= t.get_position()[0] <= hi + 1e-9]
    lo, hi = sorted(ax.get_ylim())
    return out + [t for t in ax.get_yticklabels() if lo - 1e-9 <= t.get_position()[1] <= hi + 1e-9]


def text_artists(fig: Figure) -> list[Text]:
    """Every text a reader sees: figure texts, suptitle, axes titles, axis labels, texts in axes, legend texts,
    tick labels."""
    out = list(fig.texts)
    if fig._suptitle is not None:
        out.append(fig._suptitle)
    for ax in fig.axes:
        out += [ax.title, ax._left_title, ax._right_title, ax.xaxis.label, ax.yaxis.label, *ax.texts]
        out += _ticklabels_shown(ax)
        if ax.get_legend() is not None:
            out += ax.get_legend().get_texts()
    for lg in fig.legends:
        out += lg.get_texts()
    return [t for t in out if _shown(t)]


def assert_texts_inside(fig: Figure) -> None:
    """Every text artist lies within the figure's bounds (nothing is cut at an edge)."""
    r = drawn(fig)
    fb = fig.bbox
    for t in text_artists(fig):
        b = t.get_window_extent(r)
        assert b.x0 >= fb.x0 - 0.5 and b.x1 <= fb.x1 + 0.5 and b.y0 >= fb.y0 - 0.5 and b.y1 <= fb.y1 + 0.5, (
            f"text {t.get_text()[:60]!r} at {b.extents.round(1)} leaves the figure {fb.extents}")


def data_points(fig: Figure) -> np.ndarray:
    """Display coordinates of the plotted data: every line in data coordinates (densified between vertices) and
    every marker, where it shows (inside its axes), plus the corners and centre of every bar."""
    pts = []
    for ax in fig.axes:
        box = ax.bbox
        for ln in ax.lines:
            if ln.get_transform() is not ax.transData:
                continue  # axhline / axvline: reference lines spanning the axes, not data
            xy = np.asarray(ln.get_xydata(), dtype=np.float64)
            xy = xy[np.all(np.isfinite(xy), axis=1)]
            if not len(xy):
                continue
            d = ax.transData.transform(xy)
            if len(d) > 1 and ln.get_linestyle() not in ("None", "", " "):
                seg = [np.linspace(d[i], d[i + 1], 12) for i in range(len(d) - 1)]
                d = np.concatenate(seg)
            keep = (d[:, 0] >= box.x0) & (d[:, 0] <= box.x1) & (d[:, 1] >= box.y0) & (d[:, 1] <= box.y1)
            pts.append(d[keep])
        for patch in ax.patches:
            b = patch.get_window_extent()
            if b.width > 0 and b.height > 0:
                pts.append(np.array([[b.x0, b.y0], [b.x1, b.y1], [b.x0, b.y1], [b.x1, b.y0],
                                     [(b.x0 + b.x1) / 2, (b.y0 + b.y1) / 2]]))
    return np.concatenate(pts) if pts else np.zeros((0, 2))


def legends(fig: Figure):
    return list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]


def assert_legends_off_data(fig: Figure) -> None:
    """No plotted point lies inside a legend's window extent."""
    r = drawn(fig)
    pts = data_points(fig)
    assert len(pts), "no data found"
    for lg in legends(fig):
        b = lg.get_window_extent(r)
        inside = (pts[:, 0] > b.x0) & (pts[:, 0] < b.x1) & (pts[:, 1] > b.y0) & (pts[:, 1] < b.y1)
        assert not inside.any(), f"{int(inside.sum())} data points under the legend at {b.extents.round(1)}"


def overlap(a: Bbox, b: Bbox, tol: float = 0.5) -> bool:
    return a.x0 < b.x1 - tol and b.x0 < a.x1 - tol and a.y0 < b.y1 - tol and b.y0 < a.y1 - tol


def assert_titles_apart(fig: Figure) -> None:
    """The suptitle, the axes titles and the legends: no two of them overlap."""
    r = drawn(fig)
    boxes = []
    if fig._suptitle is not None and _shown(fig._suptitle):
        boxes.append(("suptitle", fig._suptitle.get_window_extent(r)))
    for i, ax in enumerate(fig.axes):
        for t in (ax.title, ax._left_title, ax._right_title):
            if _shown(t):
                boxes.append((f"axes {i} title {t.get_text()[:30]!r}", t.get_window_extent(r)))
    for k, lg in enumerate(legends(fig)):
        boxes.append((f"legend {k}", lg.get_window_extent(r)))
    for i, (na, a) in enumerate(boxes):
        for nb, b in boxes[i + 1:]:
            assert not overlap(a, b), f"{na} overlaps {nb}"


def assert_apart(fig: Figure, texts: list[Text], what: str) -> None:
    """No two of ``texts`` overlap."""
    r = drawn(fig)
    boxes = [t.get_window_extent(r) for t in texts]
    for i, a in enumerate(boxes):
        for j in range(i + 1, len(boxes)):
            assert not overlap(a, boxes[j]), f"{what}: {texts[i].get_text()!r} overlaps {texts[j].get_text()!r}"


def assert_layout(fig: Figure) -> None:
    """The checks every figure passes."""
    assert_texts_inside(fig)
    assert_legends_off_data(fig)
    assert_titles_apart(fig)
