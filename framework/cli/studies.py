"""The commands that analyse a study: ``compare`` (a built-in example or a problem file, every
back-end side by side) and ``run`` (a problem file with its own back-ends).

Each checks everything first (its output paths and page name, its input, every back-end built
with its options), then analyses, writing the ``--json`` file after each analysis, then ends
through :func:`robustrel.cli.ending.finish`.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from robustrel.cli.backend_choice import COMPARE_OPTIONS, backend_names, create_backends
from robustrel.cli.ending import Ending, finish
from robustrel.cli.execution import chosen_checkpoint, chosen_executor
from robustrel.cli.outputs import (
    JsonRecords,
    OutputPlan,
    analyses,
    check_html,
    command_line,
    html_samples,
    progress_text,
    warn_unused,
)
from robustrel.cli.parser import BUILT_IN_EXAMPLES, UsageError, backend_options
from robustrel.cli.terminal import note
from robustrel.execution.executors import SerialExecutor
from robustrel.reliability.progress import terminal_text

__all__ = ["Study", "compare_command", "load_study_file", "run_command"]


@dataclass(frozen=True)
class Study:
    """What ``compare`` analyses: a built-in example or a problem file's problems.

    Attributes
    ----------
    name : str
        The example's name or the file's title.
    problems : mapping (controller, limit state) -> ReliabilityProblem
        The cases chosen.
    space : ParameterSpace or None
        The random parameters (None: the SDOF example's).
    loops : mapping or None
        The controllers' closed loops (None: each limit state's).
    seed : int
        The seed of every analysis.
    inputs : tuple of str
        The files read (never written).
    backends : mapping name -> Backend
        A file's back-ends, with its options.
    """

    name: str
    problems: Mapping[tuple[str, str], Any]
    space: Any = None
    loops: Mapping[str, Any] | None = None
    seed: int = 0
    inputs: tuple[str, ...] = ()
    backends: Mapping[str, Any] = field(default_factory=dict)


def load_study_file(path: str) -> Any:
    """The problem file ``path``, checked whole; a file that cannot be read is a wrong input.

    Parameters
    ----------
    path : str
        The file.
    """
    from robustrel.problem_files.problem_file import load_problem_file

    try:
        return load_problem_file(path)
    except OSError as exc:
        raise UsageError(f"{exc.filename or path}: cannot read the problem file "
                         f"({exc.strerror or exc}); check the path") from None


def _chosen(names: Sequence[str], choice: str, option: str) -> list[str]:
    if choice == "all":
        return list(names)
    if choice not in names:
        raise UsageError(f"{option} {choice!r}: the study has {', '.join(names)} (or all); "
                         f"choose one of them, e.g. {option} {names[0]}")
    return [choice]


def _compare_study(args: argparse.Namespace) -> Study:
    if args.example in BUILT_IN_EXAMPLES:
        from robustrel.paper import spencer1994 as sp

        cs = _chosen(sp.SDOF_CONTROLLERS, args.controller, "--controller")
        ls = _chosen(sp.SDOF_LIMIT_STATES, args.limit_state, "--limit-state")
        return Study(args.example, {(c, s): sp.sdof_problem(c, s) for c in cs for s in ls},
                     seed=0 if args.seed is None else args.seed)
    pf = load_study_file(args.example)
    cs = _chosen(list(pf.loops), args.controller, "--controller")
    ls = _chosen(list(dict.fromkeys(s for _, s in pf.problems)), args.limit_state,
                 "--limit-state")
    problems = {k: p for k, p in pf.problems.items() if k[0] in cs and k[1] in ls}
    return Study(pf.title, problems, space=pf.space, loops=pf.loops,
                 seed=pf.seed if args.seed is None else args.seed, inputs=(args.example,),
                 backends=pf.backends)


def _judged(rows: Sequence[Any], case: Mapping[str, str]) -> list[Any]:
    """The rows of one case classed against each other, as one comparison of them all would
    class them (an error's row is its own)."""
    from robustrel.compare import judge

    results = {r.backend: r.result for r in rows if r.result is not None}
    fresh = {r.backend: r for r in judge(list(results), results, case=case)} if results else {}
    return [fresh.get(r.backend, r) for r in rows]


def _compare_rows(study: Study, backends: Sequence[Any], timeout: float,
                  log: JsonRecords) -> tuple[list[Any], bool]:
    """Every case with every back-end, one at a time, the JSON written after each; the rows
    and whether an interrupt stopped it."""
    from robustrel.compare import ComparisonInterrupted, compare

    rows: list[Any] = []
    mine: list[Any] = []  # the rows of the case running
    case: dict[str, str] = {}
    try:
        for (c, ls), problem in study.problems.items():
            note(f"comparing {len(backends)} back-ends on {terminal_text(study.name)} "
                 f"{terminal_text(c)} / {terminal_text(ls)} (at most {timeout:g} s each) ...")
            case, mine = {"controller": c, "limit_state": ls}, []
            for backend in backends:
                try:
                    mine += compare(problem, [backend], case=case, seed=study.seed,
                                    timeout_s=timeout)
                except ComparisonInterrupted as exc:
                    mine += exc.rows
                    raise
                log.update(_records(rows + _judged(mine, case), study.problems, log),
                           len(rows) + len(mine))
            rows, mine = rows + _judged(mine, case), []
    except KeyboardInterrupt:
        return rows + _judged(mine, case), True
    return rows, False


def _compare_tasks(study: Study, backends: Sequence[Any], timeout: float, log: JsonRecords,
                   executor: Any) -> tuple[list[Any], bool]:
    """Every (case, back-end) as a task on ``executor``, each back-end with its deadline in a
    process of its own on the worker; the rows in the serial order, the JSON written after
    each case; the rows and whether an interrupt stopped it."""
    from robustrel.compare import compare_cases

    note(f"comparing {len(backends)} back-ends on {terminal_text(study.name)}: "
         f"{len(study.problems)} cases as tasks on {executor.describe()} (at most "
         f"{timeout:g} s each) ...")
    labels = {key: {"controller": key[0], "limit_state": key[1]} for key in study.problems}
    rows: list[Any] = []
    try:
        for _, case_rows in compare_cases(study.problems, backends, executor=executor,
                                          cases=labels, seed=study.seed, timeout_s=timeout):
            rows += case_rows
            log.update(_records(rows, study.problems, log), len(rows))
    except KeyboardInterrupt:
        return rows, True
    return rows, False


def _records(rows: Sequence[Any], problems: Mapping[tuple[str, str], Any],
             log: JsonRecords) -> list[Any]:
    """The JSON records of comparison rows, exactly as the comparison report writes them
    (:func:`robustrel.reports.comparison.write_json`, which owns the format), read back from
    a temporary file; where that fails, each row's own record, the failure kept in ``log``
    (the command then ends with it and status 1)."""
    import json
    import tempfile
    from pathlib import Path

    from robustrel.reports.comparison import write_json

    try:
        with tempfile.TemporaryDirectory(prefix="robustrel-json-") as tmp:
            path = Path(tmp) / "rows.json"
            write_json(rows, path, problems=problems)
            return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, TypeError, ValueError, ArithmeticError, LookupError) as exc:
        log.problem = (f"the comparison's JSON records could not be made ({type(exc).__name__}: "
                       f"{exc}); the file holds each row's own fields")
        return [r.to_dict() for r in rows]


