"""Exact sensitivities against central differences of the limit state itself."""

from __future__ import annotations

import numpy as np
import pytest

import robustrel as rr
from robustrel.paper import spencer1994 as sp


def building_stability(n_stories: int) -> rr.ReliabilityProblem:
    """Stability of an ``n_stories`` shear building under velocity feedback of its first floor
    through a Pade delay (more than 24 closed-loop states from 11 stories on: the eigenvalue
    derivatives then go parameter by parameter over the rows each one touches)."""
    s = rr.ShearBuilding(n_stories)
    params = {}
    for names, mu in ((s.mass_names, 1.0), (s.damping_names, 0.5), (s.stiffness_names, 5034.0)):
        params.update({n: rr.normal(mu, 0.1 * mu) for n in names})
    params.update(k_c=rr.deterministic(2124.0), alpha=rr.deterministic(36.0),
                  tau=rr.normal(0.02, 0.002))
    loop = rr.ClosedLoop(s, rr.StaticGain([[-0.05]], sensors=("v1",)), rr.Delay("tau"))
    return rr.ReliabilityProblem(rr.ParameterSpace(params), rr.Stability(loop))

#: The tolerance of tracked-mode derivatives (the Kalman loop's stability case below).
STABILITY_TOLERANCE = 2e-4

CASES = [
    ("sdof", "kalman", "stability", 2e-4),
    ("sdof", "lqr", "stability", 1e-6),
    ("sdof", "phase", "rms_displacement", 1e-6),
    ("sdof", "kalman", "rms_control", 1e-6),
    pytest.param("3dof", "accel_feedback_g200", "stability", 1e-4, marks=pytest.mark.slow),
    pytest.param("3dof", "accel_feedback_g5000", "rms_control", 1e-5, marks=pytest.mark.slow),
    ("12-story", "velocity", "stability", 1e-4),
]


@pytest.mark.parametrize(("example", "controller", "limit_state", "tol"), CASES)
def test_exact_gradient_matches_central_differences(example, controller, limit_state, tol):
    if example == "12-story":
        problem = building_stability(12)
    else:
        make = sp.sdof_problem if example == "sdof" else sp.threedof_problem
        problem = make(controller, limit_state)
    ls = problem.evaluator  # the physical-space methods, as the problem calls them
    u = np.random.default_rng(1).standard_normal((3, problem.n_random)) * 0.8
    p = problem.space.as_mapping(problem.space.to_physical(u))
    g, G = ls.gradient(p)
    np.testing.assert_allclose(g, ls.evaluate(p), rtol=1e-12, atol=1e-12)
    scale = np.abs(G).max(axis=2) + 1e-12
    for k, name in enumerate(problem.limit_state.parameter_names):
        if problem.space[name].std == 0:
            continue
        h = 1e-4 * np.abs(p[name])  # smaller steps are dominated by round-off
        fd = (ls.evaluate({**p, name: p[name] + h})
              - ls.evaluate({**p, name: p[name] - h})) / (2 * h[:, None])
        err = np.abs(fd - G[:, :, k]) / scale
        own = [j for j in range(err.shape[1]) if j not in problem.nested_components]
        assert np.max(err[:, own]) < tol, name
        if problem.nested_components:  # an RMS limit state's tracked modes, as for stability
            assert np.max(err[:, list(problem.nested_components)]) < STABILITY_TOLERANCE, name


def test_exact_gradient_in_u_space_and_counted_once():
    problem = sp.sdof_problem("phase", "rms_control").fresh()
    u = np.array([0.3, -0.2, 0.5, 0.1])
    _, J = problem.gradient_u(u)
    assert problem.n_evaluations == 1
    h = 1e-6
    fd = np.array([(problem.g_u((u + h * e)[None])[0] - problem.g_u((u - h * e)[None])[0])
                   / (2 * h) for e in np.eye(4)]).T
    np.testing.assert_allclose(J[0], fd[0], rtol=1e-5, atol=1e-9)  # the RMS target
    scale = np.abs(J[1:]).max()  # its instability components: tracked modes
    assert np.abs(J[1:] - fd[1:]).max() < STABILITY_TOLERANCE * scale


