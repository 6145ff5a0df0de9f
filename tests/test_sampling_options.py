"""The options of the sampling, OpenTURNS and chaospy back-ends, checked when a back-end is
constructed (a bad option is a named error, never a quiet wrong answer), and importance sampling
in logarithms with its estimate clipped to [0, 1]."""

from __future__ import annotations

import contextlib
import io
import math

import numpy as np
import pytest
from scipy import special, stats

import robustrel
from robustrel import ModelError
from robustrel.cli import main
from robustrel.paper import spencer1994 as sp
from robustrel.plugin import get_registry
from robustrel.plugins.sampling import (
    beta_from_log,
    clipped_estimate,
    log_importance_estimate,
    log_importance_weights,
)

NAN = float("nan")
SAMPLERS = ("mcs", "is", "chaospy-pce", "openturns-form", "openturns-sorm", "openturns-mcs",
            "openturns-is", "openturns-subset")

OUT_OF_RANGE = [
    ("mcs", "max_samples", 0), ("mcs", "max_samples", -5), ("mcs", "batch_size", 0),
    ("mcs", "target_cov", 0.0), ("mcs", "target_cov", NAN), ("mcs", "confidence", 1.5),
    ("mcs", "confidence", 1.0), ("mcs", "confidence", 0.0), ("mcs", "max_time_s", -1.0),
    ("is", "window", -1), ("is", "defensive", -0.1), ("is", "defensive", 1.5),
    ("is", "confidence", 0.0), ("is", "max_samples", 0), ("is", "batch_size", -1),
    ("is", "target_cov", -0.1), ("is", "max_time_s", 0),
    ("chaospy-pce", "order", -1), ("chaospy-pce", "order", 0), ("chaospy-pce", "n_training", 0),
    ("chaospy-pce", "n_validation", 0), ("chaospy-pce", "n_surrogate_samples", 0),
    ("openturns-form", "max_iterations", -1), ("openturns-form", "max_iterations", 0),
    ("openturns-form", "gradient_step", 0.0), ("openturns-sorm", "hessian_step", -1e-3),
    ("openturns-sorm", "max_iterations", 0), ("openturns-mcs", "max_samples", 0),
    ("openturns-mcs", "block_size", 0), ("openturns-mcs", "target_cov", 0.0),
    ("openturns-mcs", "max_time_s", 0), ("openturns-is", "max_iterations", -1),
    ("openturns-is", "block_size", 0), ("openturns-is", "sample_check", -1),
    ("openturns-is", "gradient_step", NAN), ("openturns-subset", "conditional_probability", 1.0),
    ("openturns-subset", "conditional_probability", 0.0),
    ("openturns-subset", "max_outer_sampling", 0), ("openturns-subset", "block_size", 0),
    ("openturns-subset", "proposal_range", 0.0), ("openturns-subset", "target_cov", 0.0),
    ("openturns-subset", "max_time_s", -2.0),
]


def _needs(name: str) -> None:
    if name.startswith("openturns"):
        pytest.importorskip("openturns")
    if name.startswith("chaospy"):
        pytest.importorskip("chaospy")


def linear(beta: float = 3.0) -> robustrel.ReliabilityProblem:
    """g = beta - (a + b) / sqrt(2), a, b standard normal: p = Phi(-beta)."""
    space = robustrel.ParameterSpace({"a": robustrel.normal(0, 1), "b": robustrel.normal(0, 1)})
    return robustrel.ReliabilityProblem(
        space, robustrel.FunctionLimitState(lambda a, b: beta - (a + b) / np.sqrt(2), ["a", "b"]))


@pytest.mark.parametrize("name", SAMPLERS)
def test_defaults_are_accepted(name):
    _needs(name)
    backend = get_registry().create(name)
    assert get_registry().create(name, **backend.get_options()).get_options() == \
        backend.get_options()


@pytest.mark.parametrize("name, option, value", OUT_OF_RANGE,
                         ids=[f"{n}-{o}={v}" for n, o, v in OUT_OF_RANGE])
def test_an_out_of_range_option_is_refused_at_construction(name, option, value):
    _needs(name)
    with pytest.raises(ModelError) as info:
        get_registry().create(name, **{option: value})
    msg = str(info.value)
    assert f"{option}={value!r}" in msg and repr(name) in msg, msg


@pytest.mark.parametrize("name, option, value, fragment", [
    ("is", "defensive", 1.0, "[0, 1)"),
    ("openturns-form", "solver", "Newton", "AbdoRackwitz"),
    ("openturns-is", "solver", "Magic", "AbdoRackwitz"),
    ("openturns-sorm", "formula", "laplace", "hohenbichler"),
    ("openturns-form", "tolerances", {"absolute": 0.0}, "tolerances['absolute']"),
    ("openturns-sorm", "tolerances", {"bogus": 1e-6}, "'bogus'"),
    ("openturns-form", "tolerances", [1e-6], "mapping"),
    ("chaospy-pce", "scheme", "galerkin", "regression"),
])
def test_a_bad_choice_is_refused_at_construction(name, option, value, fragment):
    _needs(name)
    with pytest.raises(ModelError, match=option) as info:
        get_registry().create(name, **{option: value})
    assert fragment in str(info.value)


