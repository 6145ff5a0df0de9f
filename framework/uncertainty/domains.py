"""Physical domains of parameters: where a mass, a stiffness, a damping or a delay means something.

Each physical parameter of a model declares its :class:`Domain` (masses and stiffnesses > 0,
damping >= 0, delay > 0), so that three things follow from one declaration: which samples are
physical (:func:`physical_mask`), what the limit state answers outside (the rule of
:class:`~robustrel.reliability.problem.ReliabilityProblem`: such a sample is not evaluated and
counts as a failure), and how much probability the marginals put outside
(:func:`probability_outside`), which a result reports beside its answer.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from robustrel.errors import ModelError

__all__ = ["Domain", "nonnegative", "physical_mask", "positive", "probability_outside"]


@dataclass(frozen=True)
class Domain:
    """An interval of physically meaningful values of one parameter.

    Parameters
    ----------
    lower, upper : float
        The bounds (infinite for none).
    lower_open, upper_open : bool
        Whether the bound itself lies outside (``> 0`` rather than ``>= 0``).
    what : str
        What the parameter is, for messages (``"mass"``, ``"delay"``).
    """

    lower: float = -math.inf
    upper: float = math.inf
    lower_open: bool = False
    upper_open: bool = False
    what: str = "value"

    def __post_init__(self) -> None:
        if not (self.lower <= self.upper) or math.isnan(self.lower):
            raise ModelError(f"domain of a {self.what}: lower bound {self.lower!r} must not exceed "
                             f"the upper bound {self.upper!r}")

    def contains(self, values: Any) -> np.ndarray:
        """Mask of the values inside the domain (NaN lies outside).

        Parameters
        ----------
        values : array_like
            Values of the parameter.
        """
        v = np.asarray(values, dtype=float)
        low = v > self.lower if self.lower_open else v >= self.lower
        high = v < self.upper if self.upper_open else v <= self.upper
        return low & high

    def describe(self) -> str:
        """The rule in words, e.g. ``"> 0"`` or ``"in [0, 1)"``."""
        lo = "(" if self.lower_open else "["
        hi = ")" if self.upper_open else "]"
        if math.isinf(self.upper):
            return f"{'>' if self.lower_open else '>='} {self.lower:g}"
        if math.isinf(self.lower):
            return f"{'<' if self.upper_open else '<='} {self.upper:g}"
        return f"in {lo}{self.lower:g}, {self.upper:g}{hi}"

    def mass_outside(self, distribution: Any) -> float:
        """Probability that a marginal puts outside the domain.

        Parameters
        ----------
        distribution : scipy.stats frozen distribution
            The marginal (a deterministic parameter has a ``mean`` only).
        """
        if not hasattr(distribution, "cdf"):
            return 0.0 if bool(self.contains(distribution.mean())) else 1.0
        below = float(distribution.cdf(self.lower)) if math.isfinite(self.lower) else 0.0
        above = float(distribution.sf(self.upper)) if math.isfinite(self.upper) else 0.0
        return min(1.0, below + above)


def positive(what: str) -> Domain:
    """The domain ``> 0`` (a mass, a stiffness, a delay).

    Parameters
    ----------
    what : str
        What the parameter is, for messages.
    """
    return Domain(lower=0.0, lower_open=True, what=what)


def nonnegative(what: str) -> Domain:
    """The domain ``>= 0`` (a damping coefficient).

    Parameters
    ----------
    what : str
        What the parameter is, for messages.
    """
    return Domain(lower=0.0, what=what)


def physical_mask(domains: Mapping[str, Domain],
                  p: Mapping[str, np.ndarray]) -> tuple[np.ndarray, list[str]]:
    """Mask (N,) of the samples inside every declared domain, and what is wrong with the others.

    Parameters
    ----------
    domains : mapping name -> Domain
        The declared domains (parameters without one are unrestricted).
    p : mapping name -> (N,) array
        The batch.
    """
    n = len(np.atleast_1d(np.asarray(next(iter(p.values())))))
    ok = np.ones(n, dtype=bool)
    why: list[str] = []
    for name, dom in domains.items():
        if name not in p:
            continue
        inside = dom.contains(np.broadcast_to(np.asarray(p[name], dtype=float), (n,)))
        if not inside.all():
            why.append(f"{name}: {dom.what} not {dom.describe()}")
            ok &= inside
    return ok, why


def probability_outside(domains: Mapping[str, Domain],
                        marginals: Mapping[str, Any]) -> dict[str, float]:
    """Probability each random parameter's marginal puts outside its domain (those > 0 only).

    Parameters
    ----------
    domains : mapping name -> Domain
        The declared domains.
    marginals : mapping name -> distribution
        The marginals of the random parameters.
    """
    out = {}
    for name, dom in domains.items():
        if name in marginals:
            m = dom.mass_outside(marginals[name])
            if m > 0:
                out[name] = m
    return out
