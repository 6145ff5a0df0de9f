"""Mode tracking at size: which stability components FORM pursues, the rule
that gives a search up for its tangent planes, and mode shapes read from the structure's own
map of its degrees of freedom.

The rule is in ``docs/decisions/0005-which-components-are-pursued.md``: every component is
screened, best first under one bound, and given up only where the planes of two iterates agree
that its design point lies beyond the window.  The tests below hold it to losing no design
point that carries 1 % of the failure probability, against a search that pushes every such
verdict out (a wider window), on the paper's two examples and on the 10-story building with an
active mass driver.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy import optimize, stats

import robustrel as rr
from robustrel.examples import amd_building as amd
from robustrel.paper import spencer1994 as sp
from robustrel.plugin import series_system
from robustrel.plugins.form_sorm.search_context import far_verdict

#: The share of the failure probability a design point must not be lost at.
SHARE = 0.01


# -- the rule that gives a search up for its planes ------------------------------------------


def test_planes_closing_in_from_inside_the_limit_are_no_verdict():
    # the three-story gamma-200 acceleration loop's 6.6 Hz mode: its plane at the mean puts the
    # design point at 14.7, at |u| = 1.31 at 7.44 (both beyond 5.25); their secant meets
    # r = |u| at 2.25, and the mode has a design point at 2.75
    assert far_verdict((0.0, 14.7), (1.31, 7.44), 5.25) is None


@pytest.mark.parametrize("previous, current, limit", [
    ((0.0, 6.0), (2.0, 9.0), 5.0),  # the planes recede from the iterates
    ((3.0, 9.0), (2.0, 7.0), 5.0),  # the search is moving in (the merit function holds it)
    ((1.0, 12.0), (5.25, 5.5), 5.25),  # at the limit's radius the secant agrees
    ((0.0, 20.0), (1.0, 18.0), 5.0),  # closing in, too slowly: the secant meets at 10
])
def test_planes_that_agree_on_a_far_design_point_are_a_verdict(previous, current, limit):
    why = far_verdict(previous, current, limit)
    assert why is not None and why.startswith("abandoned: the tangent planes at two iterates")


def test_one_plane_within_the_limit_is_no_verdict():
    assert far_verdict((0.0, 4.0), (1.0, 9.0), 5.0) is None
    assert far_verdict((0.0, 9.0), (1.0, 4.0), 5.0) is None


class Bent(rr.LimitState):
    """``near = 3.3 - u3`` and ``bent = a - b u1 - c u1 u2``: the bent component's gradient
    turns as the search moves, so that its tangent planes at the mean and at the first iterate
    (where the line search lands after its trial at the limit is rejected) both put the design
    point beyond ``3.3 + 3``, while it lies at 4.23 and carries 2.5 % of the probability."""

    has_gradient = True
    name = "bent"
    a, b, c = 1.423, 0.0967, 0.126

    @property
    def parameter_names(self):
        return ("u1", "u2", "u3")

    @property
    def component_labels(self):
        return ("near", "bent")

    def evaluate(self, p):
        u1, u2, u3 = (np.asarray(p[k], dtype=float) for k in self.parameter_names)
        return np.column_stack([3.3 - u3, self.a - self.b * u1 - self.c * u1 * u2])

    def gradient(self, p):
        u1, u2, _ = (np.asarray(p[k], dtype=float) for k in self.parameter_names)
        G = np.zeros((len(u1), 2, 3))
        G[:, 0, 2] = -1.0
        G[:, 1, 0] = -self.b - self.c * u2
        G[:, 1, 1] = -self.c * u1
        return self.evaluate(p), G


def test_a_component_whose_planes_overshoot_from_inside_keeps_its_design_point():
    space = rr.ParameterSpace({k: rr.normal(0.0, 1.0) for k in ("u1", "u2", "u3")})
    res = rr.analyze(rr.ReliabilityProblem(space, Bent()), "form", sample_check=0)
    ls = Bent()
    star = optimize.minimize(lambda u: u @ u, np.array([3.0, 3.0]), jac=lambda u: 2 * u,
                             constraints=[{"type": "eq", "fun": lambda u: ls.a - ls.b * u[0]
                                           - ls.c * u[0] * u[1]}], method="SLSQP",
                             options={"ftol": 1e-14})
    beta_bent = float(np.sqrt(star.fun))
    betas = {dp.label: dp.beta for dp in res.design_points}
    assert betas["bent"] == pytest.approx(beta_bent, abs=1e-4), res.messages
    p_near, p_bent = stats.norm.sf(3.3), stats.norm.sf(beta_bent)
    assert p_bent / (p_near + p_bent) > 0.02  # a point that matters
    # orthogonal design points: the series probability is exact
    assert res.failure_probability == pytest.approx(1 - (1 - p_near) * (1 - p_bent), rel=1e-4)
    assert res.status == "converged"


# -- ulp noise ------------------------------------------------------------------------------


def _perturbed_problem(controller: str, seed: int | None) -> rr.ReliabilityProblem:
    """The 3-story stability problem with the controller's matrices perturbed by a random
    relative 1e-10 (None: as designed)."""
    base = sp.threedof_controller(controller)
    if seed is None:
        ctrl = base
    else:
        rng = np.random.default_rng(seed)
        mats = [m * (1 + 1e-10 * rng.standard_normal(m.shape)) for m in base.realization()]
        ctrl = rr.LTIController(control.ss(*mats), base.sensors, feedback="positive")
    return rr.ReliabilityProblem(sp.threedof_space(), rr.Stability(sp.threedof_loop(ctrl)))


def _within_window(res: rr.ReliabilityResult, window: float = 3.0) -> list[tuple[int, float]]:
    best = res.design_points[0].beta
    return [(dp.component, dp.beta) for dp in res.design_points if dp.beta <= best + window]


def test_design_points_do_not_depend_on_ulp_noise_of_the_controller():
    # noise of a relative 1e-10 in the LQG design leaves FORM's design points as they are:
    # the three within the window, not the first alone (converged, with a quarter of p missing)
    runs = [rr.analyze(_perturbed_problem("accel_feedback_g200", seed), "form", sample_check=0)
            for seed in (None, 0, 1, 2)]
    ref = _within_window(runs[0])
    assert len(ref) == 3 and sorted(j for j, _ in ref) == [1, 1, 2], ref
    for res in runs[1:]:
        got = _within_window(res)
        assert [j for j, _ in got] == [j for j, _ in ref]
        np.testing.assert_allclose([b for _, b in got], [b for _, b in ref], rtol=1e-6)
        # (the directions, and so the series, agree to the search's alignment tolerance)
        assert res.beta == pytest.approx(runs[0].beta, rel=1e-4)
        assert res.status == "converged"


# -- no design point carrying 1 % of p is lost ------------------------------------------------


def _on_its_surface(problem: rr.ReliabilityProblem, dp: rr.DesignPoint) -> bool:
    """The point lies on its component's surface when the component is evaluated afresh
    (tracked from the mean): a warm start may have given the search another mode's value."""
    fresh = problem.fresh()
    g0 = fresh.g_u(np.zeros((1, fresh.n_random)))[0, dp.component]
    g = fresh.g_u(dp.u[None, :])[0, dp.component]
    return bool(abs(g) <= 1e-3 * abs(g0))