@pytest.mark.parametrize("name, option, value", [
    ("mcs", "max_samples", -5), ("is", "window", -1.0), ("chaospy-pce", "order", 0),
    ("openturns-form", "solver", "Newton"), ("openturns-subset", "conditional_probability", 2.0),
])
def test_an_option_changed_after_construction_is_refused_when_analysing(name, option, value):
    _needs(name)
    backend = get_registry().create(name)
    setattr(backend, option, value)
    with pytest.raises(ModelError, match=option):
        backend.analyze(linear(), seed=0)


@pytest.mark.parametrize("option", ["mcs.max_samples=-5", "mcs.confidence=1.5", "is.window=-1"])
def test_the_cli_refuses_a_bad_option_before_computing(option):
    out, err = io.StringIO(), io.StringIO()
    backend = option.split(".")[0]
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["compare", "spencer1994-sdof", "--controller", "lqr", "--limit-state",
                     "stability", "--backends", backend, "--option", option])
    assert code == 2, (code, out.getvalue(), err.getvalue())
    assert option.split(".")[1].split("=")[0] in err.getvalue()
    assert out.getvalue() == ""


# ------------------------------------------------------------------ importance sampling in logs
@pytest.mark.parametrize("beta", [3.0, 30.0, 40.0, 60.0])
@pytest.mark.parametrize("seed", [0, 1])
def test_is_answers_below_the_float_range(beta, seed):
    r = robustrel.analyze(linear(beta), "is", seed=seed)
    exact = float(special.log_ndtr(-beta))
    cov = r.diagnostics["cov"]
    assert r.status == "converged", r.messages
    assert cov <= 0.1
    # the relative error of p is about its c.o.v.: so is the absolute error of log p
    assert abs(r.log_probability - exact) <= 4 * cov, (r.log_probability, exact, cov)
    assert abs(r.beta - beta) <= 4 * cov / beta, r.beta  # d log p / d beta ~ -beta
    assert abs(r.beta - beta) <= 1e-3 * beta or beta < 10
    lo, hi = r.diagnostics["log_ci"]
    assert lo <= r.log_probability <= hi <= 0.0
    if beta >= 40:  # p underflows; its log and its index do not
        assert r.failure_probability == 0.0 and math.isfinite(r.beta)


def test_is_log_estimator_matches_the_direct_sums():
    rng = np.random.default_rng(3)
    w = rng.lognormal(-5.0, 1.0, size=200)
    n = 1000
    log_p, cov = log_importance_estimate(float(special.logsumexp(np.log(w))),
                                         float(special.logsumexp(2 * np.log(w))), n)
    p = w.sum() / n
    var = (np.sum(w * w) / n - p * p) / n
    np.testing.assert_allclose(np.exp(log_p), p, rtol=1e-12)
    np.testing.assert_allclose(cov, np.sqrt(var) / p, rtol=1e-9)
    assert log_importance_estimate(-math.inf, -math.inf, n) == (-math.inf, math.inf)


def test_is_log_weights_match_the_densities_and_stay_finite_far_out():
    centres = np.array([[2.0, 1.0], [0.0, 0.0]])
    logw = np.log([0.9, 0.1])
    u = np.array([[1.0, 0.5], [-0.3, 2.0]])
    phi = stats.multivariate_normal(np.zeros(2)).pdf
    h = sum(np.exp(lw) * stats.multivariate_normal(c).pdf(u)
            for lw, c in zip(logw, centres, strict=True))
    np.testing.assert_allclose(np.exp(log_importance_weights(u, centres, logw)), phi(u) / h,
                               rtol=1e-12)
    far = np.array([[28.3, 28.3]])  # |u| = 40: phi(u) underflows, its log does not
    lw = log_importance_weights(far, np.array([[28.28, 28.28], [0.0, 0.0]]), logw)
    assert np.isfinite(lw).all() and lw[0] < -790
    assert log_importance_weights(np.empty((0, 2)), centres, logw).shape == (0,)


def test_an_estimate_above_one_is_clipped_with_its_interval():
    messages: list[str] = []
    p, log_p, ci, log_ci = clipped_estimate(math.log(1.01), 0.1, 0.95, messages)
    assert p == 1.0 and log_p == 0.0
    assert ci[1] == 1.0 and ci[0] == pytest.approx(1.01 * (1 - 1.959964 * 0.1), rel=1e-6)
    assert log_ci[1] == 0.0
    assert len(messages) == 1 and "1.01 exceeds 1" in messages[0]
    p, log_p, ci, log_ci = clipped_estimate(math.log(0.5), 0.01, 0.95, messages)
    assert p == pytest.approx(0.5) and ci[0] < 0.5 < ci[1] < 1 and len(messages) == 1
    assert clipped_estimate(-math.inf, math.inf, 0.95, []) == (0.0, -math.inf, (0.0, 0.0),
                                                               (-math.inf, -math.inf))
    p, log_p, ci, log_ci = clipped_estimate(-800.0, 0.1, 0.95, [])  # below the float range
    assert p == 0.0 and log_p == -800.0 and ci == (0.0, 0.0) and log_ci[0] < -800 < log_ci[1]


