"""Ctrl-C on the command line, at any moment: one line on standard error and exit status 130.

A command handles an interrupt itself (it writes what finished, then says so); before it runs,
while Python imports robustrel (numpy, SciPy, python-control: seconds on a cold start), and
after it returns, there is nothing to keep, so :func:`guard_start` makes SIGINT end the process
at once with the one line, instead of a traceback through the imports and death by the signal.
This module imports nothing but the standard library's ``os``, ``signal`` and ``sys``, so that
the guard can be installed before the heavy imports (the first lines of ``robustrel``'s
``__init__``, when the process is the command line).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Iterator
from types import FrameType

__all__ = ["EXIT_INTERRUPTED", "commands_handle_interrupts", "guard_start",
           "is_command_line"]

#: Exit status after an interrupt (128 + SIGINT), as shells report it.
EXIT_INTERRUPTED = 130
_LINE = b"robustrel: error: interrupted\n"


def _exit_at_once(signum: int, frame: FrameType | None) -> None:
    """SIGINT outside a command: the line, then exit 130 (nothing to write, nothing lost)."""
    with contextlib.suppress(OSError):
        os.write(2, _LINE)
    os._exit(EXIT_INTERRUPTED)


def is_command_line() -> bool:
    """Whether this process is the ``robustrel`` command line (the console script or
    ``python -m robustrel``), not a program that imports robustrel."""
    argv = list(getattr(sys, "orig_argv", ()))
    for i, arg in enumerate(argv[:-1]):
        if arg == "-m" and argv[i + 1] == "robustrel":
            return True
    if "-mrobustrel" in argv:
        return True
    script = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else ""
    return script in ("robustrel", "robustrel.exe", "robustrel-script.py")


def guard_start() -> None:
    """On the command line, make SIGINT exit at once with one line and status 130, until a
    command takes it over (:func:`commands_handle_interrupts`); elsewhere do nothing.

    Only Python's own handler is replaced: a program that installed its own keeps it.
    """
    if is_command_line() and signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        with contextlib.suppress(ValueError):  # not the main thread
            signal.signal(signal.SIGINT, _exit_at_once)


@contextlib.contextmanager
def commands_handle_interrupts() -> Iterator[None]:
    """Inside, SIGINT raises :class:`KeyboardInterrupt` (the command writes what finished and
    says so); after, the guard of :func:`guard_start` is back (where it was installed)."""
    guarded = signal.getsignal(signal.SIGINT) is _exit_at_once
    if guarded:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        if guarded:
            signal.signal(signal.SIGINT, _exit_at_once)