def _shown(row: Any) -> Any:
    """A row as the terminal shows it: its names and message escaped."""
    return replace(row, case={k: terminal_text(v) for k, v in row.case.items()},
                   backend=terminal_text(row.backend), message=terminal_text(row.message))


def _failed_text(statuses: Sequence[str]) -> str:
    """``"2 of 12 analyses failed"`` (an error, or the status ``failed``), or empty."""
    bad = sum(s in ("error", "failed") for s in statuses)
    return f"{progress_text(bad, len(statuses))} failed" if bad else ""


def compare_command(args: argparse.Namespace) -> int:
    """``robustrel compare``: check everything, compare, write, print.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.
    """
    from robustrel.cli.html_pages import check_page, compare_report
    from robustrel.reliability.registry import get_registry
    from robustrel.reports.comparison import format_rows, write_markdown

    plan = OutputPlan(files={"--json": args.json, "--markdown": args.markdown},
                      folders={"--html": args.html},
                      examples={"--json": "compare.json", "--markdown": "report.md"})
    plan.check_paths()
    check_html(args.html)
    study = _compare_study(args)
    plan.inputs = study.inputs
    if args.html:
        plan.pages["--html"] = check_page(args.html, f"compare {study.name}")
    plan.check_whole()
    names = (backend_names(args.backends) if args.backends is not None
             else get_registry().names())
    base = {**COMPARE_OPTIONS, **{n: b.get_options() for n, b in study.backends.items()}}
    backends = list(create_backends(names, backend_options(args.option), base,
                                    made=study.backends).values())
    warn_unused(args)
    planned = len(study.problems) * len(backends)
    log = JsonRecords(args.json, planned)
    executor = chosen_executor(args)
    try:
        if isinstance(executor, SerialExecutor):
            rows, stopped = _compare_rows(study, backends, args.timeout, log)
        else:
            rows, stopped = _compare_tasks(study, backends, args.timeout, log, executor)
    finally:
        executor.close()
    done = sum(not r.message.startswith("KeyboardInterrupt") for r in rows)
    ending = Ending(_records(rows, study.problems, log),
                    interrupted=f"interrupted: {progress_text(done, planned)}" if stopped else "",
                    failed=_failed_text([r.status for r in rows]))
    if rows:
        ending.lines.append(format_rows([_shown(r) for r in rows], problems=study.problems))
    if args.markdown:
        ending.writers.append((f"--markdown {args.markdown}", lambda: write_markdown(
            rows, args.markdown, title=f"robustrel compare {study.name}",
            problems=study.problems)))
    if args.html and not rows:
        ending.lines.append("no comparison finished: no HTML report written")
    elif args.html:
        ending.writers.append((f"--html {args.html}", lambda: compare_report(
            rows, study.problems, args.html, example=study.name,
            command=command_line(args), interrupted=(done, planned) if stopped else None,
            n_samples=html_samples(args), seed=study.seed, space=study.space,
            loops=study.loops)))
    return finish(log, ending, traceback=args.traceback)


