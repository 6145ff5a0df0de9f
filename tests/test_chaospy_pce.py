"""The chaospy polynomial chaos back-end: accuracy where a PCE works, honesty where it does not."""

from __future__ import annotations

import json
from math import comb

import numpy as np
import pytest
from scipy import stats

import robustrel
import robustrel.plugin
from robustrel import (
    FunctionLimitState,
    ParameterSpace,
    ReliabilityProblem,
    ReliabilityResult,
    lognormal,
    normal,
)
from robustrel.errors import AnalysisError, ModelError
from robustrel.paper.spencer1994 import sdof_problem

chaospy = pytest.importorskip("chaospy")

from robustrel.plugins.chaospy_pce import ChaospyPCE  # noqa: E402

P_LINEAR = float(stats.norm.cdf(-2.5 / np.sqrt(3.25)))  # 8.28e-2


def linear_problem(correlation: float | None = None,
                   calls: list[int] | None = None) -> ReliabilityProblem:
    """g = r - s - 2.5, r ~ N(10, 1.5), s ~ N(5, 1); ``calls`` records the points of each call."""

    def g(r: np.ndarray, s: np.ndarray) -> np.ndarray:
        if calls is not None:
            calls.append(len(r))
        return r - s - 2.5

    corr = None if correlation is None else [[1.0, correlation], [correlation, 1.0]]
    space = ParameterSpace({"r": normal(10, 1.5), "s": normal(5, 1)}, corr)
    return ReliabilityProblem(space, FunctionLimitState(g, ["r", "s"]))


@pytest.fixture(scope="module")
def linear_result() -> ReliabilityResult:
    return robustrel.analyze(linear_problem(), "chaospy-pce", seed=3, order=2)


# ---------------------------------------------------------------------- registration and options
def test_registered_with_declared_capabilities():
    assert "chaospy-pce" in robustrel.backends()
    cls = robustrel.plugin.get_registry().get("chaospy-pce")
    assert cls is ChaospyPCE and cls.method == "PCE"
    caps = cls.capabilities
    assert caps.cdf and caps.correlated_inputs and caps.series_systems
    assert not (caps.design_point or caps.importance_factors or caps.rare_events)


def test_options_are_stored_and_defaults():
    b = ChaospyPCE()
    assert b.get_options() == {"order": 3, "scheme": "regression", "n_training": None,
                               "n_validation": 1000, "n_surrogate_samples": 10**6}


@pytest.mark.parametrize("options, word", [
    ({"scheme": "galerkin"}, "galerkin"),
    ({"order": 0}, "order"),
    ({"order": 2, "n_training": 3}, "n_training"),
    ({"n_validation": 0}, "n_validation"),
    ({"n_surrogate_samples": 10.5}, "n_surrogate_samples"),
])
def test_bad_options_raise_model_error(options, word):
    with pytest.raises(ModelError, match=word):
        robustrel.analyze(linear_problem(), "chaospy-pce", seed=0, **options)


def test_non_finite_training_values_are_refused():
    ls = FunctionLimitState(lambda r, s: np.where(r > 11, np.inf, r - s), ["r", "s"])
    problem = ReliabilityProblem(linear_problem().space, ls)
    with pytest.raises(AnalysisError, match="not finite") as err:
        robustrel.analyze(problem, "chaospy-pce", seed=0, order=1)
    assert err.value.result is not None and err.value.result.status == "failed"


# ---------------------------------------------------------------------- accuracy
@pytest.mark.parametrize("scheme", ["regression", "quadrature"])
@pytest.mark.parametrize("order", [1, 2])
def test_linear_gaussian_is_reproduced(order, scheme):
    res = robustrel.analyze(linear_problem(), "chaospy-pce", seed=1, order=order, scheme=scheme)
    assert res.status == "converged", res.messages
    assert res.failure_probability == pytest.approx(P_LINEAR, rel=0.02)
    assert res.beta == pytest.approx(-stats.norm.ppf(res.failure_probability))
    assert res.diagnostics["validation"]["nrmse"] < 1e-8
    assert res.diagnostics["validation"]["misclassified"] == 0
    lo, hi = res.ci
    assert lo < res.failure_probability < hi and hi - lo < 0.01 * P_LINEAR * 4


def test_correlated_inputs_go_through_the_copula():
    res = robustrel.analyze(linear_problem(correlation=0.5), "chaospy-pce", seed=2, order=1)
    exact = stats.norm.cdf(-2.5 / np.sqrt(1.5**2 + 1 - 2 * 0.5 * 1.5))  # 2.94e-2
    assert res.status == "converged", res.messages
    assert res.failure_probability == pytest.approx(exact, rel=0.03)


