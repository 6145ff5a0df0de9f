"""The ``[parameters]``, ``[correlation]``, ``[delay]`` and ``[backends]`` tables of a problem
file, checked into plain records (numbers and names; nothing is built here)."""

from __future__ import annotations

import inspect
import keyword
import math
from collections.abc import Collection
from dataclasses import dataclass
from typing import Any

from robustrel.control.delay import MAX_PADE_ORDER
from robustrel.errors import BackendNotFoundError
from robustrel.problem_files.checks import Checker, hint
from robustrel.problem_files.text import Path
from robustrel.reliability.options import _options_of
from robustrel.uncertainty.domains import Domain, nonnegative, positive
from robustrel.uncertainty.names import name_problem, printable_problem

__all__ = ["DISTRIBUTIONS", "BackendRecord", "CorrelationRecord", "DelayRecord",
           "ParameterRecord", "check_backends", "check_correlation", "check_delay",
           "check_parameters"]

#: Each marginal's required keys and optional keys with their defaults.
DISTRIBUTIONS: dict[str, tuple[tuple[str, ...], dict[str, float]]] = {
    "normal": (("mean", "std"), {}),
    "lognormal": (("mean", "std"), {}),
    "uniform": (("low", "high"), {}),
    "truncated_normal": (("mean", "std"), {"low": -math.inf, "high": math.inf}),
    "deterministic": (("value",), {}),
}
_EXTRA = ("distribution", "domain", "unit")


@dataclass(frozen=True)
class ParameterRecord:
    """A checked parameter: its marginal's name and arguments, domain and unit."""

    name: str
    distribution: str
    arguments: dict[str, float]
    domain: Domain | None
    unit: str
    path: Path

    @property
    def is_random(self) -> bool:
        """Whether the marginal has a spread (a zero one makes it deterministic)."""
        a = self.arguments
        if self.distribution == "deterministic":
            return False
        if self.distribution == "uniform":
            return a["high"] > a["low"]
        return a["std"] > 0


@dataclass(frozen=True)
class CorrelationRecord:
    """Checked correlations: of the Gaussian copula (``"copula"``) or of the physical
    variables (``"physical"``, Nataf), as pairs or as a matrix over the random parameters."""

    of: str
    pairs: tuple[tuple[str, str, float], ...]
    matrix: list[list[float]] | None
    path: Path


@dataclass(frozen=True)
class DelayRecord:
    """The loop delay's parameter (or one per actuator channel) and Pade order."""

    parameters: tuple[str, ...]
    order: int


@dataclass(frozen=True)
class BackendRecord:
    """A back-end's registered name and the options the file gives it."""

    name: str
    options: dict[str, Any]
    path: Path


def _domain(ck: Checker, value: Any, path: Path, name: str) -> Domain | None:
    if value == "positive":
        return positive(name)
    if value == "nonnegative":
        return nonnegative(name)
    if isinstance(value, list) and len(value) == 2:
        lo, hi = (ck.number(v, (*path, i), infinite=True) for i, v in enumerate(value))
        if lo is not None and hi is not None:
            if lo <= hi:
                return Domain(lower=lo, upper=hi, what=name)
            ck.error(path, f"has lower bound {lo:g} above its upper bound {hi:g}")
        return None
    ck.error(path, f"must be \"positive\", \"nonnegative\" or [lower, upper] (closed, inf for "
                   f"none), got {value!r:.60}")
    return None


def _check_marginal(ck: Checker, kind: str, t: dict[str, Any], path: Path
                    ) -> dict[str, float] | None:
    required, optional = DISTRIBUTIONS[kind]
    infinite = kind == "truncated_normal"
    args: dict[str, float | None] = {}
    for key in (*required, *optional):
        low = 0.0 if key == "std" else None
        bound = infinite and key in ("low", "high")
        v = t.get(key, optional.get(key))
        args[key] = ck.number(v, (*path, key), low=low, infinite=bound,
                              what="a standard deviation" if key == "std" else "")
    if None in args.values():
        return None
    a: dict[str, float] = args  # type: ignore[assignment]
    if kind == "lognormal" and not a["mean"] > 0:
        ck.error((*path, "mean"), f"the mean of a lognormal marginal must be > 0, got "
                                   f"{a['mean']!r}")
    elif kind == "uniform" and a["high"] < a["low"]:
        ck.error((*path, "high"), f"must be >= low ({a['low']!r}), got {a['high']!r}")
    elif kind == "truncated_normal" and not a["low"] < a["high"]:
        ck.error((*path, "high"), f"must be > low ({a['low']!r}), got {a['high']!r}")
    else:
        return a
    return None