def run_command(args: argparse.Namespace) -> int:
    """``robustrel run FILE``: check everything, run, write, print.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.
    """
    from robustrel.cli.html_pages import check_page, run_report
    from robustrel.problem_files.run import format_run, iter_run, nesting_lines

    plan = OutputPlan(files={"--json": args.json}, folders={"--html": args.html},
                      examples={"--json": "run.json"}, inputs=(args.file,))
    plan.check_paths()
    check_html(args.html)
    pf = load_study_file(args.file)  # every error of the file before anything is computed
    if args.seed is not None:  # the seed of the analyses and of the report's figures
        pf = replace(pf, seed=args.seed)
    if args.html:
        plan.pages["--html"] = check_page(args.html, f"run {pf.title}")
    plan.check_whole()
    names = list(pf.backends) if args.backends is None else backend_names(args.backends)
    chosen = create_backends(names, backend_options(args.option),
                             {n: b.get_options() for n, b in pf.backends.items()},
                             made=pf.backends)
    warn_unused(args)
    executor = chosen_executor(args)
    try:
        checkpoint = chosen_checkpoint(args, pf.seed, pf.problems)
    except BaseException:
        executor.close()
        raise
    planned = len(pf.problems) * len(chosen)
    log = JsonRecords(args.json, planned)
    rows: list[Any] = []
    t0 = time.perf_counter()
    stopped = False
    try:
        if not isinstance(executor, SerialExecutor):
            note(f"running {analyses(planned)} on {executor.describe()} ...")
        for row in iter_run(pf.problems, chosen, seed=pf.seed, executor=executor,
                            checkpoint=checkpoint):
            rows.append(row)
            log.update([r.to_dict() for r in rows], len(rows))
    except KeyboardInterrupt:
        stopped = True
    finally:
        executor.close()
    ending = Ending([r.to_dict() for r in rows],
                    interrupted=f"interrupted: {progress_text(len(rows), planned)}"
                    if stopped else "",
                    failed=_failed_text([r.status for r in rows]))
    ending.lines += ([format_run(rows), *nesting_lines(rows, pf.problems)] if rows else []) + [
        f"\n{analyses(len(rows))} in {time.perf_counter() - t0:.1f} s"]
    if args.html and not rows:
        ending.lines.append("no analysis finished: no HTML report written")
    elif args.html:
        ending.writers.append((f"--html {args.html}", lambda: run_report(
            pf, rows, args.html, command=command_line(args), n_samples=html_samples(args),
            interrupted=(len(rows), planned) if stopped else None)))
    return finish(log, ending, traceback=args.traceback)