def _assert_nothing_that_matters_is_lost(make, reference_window: float) -> rr.ReliabilityResult:
    """FORM with its defaults finds every design point of the reference (FORM with a wider
    window) that carries ``SHARE`` of the reference's series probability, and those it misses
    carry less than that together."""
    res = rr.analyze(make(), "form", sample_check=0)
    ref = rr.analyze(make(), "form", sample_check=0, window=reference_window)
    problem = make()
    genuine = [dp for dp in ref.design_points if dp.converged and _on_its_surface(problem, dp)]
    assert genuine, ref.design_points
    p_ref = series_system([dp.beta for dp in genuine], [dp.alpha for dp in genuine]).probability
    missing = [dp for dp in genuine
               if not any(d.component == dp.component and abs(d.beta - dp.beta) <= 1e-3 * dp.beta
                          and np.linalg.norm(d.u - dp.u) <= 1e-2 * dp.beta
                          for d in res.design_points)]
    lost = sum(stats.norm.sf(dp.beta) for dp in missing)
    assert lost < SHARE * p_ref, ([(dp.beta, dp.label) for dp in missing], res.messages)
    assert res.status == "converged", res.messages
    return res


PAPER = [pytest.param(lambda c=c: sp.sdof_problem(c, "stability"), id=f"sdof-{c}")
         for c in sp.SDOF_CONTROLLERS]
