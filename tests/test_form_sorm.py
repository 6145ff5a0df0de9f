"""FORM and SORM against exact answers; series systems against closed forms and Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from robustrel import (
    FunctionLimitState,
    LimitState,
    ParameterSpace,
    ReliabilityProblem,
    analyze,
    lognormal,
    normal,
)
from robustrel.plugin import series_system

pytestmark = pytest.mark.filterwarnings("ignore:The balance properties of Sobol:UserWarning")


# ---------------------------------------------------------------------------------- FORM
def _rs_problem(correlation=None) -> ReliabilityProblem:
    space = ParameterSpace({"r": normal(10.0, 1.5), "s": normal(5.0, 1.0)}, correlation)
    return ReliabilityProblem(space, FunctionLimitState(lambda r, s: r - s, ["r", "s"]))


def test_form_exact_on_linear_gaussian_limit_state():
    res = analyze(_rs_problem(), method="form")
    beta = 5.0 / np.sqrt(1.5 ** 2 + 1.0)
    assert res.status == "converged" and res.ok
    assert res.method == "FORM" and res.backend == "form"
    assert res.beta == pytest.approx(beta, rel=1e-6)
    assert res.failure_probability == pytest.approx(stats.norm.cdf(-beta), rel=1e-6)
    assert res.importance["r"] == pytest.approx(1.5 ** 2 / 3.25, rel=1e-6)
    assert res.importance["s"] == pytest.approx(1.0 / 3.25, rel=1e-6)
    (dp,) = res.design_points
    assert dp.beta == pytest.approx(beta, rel=1e-6)
    np.testing.assert_allclose(dp.u, dp.beta * dp.alpha, rtol=1e-6)
    np.testing.assert_allclose(dp.alpha, [-1.5, 1.0] / np.sqrt(3.25), rtol=1e-6)
    # the most probable point: r* = s* = 10 - 2.25 * 5 / 3.25
    np.testing.assert_allclose(dp.x, [10.0 - 2.25 * 5.0 / 3.25] * 2, rtol=1e-6)
    assert dp.converged and dp.physical


def test_form_exact_on_correlated_gaussian_inputs():
    res = analyze(_rs_problem([[1.0, 0.5], [0.5, 1.0]]), method="form")
    beta = 5.0 / np.sqrt(1.5 ** 2 + 1.0 - 2 * 0.5 * 1.5 * 1.0)
    assert res.status == "converged"
    assert res.beta == pytest.approx(beta, rel=1e-6)


def test_form_exact_on_lognormal_ratio():
    # r - s <= 0  <=>  ln r - ln s <= 0, linear in u for lognormal r, s
    space = ParameterSpace({"r": lognormal(10.0, 2.0), "s": lognormal(5.0, 1.5)})
    res = analyze(ReliabilityProblem(space, FunctionLimitState(lambda r, s: r - s, ["r", "s"])),
                  method="form")
    zr2, zs2 = np.log1p(0.2 ** 2), np.log1p(0.3 ** 2)
    lam_r, lam_s = np.log(10.0) - 0.5 * zr2, np.log(5.0) - 0.5 * zs2
    beta = (lam_r - lam_s) / np.sqrt(zr2 + zs2)
    assert res.status == "converged"
    assert res.beta == pytest.approx(beta, rel=1e-6)
    assert res.importance["r"] == pytest.approx(zr2 / (zr2 + zs2), rel=1e-5)


# ---------------------------------------------------------------------------------- SORM
NAMES = ("u1", "u2", "u3", "u4")


def _paraboloid(beta0: float, kappa) -> ReliabilityProblem:
    """g(u) = beta0 - u4 + 0.5 * sum_i kappa_i u_i^2 in standard normal space."""
    k = np.asarray(kappa, dtype=float)

    def g(u1, u2, u3, u4):
        return beta0 - u4 + 0.5 * (k[0] * u1 ** 2 + k[1] * u2 ** 2 + k[2] * u3 ** 2)

    space = ParameterSpace({n: normal(0.0, 1.0) for n in NAMES})
    return ReliabilityProblem(space, FunctionLimitState(g, list(NAMES)))


def _exact_paraboloid(beta0: float, kappa, n: int = 80) -> float:
    """P(g <= 0) = E[Phi(-(beta0 + 0.5 sum kappa_i U_i^2))], tensor Gauss-Hermite quadrature."""
    x, w = np.polynomial.hermite_e.hermegauss(n)
    w = w / w.sum()
    grids = np.meshgrid(*([x] * len(kappa)), indexing="ij")
    weights = np.prod(np.meshgrid(*([w] * len(kappa)), indexing="ij"), axis=0)
    quad = sum(k * g ** 2 for k, g in zip(kappa, grids, strict=True))
    return float(np.sum(weights * stats.norm.sf(beta0 + 0.5 * quad)))


CASES = [(3.0, (0.1, 0.2, -0.05)), (3.0, (-0.1, -0.1, 0.05)), (-1.0, (0.1, 0.2, -0.05))]


def test_quadrature_reference_is_converged_and_discriminating():
    for beta0, kappa in CASES:
        p80 = _exact_paraboloid(beta0, kappa)
        assert _exact_paraboloid(beta0, kappa, n=120) == pytest.approx(p80, rel=1e-10)
        # a wrong curvature sign changes the answer far beyond the SORM tolerances below
        flipped = _exact_paraboloid(beta0, [-k for k in kappa])
        assert abs(flipped / p80 - 1) > 0.05
    # a flat surface gives FORM
    assert _exact_paraboloid(3.0, (0.0, 0.0, 0.0)) == pytest.approx(stats.norm.sf(3.0),
                                                                    rel=1e-12)


def test_paraboloid_formula_against_tensor_quadrature():
    # curvatures mild and strong (1 + beta kappa down to 0.1, where the integrand of the
    # Laplace inversion has a singularity near its line), one to three of them
    from robustrel.plugins.form_sorm.sorm_formulas import sorm_probabilities

    rng = np.random.default_rng(7)
    for trial in range(40):
        beta = float(rng.uniform(0.3, 6.0))
        m = int(rng.integers(1, 4))
        k = rng.normal(0.0, 0.3, m)
        if trial % 4 == 0:
            k[0] = -0.9 / beta
        if not np.all(1.0 + beta * k > 0):
            continue
        got = sorm_probabilities(beta, k)[0]["paraboloid"]
        ref = _exact_paraboloid(beta, k, n=60 if m == 3 else 120)
        assert got == pytest.approx(ref, rel=1e-7), (beta, k)


@pytest.mark.parametrize(("beta0", "kappa"), CASES)
def test_sorm_paraboloid_against_quadrature(beta0, kappa):
    exact = _exact_paraboloid(beta0, kappa)
    res = analyze(_paraboloid(beta0, kappa), method="sorm")
    print(beta0, kappa, "exact", exact, dict(res.approximations))
    assert res.status == "converged"
    assert res.method == "SORM"
    (dp,) = res.design_points
    np.testing.assert_allclose(dp.u, [0.0, 0.0, 0.0, beta0], atol=1e-6)
    assert dp.beta == pytest.approx(beta0, rel=1e-6)  # negative when the mean fails
    assert res.approximations["form"] == pytest.approx(stats.norm.sf(beta0), rel=1e-6)
    np.testing.assert_allclose(dp.details["curvatures"], np.sort(kappa), atol=1e-6)
    assert dp.details["form_probability"] == pytest.approx(stats.norm.sf(beta0), rel=1e-6)
    ap = res.approximations
    assert ap["tvedt"] == pytest.approx(exact, rel=5e-3)
    assert ap["hohenbichler"] == pytest.approx(exact, rel=2e-2)
    assert ap["breitung"] == pytest.approx(exact, rel=4e-2)
    # the exact integral over the fitted paraboloid is the default answer
    assert ap["paraboloid"] == pytest.approx(exact, rel=1e-6)
    assert res.failure_probability == pytest.approx(ap["paraboloid"], rel=1e-12)
    assert res.beta == pytest.approx(-stats.norm.ppf(res.failure_probability), rel=1e-9)


def test_sorm_breitung_and_hohenbichler_closed_forms():
    beta, k = 3.0, np.array([0.1, 0.2, -0.05])
    res = analyze(_paraboloid(beta, k), method="sorm")
    breitung = stats.norm.sf(beta) * np.prod(1 + beta * k) ** -0.5
    psi = stats.norm.pdf(beta) / stats.norm.sf(beta)
    hohenbichler = stats.norm.sf(beta) * np.prod(1 + psi * k) ** -0.5
    assert res.approximations["breitung"] == pytest.approx(breitung, rel=1e-7)
    assert res.approximations["hohenbichler"] == pytest.approx(hohenbichler, rel=1e-7)


def test_sorm_formula_option_selects_the_answer():
    res = analyze(_paraboloid(3.0, (0.1, 0.2, -0.05)), method="sorm", formula="tvedt")
    assert res.failure_probability == pytest.approx(res.approximations["tvedt"], rel=1e-12)
    assert res.options["formula"] == "tvedt"


def test_sorm_breitung_undefined_is_reported_not_raised():
    # 1 + beta * kappa = -0.5 < 0. psi(beta) > beta and beta + 1 > beta, so Hohenbichler and
    # Tvedt are undefined for this curvature too; FORM stays available.  Such a point is a
    # saddle of |u| on the surface (see the next test): the searches that would leave it for
    # the true design points are switched off to exercise the refusal.
    res = analyze(_paraboloid(3.0, (-0.5, 0.1, 0.2)), method="sorm", n_probes=0,
                  n_directions=0, saddle_check=False, formula="hohenbichler")
    ap = res.approximations
    assert set(ap) == {"form", "breitung", "hohenbichler", "tvedt", "paraboloid"}
    # the paraboloid's integral exists, but the point is no minimum of |u|: refused too
    assert ap["paraboloid"] is None
    assert any("paraboloid refused" in m for m in res.messages)
    assert ap["breitung"] is None
    assert ap["hohenbichler"] is None and ap["tvedt"] is None
    assert ap["form"] == pytest.approx(stats.norm.sf(3.0), rel=1e-6)
    assert any("Breitung undefined" in m for m in res.messages)
    assert any("Hohenbichler undefined" in m for m in res.messages)
    assert res.status == "partial"
    # the FORM probability is used for the chosen formula, and stated as such
    assert res.failure_probability == pytest.approx(stats.norm.sf(3.0), rel=1e-6)
    assert any("FORM probability is used" in m for m in res.messages)
    np.testing.assert_allclose(res.design_points[0].details["curvatures"], [-0.5, 0.1, 0.2],
                               atol=1e-6)


def test_saddle_of_a_concave_paraboloid_is_left_for_the_true_design_points():
    # g = 3 - u_n + 0.5 * (-0.5 u1^2 + ...): |u|^2 = u1^2 + (3 - u1^2 / 4)^2 is smallest at
    # u1 = +-2, beta = sqrt(8); the point (0, ..., 3) is a saddle
    res = analyze(_paraboloid(3.0, (-0.5, 0.1, 0.2)), method="form")
    betas = sorted(dp.beta for dp in res.design_points[:2])
    np.testing.assert_allclose(betas, [np.sqrt(8.0)] * 2, rtol=1e-4)
    u1 = sorted(dp.u[0] for dp in res.design_points[:2])
    np.testing.assert_allclose(u1, [-2.0, 2.0], atol=1e-2)
    # SORM recognises the stationary point at beta = 3 as a saddle and drops it
    sres = analyze(_paraboloid(3.0, (-0.5, 0.1, 0.2)), method="sorm")
    assert [round(dp.beta, 4) for dp in sres.design_points] == [2.8284, 2.8284]
    assert any("saddle" in m for m in sres.messages)


# ---------------------------------------------------------------------------------- series
def test_series_independent_components():
    b1, b2 = 1.5, 2.0
    s = series_system([b1, b2], [[1.0, 0.0], [0.0, 1.0]])
    p1, p2 = stats.norm.sf([b1, b2])
    exact = 1 - (1 - p1) * (1 - p2)
    assert s.probability == pytest.approx(exact, rel=1e-6)
    assert s.beta == pytest.approx(-stats.norm.ppf(exact), rel=1e-6)
    assert s.lower_bound <= s.probability * (1 + 1e-9)
    assert s.upper_bound >= s.probability * (1 - 1e-9)
    np.testing.assert_allclose(s.correlation, np.eye(2), atol=1e-15)


def test_series_identical_components():
    s = series_system([2.5, 2.5], [[0.6, 0.8], [0.6, 0.8]])
    assert s.probability == pytest.approx(stats.norm.sf(2.5), rel=1e-6)
    assert s.beta == pytest.approx(2.5, rel=1e-6)


def _three_components() -> tuple[np.ndarray, np.ndarray]:
    betas = np.array([2.6, 2.0, 2.3])  # deliberately not sorted
    A = np.random.default_rng(1).normal(size=(3, 4))
    return betas, A / np.linalg.norm(A, axis=1, keepdims=True)


def test_series_ditlevsen_bounds_bracket_and_correlation_order():
    betas, alphas = _three_components()
    s = series_system(betas, alphas)
    p = stats.norm.sf(betas)
    assert p.max() <= s.lower_bound <= s.probability <= s.upper_bound <= p.sum()
    assert s.upper_bound - s.lower_bound < 0.1 * s.probability  # informative bounds
    np.testing.assert_allclose(s.correlation, alphas @ alphas.T, atol=1e-12)
    assert s.to_dict()["ditlevsen_lower"] == s.lower_bound


def test_series_three_components_against_monte_carlo():
    betas, alphas = _three_components()
    s = series_system(betas, alphas)
    U = np.random.default_rng(12345).standard_normal((400_000, 4))
    fail = ((U @ alphas.T) >= betas).any(axis=1)
    p = fail.mean()
    se = np.sqrt(p * (1 - p) / len(U))
    assert abs(s.probability - p) < 4 * se


def test_form_series_limit_state_against_monte_carlo():
    betas, alphas = _three_components()

    def g(u1, u2, u3, u4):
        U = np.column_stack([u1, u2, u3, u4])
        return betas - U @ alphas.T

    space = ParameterSpace({n: normal(0.0, 1.0) for n in NAMES})
    prob = ReliabilityProblem(space, FunctionLimitState(g, list(NAMES),
                                                        labels=["c0", "c1", "c2"]))
    res = analyze(prob, method="form")
    assert res.status == "converged"
    assert len(res.design_points) == 3
    np.testing.assert_allclose([dp.beta for dp in res.design_points], np.sort(betas), rtol=1e-6)
    assert [dp.label for dp in res.design_points] == ["c1", "c2", "c0"]
    assert res.failure_probability == pytest.approx(series_system(betas, alphas).probability,
                                                    rel=1e-5)
    U = np.random.default_rng(777).standard_normal((400_000, 4))
    p = (g(*U.T).min(axis=1) <= 0).mean()
    se = np.sqrt(p * (1 - p) / len(U))
    assert abs(res.failure_probability - p) < 4 * se


@pytest.mark.parametrize("beta0", [0.3, 3.0, 8.0, 15.0])
def test_paraboloid_formula_keeps_relative_accuracy_far_in_the_tail(beta0):
    from robustrel.plugins.form_sorm.sorm_formulas import sorm_probabilities

    kappa = np.array([0.1, 0.2, -0.05])
    values, _ = sorm_probabilities(beta0, kappa)
    # p ~ 1e-51 at beta 15: an inversion that subtracted from 1/2 would have no digit left
    assert values["paraboloid"] == pytest.approx(_exact_paraboloid(beta0, kappa), rel=1e-8)
    flat, _ = sorm_probabilities(beta0, np.zeros(3))
    assert flat["paraboloid"] == pytest.approx(stats.norm.sf(beta0), rel=1e-10)


def test_search_stops_where_it_would_find_a_known_point_again_or_leave_the_window():
    from robustrel.plugins.form_sorm.ihlrf import SearchOptions, find_design_point

    prob = _paraboloid(3.0, (0.1, 0.2, -0.05))
    star = np.array([0.0, 0.0, 0.0, 3.0])
    start = np.array([1.5, 1.0, 0.0, 1.0])
    g, J = prob.gradient_u(start)
    opts = SearchOptions()

    def run(**kw):
        n0 = prob.n_evaluations
        s = find_design_point(prob, 0, start, g[0], J[0], 3.0, opts, **kw)
        return s, prob.n_evaluations - n0

    free, n_free = run()
    assert free.converged and np.allclose(free.u, star, atol=1e-2)
    rejoin, n_rejoin = run(avoid=[star])
    assert rejoin.abandoned and not rejoin.converged, rejoin.messages
    assert "rejoins the design point at beta = 3" in rejoin.messages[-1]
    assert n_rejoin < n_free
    # the tangent planes put the design point beyond 2.5 at the start and at the next iterate
    far, n_far = run(abandon_beyond=2.5)
    assert far.abandoned and 0 < n_far < n_free, far.messages
    assert "two iterates" in far.messages[-1] and "> 2.5" in far.messages[-1]


def test_search_stops_at_a_rejected_first_trial_whose_plane_points_beyond_the_limit():
    # a plane at beta 30 (g = 3 - 0.1 u_last, exact gradient): the plane at the mean overshoots
    # the limit 4, the line search's first trial at radius 4 is rejected by the merit test, and
    # its own plane points beyond 4 too: the search stops after that one evaluation instead of
    # backtracking towards the mean and stopping at the next iterate
    from robustrel.plugins.form_sorm.ihlrf import SearchOptions, find_design_point

    class Shallow(_ExactParaboloid):
        def evaluate(self, p):
            return (3.0 - 0.1 * self._u(p)[:, -1])[:, None]

        def gradient(self, p):
            G = np.zeros((len(self._u(p)), 1, self.q))
            G[:, 0, -1] = -0.1
            return self.evaluate(p), G

    ls = Shallow(np.zeros(2))
    prob = ReliabilityProblem(ParameterSpace({n: normal(0.0, 1.0) for n in ls.parameter_names}),
                              ls)
    g, J = prob.gradient_u(np.zeros(3))
    n0 = prob.n_evaluations
    s = find_design_point(prob, 0, np.zeros(3), g[0], J[0], 3.0, SearchOptions(),
                          abandon_beyond=4.0)
    assert s.abandoned and not s.converged, s.messages
    assert prob.n_evaluations - n0 == 1
    assert "first trial" in s.messages[-1] and "> 4" in s.messages[-1]
    np.testing.assert_allclose(s.u, 0.0)  # still at the iterate (the trial was not taken)


class _ExactParaboloid(LimitState):
    """``3 - u_q + sum(kappa_i u_i^2) / 2`` with its exact gradient, in any dimension."""

    has_gradient = True
    name = "paraboloid"

    def __init__(self, kappa):
        self.kappa = np.asarray(kappa, dtype=float)
        self.q = len(self.kappa) + 1

    @property
    def parameter_names(self):
        return tuple(f"u{i}" for i in range(self.q))

    def _u(self, p):
        return np.column_stack([p[n] for n in self.parameter_names])

    def evaluate(self, p):
        U = self._u(p)
        return (3.0 - U[:, -1] + 0.5 * (U[:, :-1] ** 2 @ self.kappa))[:, None]

    def gradient(self, p):
        U = self._u(p)
        G = np.zeros((len(U), 1, self.q))
        G[:, 0, :-1] = U[:, :-1] * self.kappa
        G[:, 0, -1] = -1.0
        return self.evaluate(p), G


def test_saddle_check_in_many_dimensions_uses_lanczos():
    # 301 variables: a full Hessian would cost 301 evaluations; Lanczos finds kappa = -0.5
    kappa = np.random.default_rng(1).uniform(-0.1, 0.1, 300)
    kappa[7] = -0.5
    space = ParameterSpace({f"u{i}": normal(0.0, 1.0) for i in range(301)})
    res = analyze(ReliabilityProblem(space, _ExactParaboloid(kappa)), method="form",
                  n_probes=0, n_directions=0)
    betas = sorted(dp.beta for dp in res.design_points)
    np.testing.assert_allclose(betas[:2], [np.sqrt(8.0)] * 2, rtol=1e-4)
    (first, *_) = res.diagnostics["saddle_restarts"]
    assert first["kappa"] == pytest.approx(-0.5, abs=1e-2)
    assert res.method_evaluations < 100


def test_component_flat_at_the_mean_is_searched_from_one_sigma_out():
    # g = 3 - |u1| has zero (central-difference) gradient at the mean and two design points
    space = ParameterSpace({"a": normal(0.0, 1.0), "b": normal(0.0, 1.0)})
    ls = FunctionLimitState(lambda a, b: 3.0 - np.abs(a) + 0.0 * b, ["a", "b"])
    res = analyze(ReliabilityProblem(space, ls), method="form")
    assert res.failure_probability == pytest.approx(2 * stats.norm.sf(3.0), rel=1e-4)
    assert sorted(round(dp.u[0], 3) for dp in res.design_points) == [-3.0, 3.0]
    assert any("zero gradient at the mean; searched from" in m for m in res.messages)


def test_one_overshooting_tangent_plane_does_not_drop_a_design_point_in_the_window():
    # 'wavy' decreases monotonically to its root at beta 3.067 (inside 1 + window), but its
    # tangent plane at one iterate points to beta 15.8 (a counterexample to stopping a search
    # at the first far plane)
    space = ParameterSpace({"a": normal(0.0, 1.0), "b": normal(0.0, 1.0)})
    ls = FunctionLimitState(lambda a, b: np.column_stack([1.0 - b, 3.0 - a - 0.45 * np.sin(2 * a)]),
                            ["a", "b"], labels=["lin", "wavy"])
    res = analyze(ReliabilityProblem(space, ls), method="form")
    betas = {dp.label: dp.beta for dp in res.design_points}
    assert betas["wavy"] == pytest.approx(3.0669, abs=1e-3)
    assert res.failure_probability == pytest.approx(
        1 - stats.norm.cdf(1.0) * stats.norm.cdf(3.0669389639798386), rel=1e-6)


def test_one_overshooting_tangent_plane_with_an_exact_gradient():
    # the wavy surface above with its exact gradient, where a rejected first trial's own
    # plane may end a search: the design point in the window is still found
    class Wavy(LimitState):
        has_gradient = True
        name = "wavy"

        @property
        def parameter_names(self):
            return ("a", "b")

        @property
        def component_labels(self):
            return ("lin", "wavy")

        def evaluate(self, p):
            a, b = np.asarray(p["a"], dtype=float), np.asarray(p["b"], dtype=float)
            return np.column_stack([1.0 - b, 3.0 - a - 0.45 * np.sin(2 * a)])

        def gradient(self, p):
            a = np.asarray(p["a"], dtype=float)
            G = np.zeros((len(a), 2, 2))
            G[:, 0, 1] = -1.0
            G[:, 1, 0] = -1.0 - 0.9 * np.cos(2 * a)
            return self.evaluate(p), G

    space = ParameterSpace({"a": normal(0.0, 1.0), "b": normal(0.0, 1.0)})
    res = analyze(ReliabilityProblem(space, Wavy()), method="form")
    betas = {dp.label: dp.beta for dp in res.design_points}
    assert betas["wavy"] == pytest.approx(3.0669, abs=1e-3)


def test_lanczos_saddle_check_with_a_gradient_along_the_ones_vector():
    # the gradient at the design point is parallel to (1, ..., 1): a start vector built from it
    # would be zero after projection (ARPACK error -9)
    q, s = 120, np.sqrt(120.0)

    class Equal(_ExactParaboloid):
        def evaluate(self, p):
            U = self._u(p)
            return (3.0 - U.sum(axis=1) / s - 0.4 * (U[:, 0] - U[:, 1]) ** 2)[:, None]

        def gradient(self, p):
            U = self._u(p)
            G = np.full((len(U), 1, self.q), -1.0 / s)
            d = 0.8 * (U[:, 0] - U[:, 1])
            G[:, 0, 0] -= d
            G[:, 0, 1] += d
            return self.evaluate(p), G

    space = ParameterSpace({f"u{i}": normal(0.0, 1.0) for i in range(q)})
    res = analyze(ReliabilityProblem(space, Equal(np.zeros(q - 1))), method="form", n_probes=0)
    assert min(dp.beta for dp in res.design_points) < 3.0  # left the saddle at beta 3


class _UnlabelledSurfaces(LimitState):
    """Components ``3 - u0 + 0.1 u1^2`` and ``4.5 - u1``; the untracked functions are the same
    two in the other order (an untracked function need not be its component)."""

    has_gradient = True
    has_untracked_gradient = True
    name = "two surfaces"
    component_labels = ("first", "second")
    parameter_names = ("u0", "u1")

    def evaluate(self, p):
        u0, u1 = np.asarray(p["u0"]), np.asarray(p["u1"])
        return np.column_stack([3.0 - u0 + 0.1 * u1 ** 2, 4.5 - u1])

    def gradient(self, p):
        u1 = np.asarray(p["u1"])
        G = np.zeros((len(u1), 2, 2))
        G[:, 0, 0], G[:, 0, 1], G[:, 1, 1] = -1.0, 0.2 * u1, -1.0
        return self.evaluate(p), G

    def untracked_gradient(self, p):
        g, G = self.gradient(p)
        return g[:, ::-1], G[:, ::-1]


def test_failing_seed_steps_onto_the_nearest_tangent_plane_and_seeds_its_component():
    from robustrel.plugins.form_sorm.ihlrf import SearchOptions
    from robustrel.plugins.form_sorm.search_strategies import pilot_search

    space = ParameterSpace({"u0": normal(0.0, 1.0), "u1": normal(0.0, 1.0)})
    prob = ReliabilityProblem(space, _UnlabelledSurfaces()).fresh()
    g0, J0 = prob.gradient_u(np.zeros(2))
    n0 = prob.n_evaluations
    seed = pilot_search(prob, g0, J0, 3.0, SearchOptions())
    # the first plane (index 3) is nearer than the second (4.5): one step lands on it
    assert seed.failing and np.allclose(seed.u, [3.0, 0.0]) and seed.iterations == 1
    assert prob.n_evaluations - n0 == 1
    seeded = analyze(ReliabilityProblem(space, _UnlabelledSurfaces()), "form")
    plain = analyze(ReliabilityProblem(space, _UnlabelledSurfaces()), "form", pilot=False)
    assert seeded.diagnostics["pilot"]["component"] == 0
    assert "pilot" not in plain.diagnostics
    for res in (seeded, plain):
        assert sorted(round(p.beta, 6) for p in res.design_points) == [3.0, 4.5]
    assert seeded.failure_probability == pytest.approx(plain.failure_probability, rel=1e-9)


class _CurvedSurfaces(_UnlabelledSurfaces):
    """``3 - u0 + 0.1 (u1 - 0.5)^2`` and ``4.5 - u1``: the pilot needs several steps on the
    first."""

    def evaluate(self, p):
        u0, u1 = np.asarray(p["u0"]), np.asarray(p["u1"])
        return np.column_stack([3.0 - u0 + 0.1 * (u1 - 0.5) ** 2, 4.5 - u1])

    def gradient(self, p):
        u1 = np.asarray(p["u1"])
        G = np.zeros((len(u1), 2, 2))
        G[:, 0, 0], G[:, 0, 1], G[:, 1, 1] = -1.0, 0.2 * (u1 - 0.5), -1.0
        return self.evaluate(p), G

    def physical(self, p):
        ok = np.asarray(p["u0"]) < 2.99  # a domain the first surface lies outside of
        return ok, [] if ok.all() else ["u0 >= 2.99"]


def test_pilot_search_budget_domain_and_planes():
    """The pilot evaluates at most ``max_iterations`` points (the last step's included), stops
    where it would leave the physical domain, and reports when no tangent plane has the mean on
    its safe side."""
    from robustrel.plugins.form_sorm.ihlrf import SearchOptions
    from robustrel.plugins.form_sorm.search_strategies import pilot_search

    space = ParameterSpace({"u0": normal(0.0, 1.0), "u1": normal(0.0, 1.0)})
    prob = ReliabilityProblem(space, _CurvedSurfaces()).fresh()
    g0, J0 = prob.gradient_u(np.zeros(2))
    free = SearchOptions(stop_outside_physical=False)
    for budget in (1, 2, 3):
        n0 = prob.n_evaluations
        pilot = pilot_search(prob, g0, J0, 3.0, free, max_iterations=budget)
        assert prob.n_evaluations - n0 == pilot.iterations <= budget
    full = pilot_search(prob, g0, J0, 3.0, free, max_iterations=20)
    assert full.failing or full.converged
    assert prob.g_u(full.u[None])[0].min() <= 1e-6 * 3.0
    boxed = pilot_search(prob, g0, J0, 3.0, SearchOptions(), max_iterations=20)
    assert not boxed.failing and "physical domain" in boxed.messages[0]
    # planes with the mean on their unsafe side only: nothing to step onto
    none = pilot_search(prob, -np.abs(g0), J0, 3.0, free)
    assert not (none.failing or none.converged) and none.iterations == 0
    assert "safe side" in none.messages[0]


def test_status_judges_design_points_within_the_back_ends_own_window():
    from robustrel import DesignPoint
    from robustrel.plugins.form_sorm.form import FORMBackend

    def point(beta, converged):
        return DesignPoint(u=[beta, 0.0], x=[beta, 0.0], alpha=[1.0, 0.0], beta=beta,
                           importance={"a": 1.0, "b": 0.0}, converged=converged)

    points = [point(2.0, True), point(3.0, False)]  # an unconverged point 1.0 beyond the best
    assert FORMBackend().status(points) == "not_converged"  # window 3: it matters
    assert FORMBackend(window=0.5).status(points) == "converged"  # beyond a window of 0.5
    assert FORMBackend().status([]) == "failed"
