"""Comparison reports: terminal table, JSON records, Markdown with PNG figures beside it.

Each case's table is followed by its consensus (:class:`robustrel.compare.Consensus`), what
the rows say as a whole, and, where the problems are given, the check that the RMS answers'
failure sets nest the instability answers' (a broken one is an error of ours).  Every name shown
in Markdown is escaped, so that a pipe, a backtick or a newline in it cannot break the table.
"""

from __future__ import annotations

import json
import re
import shutil
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from robustrel.compare import ComparisonRow, consensus_notes, nesting_checks
from robustrel.reliability.nesting import NestingCheck
from robustrel.reliability.problem import ReliabilityProblem
from robustrel.reports.atomic_files import atomic_save, atomic_write_text
from robustrel.reports.display import fixed, interval
from robustrel.reports.display import number as _num
from robustrel.reports.svg import plain

__all__ = ["format_rows", "write_json", "write_markdown"]


#: Problems by case: the values of a row's ``case`` in order, e.g. (controller, limit state).
Problems = Mapping[tuple[str, ...], ReliabilityProblem]


def _case_key(row: ComparisonRow) -> str:
    return " / ".join(str(v) for v in row.case.values())


def nesting(rows: Sequence[ComparisonRow], problems: Problems | None) -> list[NestingCheck]:
    """The nesting checks of the rows' cases (:func:`robustrel.compare.nesting_checks`); none
    without the problems.

    Parameters
    ----------
    rows : sequence of ComparisonRow
        The rows of several cases.
    problems : mapping case -> ReliabilityProblem, optional
        Each case's problem, keyed by the values of its rows' ``case`` (the last one the limit
        state's name, those before it the loop's, e.g. ``(controller, limit_state)``).
    """
    if not problems:
        return []
    cases = []
    for key, problem in problems.items():
        key = tuple(str(k) for k in (key if isinstance(key, tuple) else (key,)))
        mine = [r for r in rows if tuple(str(v) for v in r.case.values()) == key]
        if mine:
            cases.append((" / ".join(key[:-1]), key[-1], problem, mine))
    return nesting_checks(cases)


def consensus_parts(message: str) -> tuple[str, str]:
    """A consensus message as (head, rest) for a bold head: ``("Consensus", " [a, b]: ...")``
    or ``("No consensus", ": ...")``.

    Parameters
    ----------
    message : str
        :attr:`robustrel.compare.Consensus.message`.
    """
    for head in ("no consensus", "consensus"):
        if message.startswith(head):
            return head.capitalize(), message[len(head):]
    return "", message


def nesting_lines(checks: Sequence[NestingCheck], key: str) -> tuple[list[str], list[str]]:
    """(broken, holding): the messages of the checks whose outer case is ``key``.

    Parameters
    ----------
    checks : sequence of NestingCheck
        The checks of a report.
    key : str
        A case's label (``"controller / limit state"``).
    """
    mine = [c for c in checks if c.outer == key]
    broken = [f"error of ours: nesting broken: {c.message}" for c in mine if not c.holds]
    held = [c for c in mine if c.holds]
    holding = ([f"nesting: P({key}) >= P({held[0].inner}) holds for "
                f"{', '.join(c.backend for c in held)} (every unstable sample exceeds any RMS "
                "target)"] if held else [])
    return broken, holding


def _ci(row: ComparisonRow) -> str:
    return interval(row.ci_low, row.ci_high)


#: Narrowest message column of :func:`format_rows`, however narrow the terminal.
MIN_MESSAGE_WIDTH = 30

_COLUMNS = ("backend", "method", "probability", "beta", "95% interval", "evaluations",
            "wall s", "status", "agreement", "message")


def _cells(row: ComparisonRow) -> list[str]:
    return [str(row.backend), str(row.method or "-"), _num(row.probability), _num(row.beta),
            _ci(row), "-" if row.n_evaluations is None else str(row.n_evaluations),
            fixed(row.wall_s, 2), str(row.status), row.agreement, str(row.message)]


def _summary(group: Sequence[ComparisonRow]) -> list[str]:
    """The lines under a case's table: who is flagged, underpowered or unchecked."""
    out = []
    for label, kinds in (("disagreeing or failed", ("disagrees", "failed")),
                         ("consistent but underpowered (more samples would tell)",
                          ("consistent but underpowered",)),
                         ("unchecked (nothing independent to judge them against)",
                          ("unchecked",))):
        names = [r.backend for r in group if r.agreement in kinds]
        if names:
            out.append(f"{label}: {', '.join(names)}")
    return out


