"""How a command that analyses ends: its files written first, then what it prints, then its
exit status.

The order is what keeps every answer: the ``--json`` file (already written after each
analysis) is written a last time, whole; then each report, one failing costing only itself;
only then does anything go to standard output, so that a reader closing it early (``| head``)
loses no file.  An interrupted command says so on the first line it prints and in every JSON
record: ``interrupted: 3 of 12 analyses``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from robustrel.cli.interrupts import EXIT_INTERRUPTED
from robustrel.cli.outputs import JsonRecords, Reports
from robustrel.cli.terminal import EXIT_FAILED, EXIT_OK, fail, say
from robustrel.reliability.progress import terminal_text

__all__ = ["Ending", "finish"]

Writer = Callable[[], Iterable[str | Path] | str | Path | None]


@dataclass
class Ending:
    """What a command has to write and print once its analyses are over.

    Attributes
    ----------
    records : sequence of mapping
        The JSON records of the analyses.
    lines : list of str
        What it prints (the tables, a summary), names escaped.
    writers : list of (str, callable)
        Each report (``"--html DIR"``) and the function that writes it, returning its files.
    interrupted : str
        ``"interrupted: 3 of 12 analyses"`` after an interrupt, else empty.
    failed : str
        Why some analysis failed (``"2 of 12 analyses failed"``), else empty.
    """

    records: Sequence[Mapping[str, Any]]
    lines: list[str] = field(default_factory=list)
    writers: list[tuple[str, Writer]] = field(default_factory=list)
    interrupted: str = ""
    failed: str = ""


def finish(log: JsonRecords, ending: Ending, *, traceback: bool = False) -> int:
    """Write the JSON and the reports, then print, then return the exit status.

    Parameters
    ----------
    log : JsonRecords
        The command's ``--json`` file.
    ending : Ending
        What to write and print.
    traceback : bool
        Re-raise a report's error (``--traceback``).

    Returns
    -------
    int
        130 after an interrupt; 1 when an analysis failed or a file could not be written;
        0 otherwise.
    """
    reports = Reports(traceback=traceback)
    if log.path:
        path = log.path

        def write_json() -> str:
            log.finish(ending.records, ending.interrupted)
            return path

        reports.attempt(f"--json {path}", write_json)
        if log.problem and not reports.failures:
            reports.failures.append(f"--json {path}: {log.problem}")
    kept = log.path if log.path and str(log.path) in reports.written else ""
    for what, write in ending.writers:
        reports.attempt(what, write, kept=kept)
    head = [ending.interrupted] if ending.interrupted else []
    say(*head, *ending.lines, *(f"wrote {terminal_text(f)}" for f in reports.written))
    for line in reports.failures:
        fail(line)
    if ending.interrupted:
        fail(f"{ending.interrupted} finished; what finished is printed and written")
        return EXIT_INTERRUPTED
    if ending.failed:
        fail(f"{ending.failed}; the rows say why")
    return EXIT_FAILED if reports.failures or ending.failed else EXIT_OK
