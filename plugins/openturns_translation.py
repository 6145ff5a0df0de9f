"""The translation of a robustrel problem into OpenTURNS objects: the random parameters as a
``JointDistribution`` (normal, lognormal, uniform and truncated normal marginals; a
``NormalCopula`` for the Gaussian-copula correlation), and the limit state as one counted
``PythonFunction`` of the random parameters whose value is the series-system value
``min_j g_j`` (failure: ``g <= 0``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import openturns as ot

from robustrel.plugin import CapabilityError, ReliabilityProblem

__all__ = ["SystemFunction", "joint_distribution"]


def _scipy_parameters(dist: Any) -> dict[str, float]:
    """Shape, ``loc`` and ``scale`` of a frozen scipy.stats distribution by name."""
    shapes = dist.dist.shapes.split(", ") if dist.dist.shapes else []
    values = {"loc": 0.0, "scale": 1.0}
    values.update(zip([*shapes, "loc", "scale"], map(float, dist.args), strict=False))
    values.update({k: float(v) for k, v in dist.kwds.items()})
    return values


def _marginal(name: str, dist: Any) -> ot.Distribution:
    """The OpenTURNS marginal equal to a frozen scipy.stats distribution."""
    kind = dist.dist.name
    a = _scipy_parameters(dist)
    loc, scale = a["loc"], a["scale"]
    if kind == "norm":
        return ot.Normal(loc, scale)
    if kind == "lognorm":  # log X - loc ~ N(ln scale, s)
        return ot.LogNormal(math.log(scale), a["s"], loc)
    if kind == "uniform":
        return ot.Uniform(loc, loc + scale)
    if kind == "truncnorm":
        low, high = loc + a["a"] * scale, loc + a["b"] * scale
        if math.isfinite(low) and math.isfinite(high):
            return ot.TruncatedNormal(loc, scale, low, high)
        # a half-infinite ot.TruncatedNormal has a NaN standard deviation
        bounds = ot.Interval([low], [high], [math.isfinite(low)], [math.isfinite(high)])
        return ot.TruncatedDistribution(ot.Normal(loc, scale), bounds)
    raise CapabilityError(
        f"parameter {name!r} has a scipy.stats {kind!r} marginal; the OpenTURNS back-ends "
        "translate only norm, lognorm, uniform and truncnorm"
    )


def joint_distribution(space: Any) -> ot.JointDistribution:
    """The random parameters of a ParameterSpace as an OpenTURNS joint distribution."""
    rand = [p for p in space.parameters if p.is_random]
    marginals = [_marginal(p.name, p.distribution) for p in rand]
    R = space.correlation
    copula = (ot.IndependentCopula(len(rand)) if R is None
              else ot.NormalCopula(ot.CorrelationMatrix(np.asarray(R).tolist())))
    joint = ot.JointDistribution(marginals, copula)
    joint.setDescription(list(space.random_names))
    return joint


class SystemFunction:
    """The series-system value of a problem as a function of its random parameters.

    Deterministic parameters are inserted at their positions; every call goes through the
    problem's counter.  With ``record`` the values are kept (for the empirical CDF).
    """

    def __init__(self, problem: ReliabilityProblem, *, record: bool = False) -> None:
        self.problem = problem
        self.index = [i for i, p in enumerate(problem.space.parameters) if p.is_random]
        self.base = problem.space.means
        self.values: list[np.ndarray] | None = [] if record else None
        self.error: Exception | None = None

    def full(self, xr: Any) -> np.ndarray:
        """Physical vectors (N, n_parameters) from values (N, n_random) of the random ones."""
        xr = np.atleast_2d(np.asarray(xr, dtype=float))
        x = np.tile(self.base, (xr.shape[0], 1))
        x[:, self.index] = xr
        return x

    def __call__(self, xr: Any) -> np.ndarray:
        # counted by the problem, one batched system value (min over series components)
        try:
            g = self.problem.system_g_x(self.full(xr))
        except Exception as exc:  # OpenTURNS turns it into a RuntimeError; run() restores it
            self.error = exc
            raise
        if self.values is not None:
            self.values.append(g)
        return g

    def event(self, gradient_step: float = 1e-5, hessian_step: float = 1e-3) -> ot.ThresholdEvent:
        """The failure event ``g <= 0``; difference steps are in standard deviations."""
        f = ot.PythonFunction(len(self.index), 1, func=lambda x: [float(self([x])[0])],
                              func_sample=lambda X: self(np.asarray(X))[:, None])
        std, ev = self.problem.space.stds[self.index], f.getEvaluation()
        f.setGradient(ot.CenteredFiniteDifferenceGradient(ot.Point(gradient_step * std), ev))
        f.setHessian(ot.CenteredFiniteDifferenceHessian(ot.Point(hessian_step * std), ev))
        joint = joint_distribution(self.problem.space)
        return ot.ThresholdEvent(ot.CompositeRandomVector(f, ot.RandomVector(joint)),
                                 ot.LessOrEqual(), 0.0)

    def run(self, algo: Any) -> None:
        """Run an OpenTURNS algorithm; an error raised by the limit state is re-raised as is."""
        try:
            algo.run()
        except RuntimeError:
            if self.error is not None:
                raise self.error from None
            raise
