"""Time budgets of the sampling back-ends (``max_time_s``): an opt-in budget stops the sampling
and returns the estimate so far, not converged, with an interval that holds the truth, a message
that says the time ran out and the clock's diagnostics.

robustrel's own back-ends (``mcs``, ``is``) run on the fake clock of ``fake_clock.py``, which
moves only when the limit state is evaluated: every count and time below is exact on any
machine.  OpenTURNS' back-ends are stopped by OpenTURNS' own clock, which cannot be replaced;
their limit state sleeps 1 ms a point, and what is asserted of them holds whatever the machine's
speed: what stopped the run, that the blocks were sized to the clock, that OpenTURNS stopped
within a block of the deadline, and that the truth lies within the interval's 4 standard errors
(the number of samples follows the real clock, so a 95 % interval would miss by chance).
"""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest
from fake_clock import COST, fake_clock, priced_problem
from scipy import stats

import robustrel
from robustrel.errors import ModelError

#: g = THRESHOLD - x fails with probability P_EXACT.
P_EXACT = 0.1
THRESHOLD = float(stats.norm.isf(P_EXACT))
BUDGET_S = 1.0
#: What the sampling plugin promises of a timed batch (its module docstring): the first holds
#: one point, each later one at most ten times the previous one and at most a quarter of the
#: time left.
GROWTH, SHARE = 10, 0.25


def _assert_stopped_by_the_clock(res: robustrel.ReliabilityResult, budget: float) -> int:
    """Status not_converged, with the message and the diagnostics of a run the clock stopped
    before its budget of 10**6 samples; the number of samples."""
    assert res.status == "not_converged"
    n = res.diagnostics["n_samples"]
    assert any(m.startswith(f"time budget of {budget:g} s ran out after {n} samples")
               for m in res.messages), res.messages
    assert res.diagnostics["time_budget_exhausted"] is True
    assert res.diagnostics["max_time_s"] == budget
    assert 0 < n < 10**6
    return n


# ------------------------------------------------------------ robustrel's own, on a fake clock
def test_mcs_stops_at_its_time_budget_with_its_estimate():
    with fake_clock() as clock:
        res = robustrel.analyze(priced_problem(clock, THRESHOLD), "mcs", seed=1,
                                max_samples=10**6, max_time_s=BUDGET_S)
    n = _assert_stopped_by_the_clock(res, BUDGET_S)
    # the budget went into sampling, to within one point: a batch takes at most a quarter of
    # the time left (one point at least), and here the cost per point is known exactly
    assert res.diagnostics["per_point_s"] == COST
    assert res.diagnostics["sampling_s"] == n * COST
    assert BUDGET_S <= n * COST < BUDGET_S + COST
    assert res.n_evaluations >= n
    # the estimate so far, with an interval that covers the truth
    lo, hi = res.ci
    assert lo <= P_EXACT <= hi, (res.failure_probability, res.ci)
    assert abs(res.failure_probability - P_EXACT) <= 4 * np.sqrt(P_EXACT * (1 - P_EXACT) / n)


def test_is_stops_at_its_time_budget_with_its_estimate():
    with fake_clock() as clock:
        res = robustrel.analyze(priced_problem(clock, THRESHOLD), "is", seed=1,
                                max_samples=10**6, target_cov=1e-3, max_time_s=BUDGET_S)
    n = _assert_stopped_by_the_clock(res, BUDGET_S)
    assert any("(the design-point search took " in m for m in res.messages), res.messages
    # the design-point search is charged to the budget and the sampling has the rest of it,
    # to within one point
    search = res.diagnostics["design_point_evaluations"] * COST
    assert 0 < search < BUDGET_S
    assert res.diagnostics["sampling_s"] == n * COST
    assert BUDGET_S <= search + n * COST < BUDGET_S + COST
    assert n >= 100
    lo, hi = res.ci
    assert lo <= P_EXACT <= hi, (res.failure_probability, res.ci)
    assert res.failure_probability == pytest.approx(P_EXACT, rel=0.3)


@pytest.mark.parametrize("method", ["mcs", "is"])
def test_timed_batches_start_at_one_point_and_fit_the_time_left(method):
    with fake_clock() as clock:
        res = robustrel.analyze(priced_problem(clock, THRESHOLD, vectorized=True), method,
                                seed=1, max_samples=10**6, target_cov=1e-3,
                                max_time_s=BUDGET_S)
    n = _assert_stopped_by_the_clock(res, BUDGET_S)
    # one call a batch; the calls of the design-point search come first
    search = res.diagnostics["design_point_evaluations"] if method == "is" else 0
    ends = np.cumsum([m for m, _ in clock.calls])
    first = int(np.searchsorted(ends, search, side="right"))
    assert search == (ends[first - 1] if first else 0)
    last = int(np.searchsorted(ends, search + n))
    assert ends[last] == search + n
    batches = clock.calls[first:last + 1]
    assert batches[0][0] == 1
    for (previous, _), (m, start) in itertools.pairwise(batches):
        assert m <= GROWTH * previous, batches
        assert m == 1 or m * COST <= SHARE * (BUDGET_S - start), (m, start)


