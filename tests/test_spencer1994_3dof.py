"""The three-story building (section 3.2): Table 8's design points, the nominal claims, and a
five-story building analysed the same way."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

import robustrel
from robustrel.design import lqg
from robustrel.examples import spencer1994 as sp
from robustrel.reproduction import match_design_points

pytestmark = pytest.mark.slow  # the three-story building's analyses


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
    # the 11.5 Hz mode has a design point at beta 1.364 although its linearised index at the
    # mean is 8.97: a search pruned by that index misses it, and the series probability
    # falls to 0.155 against crude Monte Carlo's 0.195 (1e5 samples, 95 % CI 0.193-0.198)
    mode3 = [d.beta for d in res.design_points if d.label.startswith("mode 3:")]
    assert any(abs(b - 1.364) < 0.01 for b in mode3), mode3
    assert 0.17 < res.failure_probability < 0.26


def test_rms_failure_of_gamma200_accel_loop_contains_its_likeliest_instability(table8):
    # every unstable sample exceeds any RMS target, so P(RMS) >= P(unstable): the nested search
    # must reach the RMS design point on the road to the third-mode instability (beta 2.247),
    # which a search from the mean misses (beta 3.325).  (The full bound, the Table 8 series
    # 1.34e-2, is missed by 5 %: the nested search does not look for the instability's second
    # and third design points: docs/architecture.md, known gaps.)
    res = robustrel.analyze(sp.threedof_problem("accel_feedback_g200", "rms_displacement"),
                            "sorm", seed=0)
    likeliest = max(dp.probability for dp in table8["accel_feedback_g200"].design_points)
    assert res.failure_probability >= likeliest
    assert min(dp.beta for dp in res.design_points) == pytest.approx(2.247, abs=0.01)


def test_g5000_rms_control_takes_the_road_to_instability():
    """The acceleration loop at g = 5000: the RMS control action has a second design point
    (beta 3.72) on the road to instability that only the nested pilot's failing point leads
    to.  With the sensor noise counted, SORM gives 9.93e-4 over both, crude Monte Carlo
    1.133e-3 [1.068e-3, 1.201e-3] (1e6 samples, seed 11): 12 % more, the part of the road to
    instability the nested search does not pursue (docs/architecture.md, known gaps)."""
    res = robustrel.analyze(sp.threedof_problem("accel_feedback_g5000", "rms_control"), "sorm")
    betas = sorted(p.beta for p in res.design_points)
    assert betas[0] == pytest.approx(3.228, abs=2e-3) and len(betas) >= 2, betas
    assert betas[1] == pytest.approx(3.720, abs=5e-3), betas
    assert 9.6e-4 < res.failure_probability < 1.133e-3