@pytest.mark.parametrize(("example", "controller"), [
    ("sdof", "kalman"), pytest.param("3dof", "accel_feedback_g200", marks=pytest.mark.slow)])
def test_untracked_stability_gradient_matches_central_differences(example, controller):
    """Every eigenvalue's ``-Re lambda`` with its exact derivative, no tracking: the values
    are the eigenvalues' (their minimum is the series-system value), and each derivative
    matches central differences of the eigenvalue nearest to it; counted once in u-space."""
    make = sp.sdof_problem if example == "sdof" else sp.threedof_problem
    problem = make(controller, "stability").fresh()
    ls = problem.limit_state
    u = np.random.default_rng(4).standard_normal(problem.n_random) * 0.5
    x = problem.space.to_physical(u[None])
    p = problem.space.as_mapping(x)
    g, G = ls.untracked_gradient(p)
    lam = np.linalg.eigvals(ls.loop.assemble(p).A[0])
    np.testing.assert_allclose(np.sort(g[0]), np.sort(-lam.real), rtol=1e-12)
    assert g[0].min() == pytest.approx(ls.evaluate_system(p)[0], rel=1e-12)
    assert g[0].min() == pytest.approx(problem.evaluator.evaluate(p)[0].min(), rel=1e-12)
    for k, name in enumerate(ls.parameter_names):
        if problem.space[name].std == 0:
            continue
        h = 1e-6 * abs(float(p[name][0]))

        def eig_at(v, name=name):
            return np.linalg.eigvals(ls.loop.assemble({**p, name: np.array([v])}).A[0])

        up, down = eig_at(p[name][0] + h), eig_at(p[name][0] - h)
        for i, li in enumerate(lam):  # the perturbed eigenvalues nearest to each one
            d = (-up[np.argmin(abs(up - li))].real + down[np.argmin(abs(down - li))].real) / (2 * h)
            assert d == pytest.approx(G[0, i, k], rel=1e-4, abs=1e-6 * np.abs(G[0]).max()), name
    own = problem.fresh()
    g_u, J_u = own.untracked_gradient_u(u)
    assert own.n_evaluations == 1
    np.testing.assert_allclose(g_u, g[0])
    assert J_u.shape == (len(lam), problem.n_random)


@pytest.mark.parametrize("space_kind", ["independent normal", "correlated", "lognormal"])
def test_exact_gradient_to_u_space_on_every_route(space_kind):
    """The chain rule to u-space: the closed form of independent normal marginals, and the
    general Jacobian of correlated or non-normal ones (the limit state reads its parameters in
    another order than the space's), against central differences in u."""
    from robustrel import LimitState, ParameterSpace, ReliabilityProblem, lognormal, normal
    class Quadratic(LimitState):
        has_gradient = True
        parameter_names = ("b", "a", "c")  # not the space's order

        def evaluate(self, p):
            a, b, c = (np.asarray(p[k]) for k in "abc")
            return np.column_stack([a * b - 0.3 * a ** 2 + 0.1 * c, 4.0 - b])

        def gradient(self, p):
            a, b = np.asarray(p["a"]), np.asarray(p["b"])
            G = np.zeros((len(a), 2, 3))
            G[:, 0, 0], G[:, 0, 1], G[:, 1, 0], G[:, 0, 2] = a, b - 0.6 * a, -1.0, 0.1
            return self.evaluate(p), G

    spec = {"a": normal(2.0, 0.4), "c": normal(1.0, 1.0), "b": normal(3.0, 0.5)}
    corr = None
    if space_kind == "correlated":
        corr = [[1.0, 0.3, 0.5], [0.3, 1.0, 0.2], [0.5, 0.2, 1.0]]
    elif space_kind == "lognormal":
        spec["b"] = lognormal(3.0, 0.5)
    problem = ReliabilityProblem(ParameterSpace(spec, corr), Quadratic())
    u = np.array([0.4, -0.3, 0.8])
    _, J = problem.gradient_u(u)
    h = 1e-6
    fd = np.stack([(problem.g_u((u + h * e)[None])[0] - problem.g_u((u - h * e)[None])[0])
                   / (2 * h) for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-8)
