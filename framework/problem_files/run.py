"""Running a problem file: every (controller, limit state) with every back-end, one row each.

The steps show a progress bar on standard error in a terminal
(:mod:`robustrel.reliability.progress`); an analysis that raises (whatever it raises) costs
only its own row, which carries the error.  The rows print as one table per limit state (a
sampling answer with its 95 % interval, every name escaped for the terminal, every note whole,
wrapped) and serialise to JSON with the whole result of each analysis.
"""

from __future__ import annotations

import math
import shutil
import textwrap
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from robustrel.errors import AnalysisError, RobustrelError
from robustrel.execution.checkpoints import Checkpoint, options_digest
from robustrel.execution.executors import Executor, SerialExecutor
from robustrel.reliability.backend import Backend
from robustrel.reliability.nesting import check_nesting
from robustrel.reliability.problem import ReliabilityProblem
from robustrel.reliability.progress import progress, terminal_text
from robustrel.reliability.records import jsonable
from robustrel.reliability.results import ReliabilityResult

__all__ = ["RunRow", "format_run", "iter_run"]

_COLUMNS = ("controller", "backend", "p", "beta", "95% interval", "status", "evaluations",
            "time_s")
#: Narrowest width a note is wrapped to, however narrow the terminal.
MIN_NOTE_WIDTH = 40


@dataclass(frozen=True)
class RunRow:
    """One analysis of a problem file's run.

    Attributes
    ----------
    controller, limit_state, backend : str
        The case and who answered it.
    result : ReliabilityResult or None
        The answer (a partial one after an analysis error, None after another error).
    error : str
        The error that stopped the analysis ("" when it answered).
    wall_s : float
        Wall time of the step.
    """

    controller: str
    limit_state: str
    backend: str
    result: ReliabilityResult | None
    error: str = ""
    wall_s: float = 0.0

    @property
    def status(self) -> str:
        """The result's status, or ``"error"``."""
        return "error" if self.error or self.result is None else self.result.status

    @property
    def answered(self) -> bool:
        """Whether the analysis gave an answer (its status neither ``error`` nor ``failed``)."""
        return self.status not in ("error", "failed")

    def to_dict(self) -> dict[str, Any]:
        """JSON record: the case, the answer in brief, and the whole result."""
        r = self.result
        return {"controller": self.controller, "limit_state": self.limit_state,
                "backend": self.backend, "status": self.status,
                "probability": jsonable(r.failure_probability) if r else None,
                "beta": jsonable(r.beta) if r else None,
                "n_evaluations": r.n_evaluations if r else None,
                "wall_s": round(self.wall_s, 4), "error": self.error,
                "result": r.to_dict() if r else None}


def _analyze(problem: ReliabilityProblem, case: tuple[str, str], name: str, backend: Backend,
             seed: int, checkpoint: Checkpoint | None = None) -> RunRow:
    t0 = time.perf_counter()
    try:
        result = (backend.analyze(problem, seed=seed) if checkpoint is None
                  else backend.analyze(problem, seed=seed, checkpoint=checkpoint))
        return RunRow(*case, name, result, wall_s=time.perf_counter() - t0)
    except AnalysisError as exc:
        return RunRow(*case, name, exc.result, error=" ".join(str(exc).split()) or "failed",
                      wall_s=time.perf_counter() - t0)
    except RobustrelError as exc:
        return RunRow(*case, name, None, error=" ".join(str(exc).split()),
                      wall_s=time.perf_counter() - t0)
    except Exception as exc:  # a broken back-end costs only its own row, named
        return RunRow(*case, name, None, error=f"{type(exc).__name__}: "
                      + " ".join(str(exc).split()), wall_s=time.perf_counter() - t0)


