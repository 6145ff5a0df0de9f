"""The paper's SDOF example (section 3.1): Tables 3-6 reproduced within the acceptance bounds."""

from __future__ import annotations

import json

import numpy as np
import pytest
import references

import robustrel
from robustrel.cli import main
from robustrel.paper import spencer1994 as sp
from robustrel.paper.reproduction import reproduce_sdof


@pytest.fixture(scope="module")
def records():
    return reproduce_sdof()


def _paper_starts(problem, table: str, controller: str) -> list[np.ndarray]:
    """Starts at the paper's beta along its importance factors, every sign of the dominant."""
    pub = sp.reference()["sdof"]
    row = pub[table][controller]
    importance = dict(zip(pub["importance_columns"], row["importance"], strict=True))
    return references.signed_starts(row["beta"],
                                    [importance[n] for n in problem.space.random_names])


@pytest.fixture(scope="module")
def kalman_instability():
    """The Kalman loop's stability design point by SciPy's SLSQP from the paper's direction."""
    problem = sp.sdof_problem("kalman", "stability")
    return references.nearest_point(problem, _paper_starts(problem, "table4_stability", "kalman"))


def _get(records, table, controller, quantity):
    (r,) = [r for r in records if (r.table, r.controller, r.quantity) == (table, controller,
                                                                          quantity)]
    return r


@pytest.mark.parametrize("controller", sp.SDOF_CONTROLLERS)
@pytest.mark.parametrize("quantity", ["sigma_x", "sigma_xdot", "sigma_u", "J"])
def test_table3_within_0p2_percent(records, controller, quantity):
    r = _get(records, "3", controller, quantity)
    assert abs(r.relative_difference) < 2e-3, r


@pytest.mark.parametrize("table", ["4", "5", "6"])
@pytest.mark.parametrize("controller", sp.SDOF_CONTROLLERS)
def test_tables_4_to_6_beta_and_p(records, table, controller):
    # the exact probability of the fitted paraboloid (PROBAN's SORM) gives every printed beta
    # to 0.1 %, the strongly curved Table 5 lqr case included (Hohenbichler: -3.2 % there)
    beta = _get(records, table, controller, "beta")
    p = _get(records, table, controller, "p")
    assert abs(beta.relative_difference) < 1e-3, beta
    assert abs(p.relative_difference) < 5e-3, p


def test_table5_lqr_strong_curvature_formulas():
    """1 + beta kappa = 0.67 at the lqr RMS-displacement point: the asymptotic formulas part
    ways there, and only the exact paraboloid lands on the paper.  Each formula is held to its
    definition at the design point SciPy's SLSQP finds from the paper's direction, with the
    curvatures by central differences (tests/references.py)."""
    problem = sp.sdof_problem("lqr", "rms_displacement")
    u = references.nearest_point(problem,
                                 _paper_starts(problem, "table5_rms_displacement", "lqr"))
    beta = float(np.linalg.norm(u))
    kappa = references.curvatures(references.component(problem, 0), u)
    res = robustrel.analyze(problem, "sorm", n_probes=0)
    ap = res.design_points[0].details["sorm"]
    assert ap["paraboloid"] == pytest.approx(references.paraboloid(beta, kappa), rel=2e-3)
    assert ap["hohenbichler"] == pytest.approx(references.hohenbichler(beta, kappa), rel=2e-3)
    assert ap["breitung"] == pytest.approx(references.breitung(beta, kappa), rel=2e-3)
    paper = sp.reference()["sdof"]["table5_rms_displacement"]["lqr"]["p"]
    assert ap["paraboloid"] == pytest.approx(paper, rel=2e-3)
    for formula in ("hohenbichler", "breitung"):  # some 5 % off
        assert abs(ap[formula] / paper - 1) > 0.04, (formula, ap[formula], paper)


@pytest.mark.slow
def test_table5_lqr_only_the_paraboloid_lands_on_monte_carlo():
    problem = sp.sdof_problem("lqr", "rms_displacement")
    _, x = problem.space.sample(200_000, np.random.default_rng(1994))
    p = float(np.mean(problem.system_g_x(x) <= 0))
    se = float(np.sqrt(p * (1 - p) / len(x)))
    ap = robustrel.analyze(problem, "sorm", n_probes=0).design_points[0].details["sorm"]
    assert abs(ap["paraboloid"] - p) <= 4 * se, (ap, p, se)
    for formula in ("hohenbichler", "breitung"):
        assert abs(ap[formula] - p) > 4 * se, (formula, ap[formula], p, se)


@pytest.mark.parametrize("table", ["4", "5"])
@pytest.mark.parametrize("controller", sp.SDOF_CONTROLLERS)
def test_importance_factors_within_3_points(records, table, controller):
    for name in ("tau", "m", "c", "k"):
        r = _get(records, table, controller, f"importance_{name}")
        assert abs(r.computed - r.paper) <= 3.0, r


def test_form_sorm_needs_a_median_of_at_most_40_evaluations_for_stability_100_for_rms(records):
    # every limit-state point counted, gradients (one each) and Hessians included; an RMS
    # analysis searches the loop's stability too (its instability components, with their
    # curvatures), so its budget holds a stability analysis
    counts = {(r.table, r.controller): r.n_evaluations for r in records
              if r.quantity == "beta" and r.table in "456"}
    assert len(counts) == 9
    assert float(np.median([counts["4", c] for c in sp.SDOF_CONTROLLERS])) <= 40, counts
    assert float(np.median([counts[t, c] for t in "56" for c in sp.SDOF_CONTROLLERS])) <= 100, \
        counts

def test_beta_records_carry_true_evaluation_counts(records):
    for r in records:
        if r.quantity == "beta":
            assert r.n_evaluations is not None and r.n_evaluations > 10


