"""The ``robustrel`` command line: its parser and commands, and the HTML pages the commands write.

The top layer: it may import anything in the core, never a plugin module.  This package's own
import is light (the commands are imported when :func:`main` runs), so that
:mod:`robustrel.cli.interrupts` can guard Ctrl-C before the heavy imports.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``robustrel`` console script (and of ``python -m robustrel``).

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (``sys.argv[1:]`` by default).

    Returns
    -------
    int
        The exit status: 0 when every analysis answered, 1 when one failed (or a report could
        not be written), 2 after a wrong input (nothing run, nothing written), 130 after
        Ctrl-C (what finished is written).
    """
    from robustrel.cli.interrupts import guard_start

    guard_start()
    from robustrel.cli.commands import main as run

    return run(argv)
