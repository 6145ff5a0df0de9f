"""Checks of a built problem file that evaluate what it states, before anything is analysed.

- A fixed parameter must lie in the domain the model gives it (a fixed mass of 0 is refused at
  its key, rather than failing as a singular matrix when the problem is built).
- The mass matrix at the parameters' means must be positive definite.
- Every expression of a matrix entry must be defined (finite) wherever an analysis may evaluate
  it: along each random parameter's axis in standard normal space out to
  :data:`PROBE_RADIUS`, the others at their medians, and at points scattered in the ball of
  that radius; points outside the parameters' domains are skipped, as an analysis skips them.
  An expression undefined somewhere (``k + 0*sqrt(k - 6500)`` below ``k = 6500``) is an error
  naming the region, so that no sample's NaN quietly counts as a failure.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from robustrel.errors import ModelError
from robustrel.problem_files.checks import Checker
from robustrel.problem_files.expressions import Expression
from robustrel.problem_files.matrices import EntryParts, affine_form
from robustrel.problem_files.state_space import StateSpaceRecord
from robustrel.problem_files.structure import StructureRecord
from robustrel.problem_files.text import Path
from robustrel.structures.linear_structure import LinearStructure
from robustrel.structures.masses import singular_mass
from robustrel.structures.structure import Structure
from robustrel.uncertainty.domains import Domain, physical_mask
from robustrel.uncertainty.parameter_space import ParameterSpace

__all__ = ["PROBE_RADIUS", "check_fixed_values", "expression_sites", "probe_expressions"]

#: How far the expressions are probed, in standard deviations (standard normal space): a
#: probability of 6e-16 beyond, farther than any design point or sample an analysis reaches.
PROBE_RADIUS = 8.0
_AXIS = np.linspace(-PROBE_RADIUS, PROBE_RADIUS, 321)
_SCATTERED = 512


def check_fixed_values(ck: Checker, space: ParameterSpace, structure: Structure,
                       domains: Mapping[str, Domain]) -> None:
    """Record an error for each fixed parameter outside its domain and, those being inside,
    for a mass matrix that is not positive definite at the parameters' means.

    Parameters
    ----------
    ck : Checker
        Where the errors go.
    space : ParameterSpace
        The built parameters.
    structure : Structure
        The built structure.
    domains : mapping name -> Domain
        The domains of the loop's parameters (the structure's, the delay's).
    """
    before = ck.count()
    for p in space.parameters:
        dom = domains.get(p.name)
        if not p.is_random and dom is not None and not bool(dom.contains(p.mean)):
            ck.error(("parameters", p.name),
                     f"is fixed at {p.mean!r}, outside the domain of the {dom.what} it is "
                     f"({dom.describe()}): give it a value {dom.describe()}")
    if ck.count() > before or not isinstance(structure, LinearStructure) \
            or not structure.mass_parameters:
        return  # (a constant mass was checked when the structure was built)
    nominal = {n: np.array([m]) for n, m in zip(space.names, space.means, strict=True)}
    try:
        M = structure.mass_matrices(nominal)
        try:
            np.linalg.cholesky(M[0])
        except np.linalg.LinAlgError:
            raise singular_mass(M, nominal, structure.mass_parameters,
                                structure.dof_labels) from None
    except ModelError as exc:
        ck.error(("structure", "mass"), f"at the parameters' means: {exc}")


def _entries(path: Path, parts: Any) -> list[tuple[Path, Expression]]:
    """The expressions of a record's matrix (terms at a position) or story list, with their
    keys."""
    if isinstance(parts, EntryParts):
        return [((*path, *at), e) for at, e in parts.expressions()]
    if not isinstance(parts, list):
        return []
    out = []
    for i, part in enumerate(parts):
        if isinstance(part, Expression):
            out.append(((*path, i), part))
        elif isinstance(part, tuple) and isinstance(part[0], Expression):
            out.append(((*path, *part[1]) if isinstance(part[1], tuple) else path, part[0]))
    return out


def expression_sites(record: StructureRecord | StateSpaceRecord) -> list[tuple[Path, Expression]]:
    """Every expression of a structure's record with the key it stands at.

    Parameters
    ----------
    record : StructureRecord or StateSpaceRecord
        The checked ``[structure]`` table.
    """
    s: Path = ("structure",)
    if isinstance(record, StateSpaceRecord):
        found = [e for key in "ABE" for e in _entries((*s, key), getattr(record, key))]
        for name, (row, feed) in record.outputs.items():
            found += [((*s, "outputs", name), e) for part in (row, feed) if part is not None
                      for _, e in part.expressions()]
    else:
        found = [e for key in ("mass", "stiffness", "damping", "actuators", "excitation")
                 for e in _entries((*s, key), getattr(record, key))]
    return found


def _points(space: ParameterSpace) -> tuple[np.ndarray, np.ndarray]:
    """Probe points in standard normal space (M, n_random): each axis, then scattered points in
    the ball of radius PROBE_RADIUS; and the axis (or -1) each lies on."""
    n = space.n_random
    axes = [np.outer(_AXIS, np.eye(n)[i]) for i in range(n)]
    rng = np.random.default_rng(0)
    d = rng.standard_normal((_SCATTERED, n))
    d *= (PROBE_RADIUS * rng.random(_SCATTERED) / np.linalg.norm(d, axis=1))[:, None]
    on = np.concatenate([np.full(len(_AXIS), i) for i in range(n)] + [np.full(_SCATTERED, -1)])
    return np.vstack([*axes, d]), on


def _boundary(expr: Expression, space: ParameterSpace, axis: int, bad: float,
              good: float) -> float:
    """The parameter's value where ``expr`` stops being finite between two points of an axis."""
    for _ in range(50):
        mid = 0.5 * (bad + good)
        u = np.zeros((1, space.n_random))
        u[0, axis] = mid
        with np.errstate(all="ignore"):
            ok = np.isfinite(expr(space.as_mapping(space.to_physical(u)))).all()
        bad, good = (bad, mid) if ok else (mid, good)
    u = np.zeros((1, space.n_random))
    u[0, axis] = good
    param = space[space.random_names[axis]]
    edge = float(space.to_physical(u)[0, space.names.index(param.name)])
    return 0.0 if abs(edge) < 1e-9 * (abs(param.mean) + param.std) else float(f"{edge:.6g}")


