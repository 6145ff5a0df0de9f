"""Comparison reports: terminal table, JSON records, Markdown with PNG figures beside it."""

from __future__ import annotations

import json
import re
import shutil
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from robustrel.compare import ComparisonRow, sampling_notes
from robustrel.reports.atomic_files import atomic_save, atomic_write_text
from robustrel.reports.display import interval
from robustrel.reports.display import number as _num

__all__ = ["format_rows", "write_json", "write_markdown"]


def _case_key(row: ComparisonRow) -> str:
    return " / ".join(row.case.values())


def _ci(row: ComparisonRow) -> str:
    return interval(row.ci_low, row.ci_high)


#: Narrowest message column of :func:`format_rows`, however narrow the terminal.
MIN_MESSAGE_WIDTH = 30

_COLUMNS = ("backend", "method", "probability", "beta", "95% interval", "evaluations",
            "wall s", "status", "agreement", "message")


def _cells(row: ComparisonRow) -> list[str]:
    return [row.backend, row.method or "-", _num(row.probability), _num(row.beta), _ci(row),
            "-" if row.n_evaluations is None else str(row.n_evaluations), f"{row.wall_s:.2f}",
            row.status, row.agreement, row.message]


def format_rows(rows: Sequence[ComparisonRow], *, width: int | None = None) -> str:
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
    """
    width = shutil.get_terminal_size().columns if width is None else int(width)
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
        flagged = [r.backend for r in group if r.agreement in ("disagrees", "failed")]
        if flagged:
            out.append(f"disagreeing or failed: {', '.join(flagged)}")
        under = [r.backend for r in group if r.agreement == "consistent but underpowered"]
        if under:
            out.append(f"consistent but underpowered (more samples would tell): "
                       f"{', '.join(under)}")
        out += [f"note: {n}" for n in sampling_notes(group)]
    return "\n".join(out).lstrip("\n")


def _wrap(text: str, width: int) -> list[str]:
    """``text`` in lines of at most ``width`` characters (a longer word on a line of its own,
    whole)."""
    return textwrap.wrap(text, width, break_on_hyphens=False, break_long_words=False)


def write_json(rows: Sequence[ComparisonRow], path: str | Path) -> None:
    """One record per (case, back-end), written atomically (the old file or the new one).

    Parameters
    ----------
    rows : sequence of ComparisonRow
        The rows of :func:`~robustrel.compare.compare`.
    path : str or Path
        The file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps([r.to_dict() for r in rows], indent=1))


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
            ax.plot(r.result.cdf["g"], r.result.cdf["probability"], label=r.backend)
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
            ax.bar([i + k * width for i in range(len(names))], vals, width, label=r.backend)
        ax.set_xticks([i + 0.4 - width / 2 for i in range(len(names))], names)
        ax.set_ylabel("squared importance factor (%)")
        ax.legend(fontsize=8)
        ax.set_title("Importance factors")
        files["importance"] = _save(plt, fig, folder, f"{stem}-importance.png")
    return files


def write_markdown(rows: Sequence[ComparisonRow], path: str | Path, *,
                   title: str = "robustrel comparison report") -> list[Path]:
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
    """
    path = Path(path)
    folder = path.parent
    folder.mkdir(parents=True, exist_ok=True)
    written = [path]
    lines = [f"# {title}", "",
             "Every back-end answered the same question; `agreement` compares it with the "
             "consensus (the in-house SORM where it converged). It `agrees` within 3 % in "
             "beta (a FORM answer against the consensus' own FORM index: the FORM-to-SORM step "
             "is curvature), or, for sampling, with the consensus inside the 95 % interval or "
             "within 10 %. A sampled answer whose interval holds the consensus but which did "
             "not reach its own precision is `consistent but underpowered`; an answer off the "
             "consensus, or untrusted without an interval holding it, `disagrees`; an error "
             "or no answer `failed`.", ""]
    for key in dict.fromkeys(_case_key(r) for r in rows):
        group = [r for r in rows if _case_key(r) == key]
        lines += [f"## {key}", "", "| " + " | ".join(_COLUMNS) + " |",
                  "|" + "---|" * len(_COLUMNS)]
        for r in group:
            cells = [c.replace("|", "\\|") for c in _cells(r)]
            if r.agreement in ("disagrees", "failed"):
                cells[8] = f"**{r.agreement}**"
            lines.append("| " + " | ".join(cells) + " |")
        notes = sampling_notes(group)
        if notes:
            lines.append("")
            lines += [f"> **Note:** {n}" for n in notes]
        figs = _figures(group, folder, f"{path.stem}-{_slug(key)}")
        for kind, name in figs.items():
            lines += ["", f"![{kind} for {key}]({name})"]
            written.append(folder / name)
        lines.append("")
    atomic_write_text(path, "\n".join(lines))
    return written
