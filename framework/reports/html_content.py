"""What the HTML report says, as plain data for its template: the problem, the nominal closed
loop, and each limit state's comparison, design points and figures.

Every number shown comes from the objects given (problems, closed loops, comparison rows) or
from a Monte Carlo sample drawn here for the figures, whose size and seed the page states.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from robustrel.compare import ComparisonRow
from robustrel.control.closed_loop import ClosedLoop
from robustrel.limit_states.rms import RMSResponse
from robustrel.limit_states.stability import Stability
from robustrel.limit_states.stationary_response import rms
from robustrel.reliability.problem import ReliabilityProblem
from robustrel.reports.display import interval, number
from robustrel.reports.html_figures import distribution_svg, importance_svg, pole_cloud_svg
from robustrel.uncertainty.parameter_space import ParameterSpace

__all__ = ["limit_state_section", "nominal_loop", "parameter_rows", "sample_batch"]

#: Displacement responses listed in the nominal table at most.
MAX_DISPLACEMENTS = 12


def parameter_rows(space: ParameterSpace) -> list[dict[str, Any]]:
    """One row per parameter: name, unit, marginal, mean, standard deviation, c.o.v.

    Parameters
    ----------
    space : ParameterSpace
        The parameters.
    """
    rows = []
    for p in space.parameters:
        if p.is_random:
            dist = p.distribution
            args = [number(a) for a in dist.args]
            args += [f"{k}={number(v)}" for k, v in dist.kwds.items()]
            marginal = f"{dist.dist.name}({', '.join(args)})"
        else:
            marginal = "fixed"
        cov = p.std / abs(p.mean) if p.is_random and p.mean else None
        rows.append({"name": p.name, "unit": p.unit, "marginal": marginal,
                     "mean": number(p.mean), "std": number(p.std) if p.is_random else "-",
                     "cov": "-" if cov is None else f"{100 * cov:.3g} %"})
    return rows


def _poles(A: np.ndarray) -> list[dict[str, str]]:
    """The eigenvalues of ``A`` (a complex pair once), by frequency."""
    lam = np.linalg.eigvals(A)
    lam = lam[lam.imag >= -1e-12 * np.maximum(1.0, np.abs(lam))]
    rows = []
    for z in sorted(lam, key=abs):
        w = abs(z)
        rows.append({"pole": f"{number(z.real)} {'+' if z.imag >= 0 else '-'} "
                             f"{number(abs(z.imag))}j",
                     "frequency": number(w / (2 * math.pi)),
                     "damping": number(-z.real / w) if w else "-",
                     "stable": bool(z.real < 0)})
    return rows


def _nominal_outputs(loop: ClosedLoop, asked: Sequence[str]) -> list[str]:
    names = loop.output_names
    disp = [n for n in names if re.fullmatch(r"x\d+", n)][:MAX_DISPLACEMENTS]
    control = [n for n in names if re.fullmatch(r"u\d*", n)]
    return list(dict.fromkeys([*asked, *disp, *control]))


def nominal_loop(loop: ClosedLoop, nominal: Mapping[str, float], outputs: Mapping[str, Any],
                 spectral_density: Any, *, show: Any = str) -> dict[str, Any]:
    """The closed loop at the mean parameters: its poles and RMS responses.

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop.
    nominal : mapping
        The mean parameters.
    outputs : mapping name -> spectral density
        Responses the limit states read (listed first), each under its limit state's
        excitation.
    spectral_density : float or array
        Of the excitation, for the other responses.
    show : callable
        How a spectral density is written.
    """
    point = {k: np.array([v]) for k, v in nominal.items()}
    batch = loop.assemble(point)
    names = _nominal_outputs(loop, list(outputs))
    rows = batch.output_map(names)[0]
    same: dict[bytes, list[str]] = {}  # one response under two names (x and x1) listed once
    for n, row in zip(names, rows, strict=True):
        same.setdefault(row.tobytes(), []).append(n)
    table = []
    for g in same.values():
        density = next((outputs[n] for n in g if n in outputs), spectral_density)
        value = float(rms(loop, point, [g[0]], density)[0, 0])
        table.append({"output": " = ".join(g), "value": number(value),
                      "density": show(density)})
    poles = _poles(batch.A[0])
    return {"poles": poles, "n_states": int(batch.A.shape[1]),
            "stable": all(p["stable"] for p in poles), "rms": table}


def sample_batch(space: ParameterSpace, n: int, seed: int) -> dict[str, np.ndarray]:
    """A Monte Carlo sample of the parameters, as the limit states take it.

    Parameters
    ----------
    space : ParameterSpace
        The parameters.
    n : int
        Samples.
    seed : int
        Seed of the generator.
    """
    _, x = space.sample(n, np.random.default_rng(seed))
    return space.as_mapping(x)


def _response(problem: ReliabilityProblem, batch: Mapping[str, np.ndarray]
              ) -> tuple[np.ndarray, float, bool, str]:
    """(sample, threshold, fails above, axis label) of the quantity the limit state bounds."""
    ls = problem.limit_state
    if isinstance(ls, Stability):
        return ls.max_real_part(batch), 0.0, True, "max Re lambda of the closed loop (1/s)"
    if isinstance(ls, RMSResponse):
        return ls.rms(batch), ls.threshold, True, f"RMS {ls.output}"
    return (problem.limit_state.evaluate_system(batch), 0.0, False,
            f"limit-state function g ({ls.name})")


def _reference(rows: Sequence[ComparisonRow]) -> ComparisonRow | None:
    """The row whose design points are shown: SORM's, else FORM's, else any with points."""
    with_points = [r for r in rows if r.result is not None and r.result.design_points]
    for method in ("SORM", "FORM"):
        for r in with_points:
            if r.method == method:
                return r
    return with_points[0] if with_points else None


def _design_points(row: ComparisonRow, space: ParameterSpace) -> dict[str, Any]:
    """The design points of ``row`` side by side: a header per point, a row per parameter."""
    points = list(row.result.design_points) if row.result else []
    heads = [{"number": k, "label": dp.label or f"component {dp.component}",
              "beta": number(dp.beta), "p": number(dp.probability), "converged": dp.converged}
             for k, dp in enumerate(points, start=1)]
    coords = [dp.coordinates for dp in points]
    rows = []
    for p in space.parameters:
        if not p.is_random:
            continue
        cells = []
        for dp, c in zip(points, coords, strict=True):
            x = c.get(p.name)
            cells.append({"x": number(x), "shift": number((x - p.mean) / p.std)
                          if x is not None and p.std else "-",
                          "importance": f"{100 * dp.importance.get(p.name, 0.0):.1f}"})
        rows.append({"name": p.name, "unit": p.unit, "mean": number(p.mean),
                     "std": number(p.std), "points": cells})
    return {"points": heads, "rows": rows}


def _tail_points(rows: Sequence[ComparisonRow]) -> list[dict[str, Any]]:
    return [{"label": f"{r.backend} ({r.method})", "method": r.method, "p": r.probability,
             "ci": None if r.ci_low is None else (r.ci_low, r.ci_high)}
            for r in rows if r.probability is not None and math.isfinite(r.probability)]


def _row_cells(r: ComparisonRow) -> dict[str, Any]:
    return {"backend": r.backend, "method": r.method or "-", "probability": number(r.probability),
            "beta": number(r.beta),
            "interval": interval(r.ci_low, r.ci_high),
            "evaluations": "-" if r.n_evaluations is None else str(r.n_evaluations),
            "wall": f"{r.wall_s:.2f}", "status": r.status, "agreement": r.agreement,
            "agreement_class": r.agreement.replace(" ", "-"),
            "reason": r.message or ("-" if r.agreement == "agrees" else "")}


def limit_state_section(key: str, name: str, problem: ReliabilityProblem,
                        rows: Sequence[ComparisonRow], batch: Mapping[str, np.ndarray] | None,
                        *, poles: tuple[np.ndarray, np.ndarray] | None = None
                        ) -> dict[str, Any]:
    """One limit state of one controller: the comparison, design points and figures.

    Parameters
    ----------
    key : str
        Unique id of the section on the page.
    name : str
        The limit state's name in the case (a problem file's key).
    problem : ReliabilityProblem
        The problem analysed.
    rows : sequence of ComparisonRow
        Every back-end's answer, classed.
    batch : mapping or None
        The Monte Carlo sample of the figures (None: no figure of the response).
    poles : (cloud, nominal), optional
        The sample's and the mean's closed-loop eigenvalues (for a stability limit state).
    """
    ref = _reference(rows)
    points = _design_points(ref, problem.space) if ref else {"points": [], "rows": []}
    section: dict[str, Any] = {
        "key": key, "name": name,
        "components": list(problem.component_labels),
        "rows": [_row_cells(r) for r in rows], "design_points": points,
        "design_point_source": f"back-end {ref.backend}, {ref.method}" if ref else "",
        "design_point_method": ref.method if ref else "",
        "distribution": None, "n_unbounded": 0, "n_samples": 0, "unbounded": "",
        "importance": None, "pole_cloud": None, "poles_off_left": 0}
    if batch is not None:
        section.update(_distribution(key, name, problem, rows, batch))
    if ref is not None and ref.result is not None and ref.result.design_points:
        groups = [(f"#{k} {dp.label} (beta {dp.beta:.3g})", dp.importance)
                  for k, dp in enumerate(ref.result.design_points, start=1)]
        if len(groups) > 1 and ref.result.importance:
            groups.append(("system", ref.result.importance))
        section["importance"] = importance_svg(groups, title="squared importance factors",
                                               prefix=f"{key}-imp")
    if poles is not None and isinstance(problem.limit_state, Stability):
        section.update(_pole_figure(key, problem, ref, poles))
    return section


def _distribution(key: str, name: str, problem: ReliabilityProblem,
                  rows: Sequence[ComparisonRow], batch: Mapping[str, np.ndarray]
                  ) -> dict[str, Any]:
    values, threshold, above, xlabel = _response(problem, batch)
    unbounded = ("are unstable: their RMS is infinite and the curve stops short of 1"
                 if isinstance(problem.limit_state, RMSResponse)
                 else "gave no finite value: the curve stops short of 1")
    return {"distribution": distribution_svg(
                values, _tail_points(rows), threshold=threshold, above=above, xlabel=xlabel,
                title=f"{name}: distribution of the response", prefix=f"{key}-cdf"),
            "n_unbounded": int(np.count_nonzero(~np.isfinite(values))),
            "n_samples": len(values), "unbounded": unbounded}


def _pole_figure(key: str, problem: ReliabilityProblem, ref: ComparisonRow | None,
                 poles: tuple[np.ndarray, np.ndarray]) -> dict[str, Any]:
    loop = problem.limit_state.loop
    at_points = []
    if ref is not None and ref.result is not None:
        for k, dp in enumerate(ref.result.design_points, start=1):
            point = {n: np.array([v]) for n, v in {**problem.nominal,
                                                    **dp.coordinates}.items()}
            A = loop.assemble(point).A[0]
            if np.isfinite(A).all():
                at_points.append((f"design point #{k} (beta {dp.beta:.3g})",
                                  np.linalg.eigvals(A)))
    svg, n_left = pole_cloud_svg(poles[0], poles[1], at_points,
                                 title="closed-loop poles of the samples",
                                 prefix=f"{key}-poles")
    return {"pole_cloud": svg, "poles_off_left": n_left}
