"""The files of a command: every one checked before the first analysis, the JSON written after
each analysis, the reports after the last, all of them before anything is printed.

A report that cannot be drawn or written costs only itself: the JSON already holds every
analysis, the other reports are written, and the command ends with one line saying which
report failed and a non-zero status (:data:`~robustrel.cli.terminal.EXIT_FAILED`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from robustrel.cli.parser import UsageError
from robustrel.errors import ModelError
from robustrel.reports.atomic_files import (
    atomic_write_text,
    check_distinct,
    check_name_length,
    check_not_input,
    check_output_path,
    write_target,
)

__all__ = ["JsonRecords", "OutputPlan", "Reports", "analyses", "check_html", "check_output_file",
           "check_output_folder", "command_line", "has_matplotlib", "html_samples",
           "progress_text", "warn_unused"]


def has_matplotlib() -> bool:
    """Whether matplotlib can be imported (the figures need it)."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def check_output_folder(folder: str, option: str) -> None:
    """Refuse an output folder (``--html``, ``--figures``) that cannot be made: one missing is
    created when it is written, in a folder that exists and is writable.

    Parameters
    ----------
    folder : str
        The folder.
    option : str
        The option that named it.
    """
    check_output_path(folder, option, directory=True)


def check_output_file(path: str | None, option: str, *, example: str) -> None:
    """Refuse an output file that cannot be written: a name ending in a separator (a folder),
    a file whose folder cannot be made (a missing folder is made when the file is written, in
    a folder that exists and is writable), a name too long for the file system.

    Parameters
    ----------
    path : str or None
        The file (nothing to check when None).
    option : str
        The option that named it.
    example : str
        A file name for the message, e.g. ``"out.json"``.
    """
    if not path:
        return
    if path.endswith(("/", os.sep)):
        raise UsageError(f"{option} {path}: names a folder; give a file's name, e.g. "
                         f"{option} {os.path.join(path, example)}")
    folder = write_target(path).parent
    if not folder.is_dir():
        try:
            check_output_folder(str(folder), option)
        except ModelError as exc:  # named as given, with the folder that is wrong
            raise ModelError(str(exc).replace(f"{option} {folder}:",
                                              f"{option} {path} (its folder {folder}):", 1)
                             ) from None
        check_name_length(folder.parent, folder.name, f"{option} {path}")
        check_name_length(folder.parent, write_target(path).name, f"{option} {path}")
    else:
        check_output_path(path, option)


def analyses(n: int) -> str:
    """``"1 analysis"``, ``"12 analyses"``.

    Parameters
    ----------
    n : int
        How many.
    """
    return f"{n} analys{'i' if n == 1 else 'e'}s"


def progress_text(done: int, planned: int) -> str:
    """``"3 of 12 analyses"``.

    Parameters
    ----------
    done, planned : int
        Analyses finished, and planned.
    """
    return f"{done} of {analyses(planned)}"


@dataclass
class OutputPlan:
    """Every file a command writes, by the option that names it, checked as a whole.

    Attributes
    ----------
    files : mapping option -> path
        The output files (``--json``, ``--markdown``), None where not given.
    folders : mapping option -> path
        The output folders (``--html``, ``--figures``), None where not given.
    pages : mapping option -> Path
        The files written into folders (the HTML page), once known.
    inputs : tuple of str
        The files the command reads (its problem file): never written.
    examples : mapping option -> str
        A file name for each option's message.
    """

    files: Mapping[str, str | None]
    folders: Mapping[str, str | None] = field(default_factory=dict)
    pages: dict[str, Path] = field(default_factory=dict)
    inputs: tuple[str, ...] = ()
    examples: Mapping[str, str] = field(default_factory=dict)

    def check_paths(self) -> None:
        """Each file and folder on its own: writable, not a folder where a file is wanted."""
        for option, path in self.files.items():
            check_output_file(path, option, example=self.examples.get(option, "out"))
        for option, folder in self.folders.items():
            if folder:
                check_output_folder(folder, option)

    def check_whole(self) -> None:
        """Together, once the inputs and pages are known: no output over an input, no two
        outputs one file."""
        named = {f"{option} {path}": path for option, path in self.files.items() if path}
        named.update({f"{option} page {path}": path for option, path in self.pages.items()})
        for what, path in named.items():
            check_not_input(path, what, self.inputs)
        check_distinct(named)