def test_nonlinear_lognormal_against_monte_carlo():
    space = ParameterSpace({"a": lognormal(10, 2), "b": lognormal(2.5, 0.25)})
    problem = ReliabilityProblem(space, FunctionLimitState(lambda a, b: a - b**2, ["a", "b"]))
    _, x = space.sample(10**6, np.random.default_rng(2024))
    p_mc = float(np.mean(problem.system_g_x(x) <= 0))  # ~5.06e-2, standard error 0.4 %
    res = robustrel.analyze(problem, "chaospy-pce", seed=5, order=3)
    assert res.status == "converged", res.messages
    assert res.failure_probability == pytest.approx(p_mc, rel=0.03)
    assert res.diagnostics["validation"]["nrmse"] < 0.01
    assert res.diagnostics["training"]["loo_nrmse"] < 0.01


def test_sdof_lqr_rms_displacement():
    """Order 3 (35 terms, 70 training points) within 10 % of crude Monte Carlo of
    P(sigma_x > 0.018) under the LQR controller (1e5 samples: standard error 0.8 %)."""
    problem = sdof_problem("lqr", "rms_displacement")
    _, x = problem.space.sample(10**5, np.random.default_rng(1994))
    p_mc = float(np.mean(problem.system_g_x(x) <= 0))
    res = robustrel.analyze(problem, "chaospy-pce", seed=1, order=3)
    assert res.failure_probability == pytest.approx(p_mc, rel=0.10)
    assert res.status == "converged", res.messages
    # the instability region makes g singular (sigma_x -> inf): a large global error is flagged
    assert any("large validation error" in m for m in res.messages)
    checks = res.diagnostics["checks"]["evaluations"]  # the core's checks of the answer
    assert res.n_evaluations - checks == 2 * comb(4 + 3, 3) + 1000


def test_sdof_kalman_stability_is_not_trusted():
    """The surrogate's own validation distrusts it at p = 8e-7 (the core's check sample, which
    would draw its cap of points at such a p, is left out: it is not what this test holds)."""
    backend = robustrel.plugin.get_registry().create("chaospy-pce", order=2)
    backend.sample_check = 0
    res = backend.analyze(sdof_problem("kalman", "stability"), seed=0)
    assert res.status != "converged"
    assert any("cannot be trusted" in m for m in res.messages), res.messages
    assert res.diagnostics["validation"]["true_failures"] < 10
    # no interval that would claim a precision the untrusted surrogate does not have
    assert res.ci is None and len(res.diagnostics["surrogate_sampling_ci"]) == 2


def test_misclassification_comparable_to_p_is_flagged():
    """A linear surrogate of a strongly curved limit state misclassifies many points."""
    space = ParameterSpace({"a": normal(0, 1), "b": normal(0, 1)})
    ls = FunctionLimitState(lambda a, b: 2.0 - a**2 - b**2 + 0.1 * a, ["a", "b"])
    res = robustrel.analyze(ReliabilityProblem(space, ls), "chaospy-pce", seed=0, order=1,
                            n_surrogate_samples=10**5)
    assert res.status == "not_converged"
    assert any("cannot be trusted" in m or "bounds the surrogate" in m for m in res.messages)


# ---------------------------------------------------------------------- bookkeeping
def test_same_seed_same_answer(linear_result):
    again = robustrel.analyze(linear_problem(), "chaospy-pce", seed=3, order=2)
    assert again.failure_probability == linear_result.failure_probability
    assert again.diagnostics == linear_result.diagnostics
    other = robustrel.analyze(linear_problem(), "chaospy-pce", seed=4, order=2)
    assert other.failure_probability != linear_result.failure_probability


@pytest.mark.parametrize("scheme, n_train", [("regression", 2 * comb(2 + 2, 2)),
                                             ("quadrature", 3**2)])
def test_evaluation_count_is_training_plus_validation(scheme, n_train):
    calls: list[int] = []
    res = robustrel.analyze(linear_problem(calls=calls), "chaospy-pce", seed=0, order=2,
                            scheme=scheme, n_validation=500, n_surrogate_samples=10**4)
    # the back-end calls the true limit state exactly twice; the core's checks come after
    checks = res.diagnostics["checks"]["evaluations"]
    assert calls[:2] == [n_train, 500] and sum(calls[2:]) == checks
    assert res.n_evaluations == sum(calls) == n_train + 500 + checks
    assert res.diagnostics["n_training"] == n_train
    assert res.diagnostics["training"]["points"] == n_train
    if scheme == "quadrature":
        assert any(f"3^2 = {n_train} limit-state evaluations" in m for m in res.messages)


def test_reported_count_is_training_plus_validation():
    res = ChaospyPCE(order=1, n_surrogate_samples=1000).analyze(linear_problem(), seed=0)
    checks = res.diagnostics["checks"]["evaluations"]
    assert res.n_evaluations - checks == res.diagnostics["n_training"] + 1000 == 2 * 3 + 1000


def test_json_round_trip(linear_result):
    text = linear_result.to_json()
    data = json.loads(text)
    assert data["backend"] == "chaospy-pce" and data["method"] == "PCE"
    back = ReliabilityResult.from_json(text)
    assert back.failure_probability == linear_result.failure_probability
    assert back.options["order"] == 2


