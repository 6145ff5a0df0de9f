"""The three-story building (section 3.2): Table 8's design points, the nominal claims, and a
five-story building analysed the same way."""

from __future__ import annotations

import numpy as np
import pytest
import references
from scipy import stats

import robustrel
from robustrel.control.design import lqg
from robustrel.paper import spencer1994 as sp
from robustrel.paper.reproduction import match_design_points

pytestmark = pytest.mark.slow  # the three-story building's analyses


def _paper_starts(problem: robustrel.ReliabilityProblem, row: dict) -> list[np.ndarray]:
    """Starts at a paper design point's beta along its importance factors, every sign of the
    dominant ones."""
    columns = sp.reference()["three_dof"]["importance_columns"]
    importance = dict(zip(columns, row["importance"], strict=True))
    return references.signed_starts(row["beta"],
                                    [importance[n] for n in problem.space.random_names])


@pytest.fixture(scope="module")
def table8():
    return {c: robustrel.analyze(sp.threedof_problem(c, "stability"), "sorm")
            for c in sp.THREEDOF_CONTROLLERS}


@pytest.mark.parametrize("controller", sp.THREEDOF_CONTROLLERS)
def test_table8_design_points_within_0p01(table8, controller):
    pub = sp.reference()["three_dof"]["table8_stability"][controller]
    names = sp.reference()["three_dof"]["importance_columns"]
    res = table8[controller]
    matched, cosines = match_design_points(pub["design_points"], res.design_points, names)
    for paper, dp, cos in zip(pub["design_points"], matched, cosines, strict=True):
        assert dp is not None and cos > 0.99, (paper, cos)
        beta = -stats.norm.ppf(dp.probability)
        assert abs(beta - paper["beta"]) <= 0.01, (controller, paper["beta"], beta)
        for n, imp in zip(names, paper["importance"], strict=True):
            assert abs(100 * dp.importance[n] - imp) <= 3.0, (controller, n)


@pytest.mark.parametrize("controller", ["state_feedback_g200", "accel_feedback_g5000"])
def test_table8_series_within_0p01(table8, controller):
    pub = sp.reference()["three_dof"]["table8_stability"][controller]["series"]
    assert abs(table8[controller].beta - pub["beta"]) <= 0.01


def test_series_of_the_gamma200_acceleration_controller_by_two_methods(table8):
    # the paper's 2.299 does not follow from its own design points (2.314, 2.747, 3.368):
    # a union is at least as likely as its most likely member
    res = table8["accel_feedback_g200"]
    assert res.beta < 2.31
    bounds = res.diagnostics["series_system"]
    p = res.failure_probability
    assert bounds["ditlevsen_lower"] * (1 - 1e-6) <= p <= bounds["ditlevsen_upper"] * (1 + 1e-6)
    is_res = robustrel.analyze(sp.threedof_problem("accel_feedback_g200", "stability"), "is",
                               seed=0)
    lo, hi = is_res.ci
    assert lo <= res.failure_probability * 1.1 and res.failure_probability * 0.9 <= hi


def test_nominal_claims_of_the_text():
    space = sp.threedof_space()
    means = dict(zip(space.names, space.means, strict=True))
    bare = robustrel.ClosedLoop(robustrel.ShearBuilding(3),
                                robustrel.StaticGain([[0.0]], sensors=("x1",)))
    x3_bare = robustrel.rms(bare, means, ["x3"])[0, 0]
    g5 = robustrel.rms(sp.threedof_loop("accel_feedback_g5000"), means, ["x3", "u"])[0]
    g2 = robustrel.rms(sp.threedof_loop("accel_feedback_g200"), means, ["u"])[0, 0]
    assert 100 * (1 - g5[0] / x3_bare) == pytest.approx(47.0, abs=1.0)
    assert 100 * (1 - g5[1] / g2) == pytest.approx(65.0, abs=1.0)


