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

from robustrel.compare import ComparisonRow, consensus_notes
from robustrel.control.closed_loop import ClosedLoop
from robustrel.limit_states.rms import RMSResponse
from robustrel.limit_states.stability import Stability
from robustrel.limit_states.stationary_response import rms
from robustrel.reliability.nesting import NestingCheck
from robustrel.reliability.problem import ReliabilityProblem
from robustrel.reports.comparison import consensus_parts, nesting_lines
from robustrel.reports.display import as_float, fixed, interval
from robustrel.reports.display import page_number as number
from robustrel.reports.html_figures import distribution_svg, importance_svg, pole_cloud_svg
from robustrel.uncertainty.parameter_space import ParameterSpace

__all__ = ["design_point_row", "limit_state_section", "nominal_loop", "parameter_rows",
           "response_unit", "sample_batch"]

#: Displacement responses listed in the nominal table at most.
MAX_DISPLACEMENTS = 12
#: Back-ends whose design points are shown first, best first (the in-house ones).
IN_HOUSE = ("sorm", "form")
#: Response names by the kind of their unit: length, length per second, per second squared,
#: force (``u``, whose unit depends on the device, is left without one).
_RESPONSE_KINDS = ((re.compile(r"[xds]\d*"), "{L}"), (re.compile(r"v\d*"), "{L}/s"),
                   (re.compile(r"a\d*"), "{L}/s^2"), (re.compile(r"f\d*"), "{F}"))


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


def response_unit(output: str, space: ParameterSpace) -> str:
    """The unit of a named response where the parameters' units tell it, else "".

    The force and length units are read from the stiffnesses' (parameters ``k``, ``k1``, ...
    with a unit ``force/length``, all the same): ``x``, ``d``, ``s`` are lengths, ``v`` a
    length per second, ``a`` per second squared, ``f`` a force.

    Parameters
    ----------
    output : str
        The response's name (``x3``, ``d2``, ``a1``...).
    space : ParameterSpace
        The parameters, with their units.
    """
    found = {tuple(s.strip() for s in p.unit.split("/")) for p in space.parameters
             if re.fullmatch(r"k\d*", p.name) and p.unit and p.unit.count("/") == 1}
    if len(found) != 1:
        return ""
    force, length = next(iter(found))
    if not (force and length and " " not in length):
        return ""
    for pattern, form in _RESPONSE_KINDS:
        if pattern.fullmatch(output):
            return form.format(L=length, F=force)
    return ""


def _response(problem: ReliabilityProblem, batch: Mapping[str, np.ndarray]
              ) -> tuple[np.ndarray, float, bool, str]:
    """(sample, threshold, fails above, axis label) of the quantity the limit state bounds."""
    ls = problem.limit_state
    if isinstance(ls, Stability):
        return ls.max_real_part(batch), 0.0, True, "max Re lambda of the closed loop (1/s)"
    if isinstance(ls, RMSResponse):
        unit = response_unit(ls.output, problem.space)
        return (ls.rms(batch), ls.threshold, True,
                f"RMS {ls.output}" + (f" ({unit})" if unit else ""))
    return (problem.limit_state.evaluate_system(batch), 0.0, False,
            f"limit-state function g ({ls.name})")


def design_point_row(rows: Sequence[ComparisonRow]) -> ComparisonRow | None:
    """The row whose design points the page shows: a converged answer with design points that
    agrees with the consensus, else one that is unchecked (nothing contradicts it); the
    in-house SORM, then FORM, before the others.  Never a failed, unconverged or disagreeing
    one (None then).

    Parameters
    ----------
    rows : sequence of ComparisonRow
        One case's rows.
    """
    fit = [r for r in rows if r.result is not None and r.result.design_points
           and r.status == "converged" and r.result.status == "converged"]
    for verdict in ("agrees", "unchecked"):
        mine = [r for r in fit if r.agreement == verdict]
        if mine:
            rank = {name: k for k, name in enumerate(IN_HOUSE)}
            return min(mine, key=lambda r: (rank.get(r.backend, len(IN_HOUSE)),
                                            r.method != "SORM"))
    return None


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
            x = as_float(c.get(p.name))
            share = as_float(dp.importance.get(p.name, 0.0))
            cells.append({"x": number(x), "shift": number((x - p.mean) / p.std)
                          if x is not None and p.std else "-",
                          "importance": fixed(None if share is None else 100 * share, 1,
                                              infinity="∞")})
        rows.append({"name": p.name, "unit": p.unit, "mean": number(p.mean),
                     "std": number(p.std), "points": cells})
    return {"points": heads, "rows": rows}


def _tail_points(rows: Sequence[ComparisonRow]) -> list[dict[str, Any]]:
    out = []
    for r in rows:
        p, lo, hi = as_float(r.probability), as_float(r.ci_low), as_float(r.ci_high)
        if p is not None and math.isfinite(p):
            out.append({"label": f"{r.backend} ({r.method})", "method": r.method, "p": p,
                        "ci": None if lo is None or hi is None else (lo, hi)})
    return out