class JsonRecords:
    """The ``--json`` file of a command: rewritten whole, atomically, after each analysis, so
    that what finished is on disk before anything else happens.

    While the command runs, each record carries ``"incomplete"`` (how many analyses the file
    holds of those planned); the final file has the format of a complete run, one record per
    analysis, each with ``"interrupted": "interrupted: 3 of 12 analyses"`` first after an
    interrupt.

    Parameters
    ----------
    path : str or None
        The file (nothing is written when None).
    planned : int
        The analyses the command will run.
    """

    def __init__(self, path: str | None, planned: int) -> None:
        self.path = path
        self.planned = planned
        self.error = ""  # the last write that failed, while the command runs
        self.problem = ""  # what the records lack (said when the command ends)

    def _write(self, records: Sequence[Mapping[str, Any]], mark: Mapping[str, str]) -> None:
        if not self.path:
            return
        text = json.dumps([{**mark, **r} for r in records], indent=1)
        target = write_target(self.path)
        target.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.path, text)

    def update(self, records: Sequence[Mapping[str, Any]], done: int) -> None:
        """Write the records of the analyses finished so far (a failed write is kept for the
        end of the command; the analyses go on).

        Parameters
        ----------
        records : sequence of mapping
            The records so far.
        done : int
            The analyses among them that finished.
        """
        mark = {"incomplete": f"{progress_text(done, self.planned)} written; the command had "
                              "not finished"}
        try:
            self._write(records, mark)
        except OSError as exc:
            self.error = f"{exc.filename or self.path}: {exc.strerror or exc}"
        except (TypeError, ValueError) as exc:  # a value JSON cannot hold
            self.error = f"{type(exc).__name__}: {exc}"

    def finish(self, records: Sequence[Mapping[str, Any]], interrupted: str = "") -> None:
        """Write the final file.

        Parameters
        ----------
        records : sequence of mapping
            Every record.
        interrupted : str
            ``"interrupted: 3 of 12 analyses"`` after an interrupt, else empty.

        Raises
        ------
        OSError, TypeError, ValueError
            If it cannot be written (the last file written while the command ran is left).
        """
        self._write(records, {"interrupted": interrupted} if interrupted else {})
        self.error = ""


class Reports:
    """The reports of a command, written one after the other; one that fails costs only
    itself and is remembered with why.

    Parameters
    ----------
    traceback : bool
        Re-raise a report's error (``--traceback``) instead of keeping it.
    """

    def __init__(self, *, traceback: bool = False) -> None:
        self.traceback = traceback
        self.written: list[str] = []
        self.failures: list[str] = []

    def attempt(self, what: str, write: Callable[[], Iterable[str | Path] | str | Path | None],
                *, kept: str = "") -> None:
        """Run ``write``; note the files it returns, or why it failed.

        Parameters
        ----------
        what : str
            The report, as its option names it (``"--html report/"``).
        write : callable
            Writes it and returns the file (or files) written.
        kept : str
            Where the results are anyway, for the message (``"out.json"``).
        """
        try:
            files = write()
        except Exception as exc:
            if self.traceback:
                raise
            where = f"; every analysis is in {kept}" if kept else ""
            self.failures.append(f"{what}: not written: {type(exc).__name__}: {exc}{where} "
                                 "(rerun with --traceback for the details)")
            return
        if files is None:
            return
        self.written += ([str(files)] if isinstance(files, str | Path)
                         else [str(f) for f in files])


def check_html(folder: str | None) -> None:
    """Refuse an ``--html`` folder that cannot be written, or the missing extra.

    Parameters
    ----------
    folder : str or None
        The folder (nothing to check when None).
    """
    if folder:
        from robustrel.reports.html import check_html_dependencies

        check_output_folder(folder, "--html")
        check_html_dependencies()


def html_samples(args: Any) -> int:
    """The ``--html-samples`` of a command, or the report's default.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.
    """
    from robustrel.reports.html import DEFAULT_SAMPLES

    return DEFAULT_SAMPLES if args.html_samples is None else int(args.html_samples)


def command_line(args: Any) -> str:
    """The command line that made a report, as a reader would type it.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments (with ``argv``).
    """
    import shlex

    return "robustrel " + shlex.join(args.argv)


def warn_unused(args: Any) -> None:
    """A warning, once every input is checked, for an output option that does nothing
    without another (or without an extra).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.
    """
    from robustrel.cli.terminal import warn

    if getattr(args, "html_samples", None) is not None and not args.html:
        warn(f"--html-samples {args.html_samples} does nothing without --html DIR (it sizes "
             "the HTML report's figures); add --html DIR or leave it out")
    if getattr(args, "markdown", None) and not has_matplotlib():
        warn("--markdown writes the tables without their figures: they need matplotlib "
             "(python -m pip install 'robustrel[plot]')")
