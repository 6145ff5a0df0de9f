"""The public conformance suite over every built-in back-end, and the suite's own power."""

from __future__ import annotations

import numpy as np

import robustrel
import robustrel.plugin
from robustrel.plugin import Backend, Capabilities, ReliabilityResult
from robustrel.testing import CHECKS, check_backend, parametrize_with_checks

# cheap but honest settings for the sampling back-ends
BUILT_IN = [robustrel.plugin.get_registry().create(n) for n in robustrel.backends()
            if n not in ("mcs",)]
BUILT_IN.append(robustrel.plugin.get_registry().create("mcs", target_cov=0.03, max_samples=400_000))


@parametrize_with_checks(BUILT_IN)
def test_builtin_backends_conform(backend, check):
    check(backend)


class WrongProbability(Backend):
    """A deliberately broken back-end: right bookkeeping, wrong answer (p doubled)."""

    sample_check = 0  # (robustrel's own check sample would flag it: the suite must, too)

    name = "broken-double"
    method = "FORM"
    capabilities = Capabilities(design_point=False)

    def __init__(self, *, factor: float = 2.0) -> None:
        self.factor = factor

    def _analyze(self, problem, rng):
        inner = robustrel.plugin.get_registry().create("form").analyze(problem)
        problem.counter.add(inner.n_evaluations)
        p = min(inner.failure_probability * self.factor, 0.5)
        from scipy.stats import norm
        return ReliabilityResult(method=self.method, backend=self.name, status="converged",
                                 failure_probability=p, beta=float(-norm.ppf(p)))


def test_broken_backend_fails_with_the_check_named():
    report = check_backend(WrongProbability())
    failed = {k: v for k, v in report.items() if v.startswith("failed")}
    assert "reference_linear" in failed
    assert "reference_linear" in failed["reference_linear"]
    assert report["evaluations_counted"] == "passed"


def test_check_names_are_stable():
    assert {"result_is_frozen", "probability_matches_beta", "same_seed_same_answer",
            "evaluations_counted", "unknown_option_is_type_error", "reference_linear",
            "reference_rare_event"} <= set(CHECKS)


def test_robustrel_backend_fixture_runs_every_backend(robustrel_backend):
    space = robustrel.ParameterSpace({"r": robustrel.normal(10.0, 1.5),
                                      "s": robustrel.normal(6.4, 1.0)})
    problem = robustrel.ReliabilityProblem(
        space, robustrel.FunctionLimitState(lambda r, s: r - s, ["r", "s"]))
    res = robustrel_backend.analyze(problem, seed=3)
    assert 0 < res.failure_probability < 1 and np.isfinite(res.beta)
    assert res.n_evaluations > 0