def test_beta_from_log_probability():
    assert beta_from_log(0.0, float(special.log_ndtr(-40.0))) == pytest.approx(40.0, rel=1e-12)
    assert beta_from_log(float(special.ndtr(-3.0)), float(special.log_ndtr(-3.0))) == \
        pytest.approx(3.0, rel=1e-12)
    assert beta_from_log(0.0, -math.inf) == math.inf
    assert beta_from_log(1.0, 0.0) == -math.inf


def _unstable_at_mean() -> robustrel.ReliabilityProblem:
    g = sp.reference()["sdof"]["table2_controllers"]["lqr"]
    loop = robustrel.ClosedLoop(
        robustrel.ShearBuilding(1),
        robustrel.StaticGain([g["k_x"], g["k_v"]], ("x", "v"), feedback="positive"),
        robustrel.Delay("tau"))
    return robustrel.ReliabilityProblem(sp.sdof_space(), robustrel.Stability(loop))


@pytest.mark.parametrize("seed", [2, 4])
def test_is_on_a_problem_failing_at_the_mean_stays_a_probability(seed):
    r = robustrel.analyze(_unstable_at_mean(), "is", seed=seed)
    assert 0.0 <= r.ci[0] <= r.failure_probability <= r.ci[1] <= 1.0
    assert r.failure_probability > 0.7  # it fails at the mean
    if any("exceeds 1" in m and "clipped to [0, 1]" in m for m in r.messages):  # (clipped_estimate)
        assert r.failure_probability == 1.0 and r.beta == -math.inf and r.ci[1] == 1.0


def test_openturns_estimates_are_clipped_to_one():
    pytest.importorskip("openturns")
    from robustrel.plugins.openturns.translation import _estimate

    class Result:
        def getProbabilityEstimate(self):  # noqa: N802 - OpenTURNS' name
            return 1.02

        def getCoefficientOfVariation(self):  # noqa: N802
            return 0.1

    messages: list[str] = []
    p, ci, cov = _estimate(Result(), messages)
    assert p == 1.0 and ci[1] == 1.0 and 0 < ci[0] < 1 and cov == 0.1
    assert messages and "1.02 exceeds 1" in messages[0]


@pytest.mark.parametrize("name", ["openturns-is", "openturns-subset", "openturns-mcs"])
def test_openturns_intervals_are_intervals_of_probabilities(name):
    _needs(name)
    r = robustrel.analyze(linear(2.0), name, seed=0)
    assert 0.0 <= r.ci[0] <= r.failure_probability <= r.ci[1] <= 1.0


def _linear_beta(beta: float) -> robustrel.ReliabilityProblem:
    space = robustrel.ParameterSpace({"x": robustrel.normal(0.0, 1.0),
                                      "y": robustrel.normal(0.0, 1.0)})
    return robustrel.ReliabilityProblem(
        space, robustrel.FunctionLimitState(lambda x, y: beta - x + 0.0 * y, ["x", "y"]))


def test_crude_monte_carlo_stops_early_when_its_budget_cannot_answer_and_says_what_it_bounds():
    exact = float(stats.norm.sf(5.0))  # 2.9e-7: a c.o.v. of 0.05 needs 1.4e9 samples
    r = robustrel.analyze(_linear_beta(5.0), "mcs", seed=0, max_samples=10**6,
                          batch_size=50_000)
    assert r.status == "not_converged" and r.diagnostics["n_samples"] == 50_000
    assert r.ci[0] <= exact <= r.ci[1]
    (msg,) = [m for m in r.messages if m.startswith("stopped early")]
    assert f"0 failures in 50000 samples: p <= {r.ci[1]:.3g} at 95% confidence" in msg
    assert "beyond max_samples=1000000" in msg
    whole = robustrel.analyze(_linear_beta(5.0), "mcs", seed=0, max_samples=200_000,
                              batch_size=50_000, stop_early=False)
    assert whole.diagnostics["n_samples"] == 200_000  # the whole budget, as asked


def test_crude_monte_carlo_goes_on_while_its_budget_can_reach_the_target():
    exact = float(stats.norm.sf(2.5))  # 6.2e-3: 64,000 samples for a c.o.v. of 0.05
    r = robustrel.analyze(_linear_beta(2.5), "mcs", seed=0, max_samples=10**6,
                          batch_size=10_000)
    assert r.status == "converged" and not any("stopped early" in m for m in r.messages)
    n = r.diagnostics["n_samples"]
    assert 50_000 <= n <= 90_000
    assert abs(r.failure_probability - exact) <= 4 * math.sqrt(exact * (1 - exact) / n)
