"""The power of the check sample every answer gets, measured by simulation.

A back-end that returns a given answer, whatever the problem, is analysed through the public
API on cheap limit states whose probability is known exactly, at p = 1e-3 and 1e-2: the right
answer and answers off by a factor of 2 either way, each over 100 seeds.  The check must catch
a factor-2 error in at least 90 % of the seeds and flag a right answer in at most 2 %:

- **linear**: ``g = c - a``, ``p = Phi(-c)``, its design point reported;
- **curved**: ``g = c - a - 0.1 s^2`` (FORM is 1.4 to 1.7 times too low), p by quadrature;
- **a second branch missed**: ``g = c - |a|``, ``p = 2 Phi(-c)``, only the branch at ``a = c``
  reported (what a search that missed the other says: FORM's answer is the factor-2 error below);
- **a useless design point**: ``g = min(c - a, c + 2 - s)``, only the far branch's design point
  reported, so that only the check's crude share sees the failures that matter: the worst case,
  which sets the cap.

The check's size does not depend on the answer, so the three answers of one seed see the same
sample.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable

import numpy as np
import pytest
from scipy import integrate, optimize, special, stats

import robustrel
from robustrel.plugin import Backend, DesignPoint, ReliabilityProblem, ReliabilityResult

SEEDS = range(100)


class Injected(Backend):
    """Answers :attr:`answer`, whatever the problem (set it on the instance)."""

    name = "injected-answer"
    method = "injected"
    answer: ReliabilityResult

    def __init__(self) -> None:
        pass

    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator
                 ) -> ReliabilityResult:
        return self.answer


def answer(p: float, point: tuple[float, float] | None,
           ci: tuple[float, float] | None = None) -> Injected:
    """The back-end answering ``p`` with a design point at ``point`` in (a, s)."""
    points = ()
    if point is not None:
        u = np.array(point)
        beta = float(np.linalg.norm(u))
        points = (DesignPoint(u=u, x=u, alpha=u / beta, beta=beta,
                              importance={"a": (u[0] / beta) ** 2, "s": (u[1] / beta) ** 2}),)
    backend = Injected()
    backend.answer = ReliabilityResult(
        method="injected", backend="injected-answer", status="converged",
        failure_probability=p, beta=float(-special.ndtri(p)), design_points=points, ci=ci)
    return backend


def problem(g: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> ReliabilityProblem:
    space = robustrel.ParameterSpace({"a": robustrel.normal(0, 1), "s": robustrel.normal(0, 1)})
    return robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(g, ["a", "s"]))


def _sf(c: float) -> float:
    return float(special.ndtr(-c))


def _paraboloid(c: float) -> float:
    """P(a > c - 0.1 s^2) for independent standard normals a, s."""
    return integrate.quad(lambda s: stats.norm.pdf(s) * _sf(c - 0.1 * s * s), -40, 40,
                          epsabs=1e-15, limit=200)[0]


def _solve(p_of_c: Callable[[float], float], p: float) -> float:
    return optimize.brentq(lambda c: p_of_c(c) - p, 0.5, 8.0, xtol=1e-14)


def linear(p: float) -> tuple[ReliabilityProblem, tuple[float, float]]:
    c = _solve(_sf, p)
    return problem(lambda a, s: c - a + 0.0 * s), (c, 0.0)


def curved(p: float) -> tuple[ReliabilityProblem, tuple[float, float]]:
    c = _solve(_paraboloid, p)
    return problem(lambda a, s: c - a - 0.1 * s * s), (c, 0.0)


def missed_branch(p: float) -> tuple[ReliabilityProblem, tuple[float, float]]:
    c = _solve(lambda c: 2.0 * _sf(c), p)
    return problem(lambda a, s: c - np.abs(a) + 0.0 * s), (c, 0.0)


def useless_point(p: float) -> tuple[ReliabilityProblem, tuple[float, float]]:
    c = _solve(lambda c: 1.0 - (1.0 - _sf(c)) * (1.0 - _sf(c + 2.0)), p)
    return problem(lambda a, s: np.minimum(c - a, c + 2.0 - s)), (0.0, c + 2.0)


CASES = {"linear": linear, "curved": curved, "missed second branch": missed_branch,
         "useless design point": useless_point}
SLOW = {("missed second branch", 1e-3), ("useless design point", 1e-3)}


def _flagged(backend: Injected, prob: ReliabilityProblem, seed: int) -> bool:
    res = backend.analyze(prob, seed=seed)
    if res.status == "converged":
        return False
    assert any(m.startswith("a check sample saw ") for m in res.messages), res.messages
    return True


@pytest.mark.parametrize("kind, p, factor", [
    pytest.param(kind, p, factor, id=f"{kind}-p{p:g}-x{factor:g}",
                 marks=[pytest.mark.slow] if (kind, p) in SLOW else [])
    for kind in CASES for p in (1e-3, 1e-2) for factor in (0.5, 1.0, 2.0)])
def test_factor_two_errors_are_caught_and_right_answers_pass(kind, p, factor):
    prob, point = CASES[kind](p)
    backend = answer(factor * p, point)
    flagged = sum(_flagged(backend, prob, seed) for seed in SEEDS) / len(SEEDS)
    if factor == 1.0:
        assert flagged <= 0.02, flagged
    else:
        assert flagged >= 0.90, flagged


def test_a_right_answer_with_a_good_design_point_costs_a_few_thousand_points():
    """The budget: one batch of 500 at least; a good design point needs little more than the
    floor, 5 / (0.8 max(p, 5e-4)) points (12,500 at most); a useless one at most the cap."""
    for p, most in ((1e-2, 2_500), (1e-3, 10_500), (1e-5, 13_000)):
        prob, point = linear(p)
        n = [answer(p, point).analyze(prob, seed=s).diagnostics["checks"]["sample"]["n"]
             for s in range(5)]
        assert all(500 <= k <= most for k in n), (p, n)
    prob, point = useless_point(1e-3)
    figures = answer(1e-3, point).analyze(prob, seed=0).diagnostics["checks"]["sample"]
    assert figures["n"] <= robustrel.plugin.Backend.sample_check == 150_000


def test_crude_check_reports_the_exact_binomial_interval():
    """Without design points the check is crude Monte Carlo, with Clopper-Pearson's interval."""
    prob, _ = linear(1e-2)
    res = answer(1e-2, None).analyze(prob, seed=3)
    fig = res.diagnostics["checks"]["sample"]
    assert res.status == "converged" and fig["design_points"] == 0
    exact = stats.binomtest(fig["failures"], fig["n"]).proportion_ci(0.99, method="exact")
    np.testing.assert_allclose(fig["ci"], [exact.low, exact.high], rtol=1e-9)
    assert fig["p"] == fig["failures"] / fig["n"]
    assert fig["cov"] <= 0.10 and fig["ci"][0] < 1e-2 < fig["ci"][1]