def _check_one(ck: Checker, name: str, value: Any, path: Path) -> ParameterRecord | None:
    problem = name_problem(name, "parameter name")
    if problem is None and (name.startswith("_") or keyword.iskeyword(name)):
        problem = (f"parameter name {name!r} must be an identifier (letters, digits and "
                   "underscores, not starting with a digit or an underscore, not a Python "
                   "keyword)")
    if problem is not None:
        ck.error(path, problem)
        return None
    if isinstance(value, int | float) and not isinstance(value, bool):
        v = ck.number(value, path, what="a fixed value")
        return None if v is None else ParameterRecord(name, "deterministic", {"value": v},
                                                      None, "", path)
    kinds = tuple(DISTRIBUTIONS)
    if not isinstance(value, dict):
        ck.error(path, "must be a number (a fixed value) or a table with a distribution (e.g. "
                       "{ distribution = \"normal\", mean = 1.0, std = 0.1 })")
        return None
    kind = ck.string(value.get("distribution"), (*path, "distribution"), choices=kinds,
                     what="distribution")
    if kind is None:
        return None
    required, optional = DISTRIBUTIONS[kind]
    t = ck.table(value, path, allowed=(*_EXTRA, *required, *optional), required=required)
    if t is None or any(k not in t for k in required):
        return None
    args = _check_marginal(ck, kind, t, path)
    domain = _domain(ck, t["domain"], (*path, "domain"), name) if "domain" in t else None
    unit = t.get("unit", "")
    if not isinstance(unit, str):
        ck.error((*path, "unit"), "must be a string (e.g. \"lbf/in\")")
        return None
    if printable_problem(unit, "the unit"):
        ck.error((*path, "unit"), str(printable_problem(unit, "the unit")))
        return None
    if args is None or ("domain" in t and domain is None):
        return None
    return ParameterRecord(name, kind, args, domain, unit, path)


def check_parameters(ck: Checker, value: Any) -> dict[str, ParameterRecord] | None:
    """The ``[parameters]`` table: name -> record, in the file's order.

    Parameters
    ----------
    ck : Checker
        Where the errors go.
    value : object
        The table.
    """
    path: Path = ("parameters",)
    if not isinstance(value, dict) or not value:
        ck.error(path, "must be a table of at least one parameter ([parameters] with name = "
                       "value lines, or [parameters.name] tables)")
        return None
    distinct = ck.distinct(value, path, what="parameter name")
    out = {}
    for name, v in value.items():
        rec = _check_one(ck, name, v, (*path, name))
        if rec is not None:
            out[name] = rec
    if len(out) < len(value) or not distinct:
        return None
    if not any(r.is_random for r in out.values()):
        ck.error(path, "every parameter is fixed: give at least one a distribution with a "
                       "spread")
        return None
    return out


def _pairs(ck: Checker, value: Any, path: Path, random: Collection[str]
           ) -> tuple[tuple[str, str, float], ...] | None:
    if not isinstance(value, list):
        ck.error(path, "must be an array of [name, name, correlation] triples")
        return None
    out, seen = [], set()
    for i, item in enumerate(value):
        p = (*path, i)
        if not isinstance(item, list) or len(item) != 3:
            ck.error(p, f"must be [name, name, correlation], e.g. [\"k1\", \"k2\", 0.5], got "
                        f"{item!r:.60}")
            continue
        a = ck.name(item[0], (*p, 0), random, what="random parameter")
        b = ck.name(item[1], (*p, 1), random, what="random parameter")
        r = ck.number(item[2], (*p, 2), low=-1.0, high=1.0, what="a correlation")
        if a is not None and a == b:
            ck.error(p, f"correlates {a!r} with itself; its correlation is 1")
        elif None not in (a, b, r):
            key = frozenset((a, b))
            if key in seen:
                ck.error(p, f"repeats the pair ({a!r}, {b!r})")
            seen.add(key)
            out.append((a, b, r))
    return None if len(out) < len(value) else tuple(out)  # type: ignore[return-value]


