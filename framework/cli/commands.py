"""The ``robustrel`` command line: reproduce the paper, compare back-ends, list them, check and
run problem files.

``main(argv)`` runs it from Python as the console script does; the parser, with every option's
value checked as it is parsed, is :mod:`robustrel.cli.parser`; ``compare`` and ``run`` are
:mod:`robustrel.cli.studies`.

Discipline: every error is one line on standard error (``robustrel: error: ...``); the exit
status is 0 when every analysis answered, 1 when one failed (or a report could not be
written), 2 after a wrong input, 130 after Ctrl-C (:data:`~robustrel.cli.parser.EXIT_STATUS`).
Every input (each back-end built with its options, each output path and page name) is checked
before the first analysis; the files are written (atomically: a temporary file beside each,
then a rename) before anything is printed, so that a closed standard output loses nothing.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence

from robustrel.cli.ending import Ending, finish
from robustrel.cli.interrupts import EXIT_INTERRUPTED, commands_handle_interrupts, guard_start
from robustrel.cli.outputs import (
    JsonRecords,
    OutputPlan,
    check_html,
    command_line,
    has_matplotlib,
)
from robustrel.cli.parser import UsageError, build_parser
from robustrel.cli.studies import compare_command, load_study_file, run_command
from robustrel.cli.terminal import EXIT_FAILED, EXIT_USAGE, close_stdout, fail, say
from robustrel.errors import AnalysisError, ModelError, RobustrelError
from robustrel.problem_files.text import ProblemFileError
from robustrel.reliability.progress import terminal_text
from robustrel.reports.atomic_files import atomic_write_text, write_target

__all__ = ["main"]


def _reproduce_checks(args: argparse.Namespace) -> None:
    """Every input of ``reproduce`` before the first analysis: the outputs, the extras, the
    back-end (built, so that a broken one fails now)."""
    from robustrel.reliability.registry import get_registry

    plan = OutputPlan(files={"--json": args.json},
                      folders={"--figures": args.figures, "--html": args.html},
                      examples={"--json": "out.json"})
    plan.check_paths()
    if args.figures and not has_matplotlib():  # the figures are drawn after the tables
        raise ModelError("--figures needs matplotlib: install the extra with python -m pip "
                         "install 'robustrel[plot]', or leave --figures out")
    check_html(args.html)
    if args.html:
        from robustrel.cli.html_pages import check_page

        plan.pages["--html"] = check_page(args.html, f"reproduce {args.example} "
                                                     f"({args.method})")
    plan.check_whole()
    try:
        get_registry().create(args.method)  # an unknown method fails here, with the names
    except (TypeError, ValueError, AttributeError) as exc:
        raise UsageError(f"--method {args.method}: the back-end cannot be built: {exc}"
                         ) from None


def _reproduce(args: argparse.Namespace) -> int:
    from robustrel.paper.reproduction import format_records, reproduce

    _reproduce_checks(args)
    t0 = time.perf_counter()
    records = reproduce(args.example, method=args.method)
    elapsed = time.perf_counter() - t0
    ending = Ending([r.to_dict() for r in records], lines=[
        f"robustrel reproduce {args.example}: the paper's value, ours and the difference",
        format_records(records)])
    ending.lines += [f"note: {n}" for n in dict.fromkeys(
        r.extra["method_note"] for r in records if "method_note" in r.extra)]
    ending.lines.append(f"\n{len(records)} numbers in {elapsed:.1f} s")
    if args.figures:
        from pathlib import Path

        from robustrel.paper.reproduction import figures

        def draw() -> list[str]:
            Path(args.figures).mkdir(exist_ok=True)
            return figures(args.example, args.figures)

        ending.writers.append((f"--figures {args.figures}", draw))
    if args.html:
        from robustrel.cli.html_pages import reproduce_report

        ending.writers.append((f"--html {args.html}", lambda: reproduce_report(
            args.example, records, args.html, command=command_line(args),
            method=args.method)))
    return finish(JsonRecords(args.json, len(records)), ending, traceback=args.traceback)


def _backends(args: argparse.Namespace) -> int:
    from robustrel.reliability.registry import get_registry

    plan = OutputPlan(files={"--json": args.json}, examples={"--json": "backends.json"})
    plan.check_paths()
    reg = get_registry()
    infos = [i.to_dict() for i in reg.info()]
    if args.json:
        write_target(args.json).parent.mkdir(exist_ok=True)
        atomic_write_text(args.json, json.dumps(infos, indent=1))
    lines = [f"{'name':<18} {'method':<10} {'plugin':<14} {'version':<9} capabilities"]
    lines += [f"{i['name']:<18} {i['method']:<10} {i['plugin']:<14} {i['version']:<9} "
              f"{', '.join(i['capabilities'])}" for i in infos]
    broken = reg.broken()
    lines += [f"(broken plugin {name}: {error})" for name, error in broken.items()]
    lines += [f"(skipped plugin {name}: {why})" for name, why in reg.skipped().items()
              if name not in broken]
    if args.json:
        lines.append(f"wrote {args.json}")
    say(*lines)
    return 0


def _check(args: argparse.Namespace) -> int:
    say(terminal_text(load_study_file(args.file).summary()))
    return 0


def _parser() -> argparse.ArgumentParser:
    return build_parser({"reproduce": _reproduce, "compare": compare_command,
                         "backends": _backends, "check": _check, "run": run_command})


def _run(args: argparse.Namespace) -> int:
    """Run the command; every failure becomes one line on standard error and a status."""
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        fail("interrupted")
        return EXIT_INTERRUPTED
    except ProblemFileError as exc:
        for line in exc.lines():  # every error of the file, one line each
            fail(line)
        return EXIT_USAGE
    except AnalysisError as exc:  # an analysis the command needed whole failed
        fail(exc)
        return EXIT_FAILED
    except RobustrelError as exc:
        fail(exc)
        return EXIT_USAGE
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        fail(f"{where}{exc.strerror or exc}")
        return EXIT_FAILED
    except Exception as exc:
        if args.traceback:
            raise
        fail(f"internal error {type(exc).__name__}: {exc} (rerun with --traceback for "
             "the details and report it)")
        return EXIT_FAILED


def _parse_and_run(argv: list[str]) -> int:
    try:
        args = _parser().parse_args(argv)
        args.argv = argv
    except UsageError as exc:
        fail(exc)
        return EXIT_USAGE
    except SystemExit as exc:  # --help, --version
        return exc.code if isinstance(exc.code, int) else 0
    return _run(args)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``robustrel`` console script.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (``sys.argv[1:]`` by default).

    Returns
    -------
    int
        The exit status: 0 when every analysis answered; 1 when one failed, a report could
        not be written, or an unexpected error; 2 after a wrong input (nothing run or
        written); 130 after an interrupt.  Every error is one line on standard error.
    """
    guard_start()
    argv = list(sys.argv[1:] if argv is None else argv)
    with commands_handle_interrupts():
        try:
            return _parse_and_run(argv)
        except KeyboardInterrupt:  # while parsing, or while saying so
            fail("interrupted")
            return EXIT_INTERRUPTED
        except BrokenPipeError:  # --help into a closed pipe: nothing left to say
            close_stdout()
            return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
