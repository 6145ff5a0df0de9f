"""The ``robustrel`` command line: reproduce the paper, compare back-ends, list them, check and
run problem files.

``main(argv)`` runs it from Python as the console script does; the parser, with every option's
value checked as it is parsed, is :mod:`robustrel.cli.parser`.

Discipline: every error is one line on standard error (``robustrel: error: ...``) with a
non-zero exit status (2 for a wrong input, 1 for a failed file operation or an internal error,
130 for an interrupt), an option that does nothing without another a one-line warning; every
option's value and output path is checked before anything is computed; every file is
written atomically (a temporary file beside it, then a rename), so an interrupted run leaves
the previous file or the complete new one.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from robustrel.cli.parser import UsageError, backend_options, build_parser
from robustrel.errors import ModelError, RobustrelError
from robustrel.problem_files.text import ProblemFileError
from robustrel.reports.atomic_files import atomic_write_text, check_output_path

__all__ = ["main"]

#: Exit status after an interrupt (128 + SIGINT), as shells report it.
EXIT_INTERRUPTED = 130


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def _fail(text: object) -> None:
    print(f"robustrel: error: {_one_line(text)}", file=sys.stderr)


def _reproduce(args: argparse.Namespace) -> int:
    from robustrel.paper.reproduction import format_records, reproduce
    from robustrel.reliability.registry import get_registry

    _check_output_file(args.json, "--json", example="out.json")
    if args.figures:
        _check_output_folder(args.figures, "--figures")
        if not _has_matplotlib():  # the figures are drawn after the tables
            raise ModelError("--figures needs matplotlib: install the extra with python -m pip "
                             "install 'robustrel[plot]', or leave --figures out")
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
        _write_json(args.json, [r.to_dict() for r in records])
        print(f"wrote {args.json}")
    if args.figures:
        from robustrel.paper.reproduction import figures

        Path(args.figures).mkdir(exist_ok=True)
        for f in figures(args.example, args.figures):
            print(f"wrote {f}")
    if args.html:
        from robustrel.cli.html_pages import reproduce_report

        page = reproduce_report(args.example, records, args.html, command=_command(args),
                                method=args.method)
        print(f"wrote {page}")
    return 0


def _command(args: argparse.Namespace) -> str:
    """The command line that made a page, as a reader would type it."""
    import shlex

    return "robustrel " + shlex.join(args.argv)


def _has_matplotlib() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def _check_output_folder(folder: str, option: str) -> None:
    """Refuse, before computing, an output folder (``--html``, ``--figures``, the folder of
    ``--markdown``'s file) that cannot be made: one missing is created when it is written, in a
    folder that exists and is writable."""
    check_output_path(folder, option, directory=True)


def _check_output_file(path: str | None, option: str, *, example: str) -> None:
    """Refuse, before computing, an output file that cannot be written: a name ending in a
    separator (a folder), or a file whose folder cannot be made (a missing folder is made when
    the file is written, as ``--html`` makes its own, in a folder that exists and is
    writable)."""
    if not path:
        return
    if path.endswith(("/", os.sep)):
        raise UsageError(f"{option} {path}: names a folder; give a file's name, e.g. "
                         f"{option} {os.path.join(path, example)}")
    folder = Path(path).parent
    if not folder.is_dir():
        try:
            _check_output_folder(str(folder), option)
        except ModelError as exc:  # named as given, with the folder that is wrong
            raise ModelError(str(exc).replace(f"{option} {folder}:",
                                              f"{option} {path} (its folder {folder}):", 1)
                             ) from None
    else:
        check_output_path(path, option)


def _write_json(path: str, records: Any) -> None:
    """Write ``records`` as JSON to ``path`` (checked by :func:`_check_output_file`), making
    its folder if it is missing."""
    Path(path).parent.mkdir(exist_ok=True)
    atomic_write_text(path, json.dumps(records, indent=1))


def _check_html(args: argparse.Namespace) -> None:
    """Refuse, before computing, an --html folder that cannot be written or a missing extra."""
    if getattr(args, "html", None):
        from robustrel.reports.html import check_html_dependencies

        _check_output_folder(args.html, "--html")
        check_html_dependencies()


def _html_samples(args: argparse.Namespace) -> int:
    from robustrel.reports.html import DEFAULT_SAMPLES

    return DEFAULT_SAMPLES if args.html_samples is None else int(args.html_samples)


def _warn_unused(args: argparse.Namespace) -> None:
    """A warning on standard error, once every input is checked, for an option that does
    nothing without another (or without an extra)."""
    if args.html_samples is not None and not args.html:
        print(f"robustrel: warning: --html-samples {args.html_samples} does nothing without "
              "--html DIR (it sizes the HTML report's figures); add --html DIR or leave it out",
              file=sys.stderr)
    if getattr(args, "markdown", None) and not _has_matplotlib():
        print("robustrel: warning: --markdown writes the tables without their figures: they "
              "need matplotlib (python -m pip install 'robustrel[plot]')", file=sys.stderr)


def _backends(args: argparse.Namespace) -> int:
    from robustrel.reliability.registry import get_registry

    _check_output_file(args.json, "--json", example="backends.json")
    reg = get_registry()
    infos = [i.to_dict() for i in reg.info()]
    if args.json:
        _write_json(args.json, infos)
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


def _backend_names(text: str) -> list[str]:
    """The names of ``--backends``, refused when it lists none."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise UsageError("--backends lists no back-end; give comma-separated names, e.g. "
                         "--backends form,sorm")
    return names