def check_correlation(ck: Checker, value: Any, random: tuple[str, ...]
                      ) -> CorrelationRecord | None:
    """The ``[correlation]`` table over the random parameters ``random``.

    Parameters
    ----------
    ck : Checker
        Where the errors go.
    value : object
        The table.
    random : tuple of str
        The random parameters, in order.
    """
    path: Path = ("correlation",)
    t = ck.table(value, path, allowed=("of", "pairs", "matrix"))
    if t is None:
        return None
    of = ck.string(t.get("of", "copula"), (*path, "of"), choices=("copula", "physical"),
                   what="kind of correlation")
    if ("pairs" in t) == ("matrix" in t):
        ck.error(path, "give the correlations as pairs = [[name, name, r], ...] or as matrix "
                       "= [[...]] over the random parameters, one of the two")
        return None
    if "pairs" in t:
        pairs = _pairs(ck, t["pairs"], (*path, "pairs"), random)
        return None if pairs is None or of is None else CorrelationRecord(of, pairs, None,
                                                                          (*path, "pairs"))
    n = len(random)
    entries = ck.matrix(t["matrix"], (*path, "matrix"), (), rows=n, columns=n,
                        what=f"the ({n}, {n}) correlation matrix over {', '.join(random)}")
    if entries is None or of is None:
        return None
    return CorrelationRecord(of, (), [[float(v) for v in row] for row in entries],  # type: ignore
                             (*path, "matrix"))


def check_delay(ck: Checker, value: Any, parameters: Collection[str]) -> DelayRecord | None:
    """The ``[delay]`` table: its parameter (or one per actuator channel) and Pade order.

    Parameters
    ----------
    ck : Checker
        Where the errors go.
    value : object
        The table.
    parameters : collection of str
        The file's parameter names.
    """
    path: Path = ("delay",)
    t = ck.table(value, path, allowed=("parameter", "order"), required=("parameter",))
    if t is None or "parameter" not in t:
        return None
    names = ck.names(t["parameter"], (*path, "parameter"), parameters, what="parameter")
    order = ck.number(t.get("order", 3), (*path, "order"), low=1, high=MAX_PADE_ORDER,
                      integer=True, what=f"the Pade order, 1 to {MAX_PADE_ORDER}: higher ones "
                      "are realised with wrong, eventually unstable, poles")
    if names is None or order is None:
        return None
    return DelayRecord(names, int(order))


def _option_names(cls: type) -> set[str] | None:
    """The options a back-end class takes, None when its ``__init__`` takes any keyword."""
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None or klass is object:
            continue
        params = inspect.signature(getattr(init, "__wrapped__", init)).parameters.values()
        if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params) and klass is cls:
            return None
    return set(_options_of(cls))


def check_backends(ck: Checker, value: Any, registry: Any) -> list[BackendRecord]:
    """The ``[backends]`` table: one table of options per registered back-end, in order (the
    known options of the known back-ends, to be built; the others recorded as errors).

    Parameters
    ----------
    ck : Checker
        Where the errors go.
    value : object
        The table.
    registry : BackendRegistry
        The registered back-ends.
    """
    path: Path = ("backends",)
    if not isinstance(value, dict) or not value:
        ck.error(path, "must be a table of back-ends, each a table of its options (e.g. "
                       "[backends.sorm] and [backends.is] with max_samples = 50000)")
        return []
    out = []
    for name, options in value.items():
        p = (*path, name)
        try:
            cls = registry.get(name)
        except BackendNotFoundError as exc:
            ck.error(p, str(exc))
            continue
        if not isinstance(options, dict):
            ck.error(p, f"must be a table of {name}'s options ([backends.{name}], empty for "
                        "the defaults)")
            continue
        known = _option_names(cls)
        unknown = [key for key in options if known is not None and key not in known]
        for key in unknown:
            ck.error((*p, key), f"unknown option {key!r} of back-end {name!r}; "
                                 f"{hint(key, known or ())}its options are "
                                 f"{', '.join(sorted(known or ()))}")
        kept = {k: v for k, v in options.items() if k not in unknown}
        out.append(BackendRecord(name, kept, p))  # its values are checked when it is built
    return out