def test_five_story_building_with_lqg_stability():
    n = 5
    building = robustrel.ShearBuilding(n)
    params = {}
    for i in range(1, n + 1):
        params[f"m{i}"] = robustrel.normal(5.6, 0.56)
        params[f"c{i}"] = robustrel.normal(3.0, 0.3)
        params[f"k{i}"] = robustrel.normal(8000.0, 800.0)
    params.update(tau=robustrel.normal(0.02, 0.002), k_c=robustrel.deterministic(2124.0),
                  alpha=robustrel.deterministic(36.0))
    space = robustrel.ParameterSpace(params)
    nominal = dict(zip(space.names, space.means, strict=True))
    delay = robustrel.Delay("tau")
    ctrl = lqg(building, nominal, ("a1", "a3", "a5"), gamma=200.0, delay=delay)
    loop = robustrel.ClosedLoop(building, ctrl, delay)
    problem = robustrel.ReliabilityProblem(space, robustrel.Stability(loop))
    assert problem.n_random == 16 and loop.n_states == 2 * n + 3 + ctrl.n_states
    res = robustrel.analyze(problem, "form")
    assert res.status == "converged" and np.isfinite(res.beta) and res.beta > 0
    dp = res.design_points[0]
    lam = np.linalg.eigvals(loop.assemble(space.as_mapping(dp.x[None, :])).A[0])
    assert abs(lam.real.max()) < 1e-4  # the design point is on the stability boundary
    # the 11.5 Hz mode has a design point at beta ~ 1.36 (SciPy's SLSQP from seeded random
    # starts) although its linearised index at the mean is 8.97: a search pruned by that index
    # misses it, and the series probability falls to some 80 % of crude Monte Carlo's
    (j,) = [i for i, label in enumerate(problem.component_labels) if label.startswith("mode 3:")]
    rng = np.random.default_rng(3)
    starts = [1.5 * v / np.linalg.norm(v) for v in rng.standard_normal((8, problem.n_random))]
    beta3 = np.linalg.norm(references.nearest_point(problem, starts, j))
    mode3 = [d.beta for d in res.design_points if d.label.startswith("mode 3:")]
    assert any(abs(b - beta3) < 0.01 for b in mode3), (mode3, beta3)
    _, x = space.sample(20_000, np.random.default_rng(5))  # standard error 1.4 %
    p_mc = float(np.mean(problem.limit_state.max_real_part(space.as_mapping(x)) >= 0))
    assert 0.87 * p_mc < res.failure_probability < 1.33 * p_mc, (res.failure_probability, p_mc)


def test_rms_failure_of_gamma200_accel_loop_contains_its_likeliest_instability(table8):
    # every unstable sample exceeds any RMS target, so P(RMS) >= P(unstable): the nested search
    # must reach the RMS design point on the road to the third-mode instability, at that
    # instability's design point (SciPy's SLSQP from the paper's Table 8 direction: beta
    # 2.247), which a search from the mean misses (beta 3.325).  (The full bound, the Table 8
    # series 1.34e-2, is missed by 5 %: the nested search does not look for the instability's
    # second and third design points: docs/explanation/design-points.md, known gaps.)
    res = robustrel.analyze(sp.threedof_problem("accel_feedback_g200", "rms_displacement"),
                            "sorm", seed=0)
    likeliest = max(dp.probability for dp in table8["accel_feedback_g200"].design_points)
    assert res.failure_probability >= likeliest
    stability = sp.threedof_problem("accel_feedback_g200", "stability")
    row = sp.reference()["three_dof"]["table8_stability"]["accel_feedback_g200"]
    instability = references.nearest_point(stability,
                                           _paper_starts(stability, row["design_points"][0]))
    assert min(dp.beta for dp in res.design_points) == pytest.approx(
        np.linalg.norm(instability), abs=0.01)


def test_g5000_rms_control_takes_the_road_to_instability():
    """The acceleration loop at g = 5000: the RMS control action has a second design point
    (beta 3.72) on the road to instability that only the nested pilot's failing point leads
    to.  With the sensor noise counted, SORM gives some 1e-3 over both, up to 15 % less than
    sampling: the part of the road to instability the nested search does not pursue
    (docs/explanation/design-points.md, known gaps).  The references: the two design points by
    SciPy's SLSQP (from the paper's Table 10 direction, and from just inside the nearest instability
    design point, itself from the paper's Table 8 direction), and importance sampling around
    them and both instability design points (about 1.05e-3 +- 2 %)."""
    problem = sp.threedof_problem("accel_feedback_g5000", "rms_control")
    pub = sp.reference()["three_dof"]
    stability = sp.threedof_problem("accel_feedback_g5000", "stability")
    instabilities = [references.nearest_point(stability, _paper_starts(stability, row))
                     for row in pub["table8_stability"]["accel_feedback_g5000"]["design_points"]]
    near = references.nearest_point(
        problem, _paper_starts(problem, pub["table10_rms_control"]["accel_feedback_g5000"]))
    road = references.nearest_point(problem, [0.95 * instabilities[0]])
    res = robustrel.analyze(problem, "sorm")
    betas = sorted(p.beta for p in res.design_points)
    assert betas[0] == pytest.approx(np.linalg.norm(near), abs=2e-3) and len(betas) >= 2, betas
    assert betas[1] == pytest.approx(np.linalg.norm(road), abs=5e-3), betas
    p_sampled, se = references.importance_sampling(problem, [near, road, *instabilities],
                                                   40_000, seed=12)
    assert res.design_points[0].probability < res.failure_probability  # both points count
    assert 0.85 * p_sampled < res.failure_probability <= p_sampled + 4 * se, (
        res.failure_probability, p_sampled, se)
