"""The HTML pages of the commands: what ``run``, ``compare`` and ``reproduce`` hand to
:func:`robustrel.reports.html.write_html_report`."""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from robustrel.compare import ComparisonRow, judge
from robustrel.reports.html import ReportCase, write_html_report

__all__ = ["compare_report", "reproduce_report", "run_report"]


def run_report(pf: Any, rows: Sequence[Any], folder: str, *, command: str,
               n_samples: int) -> Path:
    """The page of a problem file's run: every case of the file, its analyses classed.

    Parameters
    ----------
    pf : ProblemFile
        The file.
    rows : sequence of RunRow
        Its analyses (those finished, after an interrupt).
    folder : str
        Where the page goes.
    command : str
        The command line.
    n_samples : int
        Monte Carlo samples of each controller's figures.
    """
    cases = []
    for (controller, limit_state), problem in pf.problems.items():
        mine = [r for r in rows if (r.controller, r.limit_state) == (controller, limit_state)]
        if not mine:
            continue
        results = {r.backend: r.result for r in mine if r.result is not None}
        failures = {r.backend: ("error", r.error, r.wall_s) for r in mine if r.result is None}
        judged = judge([r.backend for r in mine], results, failures,
                       case={"controller": controller, "limit_state": limit_state})
        errors = {r.backend: r for r in mine if r.error and r.result is not None}
        judged = [row if row.backend not in errors else replace(  # a partial answer: its error
            row, status="error", agreement="failed", wall_s=errors[row.backend].wall_s,
            message="; ".join(m for m in (errors[row.backend].error, row.message) if m))
            for row in judged]
        cases.append(ReportCase(controller, limit_state, problem, tuple(judged)))
    return write_html_report(folder, title=f"run {pf.title}", command=command, space=pf.space,
                             loops=pf.loops, cases=cases, n_samples=n_samples, seed=pf.seed)


def compare_report(rows: Sequence[ComparisonRow], problems: dict[tuple[str, str], Any],
                   folder: str, *, example: str, command: str, n_samples: int,
                   seed: int) -> Path:
    """The page of a comparison on a built-in example.

    Parameters
    ----------
    rows : sequence of ComparisonRow
        The comparison's rows (those finished, after an interrupt).
    problems : mapping (controller, limit state) -> ReliabilityProblem
        The problems compared.
    folder : str
        Where the page goes.
    example, command : str
        The example's and the command's names.
    n_samples, seed : int
        The Monte Carlo sample of each controller's figures.
    """
    from robustrel.paper import spencer1994 as sp
    cases = []
    for (c, ls), problem in problems.items():
        mine = tuple(r for r in rows if (r.case.get("controller"), r.case.get("limit_state"))
                     == (c, ls))
        if mine:
            cases.append(ReportCase(c, ls, problem, mine))
    loops = {c: p.limit_state.loop for (c, _), p in problems.items()}  # a controller's own
    return write_html_report(folder, title=f"compare {example}", command=command,
                             space=sp.sdof_space(), loops=loops, cases=cases,
                             n_samples=n_samples, seed=seed)


def _paper_figures(example: str) -> list[tuple[str, str]]:
    """The paper's Monte Carlo figures of ``example`` as (caption, inline SVG)."""
    import matplotlib

    from robustrel.paper.reproduction import figures
    from robustrel.reports.svg import SVG_STYLE, svg_markup

    out = []
    with tempfile.TemporaryDirectory() as tmp, matplotlib.rc_context(SVG_STYLE):
        for k, f in enumerate(figures(example, tmp, fmt="svg")):
            text = Path(f).read_text(encoding="utf-8")
            fig = Path(f).stem.rsplit("fig", 1)[-1]
            caption = (f"Fig. {fig} of the paper, recomputed: Monte Carlo CDFs of the model "
                       "(the paper's axes)")
            out.append((caption, svg_markup(text, f"paper{k}", title=caption)))
    return out


def reproduce_report(example: str, records: Sequence[Any], folder: str, *, command: str,
                     method: str) -> Path:
    """The page of a reproduction: the example, its nominal loops, the paper against ours
    with the reason for each gap, and the paper's figures recomputed.

    Parameters
    ----------
    example : str
        ``spencer1994-sdof`` or ``spencer1994-3dof``.
    records : sequence of Record
        The reproduction's numbers.
    folder : str
        Where the page goes.
    command : str
        The command line.
    method : str
        The back-end of the tables.
    """
    from robustrel.paper import spencer1994 as sp
    if example == "spencer1994-sdof":
        space, loops = sp.sdof_space(), {c: sp.sdof_loop(c) for c in sp.SDOF_CONTROLLERS}
    else:
        space = sp.threedof_space()
        loops = {c: sp.threedof_loop(c) for c in sp.THREEDOF_CONTROLLERS}
    return write_html_report(folder, title=f"reproduce {example} ({method})", command=command,
                             space=space, loops=loops, reproduction=records,
                             figures=_paper_figures(example))