def _create_backends(names: Sequence[str], given: Mapping[str, Mapping[str, object]],
                     base: Mapping[str, Mapping[str, object]],
                     made: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The back-ends of a command by name, built (their options checked) before anything is
    computed: each with its ``base`` options and the ``--option`` values ``given`` over them.
    A back-end in ``made`` that no ``--option`` names is kept as it is."""
    from robustrel.reliability.registry import get_registry

    reg = get_registry()
    for n in names:
        reg.get(n)  # an unknown name fails here, with the registered names
    stray = sorted(set(given) - set(names))
    if stray:
        raise UsageError(f"--option names back-end {', '.join(map(repr, stray))}, which is not "
                         f"in this run (back-ends in the run: {', '.join(names)}); check the "
                         "spelling or add it to --backends")
    out = {}
    for n in names:
        if made and n in made and n not in given:
            out[n] = made[n]
            continue
        options = {**base.get(n, {}), **given.get(n, {})}
        try:
            out[n] = reg.create(n, **options)
        except (TypeError, ValueError) as exc:
            shown = ", ".join(f"{k}={v!r}" for k, v in (given.get(n) or options).items())
            raise UsageError(f"back-end {n!r} rejects its options ({shown or 'none'}): "
                             f"{_one_line(exc)}") from None
    return out


def _write_rows(rows: Sequence[Any], args: argparse.Namespace, problems: dict[Any, Any]) -> None:
    from robustrel.reports.comparison import write_json, write_markdown

    if args.json:
        write_json(rows, args.json)
        print(f"wrote {args.json}")
    if args.markdown:
        files = write_markdown(rows, args.markdown, title=f"robustrel compare {args.example}")
        print(f"wrote {', '.join(str(f) for f in files)}")
    if args.html and not rows:
        print("no comparison finished: no HTML report written")
    elif args.html:
        from robustrel.cli.html_pages import compare_report

        page = compare_report(rows, problems, args.html, example=args.example,
                              command=_command(args), n_samples=_html_samples(args),
                              seed=args.seed)
        print(f"wrote {page}")


def _compare(args: argparse.Namespace) -> int:
    from robustrel.compare import ComparisonInterrupted, compare
    from robustrel.paper import spencer1994 as sp
    from robustrel.reliability.registry import get_registry
    from robustrel.reports.comparison import format_rows

    _check_output_file(args.json, "--json", example="compare.json")
    _check_output_file(args.markdown, "--markdown", example="report.md")
    _check_html(args)
    controllers = sp.SDOF_CONTROLLERS if args.controller == "all" else (args.controller,)
    states = sp.SDOF_LIMIT_STATES if args.limit_state == "all" else (args.limit_state,)
    names = (_backend_names(args.backends) if args.backends is not None
             else get_registry().names())
    backends = list(_create_backends(names, backend_options(args.option),
                                     COMPARE_OPTIONS).values())
    _warn_unused(args)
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
    from robustrel.problem_files.problem_file import load_problem_file

    print(load_problem_file(args.file).summary())
    return 0


def _run_file(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from robustrel.problem_files.problem_file import load_problem_file
    from robustrel.problem_files.run import format_run, iter_run

    _check_output_file(args.json, "--json", example="run.json")
    _check_html(args)
    pf = load_problem_file(args.file)  # every error of the file before anything is computed
    if args.seed is not None:  # the seed of the analyses and of the report's figures
        pf = replace(pf, seed=args.seed)
    names = list(pf.backends) if args.backends is None else _backend_names(args.backends)
    chosen = _create_backends(names, backend_options(args.option),
                              {n: b.get_options() for n, b in pf.backends.items()},
                              made=pf.backends)
    _warn_unused(args)
    rows: list[Any] = []
    t0 = time.perf_counter()
    try:
        for row in iter_run(pf.problems, chosen, seed=pf.seed):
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
        _write_json(args.json, [r.to_dict() for r in rows])
        print(f"wrote {args.json}")
    if args.html and not rows:
        print("no analysis finished: no HTML report written")
    elif args.html:
        from robustrel.cli.html_pages import run_report

        page = run_report(pf, rows, args.html, command=_command(args),
                          n_samples=_html_samples(args))
        print(f"wrote {page}")


def _parser() -> argparse.ArgumentParser:
    return build_parser({"reproduce": _reproduce, "compare": _compare, "backends": _backends,
                         "check": _check, "run": _run_file})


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
    except SystemExit as exc:  # --help, --version
        return exc.code if isinstance(exc.code, int) else 0
    return _run(args)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
