"""The result record: what an analysis found and how it was obtained.

Every back-end returns a :class:`ReliabilityResult`; its design points are
:class:`~robustrel.reliability.design_point.DesignPoint` records.  Arrays are stored read-only,
and both records round-trip through JSON (:meth:`ReliabilityResult.to_json` /
:meth:`ReliabilityResult.from_json`).
"""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import Any

import numpy as np
from scipy import special

from robustrel.errors import ResultError
from robustrel.reliability.design_point import DesignPoint
from robustrel.reliability.records import (
    ValueRecord,
    frozen_array,
    frozen_mapping,
    jsonable,
    unjson,
    unjson_float,
)

__all__ = ["STATUSES", "ReliabilityResult"]

#: ``converged``: every convergence check passed; ``not_converged``: the answer is the best found
#: but a check failed (see ``messages``); ``partial``: part of the analysis failed (some components
#: or approximations are missing, see ``messages``); ``failed``: no answer.
STATUSES = ("converged", "not_converged", "partial", "failed")


@dataclass(frozen=True, kw_only=True, eq=False)
class ReliabilityResult(ValueRecord):
    """The answer of one back-end to one reliability problem.

    Attributes
    ----------
    method : str
        What was computed (``"FORM"``, ``"SORM"``, ``"MCS"``, ...).
    backend : str
        Registered name of the back-end.
    status : str
        One of :data:`STATUSES`.
    failure_probability, beta : float
        The system answer; ``beta = -Phi^{-1}(failure_probability)``.
    log_probability : float
        ``log(failure_probability)``, carried separately so that probabilities below the float
        range (``beta`` beyond about 37.5) keep their value: there ``failure_probability`` is 0
        and ``beta = -Phi^{-1}(exp(log_probability))`` stays finite.  Computed from the
        probability (or from ``beta`` where the probability underflows) when not given.
    ci : (float, float) or None
        Confidence interval of the probability where it was sampled.
    n_evaluations : int
        True number of limit-state points evaluated (gradients, Hessians and restarts included).
    elapsed_s : float
        Wall time of the analysis.
    seed : int or None
        Seed of the random generator, where one was used.
    options : mapping
        The back-end's options as used.
    design_points : tuple of DesignPoint
        Every design point found, most important first.
    importance : mapping name -> float
        Squared importance factors of the system answer.
    approximations : mapping name -> float or None
        Alternative estimates (e.g. SORM formulas); None where a formula was refused.
    messages : tuple of str
        Plain-language notes: why a status is not ``converged``, refused formulas, flags.
    diagnostics : mapping
        Numbers a reader may want (iterations, bounds, curvatures, residuals).
    cdf : mapping, optional
        Distribution function of the (system) limit-state value where the back-end estimates
        one: ``{"g": increasing values, "probability": P(G <= g)}``; empty otherwise.
    """

    method: str
    backend: str
    status: str
    failure_probability: float
    beta: float
    log_probability: float | None = None
    ci: tuple[float, float] | None = None
    n_evaluations: int = 0
    elapsed_s: float = 0.0
    seed: int | None = None
    options: Mapping[str, Any] = field(default_factory=dict)
    design_points: tuple[DesignPoint, ...] = ()
    importance: Mapping[str, float] = field(default_factory=dict)
    approximations: Mapping[str, float | None] = field(default_factory=dict)
    messages: tuple[str, ...] = ()
    diagnostics: Mapping[str, Any] = field(default_factory=dict)
    cdf: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.status, str) or self.status not in STATUSES:
            raise ResultError(f"result of {self.backend or 'a back-end'!r}: status "
                              f"{self.status!r} is not one of {STATUSES}; report "
                              "'not_converged' with a message for an answer that is not "
                              "trustworthy, 'failed' (with NaN) for none")
        _check_fields(self)
        object.__setattr__(self, "failure_probability", float(self.failure_probability))
        object.__setattr__(self, "beta", float(self.beta))
        for name in ("options", "importance", "approximations", "diagnostics"):
            object.__setattr__(self, name, frozen_mapping(getattr(self, name)))
        cdf = {k: frozen_array(v) for k, v in dict(self.cdf or {}).items()}
        object.__setattr__(self, "cdf", MappingProxyType(cdf))
        object.__setattr__(self, "design_points", tuple(self.design_points))
        messages = (self.messages,) if isinstance(self.messages, str) else self.messages
        object.__setattr__(self, "messages", tuple(str(m) for m in messages))
        if self.ci is not None:
            object.__setattr__(self, "ci", (float(self.ci[0]), float(self.ci[1])))
        object.__setattr__(self, "log_probability", _log_probability(self))
        _validate(self)

    def __repr__(self) -> str:
        return (f"ReliabilityResult(method={self.method!r}, p={self.failure_probability:.3e}, "
                f"beta={self.beta:.4f}, status={self.status!r}, "
                f"evaluations={self.n_evaluations})")

    def describe(self) -> str:
        """The whole answer on several lines: interval, cost, importance factors, design
        points with named coordinates, approximations, messages and the diagnostics' keys
        (no gradients or Hessians)."""
        from robustrel.reliability.result_text import describe_result

        return describe_result(self)

    @property
    def method_evaluations(self) -> int:
        """Evaluations of the method itself: ``n_evaluations`` without those of the checks
        :meth:`Backend.analyze` adds (``diagnostics["checks"]["evaluations"]``)."""
        checks = self.diagnostics.get("checks") or {}
        return self.n_evaluations - int(checks.get("evaluations", 0))

    @property
    def ok(self) -> bool:
        """True when the status is ``converged``."""
        return self.status == "converged"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (non-finite floats become the strings "inf", "-inf")."""
        return {f.name: jsonable(getattr(self, f.name)) for f in fields(self)}

    def to_json(self, **kwargs: Any) -> str:
        """Serialise to a JSON string.

        Parameters
        ----------
        **kwargs
            Passed to :func:`json.dumps` (``indent=1``, ...).
        """
        return json.dumps(self.to_dict(), **kwargs)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ReliabilityResult:
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        d : mapping
            A record as :meth:`to_dict` writes it.

        Raises
        ------
        ResultError
            If ``d`` is not a mapping or is not a consistent answer.
        TypeError
            If fields are missing or unknown.
        """
        if not isinstance(d, Mapping):
            raise ResultError(f"a result record must be a mapping (a JSON object) of its "
                              f"fields, got a {type(d).__name__}: {_short(d)}")
        kw = dict(d)
        points = kw.get("design_points", ())
        if not isinstance(points, list | tuple) or not all(isinstance(p, Mapping)
                                                           for p in points):
            raise ResultError(f"design_points of a result record must be a list of objects, "
                              f"got {_short(points)}")
        ci = kw.get("ci")
        if ci is not None and (not isinstance(ci, list | tuple) or len(ci) != 2):
            raise ResultError(f"ci of a result record must be null or a pair [low, high], "
                              f"got {_short(ci)}")
        kw["design_points"] = tuple(DesignPoint.from_dict(p) for p in kw.get("design_points", ()))
        for k in ("failure_probability", "beta", "log_probability"):
            if k in kw:
                kw[k] = unjson_float(kw[k])
        if kw.get("ci") is not None:
            kw["ci"] = tuple(unjson_float(v) for v in kw["ci"])
        for k in ("approximations", "options", "diagnostics", "importance", "cdf"):
            if k in kw:
                kw[k] = unjson(kw[k])
        kw["messages"] = tuple(kw.get("messages", ()))
        return cls(**kw)

    @classmethod
    def from_json(cls, text: str) -> ReliabilityResult:
        """Inverse of :meth:`to_json`.

        Parameters
        ----------
        text : str
            A JSON object as :meth:`to_json` writes it.

        Raises
        ------
        ResultError
            If ``text`` is not JSON, not an object, or not a consistent answer.
        """
        try:
            data = json.loads(text)
        except (TypeError, ValueError) as exc:  # JSONDecodeError is a ValueError
            raise ResultError(f"a result record must be JSON text of an object, got "
                              f"{_short(text)}: {type(exc).__name__}: {exc}") from None
        return cls.from_dict(data)

    def to_dataframe(self) -> Any:
        """Design points as a pandas DataFrame, one row each: component, label, beta,
        probability, converged, then ``x_<name>`` coordinates and ``importance_<name>``
        factors (pandas, extra ``pandas``, is imported only here)."""
        import pandas as pd

        rows = []
        for dp in self.design_points:
            row: dict[str, Any] = {"component": dp.component, "label": dp.label,
                                   "beta": dp.beta, "probability": dp.probability,
                                   "converged": dp.converged}
            row.update({f"x_{k}": v for k, v in dp.coordinates.items()})
            row.update({f"importance_{k}": v for k, v in dp.importance.items()})
            rows.append(row)
        return pd.DataFrame(rows)