def _where_axis(expr: Expression, space: ParameterSpace, u: np.ndarray, x: np.ndarray,
                inside: np.ndarray, finite: np.ndarray, i: int) -> str:
    """Where on axis i the expression is not finite nearest the median, in words."""
    t = u[:, i]
    name = space.random_names[i]
    k = int(np.argmin(np.where(~finite, abs(t), np.inf)))
    side = "below" if t[k] < 0 else "above"
    value = float(x[k, space.names.index(name)])
    beyond = (t <= t[k]) if t[k] < 0 else (t >= t[k])
    toward = np.flatnonzero(inside & finite & ((t > t[k]) if t[k] < 0 else (t < t[k])))
    region = f"at {name} = {value:.6g}"
    if toward.size and not (finite & inside & beyond).any():
        j = toward[np.argmin(abs(t[toward] - t[k]))]
        edge = _boundary(expr, space, i, float(t[k]), float(t[j]))
        bounds = f"[{edge:.6g}, inf]" if side == "below" else f"[-inf, {edge:.6g}]"
        region = f"for {name} {side} about {edge:.6g} (at {name} = {value:.6g}"
        return (f"{region}, {abs(t[k]):.2g} standard deviations {side} the median, the other "
                f"parameters at their medians): restrict the parameter's domain (domain = "
                f"{bounds}) or rewrite the expression")
    return (f"{region} ({abs(t[k]):.2g} standard deviations {side} the median, the other "
            "parameters at their medians): restrict the parameter's domain or rewrite the "
            "expression")


def _problem(expr: Expression, space: ParameterSpace, probe: tuple[Any, ...]) -> str | None:
    """What is wrong with an expression over the probe points, or None."""
    form = affine_form(expr)
    if form is not None:
        if all(np.isfinite(v) for v in (form[0], *form[1].values())):
            return None
        return "is not a finite number: write a finite one"
    u, on, x, batch, inside = probe
    with np.errstate(all="ignore"):
        values = np.broadcast_to(expr(batch), (len(u),))
    finite = np.isfinite(values)
    if finite[inside].all():
        return None
    kind = "undefined (NaN)" if np.isnan(values[inside & ~finite]).any() else "infinite"
    reads = [space.random_names.index(n) for n in expr.parameters if n in space.random_names]
    for i in reads:
        row = on == i
        if (~finite & inside & row).any():
            mask = row
            return f"is {kind} " + _where_axis(expr, space, u[mask], x[mask], inside[mask],
                                               finite[mask], i)
    k = int(np.flatnonzero(inside & ~finite)[0])
    at = ", ".join(f"{n} = {float(batch[n][k]):.6g}" for n in expr.parameters) or "the values"
    return (f"is {kind} at {at} (a point {np.linalg.norm(u[k]):.2g} standard deviations from "
            "the medians): restrict the parameters' domains or rewrite the expression")


def probe_expressions(ck: Checker, sites: list[tuple[Path, Expression]], space: ParameterSpace,
                      domains: Mapping[str, Domain]) -> None:
    """Record an error for every expression that is not finite somewhere an analysis may
    evaluate it (see the module's docstring); each distinct text is probed once.

    Parameters
    ----------
    ck : Checker
        Where the errors go.
    sites : list of (key path, Expression)
        The expressions and their keys (:func:`expression_sites`).
    space : ParameterSpace
        The built parameters.
    domains : mapping name -> Domain
        The domains of the loop's parameters (points outside are not probed).
    """
    if not sites:
        return
    u, on = _points(space)
    x = space.to_physical(u)
    batch = space.as_mapping(x)
    inside, _ = physical_mask(domains, batch)
    probe = (u, on, x, batch, inside)
    seen: dict[str, str | None] = {}
    for path, expr in sites:
        if expr.text not in seen:
            seen[expr.text] = _problem(expr, space, probe)
        if seen[expr.text] is not None:
            ck.error(path, f"expression {expr.text!r} {seen[expr.text]}")