def _run_case(shared: tuple[Mapping[tuple[str, str], ReliabilityProblem], Mapping[str, Backend],
                            int], step: tuple[tuple[str, str], str]) -> dict[str, Any]:
    """One analysis of a sweep, on a worker: its row as JSON values (a result's read-only
    mappings do not pickle; its JSON reads back to the same result)."""
    problems, backends, seed = shared
    case, name = step
    row = _analyze(problems[case], case, name, backends[name], seed)
    return {"result": None if row.result is None else row.result.to_json(),
            "error": row.error, "wall_s": row.wall_s}


def _sweep(problems: Mapping[tuple[str, str], ReliabilityProblem],
           backends: Mapping[str, Backend], seed: int, executor: Executor,
           steps: list[tuple[tuple[str, str], str]]) -> Iterator[tuple[int, RunRow]]:
    """The analyses as tasks on ``executor``: (position in ``steps``, row), as they finish."""
    for position, got in executor.map_unordered(_run_case, (problems, backends, seed), steps):
        case, name = steps[position]
        result = None if got["result"] is None else ReliabilityResult.from_json(got["result"])
        yield position, RunRow(*case, name, result, error=got["error"], wall_s=got["wall_s"])


def _section(step: tuple[tuple[str, str], str], backend: Backend) -> str:
    """An analysis' name in a checkpoint: its case, back-end and options."""
    (controller, limit_state), name = step
    digest = options_digest({k: jsonable(v) for k, v in backend.get_options().items()})
    return f"analysis/{controller}/{limit_state}/{name}/{digest}"


def _restored(checkpoint: Checkpoint | None, steps: list[tuple[tuple[str, str], str]],
              backends: Mapping[str, Backend]) -> dict[int, RunRow]:
    """The analyses a checkpoint holds whole, by position."""
    rows = {}
    for i, step in enumerate(steps):
        found = {} if checkpoint is None else checkpoint.chunks(
            _section(step, backends[step[1]]), [1])
        if 0 in found:
            got = found[0][0]
            rows[i] = RunRow(*step[0], step[1], ReliabilityResult.from_json(got["result"]),
                             wall_s=got["wall_s"])
    return rows


def iter_run(problems: Mapping[tuple[str, str], ReliabilityProblem],
             backends: Mapping[str, Backend], *, seed: int,
             executor: Executor | None = None,
             checkpoint: Checkpoint | None = None) -> Iterator[RunRow]:
    """Analyse every problem with every back-end, limit state by limit state.

    Parameters
    ----------
    problems : mapping (controller, limit state) -> ReliabilityProblem
        The problems of a file (:attr:`ProblemFile.problems
        <robustrel.problem_files.problem_file.ProblemFile.problems>`).
    backends : mapping name -> Backend
        The back-ends.
    seed : int
        The seed of every analysis.
    executor : Executor, optional
        Where the analyses run, each a task (serial by default); the rows are those of a
        serial run, in the same order.
    checkpoint : Checkpoint, optional
        Where every analysis that finishes without an error is written whole, and, in a
        serial run, the sampling chunks of the one running; the analyses it holds are not
        run again.

    Yields
    ------
    RunRow
        One per (controller, limit state, back-end), in the file's order.
    """
    steps = [(case, name) for case in problems for name in backends]
    ready = _restored(checkpoint, steps, backends)
    todo = [i for i in range(len(steps)) if i not in ready]
    if executor is not None and not isinstance(executor, SerialExecutor):
        finished = ((todo[k], row) for k, row in _sweep(problems, backends, seed, executor,
                                                        [steps[i] for i in todo]))
    else:
        finished = ((i, _analyze(problems[steps[i][0]], *steps[i], backends[steps[i][1]], seed,
                                 checkpoint)) for i in todo)
    following = 0
    with progress(len(steps), "robustrel run", unit="analysis") as bar:
        while following < len(steps):
            if following not in ready:
                i, row = next(finished)
                ready[i] = row
                if checkpoint is not None and row.result is not None and not row.error:
                    checkpoint.write(_section(steps[i], backends[steps[i][1]]), 0, 1, (
                        {"result": row.result.to_json(), "wall_s": row.wall_s}, 0, 0))
                continue
            row = ready.pop(following)
            bar.describe(f"{row.limit_state} / {row.controller} / {row.backend}")  # escaped
            yield row
            bar.update(1)
            following += 1


