"""Time budgets of the sampling back-ends: a slow, unvectorised limit state and ``max_time_s``.

Each test runs a limit state that sleeps 1 ms a call, one call a point, with a sample budget
of a million points (about 17 minutes of calls) and a time budget of about a second, and asserts
that the analysis stops near its time budget (``result.elapsed_s``, stamped by the template
method), says so, and returns a sensible estimate.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from scipy import stats

import robustrel
from robustrel.errors import ModelError

#: The limit state 1.2816 - x fails with probability 0.1.
P_EXACT = 0.1
#: Margin on the time budget: one batch at most a quarter of the time left, plus bookkeeping.
MARGIN_S = 0.5
BUDGET_S = 1.0


def slow_problem(calls: list[int] | None = None) -> robustrel.ReliabilityProblem:
    """g = Phi^-1(0.9) - x, x, y ~ N(0, 1), evaluated one point at a time, 1 ms a point."""

    def g(x: float, y: float) -> float:
        time.sleep(1e-3)
        if calls is not None:
            calls.append(1)
        return float(stats.norm.ppf(1 - P_EXACT)) - x

    space = robustrel.ParameterSpace({"x": robustrel.normal(0, 1), "y": robustrel.normal(0, 1)})
    return robustrel.ReliabilityProblem(
        space, robustrel.FunctionLimitState(g, ["x", "y"], vectorized=False))


def _assert_stopped_by_the_clock(res: robustrel.ReliabilityResult, budget: float,
                                 before: float = 0.0) -> None:
    """The run ended within MARGIN_S of its budget (or of work done before the sampling), with
    status not_converged, the message and the diagnostics of a run the clock stopped."""
    assert res.elapsed_s <= max(budget, before) + MARGIN_S, res.elapsed_s
    assert res.elapsed_s >= budget * 0.9, res.elapsed_s  # it used its time, not less
    assert res.status == "not_converged"
    n = res.diagnostics["n_samples"]
    assert any(m.startswith(f"time budget of {budget:g} s ran out after {n} samples")
               for m in res.messages), res.messages
    assert res.diagnostics["time_budget_exhausted"] is True
    assert res.diagnostics["max_time_s"] == budget
    assert 0 < n < 10**6


def test_mcs_stops_at_its_time_budget_with_its_estimate():
    calls: list[int] = []
    res = robustrel.analyze(slow_problem(calls), "mcs", seed=1, max_samples=10**6,
                            max_time_s=BUDGET_S)
    _assert_stopped_by_the_clock(res, BUDGET_S)
    n = res.diagnostics["n_samples"]
    assert n > 300  # at 1 ms a point, most of the second went into sampling
    assert sum(calls) >= n
    # the estimate so far, with an interval that covers the truth
    lo, hi = res.ci
    assert lo <= P_EXACT <= hi, (res.failure_probability, res.ci)
    assert abs(res.failure_probability - P_EXACT) <= 4 * np.sqrt(P_EXACT * (1 - P_EXACT) / n)


def test_is_stops_at_its_time_budget_with_its_estimate():
    # the design-point search is charged to the budget: give the sampling one second after it
    search = robustrel.analyze(slow_problem(), "form").elapsed_s
    budget = round(search + BUDGET_S, 1)
    # (the number of samples follows the clock, so the interval is wide enough never to miss
    # by chance: 99.99 %, where the default 95 % misses one run in twenty)
    res = robustrel.analyze(slow_problem(), "is", seed=1, max_samples=10**6, target_cov=1e-3,
                            max_time_s=budget, confidence=0.9999)
    _assert_stopped_by_the_clock(res, budget, res.diagnostics["design_point_s"])
    n = res.diagnostics["n_samples"]
    assert n >= 100
    lo, hi = res.ci
    assert lo <= P_EXACT <= hi, (res.failure_probability, res.ci)
    assert res.failure_probability == pytest.approx(P_EXACT, rel=0.3)


def test_without_a_time_budget_batches_and_answers_are_unchanged():
    fast = robustrel.ReliabilityProblem(
        robustrel.ParameterSpace({"x": robustrel.normal(0, 1)}),
        robustrel.FunctionLimitState(lambda x: 1.2815515655446004 - x, ["x"]))
    res = robustrel.analyze(fast, "mcs", seed=4, batch_size=1000)
    assert res.status == "converged"
    assert res.diagnostics["n_samples"] % 1000 == 0  # whole batches of batch_size
    assert res.diagnostics["time_budget_exhausted"] is False
    # a generous time budget changes the batches, not the verdict
    timed = robustrel.analyze(fast, "mcs", seed=4, batch_size=1000, max_time_s=600)
    assert timed.status == "converged"
    assert timed.diagnostics["n_samples"] >= 1000  # never accepted on fewer than a batch
    assert timed.failure_probability == pytest.approx(P_EXACT, rel=0.2)


@pytest.mark.parametrize("method", ["mcs", "is"])
def test_a_first_batch_is_not_trusted_on_its_own(method):
    # one point gives a zero variance estimate; with a time budget that stops after it, the
    # answer must not be converged (p = P(x > -4) ~ 1, so that the point fails)
    always = robustrel.ReliabilityProblem(
        robustrel.ParameterSpace({"x": robustrel.normal(0, 1)}),
        robustrel.FunctionLimitState(lambda x: -4.0 - x, ["x"]))
    res = robustrel.analyze(always, method, seed=0, max_time_s=1e-9)
    assert res.diagnostics["n_samples"] == 1
    assert res.status == "not_converged"
    assert any("time budget of 1e-09 s ran out after 1 samples" in m for m in res.messages)


@pytest.mark.parametrize("method", ["openturns-mcs", "openturns-is", "openturns-subset"])
def test_openturns_sampling_stops_at_its_time_budget_with_its_estimate(method):
    pytest.importorskip("openturns")
    # the FORM search of importance sampling is charged to the budget: one second after it
    search = (robustrel.analyze(slow_problem(), "openturns-form").elapsed_s
              if method == "openturns-is" else 0.0)
    budget = round(search + BUDGET_S, 1)
    res = robustrel.analyze(slow_problem(), method, seed=1, max_samples=10**6, target_cov=1e-3,
                            max_time_s=budget) if method != "openturns-subset" else \
        robustrel.analyze(slow_problem(), method, seed=1, max_time_s=budget)
    _assert_stopped_by_the_clock(res, budget, res.diagnostics.get("form_s", 0.0))
    n = res.diagnostics["n_samples"]
    assert n >= 200
    # OpenTURNS looks at its clock between blocks: they were sized to the clock
    assert res.diagnostics["block_size"] < n
    lo, hi = res.ci
    assert lo <= P_EXACT <= hi, (res.failure_probability, res.ci)
    assert res.failure_probability == pytest.approx(P_EXACT, rel=0.5)


@pytest.mark.parametrize("method", ["mcs", "is", "openturns-mcs", "openturns-is",
                                    "openturns-subset"])
@pytest.mark.parametrize("bad", [0, -1.0, "1", float("nan"), True])
def test_bad_time_budget_names_the_option(method, bad):
    if method.startswith("openturns"):
        pytest.importorskip("openturns")
    with pytest.raises(ModelError, match="max_time_s"):
        robustrel.analyze(slow_problem(), method, seed=0, max_time_s=bad)