def _row_cells(r: ComparisonRow) -> dict[str, Any]:
    return {"backend": r.backend, "method": r.method or "-", "probability": number(r.probability),
            "beta": number(r.beta),
            "interval": interval(r.ci_low, r.ci_high, infinity="∞"),
            "evaluations": "-" if r.n_evaluations is None else str(r.n_evaluations),
            "wall": fixed(r.wall_s, 2, infinity="∞"), "status": r.status,
            "agreement": r.agreement,
            "agreement_class": r.agreement.replace(" ", "-"),
            "reason": r.message or ("-" if r.agreement == "agrees" else "")}


def _verdict_text(row: ComparisonRow) -> str:
    return ("agrees with the consensus" if row.agreement == "agrees" else
            "unchecked: nothing independent to judge it against")


def limit_state_section(key: str, name: str, problem: ReliabilityProblem,
                        rows: Sequence[ComparisonRow], batch: Mapping[str, np.ndarray] | None,
                        *, poles: tuple[np.ndarray, np.ndarray] | None = None,
                        nesting: Sequence[NestingCheck] = (), label: str | None = None
                        ) -> dict[str, Any]:
    """One limit state of one controller: the comparison, its consensus, the nesting checks,
    design points and figures.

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
    nesting : sequence of NestingCheck
        The report's nesting checks (:func:`robustrel.compare.nesting_checks`); those whose
        outer case is ``label`` are shown here.
    label : str, optional
        The case's label in the checks (``"controller / limit state"``; ``name`` by default).
    """
    ref = design_point_row(rows)
    points = _design_points(ref, problem.space) if ref else {"points": [], "rows": []}
    first, *notes = consensus_notes(rows) if rows else ("", )
    broken, holding = nesting_lines(nesting, label or name)
    section: dict[str, Any] = {
        "key": key, "name": name,
        "components": list(problem.component_labels),
        "rows": [_row_cells(r) for r in rows], "design_points": points,
        "consensus": consensus_parts(first) if first else None, "notes": notes,
        "nesting_broken": [b[len("error of ours: "):] for b in broken],
        "nesting_holding": holding,
        "design_point_source": (f"back-end {ref.backend}, {ref.method}, which "
                                f"{_verdict_text(ref)}") if ref else "",
        "design_point_method": ref.method if ref else "",
        "design_point_missing": "" if ref else _no_points(rows),
        "distribution": None, "n_unbounded": 0, "n_samples": 0, "unbounded": "",
        "importance": None, "pole_cloud": None, "poles_off_left": 0}
    if batch is not None:
        section.update(_distribution(key, name, problem, rows, batch))
    if ref is not None and ref.result is not None and ref.result.design_points:
        groups = [(f"#{k} {dp.label} (beta {number(dp.beta, 3)})", dp.importance)
                  for k, dp in enumerate(ref.result.design_points, start=1)]
        if len(groups) > 1 and ref.result.importance:
            groups.append(("system", ref.result.importance))
        section["importance"] = importance_svg(groups, title="squared importance factors",
                                               prefix=f"{key}-imp")
    if poles is not None and isinstance(problem.limit_state, Stability):
        section.update(_pole_figure(key, problem, ref, poles))
    return section


def _no_points(rows: Sequence[ComparisonRow]) -> str:
    """Why no design point is shown, when some answer has them."""
    having = [r.backend for r in rows if r.result is not None and r.result.design_points]
    if not having:
        return ""
    return (f"The design points of {', '.join(having)} are not shown: none of these answers "
            "both converged and agrees with the consensus (or is unchecked).")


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


def _critical(lam: np.ndarray) -> complex:
    """The eigenvalue with the largest real part (at a design point: the one on the axis)."""
    return complex(lam[int(np.argmax(lam.real))])


def _pole_figure(key: str, problem: ReliabilityProblem, ref: ComparisonRow | None,
                 poles: tuple[np.ndarray, np.ndarray]) -> dict[str, Any]:
    loop = problem.limit_state.loop
    at_points = []
    critical: list[complex] = []
    if ref is not None and ref.result is not None:
        for k, dp in enumerate(ref.result.design_points, start=1):
            point = {n: np.array([as_float(v)]) for n, v in {**problem.nominal,
                                                             **dp.coordinates}.items()}
            A = loop.assemble(point).A[0]
            if np.isfinite(A).all():
                lam = np.linalg.eigvals(A)
                at_points.append((f"design point #{k} (beta {number(dp.beta, 3)})", lam))
                crossing = _critical(lam)  # and where that mode sits at the mean
                nominal = poles[1][int(np.argmin(np.abs(poles[1] - crossing)))]
                critical += [crossing, complex(nominal)]
    svg, n_left = pole_cloud_svg(poles[0], poles[1], at_points,
                                 title="closed-loop poles of the samples",
                                 prefix=f"{key}-poles", critical=critical)
    return {"pole_cloud": svg, "poles_off_left": n_left}
