"""The OpenTURNS back-ends against exact answers, robustrel's own FORM and the paper's SDOF case."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats

import robustrel
import robustrel.plugin
from robustrel.errors import CapabilityError, ModelError

ot = pytest.importorskip("openturns")

from robustrel.examples import spencer1994 as sp  # noqa: E402
from robustrel.plugins.openturns_backend import joint_distribution  # noqa: E402

BETA_LINEAR = 5.0 / np.sqrt(3.25)
SAMPLERS = ("openturns-is", "openturns-subset", "openturns-mcs")
ALL = ("openturns-form", "openturns-sorm", *SAMPLERS)


def linear_problem(shift: float = 0.0, counter: list[int] | None = None):
    """g = r + d - s with r ~ N(10, 1.5), s ~ N(5, 1) and d = shift fixed between them."""

    def g(r, d, s):
        if counter is not None:
            counter.append(len(r))
        return r + d - s

    space = robustrel.ParameterSpace({"r": robustrel.normal(10.0, 1.5),
                                      "d": robustrel.deterministic(shift),
                                      "s": robustrel.normal(5.0, 1.0)})
    return robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(g, ["r", "d", "s"]))


def _no_openturns(value) -> bool:
    if isinstance(value, dict):
        return all(_no_openturns(v) for v in value.values())
    if isinstance(value, list):
        return all(_no_openturns(v) for v in value)
    return not type(value).__module__.startswith("openturns")


def test_registered_under_the_openturns_plugin():
    info = {i.name: i for i in robustrel.plugin.get_registry().info()}
    for name in ALL:
        assert info[name].plugin == "openturns"
    assert info["openturns-sorm"].cls.method == "SORM"


@pytest.mark.parametrize("solver", ["AbdoRackwitz", "SQP", "Cobyla"])
def test_form_linear_gaussian_exact(solver):
    res = robustrel.analyze(linear_problem(), "openturns-form", solver=solver)
    assert res.status == "converged", res.messages
    assert res.beta == pytest.approx(BETA_LINEAR, abs=1e-4)
    dp = res.design_points[0]
    assert dp.x[1] == 0.0  # the deterministic parameter sits at its position
    assert np.allclose(dp.u, dp.beta * dp.alpha, atol=1e-6)
    assert dp.importance["r"] == pytest.approx(1.5 ** 2 / 3.25, abs=1e-4)
    assert sum(dp.details["openturns_importance_factors"].values()) == pytest.approx(1.0)


def test_sorm_linear_all_formulas_are_form():
    res = robustrel.analyze(linear_problem(), "openturns-sorm")
    assert res.status == "converged", res.messages
    assert res.beta == pytest.approx(BETA_LINEAR, abs=1e-4)
    assert set(res.approximations) == {"form", "hohenbichler", "breitung", "tvedt"}
    for p in res.approximations.values():
        assert p == pytest.approx(stats.norm.sf(BETA_LINEAR), rel=1e-3)


def test_sorm_formula_openturns_cannot_evaluate_is_none_with_a_message():
    # g = 3 - b - 0.16 a^2: kappa = -0.32 lies between -1/beta and -1/psi(beta)
    space = robustrel.ParameterSpace({"a": robustrel.normal(0, 1), "b": robustrel.normal(0, 1)})
    problem = robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(
        lambda a, b: 3.0 - b - 0.16 * a ** 2, ["a", "b"]))
    res = robustrel.analyze(problem, "openturns-sorm")
    assert res.approximations["hohenbichler"] is None and res.approximations["tvedt"] is None
    assert res.approximations["breitung"] == pytest.approx(stats.norm.sf(3) / np.sqrt(1 - 0.96),
                                                           rel=1e-3)
    assert res.status == "partial"
    assert res.failure_probability == pytest.approx(stats.norm.sf(3), rel=1e-6)
    assert any("hohenbichler" in m for m in res.messages)
    res = robustrel.analyze(problem, "openturns-sorm", formula="breitung")
    assert res.status == "converged"
    assert res.failure_probability == res.approximations["breitung"]


@pytest.mark.parametrize("method", SAMPLERS)
def test_sampling_agrees_with_exact_and_is_reproducible(method):
    exact = stats.norm.sf(3.5 / np.sqrt(3.25))  # ~ 2.6e-2
    problem = linear_problem(shift=-1.5)
    res = robustrel.analyze(problem, method, seed=7)
    lo, hi = res.ci
    se = (hi - lo) / (2 * stats.norm.ppf(0.975))
    assert abs(res.failure_probability - exact) <= 3 * se, (res.failure_probability, res.ci)
    assert res.status == "converged", res.messages
    assert res.diagnostics["coefficient_of_variation"] > 0
    again = robustrel.analyze(problem, method, seed=7)
    assert again.failure_probability == res.failure_probability
    assert again.n_evaluations == res.n_evaluations
    other = robustrel.analyze(problem, method, seed=8)
    assert other.failure_probability != res.failure_probability


def test_mcs_empirical_cdf_and_out_of_budget():
    res = robustrel.analyze(linear_problem(shift=-1.5), "openturns-mcs", seed=1)
    g, prob = res.cdf["g"], res.cdf["probability"]
    assert 2 <= len(g) <= 2000 and len(g) == len(prob)
    assert np.all(np.diff(g) >= 0) and np.all(np.diff(prob) > 0) and prob[-1] == 1.0
    assert np.interp(0.0, g, prob) == pytest.approx(res.failure_probability, abs=0.01)
    short = robustrel.analyze(linear_problem(), "openturns-mcs", seed=1, max_samples=2000)
    assert short.status == "not_converged"
    assert any("out of budget" in m for m in short.messages)
    assert short.n_evaluations == 2000


def test_lognormal_correlated_form_matches_robustrel_form():
    space = robustrel.ParameterSpace(
        {"r": robustrel.lognormal(10.0, 1.5), "s": robustrel.normal(5.0, 1.0),
         "t": robustrel.uniform(0.0, 2.0)},
        correlation=[[1.0, 0.4, 0.0], [0.4, 1.0, -0.2], [0.0, -0.2, 1.0]])
    problem = robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(
        lambda r, s, t: r - s - t, ["r", "s", "t"]))
    ours = robustrel.analyze(problem, "form")
    theirs = robustrel.analyze(problem, "openturns-form")
    assert theirs.status == "converged", theirs.messages
    assert theirs.beta == pytest.approx(ours.beta, abs=1e-3)
    dp = theirs.design_points[0]
    assert np.allclose(dp.u, dp.details["openturns_standard_point"], atol=1e-6)


def test_marginals_translate_exactly():
    space = robustrel.ParameterSpace({
        "a": robustrel.lognormal(3.0, 0.6), "b": robustrel.uniform(-1.0, 4.0),
        "c": robustrel.truncated_normal(1.0, 0.5, 0.2, 3.0),
        "e": robustrel.truncated_normal(1.0, 0.5, high=2.0)})
    joint = joint_distribution(space)
    for i, p in enumerate(space.parameters):
        x = p.distribution.ppf(np.linspace(0.01, 0.99, 9))
        cdf = np.array(joint.getMarginal(i).computeCDF(x[:, None])).ravel()
        assert np.allclose(cdf, np.linspace(0.01, 0.99, 9), atol=1e-12), p.name
        assert joint.getMarginal(i).getStandardDeviation()[0] == pytest.approx(p.std)


def test_unsupported_marginal_and_bad_options_are_refused():
    space = robustrel.ParameterSpace({"r": robustrel.marginal("gumbel_r", 10, 2),
                                      "s": robustrel.normal(5, 1)})
    problem = robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(
        lambda r, s: r - s, ["r", "s"]))
    with pytest.raises(CapabilityError, match="'r'"):
        robustrel.analyze(problem, "openturns-form")
    with pytest.raises(ModelError, match="solver"):
        robustrel.analyze(linear_problem(), "openturns-form", solver="Newton")
    with pytest.raises(ModelError, match="formula"):
        robustrel.analyze(linear_problem(), "openturns-sorm", formula="laplace")


@pytest.mark.parametrize("method", ALL)
def test_evaluations_counted_and_result_is_plain_json(method):
    calls: list[int] = []
    res = robustrel.analyze(linear_problem(shift=-1.5, counter=calls), method, seed=3)
    assert res.n_evaluations > 0
    assert res.n_evaluations == sum(calls)
    d = res.to_dict()
    assert _no_openturns(d)
    json.dumps(d)
    assert robustrel.ReliabilityResult.from_json(res.to_json()).beta == pytest.approx(res.beta)


def test_starting_point_and_tolerances_are_used():
    res = robustrel.analyze(linear_problem(), "openturns-form", starting_point={"s": 7.0},
                            tolerances={"constraint": 1e-10})
    assert res.beta == pytest.approx(BETA_LINEAR, abs=1e-6)
    assert res.options["starting_point"] == {"s": 7.0}


def test_unfinished_search_is_not_converged_and_says_why():
    problem = sp.sdof_problem("phase", "rms_displacement")
    res = robustrel.analyze(problem, "openturns-form", max_iterations=1)
    assert res.status == "not_converged"
    assert any("budget of 1 iterations" in m for m in res.messages)
    assert any("off the limit state" in m for m in res.messages)
    assert not res.design_points[0].converged
    assert ot.ResourceMap.GetAsScalar("Analytical-LimitStateToleranceFactor") == 1.1
    # Cobyla stops at OpenTURNS' absolute constraint tolerance: the status follows the residual
    res = robustrel.analyze(problem, "openturns-form", solver="Cobyla")
    assert (res.status == "not_converged") == (res.design_points[0].residual > 1e-3)


def test_limit_state_errors_keep_their_type():
    space = robustrel.ParameterSpace({"r": robustrel.normal(10, 1.5), "s": robustrel.normal(5, 1)})
    problem = robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(
        lambda r, s: np.where(r < 8, np.nan, r - s), ["r", "s"]))
    with pytest.raises(ModelError, match="NaN"):
        robustrel.analyze(problem, "openturns-form")


def test_sdof_phase_stability_sorm_reproduces_the_paper():
    res = robustrel.analyze(sp.sdof_problem("phase", "stability"), "openturns-sorm")
    assert res.status == "converged", res.messages
    assert res.beta == pytest.approx(3.832, rel=0.03)
    assert res.importance["m"] > 0.6 and res.importance["tau"] > 0.25


def test_sdof_kalman_stability_form_from_the_mean_finds_the_far_design_point():
    """Known peer failure: one search of the system limit state, started at the mean, follows
    the least stable mode there (a 0.2 Hz real mode, k only) to beta ~ 13, not the structural
    mode's 4.82 that robustrel's per-component FORM finds.  The point is flagged non-physical."""
    res = robustrel.analyze(sp.sdof_problem("kalman", "stability"), "openturns-form")
    dp = res.design_points[0]
    assert res.beta > 10
    assert dp.importance["k"] > 0.99
    assert not dp.physical
    assert any("physical domain" in m for m in res.messages)
