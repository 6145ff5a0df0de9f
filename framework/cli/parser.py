"""The parser of the ``robustrel`` command line: its commands and their options.

An option two commands share is defined once here (the same help, the same parsing, the same
errors), and every value is checked as it is parsed: a wrong one is refused before any command
starts, whatever other options are given (``--html-samples 1`` without ``--html`` included).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import math
import re
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, NoReturn

from robustrel.errors import RobustrelError

__all__ = ["BUILT_IN_EXAMPLES", "DEFAULT_TIMEOUT_S", "EXIT_STATUS", "UsageError",
           "backend_options", "build_parser", "version"]

#: Default deadline of each back-end in ``compare``, seconds.
DEFAULT_TIMEOUT_S = 600.0
#: The built-in examples ``compare`` runs without a problem file.
BUILT_IN_EXAMPLES = ("spencer1994-sdof",)
#: The exit status of every command, as ``--help`` shows it (and docs/reference/cli.md).
EXIT_STATUS = """\
exit status:
  0    every analysis answered and every file was written
  1    an analysis failed (an error, or the status 'failed'), or a report could not be
       written; every analysis that finished is written (--json first)
  2    a wrong input (an argument, a back-end or its option, an output path or name, a
       problem file): said on one line before anything is run or written
  130  interrupted (Ctrl-C): what finished is written and marked 'interrupted: k of n
       analyses'"""