def _number(v: float, fmt: str) -> str:
    return format(v, fmt) if math.isfinite(v) else str(v)


def _interval(r: ReliabilityResult) -> str:
    """A sampling answer's 95 % interval, ``-`` for an answer without one."""
    if r.ci is None:
        return "-"
    return f"[{_number(r.ci[0], '.3e')}, {_number(r.ci[1], '.3e')}]"


def _cells(row: RunRow) -> list[str]:
    r = row.result
    names = [terminal_text(row.controller), terminal_text(row.backend)]
    if r is None:
        return [*names, "-", "-", "-", row.status, "-", f"{row.wall_s:.2f}"]
    return [*names, _number(r.failure_probability, ".4e"), _number(r.beta, ".4f"),
            _interval(r), row.status, str(r.n_evaluations), f"{row.wall_s:.2f}"]


def _note(row: RunRow, width: int) -> list[str]:
    """The row's error or its result's messages, whole, wrapped to ``width`` (a longer word on
    a line of its own), the lines after the first indented."""
    r = row.result
    why = row.error or ("; ".join(r.messages) if r is not None and not r.ok else "")
    if not why:
        return []
    text = terminal_text(f"note: {row.controller}/{row.backend}: {why}")
    return textwrap.wrap(text, max(width, MIN_NOTE_WIDTH), subsequent_indent="    ",
                         break_long_words=False, break_on_hyphens=False)


def format_run(rows: Sequence[RunRow], *, width: int | None = None) -> str:
    """One table per limit state: controller, back-end, p, beta, the 95 % interval of a
    sampling answer, status, evaluations, time; then each row's note, whole.

    Parameters
    ----------
    rows : sequence of RunRow
        The rows of a run.
    width : int, optional
        Width the notes wrap at (the terminal's by default); nothing is cut.
    """
    width = shutil.get_terminal_size().columns if width is None else int(width)
    out: list[str] = []
    for ls in dict.fromkeys(r.limit_state for r in rows):
        group = [r for r in rows if r.limit_state == ls]
        table = [list(_COLUMNS)] + [_cells(r) for r in group]
        widths = [max(len(t[i]) for t in table) for i in range(len(_COLUMNS))]
        out.append(f"\n== {terminal_text(ls)} ==")
        out += ["  ".join(c.ljust(w) for c, w in zip(t, widths, strict=True)).rstrip()
                for t in table]
        for r in group:
            out += _note(r, width)
    return "\n".join(out).lstrip("\n")


def nesting_lines(rows: Sequence[RunRow],
                  problems: Mapping[tuple[str, str], ReliabilityProblem]) -> list[str]:
    """``P(RMS > b) >= P(instability)`` for each pair of a run's answers of one back-end whose
    failure sets nest (an RMS limit state and the stability of the same loop), in words; a
    break is an error of ours (:func:`robustrel.reliability.nesting.check_nesting`).

    Parameters
    ----------
    rows : sequence of RunRow
        The rows of a run.
    problems : mapping (controller, limit state) -> ReliabilityProblem
        The problems the rows answer.
    """
    answers = [(f"{r.controller} / {r.limit_state}",
                problems[r.controller, r.limit_state].limit_state, r.result)
               for r in rows if r.result is not None and (r.controller, r.limit_state) in problems]
    checks = check_nesting(answers)
    if not checks:
        return []
    broken = [c for c in checks if not c.holds]
    head = (f"nesting: {len(checks) - len(broken)} of {len(checks)} pairs hold "
            "P(RMS > target) >= P(instability)")
    return [head + (":" if broken else ""),
            *(f"  ERROR (ours): {c.message}" for c in broken)]