def _is_real(v: Any) -> bool:
    """A real number (a NumPy scalar or 0-d array included), not a bool."""
    if isinstance(v, np.ndarray):
        return v.ndim == 0 and v.dtype.kind in "iuf"
    return isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_)


def _check_fields(r: ReliabilityResult) -> None:
    """A :class:`ResultError` naming a number field that holds something else (text, None,
    a complex value), before anything converts it."""
    where = f"result of {r.backend or 'a back-end'!r}"
    for name in ("failure_probability", "beta", "elapsed_s"):
        v = getattr(r, name)
        if not _is_real(v):
            hint = " (NaN, with status 'failed', for no answer)" if name != "elapsed_s" else ""
            raise ResultError(f"{where}: {name} is {_short(v)} ({type(v).__name__}); it must be "
                              f"a real number{hint}")
    if r.log_probability is not None and not _is_real(r.log_probability):
        raise ResultError(f"{where}: log_probability is {_short(r.log_probability)}; it must "
                          "be a real number or None")
    ci = r.ci
    if ci is not None and (isinstance(ci, str) or not hasattr(ci, "__len__") or len(ci) != 2
                           or not all(_is_real(v) for v in ci)):
        raise ResultError(f"{where}: ci is {_short(ci)}; it must be None or a pair (low, high) "
                          "of probabilities")
    n = r.n_evaluations
    if not (isinstance(n, numbers.Integral) and not isinstance(n, bool | np.bool_)):
        raise ResultError(f"{where}: n_evaluations is {_short(n)} ({type(n).__name__}); it "
                          "must be an integer")
    if r.seed is not None and not (isinstance(r.seed, numbers.Integral)
                                   and not isinstance(r.seed, bool | np.bool_)):
        raise ResultError(f"{where}: seed is {_short(r.seed)}; it must be an integer or None")


