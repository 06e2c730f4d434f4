"""The self-contained HTML player (issue #18): one page that plays clips, retimes, blends and the four-method
comparison in any browser, offline.

- :mod:`~pipeline.viz.player.encoding`: float32 arrays, byte-shuffled, gzipped, base64 (and back);
- :mod:`~pipeline.viz.player.clip_data`: one clip's drawn points from the forward kinematics (metres, Y up),
  bones, landmark markers and foot contacts;
- :mod:`~pipeline.viz.player.scenes`: the pages' data for ``view``, ``retime --view``, ``blend --view`` and
  ``compare`` (clips, warps, metrics table);
- :mod:`~pipeline.viz.player.page`: the HTML, with the page's script and style (``player.js``, ``player.css``,
  package data) inlined.
"""

from pipeline.viz.player.page import page_html, write_page

__all__ = ["page_html", "write_page"]