def format_rows(rows: Sequence[ComparisonRow], *, width: int | None = None,
                problems: Problems | None = None) -> str:
    """Terminal tables, one per case; long messages wrap onto continuation lines.

    Parameters
    ----------
    rows : sequence of ComparisonRow
        The rows of :func:`~robustrel.compare.compare`.
    width : int, optional
        Width of the table in characters (the terminal's by default).  The message column takes
        what the other columns leave and wraps there; where that is under
        :data:`MIN_MESSAGE_WIDTH`, each message goes under its row, indented, wrapped to the
        width.  Nothing is cut.
    problems : mapping case -> ReliabilityProblem, optional
        Each case's problem (see :func:`nesting`): with them the report checks that the RMS
        answers' failure sets nest the instability answers'.
    """
    width = shutil.get_terminal_size().columns if width is None else int(width)
    checks = nesting(rows, problems)
    out: list[str] = []
    for key in dict.fromkeys(_case_key(r) for r in rows):
        group = [r for r in rows if _case_key(r) == key]
        table = [list(_COLUMNS)] + [_cells(r) for r in group]
        widths = [max(len(t[i]) for t in table) for i in range(len(_COLUMNS) - 1)]
        fixed = sum(widths) + 2 * len(widths)
        beside = width - fixed >= MIN_MESSAGE_WIDTH
        out.append(f"\n== {key} ==")
        for k, t in enumerate(table):
            line = "  ".join(c.ljust(w) for c, w in zip(t[:-1], widths, strict=True))
            if k == 0 and not beside:
                out.append(line.rstrip())
                continue
            pieces = _wrap(t[-1], width - fixed if beside else max(width - 4, 20))
            if beside:
                out.append(f"{line}  {pieces[0]}".rstrip() if pieces else line.rstrip())
                out += [" " * fixed + piece for piece in pieces[1:]]
            else:
                out += [line.rstrip()] + ["    " + piece for piece in pieces]
        out += _summary(group)
        broken, holding = nesting_lines(checks, key)
        for text in (*consensus_notes(group), *holding):
            out += _wrap(text, max(width, 40))
        for text in broken:
            out += _wrap(f"ERROR (ours): {text[len('error of ours: '):]}", max(width, 40))
    return "\n".join(out).lstrip("\n")


def _wrap(text: str, width: int) -> list[str]:
    """``text`` in lines of at most ``width`` characters (a longer word on a line of its own,
    whole)."""
    return textwrap.wrap(text, width, break_on_hyphens=False, break_long_words=False)


def _check_record(check: NestingCheck) -> dict[str, Any]:
    return {"outer": check.outer, "inner": check.inner, "holds": check.holds,
            "message": check.message}


def write_json(rows: Sequence[ComparisonRow], path: str | Path, *,
               problems: Problems | None = None) -> None:
    """One record per (case, back-end), written atomically (the old file or the new one).

    Each record holds the row's fields (:meth:`ComparisonRow.to_dict`) and ``nesting``: with
    the problems, the nesting checks its answer is part of (``outer``, ``inner``, ``holds``,
    ``message``; a check that does not hold is an error of ours), else null (not checked).

    Parameters
    ----------
    rows : sequence of ComparisonRow
        The rows of :func:`~robustrel.compare.compare`.
    path : str or Path
        The file.
    problems : mapping case -> ReliabilityProblem, optional
        Each case's problem (see :func:`nesting`).
    """
    checks = nesting(rows, problems)
    records = []
    for r in rows:
        key = _case_key(r)
        record = r.to_dict()
        record["nesting"] = None if not problems else [
            _check_record(c) for c in checks
            if c.backend == r.backend and key in (c.outer, c.inner)]
        records.append(record)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(records, indent=1))


_MD_SPECIAL = re.compile(r"([\\`*_\[\]<>|#&~])")


def md(text: object) -> str:
    """``text`` as literal Markdown on one line: every character Markdown reads as markup
    (pipes, backticks, emphasis, brackets, HTML) escaped, line breaks made spaces.

    Parameters
    ----------
    text : object
        A name, a message, a title.
    """
    return _MD_SPECIAL.sub(r"\\\1", " ".join(str(text).splitlines()))


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def _save(plt: Any, fig: Any, folder: Path, name: str) -> str:
    """Write one figure as PNG beside the report (atomically) and close it; returns the name."""
    fig.tight_layout()
    try:
        atomic_save(folder / name, lambda fh: fig.savefig(fh, format="png", dpi=110))
    finally:
        plt.close(fig)
    return name


def _label(name: str) -> str:
    """A back-end's name as a legend shows it literally (no mathematics, not hidden)."""
    return plain(name).lstrip("_") or "-"


