"""The OpenTURNS back-ends against exact answers, robustrel's own FORM and the paper's SDOF case."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats

import robustrel
import robustrel.plugin
from robustrel.control import design
from robustrel.errors import AnalysisError, CapabilityError, ModelError

ot = pytest.importorskip("openturns")

from robustrel.paper import spencer1994 as sp  # noqa: E402
from robustrel.plugins.openturns.backends import joint_distribution  # noqa: E402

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
    # Breitung's 6.7e-3 is twice the exact 3.23e-3 here: with the other two formulas undefined
    # it cannot be checked against them, and is not converged
    res = robustrel.analyze(problem, "openturns-sorm", formula="breitung")
    assert res.failure_probability == res.approximations["breitung"]
    assert res.design_points[0].converged
    assert res.status == "not_converged"
    assert any("breitung formula cannot be checked against the others" in m
               for m in res.messages), res.messages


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
    # the sample budget, plus what the core's checks of the answer evaluated
    assert short.n_evaluations - short.diagnostics["checks"]["evaluations"] == 2000


def test_lognormal_correlated_form_matches_robustrel_form():
    space = robustrel.ParameterSpace(
        {"r": robustrel.lognormal(10.0, 1.5), "s": robustrel.normal(5.0, 1.0),
         "t": robustrel.uniform(0.0, 2.0)},
        correlation=[[1.0, 0.4, 0.0], [0.4, 1.0, -0.2], [0.0, -0.2, 1.0]])
    problem = robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(
        lambda r, s, t: r - s - t, ["r", "s", "t"]))
    ours = robustrel.analyze(problem, "form")
    theirs = robustrel.analyze(problem, "openturns-form")
    assert theirs.beta == pytest.approx(ours.beta, abs=1e-3)
    # both are first-order answers some 50 % above the truth (the lognormal and uniform
    # marginals bend the surface in u-space): FORM says so, and the checks treat both alike
    assert theirs.status == ours.status
    assert any("use SORM" in m for m in ours.messages), ours.messages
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
    with pytest.raises(ModelError, match=r"tolerances\['absolute'\] must be a number > 0"):
        robustrel.analyze(linear_problem(), "openturns-form", tolerances={"absolute": "tiny"})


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


@pytest.mark.parametrize("solver, budget", [("AbdoRackwitz", 1), ("SQP", 2)])
def test_unfinished_search_is_not_converged_and_says_why(solver, budget):
    """A search stopped by its iteration budget is not converged and robustrel says, in its own
    words, that the budget ran out: it reads the result's iteration count, so the verdict does
    not depend on what status or message an OpenTURNS version gives an exhausted budget.  (The
    RMS limit state is a series system of the RMS target and its nested instability modes.)"""
    problem = sp.sdof_problem("phase", "rms_control")
    check = ot.ResourceMap.GetAsScalar("Analytical-LimitStateToleranceFactor")
    res = robustrel.analyze(problem, "openturns-form", solver=solver, max_iterations=budget)
    assert res.status == "not_converged"
    (dp,) = [d for d in res.design_points if d.component == 0]  # the RMS target's
    assert dp.details["iterations"] >= budget
    assert any(m.startswith(f"component 0 ({dp.label}): OpenTURNS {solver} ran out of its "
                            f"budget of {budget} iterations (max_iterations)")
               for m in res.messages), res.messages
    assert any(m.startswith(f"component 0 ({dp.label}): design point is off the limit state")
               for m in res.messages)
    assert not dp.converged
    # with the default budget the same searches end, converged, without that message
    done = robustrel.analyze(problem, "openturns-form", solver=solver)
    assert done.status == "converged", done.messages
    assert all(d.details["iterations"] < done.options["max_iterations"]
               for d in done.design_points)
    assert not any("ran out of its budget" in m for m in done.messages)
    # the limit-state check robustrel switches off during the search is restored after it
    assert ot.ResourceMap.GetAsScalar("Analytical-LimitStateToleranceFactor") == check


def test_cobyla_status_follows_the_residual():
    """Cobyla stops at OpenTURNS' absolute constraint tolerance: a design point is converged
    only where its relative residual is within 1e-3, and the answer only where every point
    that matters is."""
    problem = sp.sdof_problem("phase", "rms_control")
    res = robustrel.analyze(problem, "openturns-form", solver="Cobyla")
    for dp in res.design_points:
        assert not (dp.converged and dp.residual > 1e-3)
    near = [dp for dp in res.design_points if dp.beta <= res.design_points[0].beta + 3]
    assert (res.status == "converged") == all(dp.converged for dp in near), res.messages


def test_limit_state_errors_keep_their_type():
    space = robustrel.ParameterSpace({"r": robustrel.normal(10, 1.5), "s": robustrel.normal(5, 1)})
    problem = robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(
        lambda r, s: np.where(r < 8, np.nan, r - s), ["r", "s"]))
    with pytest.raises(ModelError, match="NaN"):
        robustrel.analyze(problem, "openturns-form")


def test_sdof_phase_stability_sorm_reproduces_the_paper():
    res = robustrel.analyze(sp.sdof_problem("phase", "stability"), "openturns-sorm")
    assert res.status == "converged", res.messages
    paper = sp.reference()["sdof"]["table4_stability"]["phase"]  # importance: 67 % m, 32 % tau
    assert res.beta == pytest.approx(paper["beta"], rel=0.03)
    assert res.importance["m"] > 0.6 and res.importance["tau"] > 0.25


def test_sdof_kalman_stability_form_per_mode_finds_the_design_point_and_names_lost_searches():
    """One search per mode, each from the mean: the mode that fails first gives robustrel's
    design point (beta = 4.82).  The search of the least stable mode at the mean (a 0.2 Hz real
    mode, k only) runs toward k <= 0, where the limit state is not evaluated (g = 0) and its
    gradient is zero: OpenTURNS stops there, at |u| = 13.9.  That mode is named with the likely
    cause; having stopped outside the physical domain far beyond the design point, it does not
    hold up the status."""
    problem = sp.sdof_problem("kalman", "stability")
    res = robustrel.analyze(problem, "openturns-form")
    ours = robustrel.analyze(problem, "form", sample_check=0)
    assert res.beta == pytest.approx(ours.beta, abs=2e-3)
    nearest = res.design_points[0]
    assert nearest.physical and nearest.converged
    assert nearest.component == ours.design_points[0].component
    lost = [m for m in res.messages if " its search failed, and the answer leaves it out: "
            "openturns-form: OpenTURNS FORM with the AbdoRackwitz solver failed: " in m]
    assert lost and lost[0].startswith("component 0 (mode 1: ")
    assert "likely cause: the search stepped outside the physical domain (k: stiffness" in lost[0]
    assert all("(it stopped outside the physical domain at |u| = " in m for m in lost)
    assert res.status == "converged", res.messages


def test_a_search_that_fails_near_the_design_points_holds_up_the_status():
    """Component 1 is constant: its search from the mean has no gradient to follow, and the
    answer without it cannot say whether it fails."""
    space = robustrel.ParameterSpace({"a": robustrel.normal(0, 1), "b": robustrel.normal(0, 1)})
    problem = robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(
        lambda a, b: np.stack([3.0 - a, 1.0 + 0.0 * b], axis=-1), ["a", "b"],
        labels=["ramp", "flat"]))
    res = robustrel.analyze(problem, "openturns-form")
    assert res.beta == pytest.approx(3.0, abs=1e-6)
    assert res.status == "not_converged"
    assert any(m.startswith("component 1 (flat): its search failed, and the answer leaves it "
                            "out: openturns-form: OpenTURNS FORM with the AbdoRackwitz solver "
                            "failed: ") for m in res.messages), res.messages


# ---------------------------------------------------------------------- errors and honesty
def constant_problem(value: float):
    """g = value whatever r and s: the gradient is zero everywhere."""
    space = robustrel.ParameterSpace({"r": robustrel.normal(10, 1.5), "s": robustrel.normal(5, 1)})
    return robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(
        lambda r, s: value + 0.0 * r, ["r", "s"]))


@pytest.mark.parametrize("value", [1.0, -1.0])
@pytest.mark.parametrize("method, solver", [("openturns-form", "AbdoRackwitz"),
                                            ("openturns-form", "SQP"),
                                            ("openturns-sorm", "AbdoRackwitz"),
                                            ("openturns-is", "AbdoRackwitz")])
def test_zero_gradient_at_the_mean_is_an_analysis_error_naming_the_algorithm(value, method,
                                                                             solver):
    with pytest.raises(AnalysisError) as info:
        robustrel.analyze(constant_problem(value), method, solver=solver)
    assert type(info.value) is AnalysisError  # not OpenTURNS' raw RuntimeError
    msg = str(info.value)
    cause = info.value.__cause__
    assert isinstance(cause, RuntimeError) and not isinstance(cause, robustrel.RobustrelError)
    # OpenTURNS' own message, whatever its wording, is passed on whole (on one line)
    assert msg.startswith(f"{method}: OpenTURNS FORM with the {solver} solver failed: "
                          f"{' '.join(str(cause).split())}; ")
    assert ("likely cause: the gradient is zero at the mean (the limit state does not depend "
            "on the random parameters there" in msg)


@pytest.mark.parametrize("method", ["openturns-form", "openturns-sorm", "openturns-is"])
def test_every_component_search_failing_is_the_first_ones_analysis_error(method):
    space = robustrel.ParameterSpace({"r": robustrel.normal(10, 1.5), "s": robustrel.normal(5, 1)})
    problem = robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(
        lambda r, s: np.stack([1.0 + 0.0 * r, 2.0 + 0.0 * s], axis=-1), ["r", "s"],
        labels=["one", "two"]))
    with pytest.raises(AnalysisError, match=f"^{method}: OpenTURNS FORM with the AbdoRackwitz "
                       "solver failed: .*gradient is zero at the mean"):
        robustrel.analyze(problem, method)


def test_zero_gradient_at_a_starting_point_says_so():
    with pytest.raises(AnalysisError, match="gradient is zero at the starting point"):
        robustrel.analyze(constant_problem(1.0), "openturns-form", starting_point={"r": 12.0})


@pytest.mark.parametrize("method", ALL)
def test_a_model_error_raised_inside_the_limit_state_comes_out_as_it_was(method):
    def g(r, d, s):
        if np.any(r < 9.0):
            raise ModelError("this model refuses r < 9")
        return r + d - s

    space = robustrel.ParameterSpace({"r": robustrel.normal(10.0, 1.5),
                                      "d": robustrel.deterministic(0.0),
                                      "s": robustrel.normal(5.0, 1.0)})
    problem = robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(g, ["r", "d", "s"]))
    with pytest.raises(ModelError, match="refuses r < 9") as info:
        robustrel.analyze(problem, method, seed=0)
    assert type(info.value) is ModelError


def test_subset_sampling_of_a_constant_limit_state_stops_and_says_why():
    # OpenTURNS alone adds levels at g = 1 for ever
    res = robustrel.analyze(constant_problem(1.0), "openturns-subset", seed=0)
    assert res.status == "not_converged"
    assert res.failure_probability == 0.0
    assert any(m.startswith("subset sampling stalled: the level threshold stayed at g = 1 for 3 "
                            "levels") for m in res.messages), res.messages
    assert res.diagnostics["levels"] == 3


def two_component_problem():
    """Two labelled components, r - s and 2 + r - s (the first always the smaller)."""
    space = robustrel.ParameterSpace({"r": robustrel.normal(10.0, 1.5),
                                      "s": robustrel.normal(5.0, 1.0)})
    ls = robustrel.FunctionLimitState(lambda r, s: np.stack([r - s, 2.0 + r - s], axis=-1),
                                      ["r", "s"], labels=["first", "second"])
    return robustrel.ReliabilityProblem(space, ls)


@pytest.mark.parametrize("method", ALL)
def test_several_components_the_scalar_min_is_said_where_it_is_answered(method):
    res = robustrel.analyze(two_component_problem(), method, seed=2)
    said = [m for m in res.messages if m.startswith(
        "answered the series system's scalar value min_j g_j over its 2 components; design "
        "points of the other components are not reported")]
    cls = robustrel.plugin.get_registry().get(method)
    assert len(said) == (0 if cls.capabilities.series_systems else 1), res.messages


def two_story_stability():
    """A two-story shear building under LQR state feedback (gamma = 1) through a Pade model of
    an 8.5 ms delay: the loop goes unstable beyond about 12 ms, p ~ 1e-3 (robustrel's SORM
    1.0e-3, OpenTURNS' subset sampling 1.0e-3).  Four modes, a series system."""
    table = {"m1": (5.6, 0.56), "m2": (5.6, 0.56), "c1": (2.6, 0.26), "c2": (6.3, 0.63),
             "k1": (5034.0, 503.4), "k2": (10965.0, 1096.5), "tau": (0.0085, 0.00085)}
    space = robustrel.ParameterSpace({
        **{n: robustrel.normal(m, sd) for n, (m, sd) in table.items()},
        "k_c": robustrel.deterministic(2124.0), "alpha": robustrel.deterministic(36.0)})
    building = robustrel.ShearBuilding(2)
    gains = design.lqr(building, dict(zip(space.names, space.means, strict=True)), gamma=1.0)
    loop = robustrel.ClosedLoop(building, gains, robustrel.Delay("tau"))
    return robustrel.ReliabilityProblem(space, robustrel.Stability(loop))


@pytest.fixture(scope="module")
def two_story():
    return two_story_stability()


def test_a_far_design_point_outside_the_physical_domain_is_flagged_and_left_out(two_story):
    """One search per mode: from the mean, AbdoRackwitz runs mode 1 to k2 = -949 (beta = 11.2,
    p = 2.5e-29), where g = 0 by robustrel's domain rule; that point is flagged as not physical
    and not converged, but it lies far beyond the design point of mode 2 (beta = 3.13, the one
    robustrel's FORM finds), so the answer, from mode 2, is converged."""
    res = robustrel.analyze(two_story, "openturns-form")
    ours = robustrel.analyze(two_story, "form", sample_check=0)
    assert res.beta == pytest.approx(ours.beta, abs=2e-3)
    far = [dp for dp in res.design_points if not dp.physical]
    assert far and all(not dp.converged and dp.beta > res.beta + 3 for dp in far)
    assert any(" design point lies outside the physical domain: k2: stiffness" in m
               for m in res.messages), res.messages
    assert res.status == "converged", res.messages


def nonphysical_pull():
    """g = m + 0.5 + 0.1 y, m ~ N(1, 0.5) > 0: the failure domain lies outside the physical
    domain, and AbdoRackwitz stopped after two iterations stands at m = -0.037 (g = 0 by
    robustrel's domain rule), the nearest and only design point."""
    space = robustrel.ParameterSpace({"m": robustrel.normal(1.0, 0.5),
                                      "y": robustrel.normal(0.0, 1.0)})
    return robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(
        lambda m, y: m + 0.5 + 0.1 * y, ["m", "y"], domains={"m": robustrel.positive("mass")}))


