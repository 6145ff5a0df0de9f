"""The HTML pages of the commands: what ``run``, ``compare`` and ``reproduce`` hand to
:func:`robustrel.reports.html.write_html_report`, and where the page goes.

A page is named by :func:`~robustrel.reports.atomic_files.output_name` from its title (unique to
the title), checked before the first analysis (:func:`check_page`), and written complete in a
temporary folder beside its place, then renamed onto it (through a symbolic link to its target,
keeping an existing page's mode).
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from robustrel.compare import ComparisonRow, judge
from robustrel.errors import ModelError
from robustrel.reports import html
from robustrel.reports.atomic_files import (
    NAME_MAX,
    atomic_replace,
    check_name_length,
    output_name,
    write_target,
)
from robustrel.reports.html import ReportCase

__all__ = ["check_page", "compare_report", "page_path", "reproduce_report", "run_report"]


def page_path(folder: str, title: str) -> Path:
    """Where the page of ``title`` goes in ``folder``.

    Parameters
    ----------
    folder : str
        The ``--html`` folder.
    title : str
        The page's title (``"run amd-building"``).
    """
    return Path(folder) / output_name(title)


def check_page(folder: str, title: str) -> Path:
    """Refuse, before the first analysis, a page that could not be written; returns its path.

    Parameters
    ----------
    folder : str
        The ``--html`` folder (itself already checked).
    title : str
        The page's title.

    Raises
    ------
    ModelError
        If the title is too long to name the page's file.
    """
    existing = Path(folder) if Path(folder).is_dir() else Path(folder).resolve().parent
    name_of = getattr(html, "report_filename", output_name)
    drawn = name_of(title)  # the name the writer gives the page it draws
    if len(drawn.encode()) > NAME_MAX or len(output_name(title).encode()) > NAME_MAX:
        raise ModelError(f"--html {folder}: the page's title ({len(title)} characters: "
                         f"{title[:40]!r}...) is too long to name its file; give the study a "
                         "shorter title (a problem file's 'title')")
    check_name_length(existing, drawn, f"--html {folder}")
    return page_path(folder, title)


def _publish(folder: str, title: str, draw: Callable[[str], Path]) -> Path:
    """Let ``draw`` write the page into a temporary folder inside ``folder``, then rename it to
    its unique name: a reader sees the old page or the whole new one."""
    target = page_path(folder, title)
    Path(folder).mkdir(parents=True, exist_ok=True)
    beside = write_target(target).parent  # a link's target's folder: one file system
    with tempfile.TemporaryDirectory(dir=beside, prefix=".robustrel-page-") as tmp:
        atomic_replace(draw(tmp), target)
    return target


def run_report(pf: Any, rows: Sequence[Any], folder: str, *, command: str,
               n_samples: int, interrupted: tuple[int, int] | None = None) -> Path:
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
    interrupted : (int, int), optional
        ``(k, n)`` after an interrupt: ``k`` of the ``n`` analyses finished.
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
    title = f"run {pf.title}"
    return _publish(folder, title, lambda tmp: html.write_html_report(
        tmp, title=title, command=command, space=pf.space, loops=pf.loops, cases=cases,
        n_samples=n_samples, seed=pf.seed, interrupted=interrupted))


def compare_report(rows: Sequence[ComparisonRow], problems: Mapping[tuple[str, str], Any],
                   folder: str, *, example: str, command: str, n_samples: int,
                   seed: int, space: Any = None, loops: Mapping[str, Any] | None = None,
                   interrupted: tuple[int, int] | None = None) -> Path:
    """The page of a comparison, on a built-in example or on a problem file's problems.

    Parameters
    ----------
    rows : sequence of ComparisonRow
        The comparison's rows (those finished, after an interrupt).
    problems : mapping (controller, limit state) -> ReliabilityProblem
        The problems compared (each controller's loop is its limit state's).
    folder : str
        Where the page goes.
    example, command : str
        The study's name (the example's, or the problem file's title) and the command line.
    n_samples, seed : int
        The Monte Carlo sample of each controller's figures.
    space : ParameterSpace, optional
        The random parameters (the SDOF example's by default).
    loops : mapping name -> ClosedLoop, optional
        The controllers' closed loops (by default each problem's limit state's).
    interrupted : (int, int), optional
        ``(k, n)`` after an interrupt: ``k`` of the ``n`` analyses finished.
    """
    if space is None:
        from robustrel.paper import spencer1994 as sp

        space = sp.sdof_space()
    cases = []
    for (c, ls), problem in problems.items():
        mine = tuple(r for r in rows if (r.case.get("controller"), r.case.get("limit_state"))
                     == (c, ls))
        if mine:
            cases.append(ReportCase(c, ls, problem, mine))
    if loops is None:
        loops = {c: p.limit_state.loop for (c, _), p in problems.items()}  # a controller's own
    else:
        loops = {c: loops[c] for c in dict.fromkeys(c for c, _ in problems)}
    title = f"compare {example}"
    return _publish(folder, title, lambda tmp: html.write_html_report(
        tmp, title=title, command=command, space=space, loops=loops, cases=cases,
        n_samples=n_samples, seed=seed, interrupted=interrupted))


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
    title = f"reproduce {example} ({method})"
    figures = _paper_figures(example)
    return _publish(folder, title, lambda tmp: html.write_html_report(
        tmp, title=title, command=command, space=space, loops=loops, reproduction=records,
        figures=figures))
