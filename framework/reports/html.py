"""The HTML report of ``run``, ``compare`` and ``reproduce``: one self-contained page.

The page states the problem (structure, controllers, random parameters), the nominal closed loop
of each controller (poles, frequencies, damping ratios, RMS responses) and, for each limit state,
every back-end's answer with its agreement class and reason against the consensus (the
intersection of the converged sampling answers' intervals), the nesting of its RMS and
instability answers (a broken one shown as an error of ours), the design points of an answer
that converged and agrees, in physical units with their importance factors, the distribution
of the response in the style of the paper's Figs. 4-9 with the analyses' tail points, and for
stability the closed-loop pole cloud.
A reproduction adds the paper's numbers against ours, with the reason for each gap; an
interrupted run says at the top how many of its analyses finished.

Figures are inline SVG drawn by matplotlib; the page is rendered by Jinja2 with autoescaping,
so no text given by a user (a parameter's or a controller's name) can become markup.  Needs the
extra ``html`` (Jinja2 and matplotlib).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robustrel.compare import AGREEMENT_CLASSES, ComparisonRow, nesting_checks
from robustrel.control.closed_loop import ClosedLoop
from robustrel.errors import ModelError
from robustrel.limit_states.rms import RMSResponse
from robustrel.limit_states.stability import Stability
from robustrel.reliability.nesting import NestingCheck
from robustrel.reliability.problem import ReliabilityProblem
from robustrel.reports.atomic_files import atomic_write_text, output_name
from robustrel.reports.display import page_number as number
from robustrel.reports.html_content import (
    limit_state_section,
    nominal_loop,
    parameter_rows,
    sample_batch,
)
from robustrel.reports.html_figures import MAX_CLOUD_POINTS
from robustrel.reports.published_values import difference, footnote_marks
from robustrel.uncertainty.parameter_space import ParameterSpace

__all__ = ["DEFAULT_SAMPLES", "ReportCase", "build_context", "check_html_dependencies",
           "report_filename", "write_html_report"]

#: Monte Carlo samples drawn for each controller's figures.
DEFAULT_SAMPLES = 2000


@dataclass(frozen=True)
class ReportCase:
    """One analysed case of a report: a controller, a limit state, and the back-ends' rows.

    Parameters
    ----------
    controller, limit_state : str
        The case's names.
    problem : ReliabilityProblem
        The problem the back-ends answered.
    rows : tuple of ComparisonRow
        Their answers, with agreement classes (:func:`robustrel.compare.judge`).
    """

    controller: str
    limit_state: str
    problem: ReliabilityProblem
    rows: tuple[ComparisonRow, ...] = field(default=())


def check_html_dependencies() -> None:
    """Raise :class:`~robustrel.ModelError` naming the extra to install when Jinja2 or
    matplotlib is missing (called before anything is computed)."""
    missing = []
    for module in ("jinja2", "matplotlib"):
        try:
            __import__(module)
        except ImportError:
            missing.append(module)
    if missing:
        raise ModelError(f"the HTML report needs {' and '.join(missing)}: install the extra "
                         "with python -m pip install 'robustrel[html]'")


def report_filename(title: str) -> str:
    """The page's file name: the title's slug, unique to the title
    (:func:`robustrel.reports.atomic_files.output_name`: a plain title keeps its slug, any
    other gets a hash of itself, so two titles never share a page).

    Parameters
    ----------
    title : str
        The report's title, e.g. ``"compare spencer1994-sdof"``.
    """
    return output_name(title)


def _density_text(density: Any) -> str:
    return (number(float(density)) if np.ndim(density) == 0
            else np.array2string(np.asarray(density, dtype=float), precision=4))


def _noise_text(loop: ClosedLoop) -> str:
    Sv = loop.sensor_noise
    if Sv is None:
        return "none"
    sensors = ", ".join(loop.controller.sensors)
    if np.allclose(Sv, Sv[0, 0] * np.eye(len(Sv))):
        return f"spectral density {number(float(Sv[0, 0]))} on each sensor ({sensors})"
    return f"spectral density {_density_text(Sv)} on the sensors ({sensors})"


#: Samples whose closed-loop eigenvalues are computed at once for the pole cloud.
_CLOUD_BLOCK = 500


def _cloud_samples(loop: ClosedLoop, n: int) -> int:
    """How many of ``n`` samples the pole cloud draws (at most MAX_CLOUD_POINTS poles)."""
    return max(1, min(n, MAX_CLOUD_POINTS // max(loop.n_states, 1)))


def _pole_cloud(loop: ClosedLoop, batch: Mapping[str, np.ndarray]) -> np.ndarray:
    """The eigenvalues of as many samples as the cloud draws, block by block (finite ones)."""
    take = _cloud_samples(loop, len(next(iter(batch.values()))))
    out = []
    for start in range(0, take, _CLOUD_BLOCK):
        A = loop.assemble({k: v[start:min(take, start + _CLOUD_BLOCK)]
                           for k, v in batch.items()}).A
        A = A[np.isfinite(A).all(axis=(1, 2))]
        if len(A):
            out.append(np.linalg.eigvals(A).ravel())
    return np.concatenate(out) if out else np.zeros(0, dtype=complex)


def _controller_section(index: int, name: str, loop: ClosedLoop, space: ParameterSpace,
                        cases: Sequence[ReportCase], n_samples: int, seed: int,
                        nesting: Sequence[NestingCheck] = ()) -> dict[str, Any]:
    rms_states = [c.problem.limit_state for c in cases
                  if isinstance(c.problem.limit_state, RMSResponse)]
    density = rms_states[0].spectral_density if rms_states else 1.0
    asked = {s.output: s.spectral_density for s in rms_states}
    nominal = {n: float(v) for n, v in zip(space.names, space.means, strict=True)}
    section: dict[str, Any] = {
        "name": name, "key": f"c{index}", "controller": repr(loop.controller),
        "sensor_noise": _noise_text(loop),
        "nominal": nominal_loop(loop, nominal, asked, density, show=_density_text),
        "unphysical": None, "cloud_samples": 0, "limit_states": []}
    if not cases:
        return section
    batch: Mapping[str, np.ndarray] | None = sample_batch(space, n_samples, seed)
    ok, why = loop.physical(batch)  # e.g. a negative mass drawn from a wide marginal
    if not ok.all():
        batch = {k: np.asarray(v)[ok] for k, v in batch.items()} if ok.any() else None
        section["unphysical"] = {"n": int(np.count_nonzero(~ok)), "why": "; ".join(why)}
    poles = None
    if batch is not None and any(isinstance(c.problem.limit_state, Stability) for c in cases):
        poles = (_pole_cloud(loop, batch), np.linalg.eigvals(loop.assemble(
            {k: np.array([v]) for k, v in nominal.items()}).A[0]))
        section["cloud_samples"] = _cloud_samples(loop, len(next(iter(batch.values()))))
    for k, case in enumerate(cases):
        section["limit_states"].append(limit_state_section(
            f"{section['key']}-{k}", case.limit_state, case.problem, case.rows, batch,
            poles=poles, nesting=nesting, label=f"{case.controller} / {case.limit_state}"))
    return section


def _reproduction_rows(records: Sequence[Any]) -> list[dict[str, Any]]:
    marks = footnote_marks(records)
    out = []
    for r in records:
        extra = r.extra
        diff = difference(r)
        within = extra.get("within_tolerance")
        out.append({"table": r.table, "controller": r.controller,
                    "design_point": str(extra.get("design_point", "")),
                    "quantity": r.quantity, "paper": number(r.paper),
                    "ours": number(r.computed), "difference": diff,
                    "within": "-" if within is None else ("yes" if within else "no"),
                    "reason": marks.get(extra.get("gap_reason", ""), "")})
    return out


def build_context(*, title: str, command: str, space: ParameterSpace,
                  loops: Mapping[str, ClosedLoop], cases: Sequence[ReportCase] = (),
                  reproduction: Sequence[Any] = (), figures: Sequence[tuple[str, str]] = (),
                  n_samples: int = DEFAULT_SAMPLES, seed: int = 0,
                  interrupted: tuple[int, int] | None = None) -> dict[str, Any]:
    """Everything the page shows, as plain data (see :func:`write_html_report`).

    Parameters
    ----------
    title, command : str
        The page's title and the command that made it.
    space : ParameterSpace
        The random parameters.
    loops : mapping name -> ClosedLoop
        The controllers' closed loops.
    cases : sequence of ReportCase
        The analysed cases.
    reproduction : sequence of Record
        Paper against ours (``reproduce``).
    figures : sequence of (title, svg)
        Further figures (the paper's).
    n_samples, seed : int
        The Monte Carlo sample of each controller's figures.
    interrupted : (int, int), optional
        ``(k, n)``: the run was interrupted after ``k`` of its ``n`` analyses.
    """
    from markupsafe import Markup

    if not loops:
        raise ModelError("a report needs at least one closed loop")
    first = next(iter(loops.values()))
    checks = nesting_checks((c.controller, c.limit_state, c.problem, c.rows) for c in cases)
    controllers = [_controller_section(k, name, loop, space,
                                       [c for c in cases if c.controller == name],
                                       n_samples, seed, checks)
                   for k, (name, loop) in enumerate(loops.items())]
    for c in controllers:  # SVG markup drawn by matplotlib, which escapes its text
        for ls in c["limit_states"]:
            for key in ("distribution", "importance", "pole_cloud"):
                if ls.get(key):
                    ls[key] = Markup(ls[key])
    rows = [r for c in cases for r in c.rows]
    return {"title": title, "command": command, "structure": repr(first.structure),
            "delay": repr(first.delay) if first.delay is not None else "none",
            "parameters": parameter_rows(space), "correlation": _correlation(space),
            "controllers": controllers, "reproduction": _reproduction_rows(reproduction),
            "gap_reasons": [{"mark": m, "text": t}
                            for t, m in footnote_marks(reproduction).items()],
            "figures": [(t, Markup(s)) for t, s in figures],
            "n_samples": n_samples, "seed": seed, "classes": AGREEMENT_CLASSES,
            "counts": {k: sum(r.agreement == k for r in rows) for k in AGREEMENT_CLASSES},
            "tolerances": sorted(dict.fromkeys(r.extra["tolerance"] for r in reproduction
                                               if r.extra.get("tolerance")),
                                 key=lambda t: t.startswith("other")),
            "n_gaps": sum(1 for r in reproduction
                          if r.extra.get("within_tolerance") is False),
            "interrupted": _interrupted(interrupted),
            "nesting_broken": [{"message": c.message, "outer": c.outer, "inner": c.inner}
                               for c in checks if not c.holds],
            "n_nesting": len(checks),
            "made": time.strftime("%Y-%m-%d %H:%M:%S %Z")}


def _interrupted(interrupted: tuple[int, int] | None) -> str:
    """The banner of an interrupted run, ``""`` for a whole one."""
    if interrupted is None:
        return ""
    try:
        k, n = (int(v) for v in interrupted)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"interrupted must be (finished, total) analyses, got "
                         f"{interrupted!r}") from exc
    if not 0 <= k <= n:
        raise ModelError(f"interrupted must be (finished, total) with 0 <= finished <= total, "
                         f"got {interrupted!r}")
    return (f"interrupted: {k} of {n} analyses finished; the page shows those only, and the "
            "verdicts are of the answers it holds")


def _correlation(space: ParameterSpace) -> list[dict[str, str]]:
    R = space.correlation
    if R is None:
        return []
    names = space.random_names
    return [{"a": names[i], "b": names[j], "rho": number(float(R[i, j]))}
            for i in range(len(names)) for j in range(i + 1, len(names))
            if R[i, j] != 0 and math.isfinite(R[i, j])]


def write_html_report(folder: str | Path, *, title: str, command: str, space: ParameterSpace,
                      loops: Mapping[str, ClosedLoop], cases: Sequence[ReportCase] = (),
                      reproduction: Sequence[Any] = (), figures: Sequence[tuple[str, str]] = (),
                      n_samples: int = DEFAULT_SAMPLES, seed: int = 0,
                      interrupted: tuple[int, int] | None = None) -> Path:
    """Write the report as one self-contained HTML page in ``folder``; returns its path.

    Parameters
    ----------
    folder : str or Path
        The directory (created if missing); the page is named by :func:`report_filename`.
    title, command : str
        The page's title and the command that made it (shown on the page).
    space : ParameterSpace
        The random parameters.
    loops : mapping name -> ClosedLoop
        The controllers' closed loops, in the order shown.
    cases : sequence of ReportCase
        The analysed cases (controller, limit state, rows).
    reproduction : sequence of Record
        Paper against ours, from :func:`robustrel.paper.reproduction.reproduce`.
    figures : sequence of (title, svg)
        Further figures as SVG markup.
    n_samples : int
        Monte Carlo samples drawn for each controller's distribution figures and pole cloud.
    seed : int
        Their seed.
    interrupted : (int, int), optional
        ``(k, n)`` when the run was interrupted after ``k`` of its ``n`` analyses: the page
        says so at the top.
    """
    import jinja2

    if n_samples < 2:
        raise ModelError(f"n_samples must be at least 2 for a distribution, got {n_samples}")
    context = build_context(title=title, command=command, space=space, loops=loops,
                            cases=cases, reproduction=reproduction, figures=figures,
                            n_samples=n_samples, seed=seed, interrupted=interrupted)
    env = jinja2.Environment(loader=jinja2.PackageLoader("robustrel.reports", "templates"),
                             autoescape=True, undefined=jinja2.StrictUndefined,
                             trim_blocks=True, lstrip_blocks=True)
    html = env.get_template("report.html.j2").render(**context)
    path = Path(folder)
    path.mkdir(parents=True, exist_ok=True)
    out = path / report_filename(title)
    atomic_write_text(out, html)
    return out
