"""The terminal text of a reproduction: one block per published table, paper against ours.

Rows outside the stated tolerance (:mod:`robustrel.paper.gaps`) carry a footnote letter; the
reasons are listed under each table.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence

from robustrel.paper.gaps import TOLERANCES
from robustrel.reports.published_values import Record, difference, footnote_marks

__all__ = ["format_records"]

#: Width of the wrapped notes under a table.
_WIDTH = 100


def _fmt(v: float) -> str:
    if v == 0 or not math.isfinite(v):
        return f"{v:g}"
    return f"{v:.4g}" if 1e-3 <= abs(v) < 1e5 else f"{v:.4e}"


_TITLES = {"3": "Table 3: nominal RMS responses (unit white noise)",
           "4": "Table 4: stability (SORM)",
           "5": "Table 5: RMS displacement > 0.018 in (SORM)",
           "6": "Table 6: RMS control > 0.055 in (SORM)",
           "8": "Table 8: stability of the three-story building (SORM; design points "
                "paired with the paper's by their importance factors)",
           "9": "Table 9: top-floor RMS displacement (SORM, the design point matching the "
                "paper's)",
           "10": "Table 10: RMS control (SORM, the design point matching the paper's)",
           "text": "Claims of the text (percent; probabilities of instability for 1 ms)"}


def _wrapped(text: str, first: str, indent: int = 6) -> list[str]:
    return textwrap.wrap(text, _WIDTH, initial_indent=first,
                         subsequent_indent=" " * indent)


#: The stability table of each RMS table: the instability set of the same loops.
_NESTED_IN = {"5": "4", "6": "4", "9": "8", "10": "8"}


def _system_p(records: Sequence[Record], table: str, controller: str) -> float | None:
    """The series-system probability of one cell: the ``system_p`` of any of its rows (the p
    row of Tables 5 and 6, the beta row of Tables 9 and 10), or a series row's p (Table 8)."""
    cell = [r for r in records if r.table == table and r.controller == controller]
    for r in cell:
        if "system_p" in r.extra:
            return float(r.extra["system_p"])
    for r in cell:
        if r.quantity == "p" and r.extra.get("design_point") == "series":
            return float(r.computed)
    return None


def _nesting_lines(records: Sequence[Record], table: str) -> list[str]:
    """``P(RMS > b) >= P(instability)`` for each controller of an RMS table: every unstable
    sample exceeds any RMS target, so a break is an error of ours, whatever the paper says."""
    inner = _NESTED_IN.get(table)
    if inner is None:
        return []
    parts, broken = [], []
    for c in dict.fromkeys(r.controller for r in records if r.table == table):
        outer_p, inner_p = _system_p(records, table, c), _system_p(records, inner, c)
        if outer_p is None or inner_p is None:
            continue
        holds = outer_p >= inner_p
        parts.append(f"{c}: {_fmt(outer_p)} {'>=' if holds else '<'} {_fmt(inner_p)}")
        if not holds:
            broken.append(c)
    if not parts:
        return []
    verdict = ("holds" if not broken else
               f"BROKEN for {', '.join(broken)}: an error of ours (every unstable sample "
               "exceeds any RMS target), not the paper's")
    return _wrapped(f"Nesting, P(this table) >= P(instability, Table {inner}), series "
                    f"systems: {'; '.join(parts)}: {verdict}", "  ", 4)


def format_records(records: Sequence[Record]) -> str:
    """Plain-text tables: one block per published table.

    Parameters
    ----------
    records : sequence of Record
        The records of :func:`reproduce`.
    """
    lines: list[str] = []
    for table in dict.fromkeys(r.table for r in records):
        lines.append("")
        lines.append(_TITLES.get(table, f"Table {table}"))
        lines.append(f"  {'controller':<10} {'quantity':<16} {'paper':>11} {'ours':>11} "
                     f"{'diff':>9}  {'evaluations':>11}")
        rows = [r for r in records if r.table == table]
        notes = footnote_marks(rows)
        for r in rows:
            dp = r.extra.get("design_point")
            name = r.controller if dp is None else f"{r.controller} #{dp}"
            ev = "" if r.n_evaluations is None else str(r.n_evaluations)
            mark = (f"  [{notes[r.extra.get('gap_reason') or 'no reason given']}]"
                    if r.extra.get("within_tolerance") is False else "")
            lines.append(f"  {name:<10} {r.quantity:<16} {_fmt(r.paper):>11} "
                         f"{_fmt(r.computed):>11} {difference(r):>9}  {ev:>11}{mark}")
        if table in ("9", "10"):
            betas = [r for r in records if r.table == table and r.quantity == "beta"]
            lines.append("  Series system over every design point found (the full RMS "
                         "probability beside the single point's above): " + "; ".join(
                f"{r.controller}: {r.extra['n_design_points']} points, beta "
                f"{r.extra['system_beta']:.4g}, p {_fmt(r.extra['system_p'])}" for r in betas))
            lines.append("  Nominal-RMS change that would give the paper's beta (first order): "
                         + "; ".join(f"{r.controller}: "
                                     f"{r.extra['rms_change_for_paper_beta_percent']:+.1f} %"
                                     for r in betas
                                     if "rms_change_for_paper_beta_percent" in r.extra))
            for r in betas:
                if "note" in r.extra:
                    lines.append(f"  {r.controller}: {r.extra['note']} (pattern cosine "
                                 f"{r.extra['pattern_cosine']:.2f})")
        if table == "8":
            lines += [f"  {r.controller} #{r.extra['design_point']}: destabilises "
                      f"{r.extra['frequency_hz']:.3g} Hz, mode shape (floors 1..n) "
                      + ", ".join(f"{v:+.2f}" for v in r.extra["mode_shape"])
                      for r in records if r.table == "8" and r.quantity == "beta"
                      and "mode_shape" in r.extra]
            lines.append("  Series probability by importance sampling at the design points: "
                         + "; ".join(f"{r.controller}: {_fmt(r.extra['importance_sampling_p'])}"
                                     for r in records if r.table == "8" and r.quantity == "p"
                                     and r.extra.get("design_point") == "series"))
        formula_rows = [r for r in records if r.table == table and r.quantity == "p"
                        and "formulas" in r.extra]
        multi = [r for r in formula_rows if r.extra.get("n_design_points", 1) > 1]
        if multi:
            lines.append("  Series system over every design point found (the paper lists one): "
                         + "; ".join(f"{r.controller}: {r.extra['n_design_points']} points, "
                                     f"beta {r.extra['system_beta']:.4g}, "
                                     f"p {_fmt(r.extra['system_p'])}" for r in multi))
        lines += _nesting_lines(records, table)
        if formula_rows:
            lines.append("  SORM formulas (probability): " + "; ".join(
                f"{r.controller}: " + ", ".join(
                    f"{k} {_fmt(v) if v is not None else 'undefined'}"
                    for k, v in r.extra["formulas"].items()) for r in formula_rows)
                + "  (most probable design point)")
        if notes:
            lines.append("  Outside the stated tolerance, and why:")
            for reason, letter in notes.items():
                lines += _wrapped(reason, f"  [{letter}] ", 5 + len(letter))
    if any("within_tolerance" in r.extra for r in records):
        lines += ["", *_wrapped("Stated tolerances: " + TOLERANCES, "", 2)]
    return "\n".join(lines).lstrip("\n")
