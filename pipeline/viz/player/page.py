"""The player page: one self-contained HTML file (issue #18).

The scene (:mod:`pipeline.viz.player.scenes`) goes in as JSON in a ``<script type="application/json">`` block;
the page's script and style are the package data files ``player.js`` and ``player.css`` (read with
:mod:`importlib.resources`), inlined. Nothing refers to the network: no external script, style, font or image.
The same scene gives the same bytes.
"""

from __future__ import annotations

import html
import json
from collections.abc import Iterable
from importlib import resources
from pathlib import Path

from pipeline.io.atomic import write_bytes_atomic
from pipeline.io.safe_paths import check_outputs

__all__ = ["PAGE_SUFFIXES", "check_page_output", "page_html", "write_page"]

PAGE_SUFFIXES = (".html", ".htm")


def _asset(name: str) -> str:
    return resources.files("pipeline.viz.player").joinpath(name).read_text(encoding="utf-8")


def _script_safe_json(data: dict) -> str:
    # Inside <script> only "</" could end the block early; "<!--" could open a comment state.
    text = json.dumps(data, separators=(",", ":"), sort_keys=True, allow_nan=False)
    return text.replace("</", "<\\/").replace("<!--", "<\\!--")


def page_html(scene: dict) -> str:
    """The page for ``scene`` as HTML text."""
    title = html.escape(scene.get("title") or "elastic-mocap player")
    return (
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
        f"<title>{title}</title>\n<style>\n{_asset('player.css')}\n</style>\n</head>\n<body>\n"
        f"<script id=\"player-data\" type=\"application/json\">{_script_safe_json(scene)}</script>\n"
        f"<script>\n{_asset('player.js')}\n</script>\n</body>\n</html>\n"
    )


def check_page_output(path: str | Path, inputs: Iterable[str | Path | None], what: str = "the page",
                      others: Iterable[str | Path | None] = ()) -> None:
    """Refuse, before any work, a page path that is an input, one of the job's ``others`` outputs, cannot be
    written, or does not end in .html (:func:`pipeline.io.safe_paths.check_outputs`)."""
    outs = [(Path(path), PAGE_SUFFIXES, what)] + [(Path(o), None, "an output") for o in others if o is not None]
    check_outputs(outs, inputs)


def write_page(path: str | Path, scene: dict, inputs: Iterable[str | Path | None] = ()) -> Path:
    """Check ``path`` (:func:`check_page_output`) and write the page there atomically; returns the path."""
    check_page_output(path, inputs)
    return write_bytes_atomic(path, page_html(scene).encode("utf-8"))
