"""Shared plumbing of the figures: a Figure on the Agg canvas, deterministic PNG bytes written atomically, colours.

Figures are built on :class:`matplotlib.figure.Figure` with the Agg canvas attached directly, never through
pyplot's global figure registry, so nothing leaks between calls or threads and the caller's backend is left
alone. Matplotlib is imported when the first figure is made, not when this module is imported: a command that
draws nothing never loads it.

Output is deterministic: the PNG carries no ``Software`` tag or timestamp, so re-rendering the same data gives
byte-identical files (a batch re-run does not show every figure as changed). The pixel size of every image is
``figsize_in * dpi`` exactly (no ``bbox_inches="tight"``, which would crop to a data-dependent size).
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from pipeline.body.motion import Motion
from pipeline.io.atomic import write_bytes_atomic

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: Colours: left limbs blue, right limbs vermilion, the rest dark grey (Okabe-Ito, readable with colour blindness).
SIDE_COLOURS = {"left": "#0072B2", "right": "#D55E00", "centre": "#404040"}
#: Colour cycle for methods / motions / series (Okabe-Ito, then greys).
CYCLE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#999999")


def new_figure(figsize_in: tuple[float, float], dpi: float, **kw) -> Figure:
    """A constrained-layout Figure of ``figsize_in`` inches at ``dpi``, on its own Agg canvas (no pyplot).

    Raises
    ------
    ValueError
        If the size is not two positive finite numbers or ``dpi`` is not positive.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    w, h = (float(x) for x in figsize_in)
    if not (w > 0 and h > 0 and math.isfinite(w) and math.isfinite(h)):
        raise ValueError(f"figsize_in must be two positive numbers (inches), got {figsize_in!r}")
    if not (dpi > 0 and math.isfinite(dpi)):
        raise ValueError(f"dpi must be positive, got {dpi!r}")
    fig = Figure(figsize=(w, h), dpi=dpi, layout="constrained", **kw)
    FigureCanvasAgg(fig)  # attach the Agg canvas explicitly: no pyplot, no global backend switch
    return fig


def fit_text(text: str, width_in: float, fontsize_pt: float, margin_in: float = 0.3) -> str:
    """``text`` wrapped at spaces into lines that fit ``width_in`` inches at ``fontsize_pt`` (a generous estimate
    of the glyphs' width), so that a title or a note is never cut at the figure's edge."""
    import textwrap

    chars = max(20, int((width_in - 2 * margin_in) * 72.0 / (0.62 * fontsize_pt)))
    return "\n".join(textwrap.fill(line, chars) if len(line) > chars else line for line in text.split("\n"))


def png_bytes(fig: Figure, dpi: float) -> bytes:
    """``fig`` rendered to PNG bytes in memory."""
    buf = io.BytesIO()
    # No Software tag (it carries the matplotlib version) and no other metadata: identical data, identical bytes.
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()


def save_png(fig: Figure, path: str | Path, dpi: float) -> Path:
    """Render ``fig`` to PNG bytes in memory and write them atomically."""
    return write_bytes_atomic(path, png_bytes(fig, dpi))


def display_scales(motions: Mapping[str, Motion]) -> tuple[str, dict[str, float]]:
    """Per-motion factor to the display unit and the unit's name (``"m"`` or ``"file units"``)."""
    from pipeline.body.units import guess_unit

    out = {}
    for name, m in motions.items():
        try:
            out[name] = float(guess_unit(m)[1])
        except ValueError:
            return "file units", {n: 1.0 for n in motions}
    return "m", out


def check_motions(motions: Mapping[str, Motion], what: str) -> None:
    """Raise ValueError, naming ``what``, unless ``motions`` is a non-empty dict name -> Motion with frames."""
    if not isinstance(motions, Mapping) or not motions:
        raise ValueError(f"{what}: need a non-empty dict of name -> Motion")
    for name, m in motions.items():
        if not isinstance(m, Motion):
            raise ValueError(f"{what}: {name!r} is a {type(m).__name__}, not a Motion")
        if m.n_frames < 1:
            raise ValueError(f"{what}: motion {name!r} has no frames")