def test_cdf_is_monotone_and_matches_p(linear_result):
    g, prob = linear_result.cdf["g"], linear_result.cdf["probability"]
    assert len(g) == len(prob) <= 2000
    assert np.all(np.diff(g) > 0) and np.all(np.diff(prob) >= 0)
    assert prob.min() >= 0 and prob.max() <= 1
    assert np.interp(0.0, g, prob) == pytest.approx(linear_result.failure_probability, rel=0.01)
    # G = r - s - 2.5 is N(2.5, 3.25): compare the distribution function at its quartiles
    for z in (-0.674, 0.0, 0.674):
        v = 2.5 + z * np.sqrt(3.25)
        assert np.interp(v, g, prob) == pytest.approx(stats.norm.cdf(z), abs=3e-3)


def test_sobol_indices(linear_result):
    sobol = linear_result.diagnostics["sobol_first_order"]
    assert set(sobol) == {"r", "s"}
    assert sum(sobol.values()) <= 1 + 1e-9
    assert sobol["r"] == pytest.approx(1.5**2 / 3.25, abs=1e-6)
    assert sobol["s"] == pytest.approx(1 / 3.25, abs=1e-6)
    assert dict(linear_result.importance) == {}  # Sobol indices are not importance factors


def test_sobol_indices_of_a_quadratic_are_exact():
    """g = u1 + u2^2 in standard normals: var(u1) = 1 and var(u2^2) = 2, so the first-order
    indices are 1/3 and 2/3, which a degree-2 expansion reproduces exactly."""
    space = ParameterSpace({"u1": normal(0.0, 1.0), "u2": normal(0.0, 1.0)})
    problem = ReliabilityProblem(space, FunctionLimitState(lambda u1, u2: 4.0 - u1 - u2**2,
                                                           ["u1", "u2"]))
    res = robustrel.analyze(problem, "chaospy-pce", seed=0, order=2, n_surrogate_samples=1000)
    sobol = res.diagnostics["sobol_first_order"]
    assert sobol["u1"] == pytest.approx(1.0 / 3.0, abs=1e-8)
    assert sobol["u2"] == pytest.approx(2.0 / 3.0, abs=1e-8)


def test_ci_message_and_no_design_points(linear_result):
    assert any("surrogate sampling error only" in m for m in linear_result.messages)
    assert linear_result.design_points == ()


# ---------------------------------------------------------------------- errors from inside chaospy
def test_an_order_chaospy_cannot_build_is_an_analysis_error_naming_the_step():
    # numpoly (chaospy's polynomials) fails on a Hermite expansion of order 70 with a raw
    # UnicodeDecodeError from its C code
    space = ParameterSpace({"r": normal(10.0, 1.5)})
    problem = ReliabilityProblem(space, FunctionLimitState(lambda r: r - 8.0, ["r"]))
    with pytest.raises(AnalysisError) as info:
        robustrel.analyze(problem, "chaospy-pce", seed=0, order=70)
    assert type(info.value) is AnalysisError
    msg = str(info.value)
    assert msg.startswith("chaospy-pce: chaospy's generate_expansion (the order-70 Hermite "
                          "expansion in 1 dimension) failed: UnicodeDecodeError: ")
    assert "likely cause: the order is too high for numpoly" in msg
    assert isinstance(info.value.__cause__, UnicodeDecodeError)


def test_a_failed_least_squares_fit_is_an_analysis_error_naming_the_step(monkeypatch):
    # the fault is injected: numpy's least squares raises when its SVD does not converge
    def fails(*args, **kwargs):
        raise np.linalg.LinAlgError("SVD did not converge in Linear Least Squares")

    monkeypatch.setattr(chaospy, "fit_regression", fails)
    with pytest.raises(AnalysisError) as info:
        robustrel.analyze(linear_problem(), "chaospy-pce", seed=0, order=2)
    msg = str(info.value)
    assert msg.startswith("chaospy-pce: chaospy's fit_regression (least squares of 6 terms on "
                          "12 points) failed: LinAlgError: SVD did not converge")
    assert "likely cause: the least-squares or quadrature system is singular" in msg
    assert isinstance(info.value.__cause__, np.linalg.LinAlgError)


@pytest.mark.parametrize("scheme", ["regression", "quadrature"])
def test_a_model_error_raised_inside_the_limit_state_comes_out_as_it_was(scheme):
    def g(r, s):
        if np.any(r > 12.0):
            raise ModelError("this model refuses r > 12")
        return r - s

    problem = ReliabilityProblem(ParameterSpace({"r": normal(10, 1.5), "s": normal(5, 1)}),
                                 FunctionLimitState(g, ["r", "s"]))
    with pytest.raises(ModelError, match="refuses r > 12") as info:
        robustrel.analyze(problem, "chaospy-pce", seed=0, order=2, scheme=scheme)
    assert type(info.value) is ModelError