def test_without_a_time_budget_batches_and_answers_are_unchanged():
    with fake_clock() as clock:
        fast = priced_problem(clock, THRESHOLD, vectorized=True)
        res = robustrel.analyze(fast, "mcs", seed=4, batch_size=1000)
        assert res.status == "converged"
        assert res.diagnostics["n_samples"] % 1000 == 0  # whole batches of batch_size
        assert res.diagnostics["time_budget_exhausted"] is False
        # a generous time budget changes the batches, not the verdict
        timed = robustrel.analyze(fast, "mcs", seed=4, batch_size=1000, max_time_s=600)
    assert timed.status == "converged"
    assert timed.diagnostics["time_budget_exhausted"] is False
    assert timed.diagnostics["n_samples"] >= 1000  # never accepted on fewer than a batch
    assert timed.failure_probability == pytest.approx(P_EXACT, rel=0.2)


@pytest.mark.parametrize("method", ["mcs", "is"])
def test_a_first_batch_is_not_trusted_on_its_own(method):
    # one point gives a zero variance estimate; with a time budget that stops after it, the
    # answer must not be converged (p = P(x > -4) ~ 1, so that the point fails)
    with fake_clock() as clock:
        res = robustrel.analyze(priced_problem(clock, -4.0, vectorized=True), method, seed=0,
                                max_time_s=1e-9)
    assert res.diagnostics["n_samples"] == 1
    assert res.status == "not_converged"
    assert any("time budget of 1e-09 s ran out after 1 samples" in m for m in res.messages)


# ------------------------------------------------------------ OpenTURNS, on its own clock
def sleeping_problem(starts: list[float]) -> robustrel.ReliabilityProblem:
    """g = THRESHOLD - x, x, y ~ N(0, 1), evaluated one point at a time, sleeping 1 ms a point;
    ``starts`` receives the time (``time.perf_counter``) each call starts."""

    def g(x: float, y: float) -> float:
        starts.append(time.perf_counter())
        time.sleep(1e-3)
        return THRESHOLD - x

    space = robustrel.ParameterSpace({"x": robustrel.normal(0, 1), "y": robustrel.normal(0, 1)})
    return robustrel.ReliabilityProblem(
        space, robustrel.FunctionLimitState(g, ["x", "y"], vectorized=False))


@pytest.mark.parametrize("method", ["openturns-mcs", "openturns-is", "openturns-subset"])
def test_openturns_sampling_stops_at_its_time_budget_with_its_estimate(method, monkeypatch):
    pytest.importorskip("openturns")
    from robustrel.plugins.openturns import backends as openturns_backends

    clocks: list[openturns_backends.TimeBudget] = []

    class Recorded(openturns_backends.TimeBudget):
        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            clocks.append(self)

    monkeypatch.setattr(openturns_backends, "TimeBudget", Recorded)
    starts: list[float] = []
    options = {"max_samples": 10**6, "target_cov": 1e-3} if method != "openturns-subset" else {}
    res = robustrel.analyze(sleeping_problem(starts), method, seed=1, block_size=1000,
                            max_time_s=BUDGET_S, **options)
    n = _assert_stopped_by_the_clock(res, BUDGET_S)
    assert res.elapsed_s >= BUDGET_S * 0.9  # it used its time, not less
    # the blocks were sized to the clock: at 1 ms a point or more, a quarter of the budget
    # holds at most 250 points, where 1000 were asked for
    block = res.diagnostics["block_size"]
    assert block <= SHARE * BUDGET_S / 1e-3
    # OpenTURNS looks at its clock between blocks only: it finishes the block in which the
    # time ran out, and, its clock starting a moment after robustrel's, may begin one more
    (clock,) = clocks
    before = sum(t <= clock.start + BUDGET_S for t in starts)
    assert n < before + 2 * block, (n, before, block)
    # the estimate so far: its interval, widened to 4 standard errors, holds the truth
    lo, hi = res.ci
    assert lo <= res.failure_probability <= hi
    assert abs(res.failure_probability - P_EXACT) <= 4 * (hi - lo) / (2 * 1.96), res.ci


@pytest.mark.parametrize("method", ["mcs", "is", "openturns-mcs", "openturns-is",
                                    "openturns-subset"])
@pytest.mark.parametrize("bad", [0, -1.0, "1", float("nan"), True])
def test_bad_time_budget_names_the_option(method, bad):
    if method.startswith("openturns"):
        pytest.importorskip("openturns")
    problem = robustrel.ReliabilityProblem(
        robustrel.ParameterSpace({"x": robustrel.normal(0, 1)}),
        robustrel.FunctionLimitState(lambda x: THRESHOLD - x, ["x"]))
    with pytest.raises(ModelError, match="max_time_s"):
        robustrel.analyze(problem, method, seed=0, max_time_s=bad)