class UsageError(RobustrelError, ValueError):
    """A command-line argument is wrong; the message says which and how to fix it."""


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (no usage block), raised, not exited."""

    def error(self, message: str) -> NoReturn:
        # a value check's message starts with its option's name: not "argument --seed: --seed"
        named = re.fullmatch(r"argument ([^:]+): (.*)", message, flags=re.S)
        if named and named.group(2).startswith(named.group(1).split("/")[-1] + " "):
            message = named.group(2)
        raise UsageError(f"{message} (see '{self.prog} --help')")


def version() -> str:
    """The installed version of robustrel (the package's own where no metadata is installed)."""
    try:
        return importlib.metadata.version("robustrel")
    except importlib.metadata.PackageNotFoundError:
        from robustrel import __version__

        return __version__


def _integer(option: str, low: int, what: str, example: str) -> Callable[[str], int]:
    """The parser of an integer option of at least ``low``; its error names the option, the
    value given and an example."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = low - 1
        if value < low:
            raise argparse.ArgumentTypeError(f"{option} must be {what}, got {text!r}; e.g. "
                                             f"{example}")
        return value
    return parse


def _timeout(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(
            f"--timeout must be a positive number of seconds, got {text}; give a finite "
            f"deadline for each back-end, e.g. --timeout 3600 (default {DEFAULT_TIMEOUT_S:g})")
    return value


def _study(text: str) -> str:
    """``compare``'s study: a built-in example's name, or a problem file that exists."""
    if text in BUILT_IN_EXAMPLES or Path(text).is_file():
        return text
    raise argparse.ArgumentTypeError(
        f"{text!r} is neither a built-in example ({', '.join(BUILT_IN_EXAMPLES)}) nor a "
        "problem file that exists; give one, e.g. robustrel compare spencer1994-sdof or "
        "robustrel compare examples/amd_building.toml")


def _backend_option(text: str) -> tuple[str, str, object]:
    """``BACKEND.OPTION=VALUE`` as (back-end, option, value); the value read as JSON (a
    number, ``true``, ``null``, a list) where it is JSON, as text otherwise."""
    key, equals, value = text.partition("=")
    backend, dot, option = key.partition(".")
    if not (equals and dot and backend.strip() and option.strip()):
        raise argparse.ArgumentTypeError(f"--option {text!r} must look like "
                                         "BACKEND.OPTION=VALUE, e.g. mcs.max_samples=1000000")
    try:
        parsed: object = json.loads(value)
    except json.JSONDecodeError:
        parsed = value
    return backend.strip(), option.strip(), parsed


def backend_options(items: Iterable[tuple[str, str, object]]) -> dict[str, dict[str, object]]:
    """The ``--option`` values of a command by back-end (the last of a repeated option wins).

    Parameters
    ----------
    items : iterable of (str, str, object)
        (back-end, option, value), as parsed.
    """
    out: dict[str, dict[str, object]] = {}
    for backend, option, value in items:
        out.setdefault(backend, {})[option] = value
    return out


def _backend_arguments(p: argparse.ArgumentParser, *, seed_default: int | None,
                       seed_default_text: str) -> None:
    """``--option`` and ``--seed``: what reaches every back-end of the command, and is
    recorded in each result."""
    p.add_argument("--option", action="append", default=[], type=_backend_option,
                   metavar="BACKEND.OPTION=VALUE",
                   help="back-end option, e.g. mcs.max_samples=1000000 (repeatable; the value "
                        "is read as JSON where it is JSON, as text otherwise; recorded in each "
                        "result's options)")
    p.add_argument("--seed", default=seed_default, metavar="SEED",
                   type=_integer("--seed", 0, "a non-negative integer", "--seed 0"),
                   help="seed of every back-end's random generator, a non-negative integer, "
                        f"recorded in each result (default: {seed_default_text})")


def _execution_arguments(p: argparse.ArgumentParser, *, checkpoint: bool) -> None:
    """``--workers``, ``--scheduler`` and ``--executor``: where the analyses run; and
    ``--checkpoint``: where finished sampling chunks are kept."""
    p.add_argument("--workers", metavar="N", type=_integer(
        "--workers", 1, "a whole number of workers >= 1", "--workers 2"),
        help="run the analyses as tasks on N workers: a local Dask cluster on the loopback "
             "interface (the dask extra), or N local processes with --executor processes")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the analyses as tasks on a running Dask cluster, e.g. "
                        "tcp://10.0.0.5:8786")
    p.add_argument("--executor", choices=["serial", "processes", "dask"],
                   help="where the tasks run (default: dask with --workers or --scheduler, "
                        "else serial)")
    if checkpoint:
        p.add_argument("--checkpoint", metavar="FILE",
                       help="write every finished analysis (and, in a serial run, every "
                            "finished sampling chunk) to FILE; the same command run again "
                            "after a kill resumes from it")


def _html_arguments(p: argparse.ArgumentParser, *, samples: bool = True) -> None:
    from robustrel.reports.html import DEFAULT_SAMPLES

    p.add_argument("--html", metavar="DIR", help="also write a self-contained HTML report "
                                                 "(one page, figures inline) in DIR (created "
                                                 "if missing)")
    if samples:  # None when not given: the command warns that it needs --html
        p.add_argument("--html-samples", metavar="N", type=_integer(
            "--html-samples", 2, "an integer of at least 2 (the Monte Carlo samples of the "
            "report's figures)", f"--html-samples {DEFAULT_SAMPLES} (the default)"),
            help="with --html: Monte Carlo samples per controller drawn for the report's "
                 f"figures (at least 2; default: {DEFAULT_SAMPLES})")


def _reproduce_command(sub: Any) -> argparse.ArgumentParser:
    r = sub.add_parser("reproduce", help="recompute a paper example next to the published values",
                       epilog=EXIT_STATUS, formatter_class=argparse.RawDescriptionHelpFormatter)
    r.add_argument("example", choices=["spencer1994-sdof", "spencer1994-3dof"])
    r.add_argument("--json", metavar="FILE", help="write one JSON record per number")
    r.add_argument("--method", default="sorm", help="back-end for the tables (default: sorm)")
    r.add_argument("--figures", metavar="DIR", help="also write the paper's Monte Carlo figures "
                                                    "in DIR (created if missing)")
    _html_arguments(r, samples=False)  # the paper's figures keep the paper's sample sizes
    return r


def _compare_command(sub: Any) -> argparse.ArgumentParser:
    c = sub.add_parser("compare", help="answer one problem with every back-end, side by side",
                       epilog=EXIT_STATUS, formatter_class=argparse.RawDescriptionHelpFormatter)
    c.add_argument("example", metavar="EXAMPLE_OR_FILE", type=_study,
                   help="a built-in example (spencer1994-sdof) or a problem file (FILE.toml, "
                        "see docs/problem-files.md)")
    c.add_argument("--controller", default="all",
                   help="one controller, or all (default); spencer1994-sdof has lqr, phase, "
                        "kalman, a problem file its own")
    c.add_argument("--limit-state", default="all",
                   help="one limit state, or all (default); spencer1994-sdof has stability, "
                        "rms_displacement, rms_control, a problem file its own")
    c.add_argument("--backends", help="comma-separated back-end names (default: all registered)")
    _backend_arguments(c, seed_default=None,
                       seed_default_text="0, or the problem file's seed")
    c.add_argument("--timeout", type=_timeout, default=DEFAULT_TIMEOUT_S, metavar="SECONDS",
                   help="deadline of each back-end, run in its own worker process "
                        f"(default: {DEFAULT_TIMEOUT_S:g})")
    _execution_arguments(c, checkpoint=False)
    c.add_argument("--json", metavar="FILE", help="write one JSON record per (case, back-end)")
    c.add_argument("--markdown", metavar="FILE", help="write a Markdown report with PNG figures "
                                                      "beside it (its folder created if missing)")
    _html_arguments(c)
    return c


def _run_command(sub: Any) -> argparse.ArgumentParser:
    f = sub.add_parser("run", help="run a problem file: every controller, limit state and "
                                   "back-end it states",
                       epilog=EXIT_STATUS, formatter_class=argparse.RawDescriptionHelpFormatter)
    f.add_argument("file", help="the problem file (see docs/problem-files.md)")
    f.add_argument("--json", metavar="OUT", help="write one JSON record per analysis")
    f.add_argument("--backends", help="comma-separated back-end names replacing the file's "
                                      "(their options from the file where it gives them)")
    _backend_arguments(f, seed_default=None,
                       seed_default_text="the file's seed, 0 where it states none")
    _execution_arguments(f, checkpoint=True)
    _html_arguments(f)
    return f


def build_parser(commands: Mapping[str, Callable[[argparse.Namespace], int]]
                 ) -> argparse.ArgumentParser:
    """The parser of the ``robustrel`` command line.

    Parameters
    ----------
    commands : mapping name -> callable
        The function of each command (``reproduce``, ``compare``, ``backends``, ``check``,
        ``run``), set as the parsed arguments' ``func``.
    """
    p = _Parser(prog="robustrel", description=(
        "Reliability-based robustness of controlled structures (Spencer et al. 1994)."),
        epilog=EXIT_STATUS, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"%(prog)s {version()}",
                   help="print robustrel's version and exit")
    p.add_argument("--traceback", action="store_true",
                   help="show the full traceback of an unexpected error")
    sub = p.add_subparsers(dest="command", required=True)
    _reproduce_command(sub).set_defaults(func=commands["reproduce"])
    _compare_command(sub).set_defaults(func=commands["compare"])
    b = sub.add_parser("backends", help="list registered back-ends (and broken plugins)")
    b.add_argument("--json", metavar="FILE", help="write the list as JSON")
    b.set_defaults(func=commands["backends"])
    k = sub.add_parser("check", help="check a problem file (TOML) without computing anything")
    k.add_argument("file", help="the problem file (see docs/problem-files.md)")
    k.set_defaults(func=commands["check"])
    _run_command(sub).set_defaults(func=commands["run"])
    return p