def test_a_contradicted_answer_names_both_numbers():
    prob, point = missed_branch(1e-2)
    res = answer(0.5e-2, point).analyze(prob, seed=1)  # what FORM on one branch says
    fig = res.diagnostics["checks"]["sample"]
    assert res.status == "not_converged"
    text = next(m for m in res.messages if m.startswith("a check sample saw "))
    assert (f"{fig['failures']} failures in {fig['n']} points: p in [{fig['ci'][0]:.3g}, "
            f"{fig['ci'][1]:.3g}] at 99 %") in text
    assert "where the answer p = 0.005, even 25 % higher, lies below it" in text
    assert "misses part of the failure domain" in text
    assert fig["ci"][0] > 0.005 * 1.25 and fig["ci"][0] < 1e-2 < fig["ci"][1]


@pytest.mark.parametrize("ci, converged", [((0.8e-2, 1.2e-2), True),
                                           ((0.45e-2, 0.55e-2), False),
                                           ((1.8e-2, 2.2e-2), False)])
def test_a_sampled_answer_is_contradicted_only_beyond_its_interval(ci, converged):
    prob, point = linear(1e-2)
    p = (ci[0] + ci[1]) / 2
    res = answer(p, point, ci=ci).analyze(prob, seed=2)
    assert (res.status == "converged") == converged, res.messages


def test_a_cap_below_the_power_says_so():
    """A cap (``sample_check``) too small for the target c.o.v. is noted, not failed."""
    prob, point = useless_point(1e-3)
    backend = answer(1e-3, point)
    backend.sample_check = 1000
    res = backend.analyze(prob, seed=0)
    fig = res.diagnostics["checks"]["sample"]
    assert res.status == "converged" and fig["n"] == 1000 and not fig["target_reached"]
    assert any(m.startswith("the check sample stopped at its cap of 1000 points")
               for m in res.messages), res.messages


def test_far_tail_answer_checked_in_logarithms():
    """p = Phi(-40) ~ 3.7e-350, below the float range: the weights are summed in logs."""
    prob = problem(lambda a, s: 40.0 - a + 0.0 * s)
    log_p = float(special.log_ndtr(-40.0))
    for factor, converged in ((1.0, True), (2.0, False)):
        backend = answer(0.5, (40.0, 0.0))
        backend.answer = ReliabilityResult(
            method="injected", backend="injected-answer", status="converged",
            failure_probability=0.0, beta=float(-special.ndtri_exp(log_p + math.log(factor))),
            log_probability=log_p + math.log(factor),
            design_points=backend.answer.design_points)
        res = backend.analyze(prob, seed=0)
        fig = res.diagnostics["checks"]["sample"]
        assert (res.status == "converged") == converged, res.messages
        assert fig["log_ci"][0] < log_p < fig["log_ci"][1]


def test_under_a_time_budget_the_check_may_stop_early_and_says_so(monkeypatch):
    """Only a budget the user set (``max_time_s``) lets the clock stop the check: on a clock
    where every reading is 30 s after the last, its first batch of 50 points is its last."""
    prob, point = linear(1e-2)
    backend = answer(1e-2, point)
    backend.max_time_s = 1e6
    ticks = itertools.count()
    monkeypatch.setattr(time, "perf_counter", lambda: 30.0 * next(ticks))
    res = backend.analyze(prob, seed=0)
    fig = res.diagnostics["checks"]["sample"]
    assert fig["n"] == 50 and not fig["target_reached"]
    assert any(m.startswith("the check sample was cut to 50 points by its time limit of ")
               for m in res.messages), res.messages
