"""What the commands show: results on standard output, errors and progress on standard error.

Every line goes through here.  A name on it is escaped
(:func:`~robustrel.reliability.progress.terminal_text`), so that a controller named with a
newline and an ANSI escape cannot forge a row; an error is one line.  Standard output closed by
its reader (``robustrel run p.toml | head``: a broken pipe) ends the printing quietly: the
commands write their files before they print, so nothing is lost, and the exit status stays the
command's.
"""

from __future__ import annotations

import contextlib
import os
import sys

from robustrel.reliability.progress import terminal_text

__all__ = ["EXIT_FAILED", "EXIT_OK", "EXIT_USAGE", "close_stdout", "fail", "note", "say",
           "warn"]

#: Every analysis answered, every file was written.
EXIT_OK = 0
#: An analysis failed (an error, or a ``failed`` status), or a report could not be written.
EXIT_FAILED = 1
#: A wrong input: an argument, an option of a back-end, an output path, a problem file.
#: Nothing was run or written.
EXIT_USAGE = 2


class _Stdout:
    """Whether standard output still has a reader."""

    closed = False


def _one_line(text: object) -> str:
    return terminal_text(" ".join(str(text).split()))


def close_stdout() -> None:
    """After a broken pipe: standard output goes to the null device (so that the interpreter's
    last flush does not fail again) and nothing more is printed."""
    _Stdout.closed = True
    with contextlib.suppress(OSError, ValueError, AttributeError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)


def say(*lines: str) -> None:
    """Print result lines on standard output (already formatted; names escaped by the
    caller's table); nothing once standard output is closed.

    Parameters
    ----------
    *lines : str
        The lines.
    """
    if _Stdout.closed:
        return
    try:
        for line in lines:
            print(line)
        sys.stdout.flush()
    except BrokenPipeError:
        close_stdout()


def _to_stderr(line: str) -> None:
    with contextlib.suppress(BrokenPipeError, OSError, ValueError):
        print(line, file=sys.stderr, flush=True)


def fail(text: object) -> None:
    """One line ``robustrel: error: ...`` on standard error.

    Parameters
    ----------
    text : object
        What went wrong and what to do (its whitespace made single spaces).
    """
    _to_stderr(f"robustrel: error: {_one_line(text)}")


def warn(text: object) -> None:
    """One line ``robustrel: warning: ...`` on standard error.

    Parameters
    ----------
    text : object
        The warning.
    """
    _to_stderr(f"robustrel: warning: {_one_line(text)}")


def note(text: object) -> None:
    """One progress line on standard error (e.g. ``comparing ...``).

    Parameters
    ----------
    text : object
        The line.
    """
    _to_stderr(_one_line(text))