def _short(v: Any, limit: int = 80) -> str:
    """``repr(v)`` cut to ``limit`` characters, on one line."""
    text = " ".join(repr(v).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


#: Largest accepted relative difference between ``Phi(-beta)`` and ``p``.
BETA_CONSISTENCY = 1e-6
#: How far above 1 the upper bound of an interval may lie (rounding).
CI_SLACK = 1e-12


def _log_probability(r: ReliabilityResult) -> float:
    """``log p`` as given, or from ``p`` (from ``beta`` where ``p`` underflows)."""
    p, lp = r.failure_probability, r.log_probability
    if math.isnan(p):
        return math.nan
    if p >= 1e-300:  # representable: the logarithm follows (a replaced p takes a new one)
        return math.log(p)
    if lp is not None:
        return float(lp)
    if p > 0:
        return math.log(p)
    return float(special.log_ndtr(-r.beta)) if math.isfinite(r.beta) else -math.inf


def _consistent(p: float, beta: float, log_p: float) -> bool:
    """Whether ``Phi(-beta)`` is ``p`` to the precision a float ``p`` has (relative 1e-6 of
    the smaller of ``p`` and ``1 - p``, a few ulp near 1; through ``log p`` below the float
    range)."""
    if p == 0.0:
        if math.isinf(log_p):
            return beta == math.inf
        return abs(float(special.log_ndtr(-beta)) - log_p) <= BETA_CONSISTENCY * abs(log_p)
    if p == 1.0:
        return beta < -8.0
    q = float(special.ndtr(-beta))
    return abs(q - p) <= BETA_CONSISTENCY * min(p, 1.0 - p) + 4e-16


def _validate(r: ReliabilityResult) -> None:
    """Raise :class:`ResultError` unless the answer is a probability whose index, logarithm
    and interval agree with it (NaN only when the status is ``failed``)."""
    p, b, lp = r.failure_probability, r.beta, r.log_probability
    where = f"result of {r.backend or 'a back-end'!r} ({r.method or 'no method'})"
    if math.isnan(p) or math.isnan(b):
        if r.status != "failed":
            raise ResultError(f"{where}: probability {p} / beta {b} is NaN with status "
                              f"{r.status!r}; NaN is allowed only with status 'failed'")
        return
    if not 0.0 <= p <= 1.0:
        raise ResultError(f"{where}: failure probability {p!r} is not in [0, 1]")
    if not lp <= 0.0 or (p > 0 and abs(lp - math.log(p)) > 1e-6 * max(1.0, abs(lp))):
        raise ResultError(f"{where}: log probability {lp!r} does not match p = {p!r}")
    if not _consistent(p, b, lp):
        raise ResultError(f"{where}: beta = {b!r} is inconsistent with p = {p!r} "
                          f"(Phi(-beta) = {float(special.ndtr(-b))!r}); report "
                          "beta = -Phi^-1(p)")
    if r.ci is not None:
        lo, hi = r.ci
        slack = 1e-9 * max(p, 1e-300)
        if not (0.0 <= lo <= hi and lo - slack <= p <= hi + slack):
            raise ResultError(f"{where}: interval {r.ci} does not contain p = {p!r} or is not "
                              "an interval of probabilities")
        if not hi <= 1.0 + CI_SLACK:
            raise ResultError(f"{where}: interval {r.ci} reaches above 1 (upper bound {hi!r}); "
                              "an interval of a probability lies in [0, 1]: clip it, or use "
                              "an interval that respects the bounds (Clopper-Pearson, Wilson)")
    if r.n_evaluations < 0:
        raise ResultError(f"{where}: n_evaluations {r.n_evaluations!r} is negative")