def _figures(rows: Sequence[ComparisonRow], folder: Path, stem: str) -> dict[str, str]:
    """CDF overlay and importance bars for one case; {} when matplotlib is missing."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return {}
    files: dict[str, str] = {}
    with_cdf = [r for r in rows if r.result is not None and len(r.result.cdf.get("g", ()))]
    if with_cdf:
        fig, ax = plt.subplots(figsize=(6, 4))
        for r in with_cdf:
            ax.plot(r.result.cdf["g"], r.result.cdf["probability"], label=_label(r.backend))
        ax.axvline(0.0, color="k", lw=0.8, ls="--")
        ax.set_xlabel("limit-state value g (failure: g <= 0)")
        ax.set_ylabel("P(G <= g)")
        ax.set_yscale("log")
        ax.legend(fontsize=8)
        ax.set_title("Distribution of the limit-state value")
        files["cdf"] = _save(plt, fig, folder, f"{stem}-cdf.png")
    with_imp = [r for r in rows if r.result is not None and r.result.importance]
    if with_imp:
        names = list(with_imp[0].result.importance)
        fig, ax = plt.subplots(figsize=(6, 4))
        width = 0.8 / len(with_imp)
        for k, r in enumerate(with_imp):
            vals = [100 * r.result.importance.get(n, 0.0) for n in names]
            ax.bar([i + k * width for i in range(len(names))], vals, width, label=_label(r.backend))
        ax.set_xticks([i + 0.4 - width / 2 for i in range(len(names))],
                      [plain(n) for n in names])
        ax.set_ylabel("squared importance factor (%)")
        ax.legend(fontsize=8)
        ax.set_title("Importance factors")
        files["importance"] = _save(plt, fig, folder, f"{stem}-importance.png")
    return files


#: What the Markdown report says of its verdicts, once at the top.
_MD_INTRO = (
    "Every back-end answered the same question. The consensus of each case is the intersection "
    "of the 95 % intervals of the sampling answers that passed their checks (converged). A "
    "design-point answer or a surrogate `agrees` when its probability lies in it, within 3 % in "
    "beta; a sampling answer when its interval overlaps the intersection of the others' "
    "(converged), or is `consistent but underpowered` (short of its own precision). An answer "
    "off the consensus `disagrees`; one with nothing independent to judge it against (no "
    "sampling answer passed its checks, only its own interval, only its own method family, or "
    "sampling answers that disagree among themselves) is `unchecked`, never `agrees`; an error "
    "or no answer `failed`. Each row's message says why.")


def _md_case(group: Sequence[ComparisonRow], key: str, checks: Sequence[NestingCheck]
             ) -> list[str]:
    """One case's table, its consensus and notes, and its nesting checks, in Markdown."""
    lines = [f"## {md(key)}", "", "| " + " | ".join(_COLUMNS) + " |",
             "|" + "---|" * len(_COLUMNS)]
    for r in group:
        cells = [md(c) for c in _cells(r)]
        if r.agreement in ("disagrees", "failed"):
            cells[8] = f"**{r.agreement}**"
        lines.append("| " + " | ".join(cells) + " |")
    first, *notes = consensus_notes(group)
    head, rest = consensus_parts(first)
    lines += ["", f"**{head}**{md(rest)}"]
    lines += [f"> **Note:** {md(n)}" for n in notes]
    broken, holding = nesting_lines(checks, key)
    lines += [f"\n> **Error of ours:** {md(b[len('error of ours: '):])}" for b in broken]
    lines += [f"\n{md(h)}" for h in holding]
    return lines


def write_markdown(rows: Sequence[ComparisonRow], path: str | Path, *,
                   title: str = "robustrel comparison report",
                   problems: Problems | None = None) -> list[Path]:
    """A Markdown report with PNG figures written beside it; returns the files written.

    Every file is written atomically: a reader sees the old file or the complete new one.

    Parameters
    ----------
    rows : sequence of ComparisonRow
        The rows of :func:`~robustrel.compare.compare`.
    path : str or Path
        The Markdown file (its figures go beside it).
    title : str
        The page's title.
    problems : mapping case -> ReliabilityProblem, optional
        Each case's problem (see :func:`nesting`): with them a nesting check that does not hold
        is shown as an error of ours.
    """
    checks = nesting(rows, problems)
    path = Path(path)
    folder = path.parent
    folder.mkdir(parents=True, exist_ok=True)
    written = [path]
    lines = [f"# {md(title)}", "", _MD_INTRO, ""]
    for key in dict.fromkeys(_case_key(r) for r in rows):
        group = [r for r in rows if _case_key(r) == key]
        lines += _md_case(group, key, checks)
        figs = _figures(group, folder, f"{path.stem}-{_slug(key)}")
        for kind, name in figs.items():
            lines += ["", f"![{kind} for {md(key)}]({name})"]
            written.append(folder / name)
        lines.append("")
    atomic_write_text(path, "\n".join(lines))
    return written
