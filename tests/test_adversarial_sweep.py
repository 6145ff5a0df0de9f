"""Every registered back-end against adversarial problems: no quiet wrong answer.

For each (problem, back-end) the answer must be right (to 10 %, the exact value computed here),
or not ``converged`` with a reason in its messages, or a named robustrel error.  The problems:
unstable at the mean (a positive-feedback loop, and a function failing at the mean), non-physical
tails, several failure regions of one function, a far tail (beta = 40), a flat limit state that
never fails, and a strongly curved one.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, special, stats

import robustrel
from robustrel import (
    ClosedLoop,
    Delay,
    FunctionLimitState,
    ParameterSpace,
    ReliabilityProblem,
    RobustrelError,
    ShearBuilding,
    Stability,
    StaticGain,
    normal,
    positive,
)
from robustrel.paper import spencer1994 as sp
from robustrel.plugin import get_registry

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

#: Small budgets: each analysis well under a second.
BUDGETS = {"mcs": {"max_samples": 200_000}, "openturns-mcs": {"max_samples": 100_000},
           "openturns-is": {"max_samples": 20_000}}


def _standard(n: int, fn, **kw) -> ReliabilityProblem:
    names = [f"u{i}" for i in range(n)]
    space = ParameterSpace({nm: normal(0.0, 1.0) for nm in names})
    return ReliabilityProblem(space, FunctionLimitState(fn, names, **kw))


def _positive_feedback() -> tuple[ReliabilityProblem, float]:
    """The SDOF tendon structure with the LQR gains fed back with the wrong sign: two real
    eigenvalues in the right half-plane at the mean; crude Monte Carlo sees every sample
    unstable."""
    gain = np.asarray(sp.sdof_controller("lqr").gain).ravel()
    loop = ClosedLoop(ShearBuilding(1), StaticGain(gain, sensors=("x", "v"),
                                                   feedback="positive"), Delay("tau"))
    return ReliabilityProblem(sp.sdof_space(), Stability(loop)), 1.0


def _paraboloid_exact() -> float:
    # P[u4 >= 3 + (u0^2 + ... + u3^2) / 4]: the chi-square(4) mixture of normal tails
    return integrate.quad(lambda x: stats.chi2.pdf(x, 4) * stats.norm.sf(3.0 + 0.25 * x),
                          0.0, np.inf, epsabs=0.0, epsrel=1e-10)[0]


def _nonphysical() -> tuple[ReliabilityProblem, None]:
    """A mass of mean 1 and std 1 (16 % of it below zero); the answer depends on the rule for
    non-physical samples, so no answer may claim to be converged."""
    space = ParameterSpace({"m": normal(1.0, 1.0), "y": normal(0.0, 1.0)})
    ls = FunctionLimitState(lambda m, y: 2.0 - m + 0.0 * y, ["m", "y"],
                            domains={"m": positive("mass")})
    return ReliabilityProblem(space, ls), None


PROBLEMS = {
    "unstable-at-mean-loop": _positive_feedback,
    "fails-at-mean": lambda: (_standard(2, lambda u0, u1: -1.0 - u0 + 0.0 * u1),
                              float(stats.norm.cdf(1.0))),
    "non-physical-tails": _nonphysical,
    "mirror-regions": lambda: (_standard(2, lambda u0, u1: 3.0 - np.abs(u0) + 0.0 * u1),
                               2.0 * float(stats.norm.sf(3.0))),
    "three-regions-min": lambda: (
        _standard(2, lambda u0, u1: np.minimum(np.minimum(3.0 - u0, 3.0 + u0), 3.5 - u1)),
        1.0 - (1.0 - 2.0 * float(stats.norm.sf(3.0))) * float(stats.norm.cdf(3.5))),
    "far-tail-beta-40": lambda: (
        _standard(2, lambda u0, u1: 40.0 - (u0 + u1) / math.sqrt(2.0)),
        float(special.log_ndtr(-40.0))),  # (a log probability: see _is_right)
    "flat-never-fails": lambda: (_standard(2, lambda u0, u1: 1.0 + 0.0 * u0), 0.0),
    "curved-paraboloid": lambda: (
        _standard(5, lambda u0, u1, u2, u3, u4:
                  3.0 - u4 + 0.25 * (u0 ** 2 + u1 ** 2 + u2 ** 2 + u3 ** 2)),
        _paraboloid_exact()),
}

_CACHE: dict[str, tuple[ReliabilityProblem, float | None]] = {}


def _problem(name: str) -> tuple[ReliabilityProblem, float | None]:
    if name not in _CACHE:
        _CACHE[name] = PROBLEMS[name]()
    return _CACHE[name]


def _is_right(name: str, res: robustrel.ReliabilityResult, exact: float | None) -> bool:
    """Whether a converged answer is right: within 10 % (through log p for the far tail), or
    its interval, widened by 10 %, holds the exact value."""
    if exact is None:
        return False
    if name == "far-tail-beta-40":  # the same rule, in logs (p is below the float range)
        lo, hi = res.diagnostics.get("log_ci", (math.nan, math.nan))
        return (abs(res.log_probability - exact) <= math.log(1.1)
                or lo - math.log(1.1) <= exact <= hi + math.log(1.1))
    p = res.failure_probability
    if exact == 0.0:
        return p == 0.0 or res.log_probability < -700
    if res.ci is not None and res.ci[0] / 1.1 <= exact <= res.ci[1] * 1.1:
        return True
    return abs(p - exact) <= 0.1 * exact


@pytest.mark.parametrize("backend", get_registry().names())
@pytest.mark.parametrize("name", list(PROBLEMS))
def test_right_or_flagged_or_a_named_error(name: str, backend: str) -> None:
    problem, exact = _problem(name)
    try:
        res = robustrel.analyze(problem, backend, seed=1, **BUDGETS.get(backend, {}))
    except RobustrelError as exc:  # a named error: the back-end says it has no answer
        assert str(exc), (name, backend)
        return
    if res.status == "converged":
        assert _is_right(name, res, exact), (
            f"{backend} on {name}: converged p = {res.failure_probability!r} "
            f"(log p {res.log_probability:.5g}), exact {exact!r}; messages {res.messages}")
    else:
        assert res.messages, (name, backend, res.status)
