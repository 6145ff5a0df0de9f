"""The ``robustrel`` command line: reproduce the paper, compare back-ends, list them, check and
run problem files.

``main(argv)`` runs it from Python as the console script does.

Discipline: every error is one line on standard error (``robustrel: error: ...``) with a
non-zero exit status (2 for a wrong input, 1 for a failed file operation or an internal error,
130 for an interrupt); output paths are checked before anything is computed; every file is
written atomically (a temporary file beside it, then a rename), so an interrupted run leaves
the previous file or the complete new one.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from typing import Any, NoReturn

from ._atomic import atomic_write_text, check_output_path
from ._problem_file_text import ProblemFileError
from .errors import RobustrelError

__all__ = ["main"]

#: Exit status after an interrupt (128 + SIGINT), as shells report it.
EXIT_INTERRUPTED = 130
#: Default deadline of each back-end in ``compare``, seconds.
DEFAULT_TIMEOUT_S = 600.0


class UsageError(RobustrelError, ValueError):
    """A command-line argument is wrong; the message says which and how to fix it."""


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (no usage block), raised, not exited."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see '{self.prog} --help')")


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def _fail(text: object) -> None:
    print(f"robustrel: error: {_one_line(text)}", file=sys.stderr)


def _reproduce(args: argparse.Namespace) -> int:
    from .registry import get_registry
    from .reproduction import format_records, reproduce

    if args.json:
        check_output_path(args.json, "--json")
    if args.figures:
        check_output_path(args.figures, "--figures", directory=True)
    _check_html(args)
    get_registry().get(args.method)  # an unknown method fails before computing
    t0 = time.perf_counter()
    records = reproduce(args.example, method=args.method)
    elapsed = time.perf_counter() - t0
    print(f"robustrel reproduce {args.example}: the paper's value, ours and the difference")
    print(format_records(records))
    for note in dict.fromkeys(r.extra["method_note"] for r in records
                              if "method_note" in r.extra):
        print(f"note: {note}")
    print(f"\n{len(records)} numbers in {elapsed:.1f} s")
    if args.json:
        atomic_write_text(args.json, json.dumps([r.to_dict() for r in records], indent=1))
        print(f"wrote {args.json}")
    if args.figures:
        from pathlib import Path

        from .reproduction import figures

        Path(args.figures).mkdir(exist_ok=True)
        for f in figures(args.example, args.figures):
            print(f"wrote {f}")
    if args.html:
        from ._cli_reports import reproduce_report

        page = reproduce_report(args.example, records, args.html, command=_command(args),
                                method=args.method)
        print(f"wrote {page}")
    return 0


def _command(args: argparse.Namespace) -> str:
    """The command line that made a page, as a reader would type it."""
    import shlex

    return "robustrel " + shlex.join(args.argv)


def _check_html(args: argparse.Namespace) -> None:
    """Refuse, before computing, an --html folder that cannot be written or a missing extra."""
    if getattr(args, "html", None):
        from .html_report import check_html_dependencies

        check_output_path(args.html, "--html", directory=True)
        check_html_dependencies()
        if getattr(args, "html_samples", 2) < 2:
            raise UsageError(f"--html-samples must be at least 2, got {args.html_samples}; "
                             "e.g. --html-samples 2000 (the default)")


def _backends(args: argparse.Namespace) -> int:
    from .registry import get_registry

    if args.json:
        check_output_path(args.json, "--json")
    reg = get_registry()
    infos = [i.to_dict() for i in reg.info()]
    if args.json:
        atomic_write_text(args.json, json.dumps(infos, indent=1))
        print(f"wrote {args.json}")
    print(f"{'name':<18} {'method':<10} {'plugin':<14} {'version':<9} capabilities")
    for i in infos:
        print(f"{i['name']:<18} {i['method']:<10} {i['plugin']:<14} {i['version']:<9} "
              f"{', '.join(i['capabilities'])}")
    broken = reg.broken()
    for name, error in broken.items():
        print(f"(broken plugin {name}: {error})")
    for name, why in reg.skipped().items():
        if name not in broken:
            print(f"(skipped plugin {name}: {why})")
    return 0


#: Budgets for a comparison run on the command line (a user can change them with --option).
COMPARE_OPTIONS: dict[str, dict[str, object]] = {
    "mcs": {"max_samples": 200_000, "batch_size": 50_000},
    "is": {"target_cov": 0.03, "max_samples": 50_000},
    "openturns-is": {"target_cov": 0.05, "max_samples": 40_000},
    "openturns-subset": {"block_size": 2000},  # 20,000 points per level
}


def _parse_options(items: Sequence[str]) -> dict[str, dict[str, object]]:
    out: dict[str, dict[str, object]] = {}
    for item in items:
        try:
            key, value = item.split("=", 1)
            backend, option = key.split(".", 1)
        except ValueError:
            raise UsageError(f"--option {item!r} must look like BACKEND.OPTION=VALUE, e.g. "
                             "mcs.max_samples=1000000") from None
        try:
            parsed: object = json.loads(value)
        except json.JSONDecodeError:
            parsed = value
        out.setdefault(backend, {})[option] = parsed
    return out


def _create_backends(names: Sequence[str], given: dict[str, dict[str, object]]) -> list[Any]:
    """The back-ends of a run, built (and their options checked) before anything is computed."""
    from .registry import get_registry

    reg = get_registry()
    for n in names:
        reg.get(n)  # an unknown name fails here, with the registered names
    stray = sorted(set(given) - set(names))
    if stray:
        raise UsageError(f"--option names back-end {', '.join(map(repr, stray))}, which is not "
                         f"in this run (back-ends in the run: {', '.join(names)}); check the "
                         "spelling or add it to --backends")
    out = []
    for n in names:
        options = {**COMPARE_OPTIONS.get(n, {}), **given.get(n, {})}
        try:
            out.append(reg.create(n, **options))
        except (TypeError, ValueError) as exc:
            shown = ", ".join(f"{k}={v!r}" for k, v in (given.get(n) or options).items())
            raise UsageError(f"back-end {n!r} rejects its options ({shown or 'none'}): "
                             f"{_one_line(exc)}") from None
    return out


def _write_rows(rows: Sequence[Any], args: argparse.Namespace, problems: dict[Any, Any]) -> None:
    from .report import write_json, write_markdown

    if args.json:
        write_json(rows, args.json)
        print(f"wrote {args.json}")
    if args.markdown:
        files = write_markdown(rows, args.markdown, title=f"robustrel compare {args.example}")
        print(f"wrote {', '.join(str(f) for f in files)}")
    if args.html and not rows:
        print("no comparison finished: no HTML report written")
    elif args.html:
        from ._cli_reports import compare_report

        page = compare_report(rows, problems, args.html, example=args.example,
                              command=_command(args), n_samples=args.html_samples,
                              seed=args.seed)
        print(f"wrote {page}")


def _check_numbers(args: argparse.Namespace) -> None:
    """Refuse, before anything is computed, a deadline that is not a finite positive number of
    seconds and a seed that is not a non-negative integer."""
    if not (args.timeout > 0 and math.isfinite(args.timeout)):
        raise UsageError(f"--timeout must be a positive number of seconds, got "
                         f"{args.timeout:g}; give a finite deadline for each back-end, e.g. "
                         f"--timeout 3600 (default {DEFAULT_TIMEOUT_S:g})")
    if args.seed < 0:
        raise UsageError(f"--seed must be a non-negative integer, got {args.seed}; e.g. "
                         "--seed 0 (the default)")


def _compare(args: argparse.Namespace) -> int:
    from .compare import ComparisonInterrupted, compare
    from .examples import spencer1994 as sp
    from .registry import get_registry
    from .report import format_rows

    for path, option in ((args.json, "--json"), (args.markdown, "--markdown")):
        if path:
            check_output_path(path, option)
    _check_numbers(args)
    _check_html(args)
    controllers = sp.SDOF_CONTROLLERS if args.controller == "all" else (args.controller,)
    states = sp.SDOF_LIMIT_STATES if args.limit_state == "all" else (args.limit_state,)
    names = ([n.strip() for n in args.backends.split(",") if n.strip()] if args.backends
             else get_registry().names())
    if not names:
        raise UsageError("--backends lists no back-end; give comma-separated names")
    backends = _create_backends(names, _parse_options(args.option))
    rows: list[Any] = []
    problems = {(c, ls): sp.sdof_problem(c, ls) for c in controllers for ls in states}
    try:
        for (c, ls), problem in problems.items():
            print(f"comparing {len(backends)} back-ends on {args.example} {c} / {ls} "
                  f"(at most {args.timeout:g} s each) ...", file=sys.stderr)
            rows += compare(problem, backends, seed=args.seed,
                            case={"controller": c, "limit_state": ls}, timeout_s=args.timeout)
    except KeyboardInterrupt as exc:
        if isinstance(exc, ComparisonInterrupted):
            rows += exc.rows
        print(format_rows(rows))
        _write_rows(rows, args, problems)
        done = sum(not r.message.startswith("KeyboardInterrupt") for r in rows)
        _fail(f"interrupted; kept the {done} finished row{'' if done == 1 else 's'} (the "
              "running back-end's row says 'interrupted')")
        return EXIT_INTERRUPTED
    print(format_rows(rows))
    _write_rows(rows, args, problems)
    return 0


def _check(args: argparse.Namespace) -> int:
    from ._problem_file import load_problem_file

    print(load_problem_file(args.file).summary())
    return 0


def _run_file(args: argparse.Namespace) -> int:
    from ._problem_file import load_problem_file
    from ._problem_file_run import format_run, iter_run

    if args.json:
        check_output_path(args.json, "--json")
    _check_html(args)
    pf = load_problem_file(args.file)  # every error of the file before anything is computed
    chosen = None
    if args.backends is not None:
        names = [n.strip() for n in args.backends.split(",") if n.strip()]
        if not names:
            raise UsageError("--backends lists no back-end; give comma-separated names, e.g. "
                             "--backends form,sorm")
        chosen = pf.select_backends(names)
    rows: list[Any] = []
    t0 = time.perf_counter()
    try:
        for row in iter_run(pf, chosen):
            rows.append(row)
    except KeyboardInterrupt:
        _print_run(rows, args, format_run, time.perf_counter() - t0, pf)
        _fail(f"interrupted; kept the {len(rows)} finished analys{'i' if len(rows) == 1 else 'e'}s")
        return EXIT_INTERRUPTED
    _print_run(rows, args, format_run, time.perf_counter() - t0, pf)
    return 0


def _print_run(rows: Sequence[Any], args: argparse.Namespace, fmt: Any, elapsed: float,
               pf: Any) -> None:
    if rows:
        print(fmt(rows))
    print(f"\n{len(rows)} analys{'i' if len(rows) == 1 else 'e'}s in {elapsed:.1f} s")
    if args.json:
        atomic_write_text(args.json, json.dumps([r.to_dict() for r in rows], indent=1))
        print(f"wrote {args.json}")
    if args.html and not rows:
        print("no analysis finished: no HTML report written")
    elif args.html:
        from ._cli_reports import run_report

        page = run_report(pf, rows, args.html, command=_command(args),
                          n_samples=args.html_samples)
        print(f"wrote {page}")


def _html_options(p: argparse.ArgumentParser, *, samples: bool = True) -> None:
    from .html_report import DEFAULT_SAMPLES

    p.add_argument("--html", metavar="DIR", help="also write a self-contained HTML report "
                                                 "(one page, figures inline) in DIR")
    if samples:
        p.add_argument("--html-samples", type=int, default=DEFAULT_SAMPLES, metavar="N",
                       help="Monte Carlo samples per controller drawn for the report's "
                            f"figures (default: {DEFAULT_SAMPLES})")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="robustrel", description=(
        "Reliability-based robustness of controlled structures (Spencer et al. 1994)."))
    p.add_argument("--traceback", action="store_true",
                   help="show the full traceback of an unexpected error")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("reproduce", help="recompute a paper example next to the published values")
    r.add_argument("example", choices=["spencer1994-sdof", "spencer1994-3dof"])
    r.add_argument("--json", metavar="FILE", help="write one JSON record per number")
    r.add_argument("--method", default="sorm", help="back-end for the tables (default: sorm)")
    r.add_argument("--figures", metavar="DIR", help="also write the paper's Monte Carlo figures")
    _html_options(r, samples=False)  # the paper's figures keep the paper's sample sizes
    r.set_defaults(func=_reproduce)
    c = sub.add_parser("compare", help="answer one problem with every back-end, side by side")
    c.add_argument("example", choices=["spencer1994-sdof"])
    c.add_argument("--controller", default="all", choices=["all", "lqr", "phase", "kalman"])
    c.add_argument("--limit-state", default="all",
                   choices=["all", "stability", "rms_displacement", "rms_control"])
    c.add_argument("--backends", help="comma-separated back-end names (default: all registered)")
    c.add_argument("--option", action="append", default=[], metavar="BACKEND.OPTION=VALUE",
                   help="back-end option, e.g. mcs.max_samples=1000000 (repeatable)")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S, metavar="SECONDS",
                   help="deadline of each back-end, run in its own worker process "
                        f"(default: {DEFAULT_TIMEOUT_S:g})")
    c.add_argument("--json", metavar="FILE", help="write one JSON record per (case, back-end)")
    c.add_argument("--markdown", metavar="FILE", help="write a Markdown report with PNG figures")
    _html_options(c)
    c.set_defaults(func=_compare)
    b = sub.add_parser("backends", help="list registered back-ends (and broken plugins)")
    b.add_argument("--json", metavar="FILE", help="write the list as JSON")
    b.set_defaults(func=_backends)
    k = sub.add_parser("check", help="check a problem file (TOML) without computing anything")
    k.add_argument("file", help="the problem file (see docs/problem-files.md)")
    k.set_defaults(func=_check)
    f = sub.add_parser("run", help="run a problem file: every controller, limit state and "
                                   "back-end it states")
    f.add_argument("file", help="the problem file (see docs/problem-files.md)")
    f.add_argument("--json", metavar="OUT", help="write one JSON record per analysis")
    f.add_argument("--backends", help="comma-separated back-end names replacing the file's "
                                      "(their options from the file where it gives them)")
    _html_options(f)
    f.set_defaults(func=_run_file)
    return p


def _run(args: argparse.Namespace) -> int:
    """Run the command; every failure becomes one line on standard error and a status."""
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        _fail("interrupted")
        return EXIT_INTERRUPTED
    except ProblemFileError as exc:
        for line in exc.lines():  # every error of the file, one line each
            _fail(line)
        return 2
    except RobustrelError as exc:
        _fail(exc)
        return 2
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        _fail(f"{where}{exc.strerror or exc}")
        return 1
    except Exception as exc:
        if args.traceback:
            raise
        _fail(f"internal error {type(exc).__name__}: {exc} (rerun with --traceback for "
              "the details and report it)")
        return 1


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``robustrel`` console script.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (``sys.argv[1:]`` by default).

    Returns
    -------
    int
        The exit status: 0; 2 after a wrong input or an error of robustrel's; 1 after a failed
        file operation or an unexpected error; 130 after an interrupt.  Every error is one line
        on standard error.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = _parser().parse_args(argv)
        args.argv = argv
    except UsageError as exc:
        _fail(exc)
        return 2
    except SystemExit as exc:  # --help
        return exc.code if isinstance(exc.code, int) else 0
    return _run(args)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