def test_sorm_at_a_design_point_outside_the_domain_does_not_end_the_process():
    # ot.SORM computed the curvatures there: a zero gradient, a NaN Hessian, and LAPACK's
    # DGEBAL ended the whole Python process with exit code 0
    res = robustrel.analyze(nonphysical_pull(), "openturns-sorm", max_iterations=2)
    assert not res.design_points[0].physical
    assert res.status == "not_converged"
    assert res.approximations["hohenbichler"] is None and res.approximations["breitung"] is None
    assert "no curvatures at a design point outside the physical domain" in res.messages
    assert res.diagnostics["curvatures"] == []


def test_importance_sampling_around_a_wrong_centre_is_not_converged():
    res = robustrel.analyze(nonphysical_pull(), "openturns-is", seed=0, max_iterations=2)
    assert res.status == "not_converged"
    assert any(m.startswith("the sampling centre is not a converged, physical design point")
               for m in res.messages), res.messages


def test_importance_sampling_that_misses_a_failure_region_is_caught_by_the_check_sample():
    """g = 1.5 - |x - 0.01|: two failure regions, p = 0.134; FORM finds the one at x = -1.49,
    IS around it says 0.078 with a c.o.v. below 0.1; a crude sample of some hundred points
    sees twice as many failures."""
    space = robustrel.ParameterSpace({"x": robustrel.normal(0, 1), "y": robustrel.normal(0, 1)})
    problem = robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(
        lambda x, y: 1.5 - np.abs(x - 0.01) + 0.0 * y, ["x", "y"]))
    unchecked = robustrel.analyze(problem, "openturns-is", seed=0, sample_check=0)
    assert unchecked.status == "converged"  # what OpenTURNS alone would say
    assert unchecked.failure_probability < 0.6 * 2 * stats.norm.sf(1.5)
    res = robustrel.analyze(problem, "openturns-is", seed=0)
    assert res.failure_probability == unchecked.failure_probability
    assert res.status == "not_converged"
    assert any("check sample" in m for m in res.messages), res.messages  # the core's words
    assert res.diagnostics["checks"]["sample"]
    assert res.n_evaluations > unchecked.n_evaluations


def test_subset_sampling_is_converged_only_within_its_target_cov():
    space = robustrel.ParameterSpace({"x": robustrel.normal(0, 1), "y": robustrel.normal(0, 1)})
    problem = robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(
        lambda x, y: 3.7 - x + 0.0 * y, ["x", "y"]))  # p = 1.08e-4: five levels
    res = robustrel.analyze(problem, "openturns-subset", seed=0)
    assert res.diagnostics["coefficient_of_variation"] > 0.2
    assert res.status == "not_converged"
    assert any(m.startswith("coefficient of variation ") and "> target 0.2 after " in m
               for m in res.messages), res.messages
    more = robustrel.analyze(problem, "openturns-subset", seed=0, block_size=500)
    assert more.diagnostics["coefficient_of_variation"] <= 0.2
    assert more.status == "converged", more.messages
    assert more.failure_probability == pytest.approx(stats.norm.sf(3.7), rel=0.5)
