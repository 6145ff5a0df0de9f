"""matplotlib figures as SVG markup to embed in an HTML page.

Text stays text (``svg.fonttype = none``), so a reader can select and search it and a parameter
name is written, escaped, by matplotlib's SVG writer; a ``$`` in a name is escaped here so that
matplotlib does not read it as mathematics.  Every ``id`` of a figure gets the figure's own prefix
so that several figures can share one page.  Needs matplotlib (extra ``plot``).
"""

from __future__ import annotations

import io
import re
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["SVG_STYLE", "figure_svg", "new_figure", "plain", "svg_markup"]

#: matplotlib settings of every figure of a page: text kept as text, ids reproducible.
SVG_STYLE = {"svg.fonttype": "none", "svg.hashsalt": "robustrel"}

_ID = re.compile(r'\bid="([^"]+)"')


def plain(text: object) -> str:
    """``text`` as matplotlib should draw it, literally (no mathematics between ``$`` signs).

    Parameters
    ----------
    text : object
        A label, a parameter name, a title.
    """
    return str(text).replace("$", r"\$")


@contextmanager
def new_figure(width: float, height: float, ncols: int = 1) -> Iterator[tuple[Any, Any]]:
    """A matplotlib figure and its axes (off-screen, closed on leaving).

    Parameters
    ----------
    width, height : float
        Size in inches.
    ncols : int
        Axes side by side.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    with matplotlib.rc_context({**SVG_STYLE, "font.size": 9, "axes.titlesize": 10}):
        fig, axes = plt.subplots(1, ncols, figsize=(width, height), squeeze=True)
        try:
            yield fig, axes
        finally:
            plt.close(fig)


def figure_svg(fig: Any, prefix: str, *, title: str) -> str:
    """The SVG element of ``fig``, scaled to its container, its ids prefixed.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    prefix : str
        Unique on the page (letters, digits, ``-``).
    title : str
        What the figure shows, for a screen reader (the element's ``aria-label``).
    """
    buf = io.StringIO()
    fig.savefig(buf, format="svg", bbox_inches="tight", metadata={"Date": None})
    return svg_markup(buf.getvalue(), prefix, title=title)


def svg_markup(text: str, prefix: str, *, title: str) -> str:
    """An SVG document written by matplotlib as an element to embed: no XML header, scaled to
    its container, its ids prefixed, labelled.

    Parameters
    ----------
    text : str
        The SVG document.
    prefix : str
        Unique on the page (letters, digits, ``-``).
    title : str
        What the figure shows (the element's ``aria-label``).
    """
    text = text[text.index("<svg"):]
    for old in set(_ID.findall(text)):
        new = f"{prefix}-{old}"
        text = (text.replace(f'id="{old}"', f'id="{new}"').replace(f"#{old})", f"#{new})")
                .replace(f'href="#{old}"', f'href="#{new}"'))
    label = (title.replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;")
             .replace(">", "&gt;"))
    return re.sub(r'<svg ([^>]*?)width="[^"]*" height="[^"]*"',
                  lambda m: f'<svg {m.group(1)}role="img" aria-label="{label}" '
                            'class="figure-svg"', text, count=1)
