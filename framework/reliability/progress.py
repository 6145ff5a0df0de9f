"""Progress bars of long steps: on standard error, and silent unless that is a terminal.

``progress(total, desc)`` is the one hook the core offers to plugins (as
``robustrel.plugin.progress``): a context manager whose ``update(n)`` advances a `tqdm
<https://tqdm.github.io>`_ bar.  The bar is drawn only when standard error is a terminal, so a
pipe, a file, a notebook's captured output or a test run see nothing; ``ROBUSTREL_PROGRESS=0``
switches every bar off even in a terminal.  A finished bar is erased (``leave=False``), so that
what stays on the screen is the results.

:func:`terminal_text` is how any name reaches a terminal, a bar's label included: its control
characters escaped, so that a name cannot move the cursor, colour the screen or start a line.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import unicodedata
from collections.abc import Iterator
from typing import Any

from tqdm import tqdm

__all__ = ["Progress", "progress", "progress_enabled", "terminal_text"]

#: Values of ``ROBUSTREL_PROGRESS`` that switch the bars off.
OFF = ("0", "off", "no", "false")


_ESCAPES = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _escaped(ch: str) -> str:
    if ch in _ESCAPES:
        return _ESCAPES[ch]
    kind = unicodedata.category(ch)
    if kind[0] != "C" and kind not in ("Zl", "Zp"):  # not a control, format or line break
        return ch
    code = ord(ch)
    return f"\\x{code:02x}" if code < 0x100 else (
        f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}")


def terminal_text(text: object) -> str:
    """``text`` as it is safe to show on a terminal: every control or format character (a
    newline, a tab, an ANSI escape ``\\x1b``, a bidirectional override, a zero-width
    character) written as its escape (``\\n``, ``\\x1b``, ``\\u202e``), so that the text stays
    on its line and in its cell and cannot move the cursor or colour the screen.

    Parameters
    ----------
    text : object
        A name, a message, a path (``str(text)`` is shown).

    Examples
    --------
    >>> print(terminal_text("lqr\\n\\x1b[31mform"))
    lqr\\n\\x1b[31mform
    """
    text = str(text)
    if text.isprintable():
        return text
    return "".join(map(_escaped, text))


def progress_enabled() -> bool:
    """Whether bars are drawn: standard error is a terminal and ``ROBUSTREL_PROGRESS`` is not
    ``0``."""
    if os.environ.get("ROBUSTREL_PROGRESS", "").strip().lower() in OFF:
        return False
    try:
        return bool(sys.stderr.isatty())
    except (AttributeError, ValueError):  # no stream, or a closed one
        return False


class Progress:
    """The handle of one bar (it does nothing when the bar is not drawn).

    Parameters
    ----------
    bar : tqdm or None
        The bar, or None when none is drawn.
    """

    def __init__(self, bar: Any) -> None:
        self._bar = bar

    @property
    def shown(self) -> bool:
        """Whether the bar is drawn."""
        return self._bar is not None

    def update(self, n: float = 1) -> None:
        """Advance the bar by ``n`` steps.

        Parameters
        ----------
        n : float
            Steps done since the last update.
        """
        if self._bar is not None:
            self._bar.update(n)

    def describe(self, text: str) -> None:
        """Change the bar's label (the step now running).

        Parameters
        ----------
        text : str
            The new label.
        """
        if self._bar is not None:
            self._bar.set_description_str(terminal_text(text))


@contextlib.contextmanager
def progress(total: float | None, desc: str, *, unit: str = "it") -> Iterator[Progress]:
    """A progress bar of ``total`` steps on standard error, drawn only in a terminal.

    Parameters
    ----------
    total : float or None
        Steps expected (None or infinite when unknown).
    desc : str
        Its label.
    unit : str
        What a step is (``"sample"``, ``"analysis"``).

    Yields
    ------
    Progress
        Call ``update(n)`` after each ``n`` steps.

    Examples
    --------
    >>> with progress(3, "batches") as bar:
    ...     for _ in range(3):
    ...         bar.update(1)
    """
    if not progress_enabled():
        yield Progress(None)
        return
    known = total is not None and math.isfinite(total)
    bar = tqdm(total=total if known else None, desc=terminal_text(desc), unit=unit,
               file=sys.stderr, leave=False, dynamic_ncols=True)
    try:
        yield Progress(bar)
    finally:
        bar.close()