def test_kalman_stability_finds_the_near_design_point_unaided(kalman_instability):
    """A search that follows the least stable mode at the mean lands at beta ~ 13 (k only);
    the right design point, the one SciPy's SLSQP reaches from the paper's direction
    (beta ~ 4.82), has m and tau dominant."""
    res = robustrel.analyze(sp.sdof_problem("kalman", "stability"), "form")
    best = res.design_points[0]
    assert best.beta == pytest.approx(np.linalg.norm(kalman_instability), abs=1e-3)
    assert best.importance["m"] > 0.6 and best.importance["tau"] > 0.15
    assert best.physical
    # the pilot search (untracked eigenvalues, one solve a step) reaches a point where this
    # mode fails, so its search starts there, and the radius bounds the others from the start
    pilot = res.diagnostics["pilot"]
    assert pilot["failing"] and pilot["component"] == best.component, pilot
    plain = robustrel.analyze(sp.sdof_problem("kalman", "stability"), "form", pilot=False)
    assert plain.design_points[0].beta == pytest.approx(best.beta, rel=1e-6)
    assert plain.failure_probability == pytest.approx(res.failure_probability, rel=1e-3)
    assert res.method_evaluations < 0.7 * plain.method_evaluations, (
        res.method_evaluations, plain.method_evaluations)


def test_mean_is_not_in_failure_and_design_point_fails():
    problem = sp.sdof_problem("phase", "stability")
    res = robustrel.analyze(problem, "form")
    dp = res.design_points[0]
    g = problem.limit_state.max_real_part(problem.space.as_mapping(dp.x[None, :]))
    assert abs(g[0]) < 1e-5  # on the limit state: max Re lambda = 0
    assert np.allclose(dp.u, dp.beta * dp.alpha, atol=1e-3)


def test_cli_json_records(tmp_path, capsys):
    out = tmp_path / "sdof.json"
    assert main(["reproduce", "spencer1994-sdof", "--json", str(out)]) == 0
    assert "Table 4" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert len(data) == 12 + 3 * 3 * 6
    kal = next(d for d in data if d["table"] == "4" and d["controller"] == "kalman"
               and d["quantity"] == "beta")
    assert set(kal) >= {"table", "controller", "quantity", "paper", "computed", "n_evaluations"}
    paper = sp.reference()["sdof"]["table4_stability"]["kalman"]["beta"]
    assert kal["paper"] == paper and abs(kal["computed"] - paper) < 0.01
    quantities = {d["quantity"] for d in data}
    assert quantities == {"sigma_x", "sigma_xdot", "sigma_u", "J", "beta", "p", "importance_tau",
                          "importance_m", "importance_c", "importance_k"}


def test_figures_4_and_5_written(tmp_path):
    pytest.importorskip("matplotlib")
    from robustrel.paper.reproduction import figures

    files = figures("spencer1994-sdof", str(tmp_path), n_samples=500)
    assert [f.rsplit("-", 1)[-1] for f in files] == ["fig4.png", "fig5.png"]
    for f in files:
        with open(f, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"


def test_monte_carlo_rms_medians_follow_the_nominal_ordering():
    space = sp.sdof_space()
    _, x = space.sample(2000, np.random.default_rng(0))
    med = {c: np.median(robustrel.rms(sp.sdof_loop(c), space.as_mapping(x), ["x"]))
           for c in sp.SDOF_CONTROLLERS}
    # Fig. 4: Kalman < phase-corrected < LQR, near the nominal values of Table 3
    assert med["kalman"] < med["phase"] < med["lqr"]
    nominal = sp.reference()["sdof"]["table3_nominal_rms"]["lqr"][0]  # sigma_x
    assert med["lqr"] == pytest.approx(nominal, rel=0.03)


def test_kalman_rms_displacement_follows_the_road_to_instability(kalman_instability):
    """A pilot point where the loop is unstable starts the road to instability (the nested
    stability searches from the mean reach no design point within the RMS window); the RMS
    search from where that road crosses the surface finds a second design point (beta 4.48)
    which lifts the series probability towards the sampling answer.  The references: both
    design points by SciPy's SLSQP (from the paper's direction, and from just inside the
    stability design point), and importance sampling around them (about 3.95e-4 +- 1 %,
    against 3.83e-4 of the first point alone)."""
    problem = sp.sdof_problem("kalman", "rms_displacement")
    near = references.nearest_point(problem,
                                    _paper_starts(problem, "table5_rms_displacement", "kalman"))
    road = references.nearest_point(problem, [0.95 * kalman_instability])
    res = robustrel.analyze(problem, "sorm")
    assert res.diagnostics["nested_pilot"]["failing"]
    betas = [p.beta for p in res.design_points]
    assert betas[0] == pytest.approx(np.linalg.norm(near), abs=1e-3)
    assert any(abs(b - np.linalg.norm(road)) < 0.01 for b in betas), betas
    p_sampled, se = references.importance_sampling(problem, [near, road], 100_000, seed=5)
    assert res.design_points[0].probability < res.failure_probability
    assert abs(res.failure_probability - p_sampled) <= 4 * se, (res.failure_probability,
                                                               p_sampled, se)


def test_pilot_point_of_a_component_left_out_bounds_nothing():
    """With max_components the pilot's failing mode may not be searched at all; its point must
    then not bound the components that are (else every one of them is abandoned)."""
    res = robustrel.analyze(sp.sdof_problem("kalman", "stability"), "sorm", max_components=2)
    plain = robustrel.analyze(sp.sdof_problem("kalman", "stability"), "sorm", max_components=2,
                              pilot=False)
    assert res.status == "converged"
    assert "not searched" in res.diagnostics["pilot"]["messages"][-1]
    assert res.failure_probability == pytest.approx(plain.failure_probability, rel=1e-6)