PAPER += [pytest.param(lambda c=c: sp.threedof_problem(c, "stability"), id=f"3dof-{c}",
                       marks=pytest.mark.slow) for c in sp.THREEDOF_CONTROLLERS]


@pytest.mark.parametrize("make", PAPER)
def test_no_design_point_carrying_1pct_is_lost_on_the_paper_examples(make):
    # the reference gives no search up for its planes before 30 beyond the best point
    _assert_nothing_that_matters_is_lost(make, 30.0)


@pytest.mark.slow
def test_no_design_point_carrying_1pct_is_lost_on_the_amd_building():
    # 21 random variables, 19 mode clusters of a 50-state loop (3rd-order Pade delay, LQG);
    # the reference pushes every verdict 3 further out (window 6: twice the default, and
    # more than twice the 2.58 within which a point carries 1 % of p whatever the best index)
    res = _assert_nothing_that_matters_is_lost(lambda: amd.problem("stability"), 6.0)
    assert amd.loop().n_states >= 40 and res.diagnostics["linearised_beta"].__len__() >= 15
    assert res.method_evaluations < 3000  # far components given up, not followed (4700+)


# -- mode shapes ------------------------------------------------------------------------------


def test_mode_shapes_follow_the_degrees_of_freedom_of_the_amd_building():
    problem = amd.problem("stability")
    states = amd.structure().mode_shape_states
    assert "AMD on 10" in states and len(states) == 11
    for j in range(3):
        d = problem.describe(np.zeros(problem.n_random), j)
        assert d["mode_shape_labels"] == list(states)
        shape = np.array(d["mode_shape"])
        assert shape.shape == (11,) and np.max(np.abs(shape)) == pytest.approx(1.0)
        assert all(isinstance(v, float) for v in d["mode_shape"])


def test_mode_shapes_of_a_state_space_structure_take_every_state():
    # three states (an odd number: the first half is no set of displacements)
    A = rr.Affine(constant=[[0, 1, 0], [0, -0.4, 1], [0, 0, -20.0]],
                  k=[[0, 0, 0], [-1, 0, 0], [0, 0, 0]])
    structure = rr.StateSpaceStructure(A, [[0], [0], [20.0]], [[0], [1], [0]])
    loop = rr.ClosedLoop(structure, rr.StaticGain([[2.0, 0.5]], sensors=("z1", "z2")))
    problem = rr.ReliabilityProblem(rr.ParameterSpace({"k": rr.normal(100.0, 10.0)}),
                                    rr.Stability(loop))
    Acl = loop.assemble({"k": np.array([100.0])}).A[0]
    lam, V = np.linalg.eig(Acl)
    for j in range(problem.n_components):
        d = problem.describe(np.zeros(1), j)
        assert d["mode_shape_labels"] == ["z1", "z2", "z3"]
        k = int(np.argmin(np.abs(lam - complex(d["eigenvalue"][0], d["eigenvalue"][1]))))
        v = np.abs(V[:3, k]) / np.max(np.abs(V[:3, k]))
        np.testing.assert_allclose(np.abs(d["mode_shape"]), v, atol=1e-9)
