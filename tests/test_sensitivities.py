"""Exact sensitivities against central differences of the limit state itself."""

from __future__ import annotations

import numpy as np
import pytest

from robustrel.examples import spencer1994 as sp

CASES = [
    ("sdof", "kalman", "stability", 2e-4),
    ("sdof", "lqr", "stability", 1e-6),
    ("sdof", "phase", "rms_displacement", 1e-6),
    ("sdof", "kalman", "rms_control", 1e-6),
    ("3dof", "accel_feedback_g200", "stability", 1e-4),
    ("3dof", "accel_feedback_g5000", "rms_control", 1e-5),
]


@pytest.mark.parametrize(("example", "controller", "limit_state", "tol"), CASES)
def test_exact_gradient_matches_central_differences(example, controller, limit_state, tol):
    make = sp.sdof_problem if example == "sdof" else sp.threedof_problem
    problem = make(controller, limit_state)
    ls = problem.limit_state
    u = np.random.default_rng(1).standard_normal((3, problem.n_random)) * 0.8
    p = problem.space.as_mapping(problem.space.to_physical(u))
    g, G = ls.gradient(p)
    np.testing.assert_allclose(g, ls.evaluate(p), rtol=1e-12, atol=1e-12)
    scale = np.abs(G).max(axis=2) + 1e-12
    for k, name in enumerate(ls.parameter_names):
        if problem.space[name].std == 0:
            continue
        h = 1e-4 * np.abs(p[name])  # smaller steps are dominated by round-off
        fd = (ls.evaluate({**p, name: p[name] + h})
              - ls.evaluate({**p, name: p[name] - h})) / (2 * h[:, None])
        assert np.max(np.abs(fd - G[:, :, k]) / scale) < tol, name


def test_exact_gradient_in_u_space_and_counted_once():
    problem = sp.sdof_problem("phase", "rms_control").counted()
    u = np.array([0.3, -0.2, 0.5, 0.1])
    _, J = problem.gradient_u(u)
    assert problem.n_evaluations == 1
    h = 1e-6
    fd = np.array([(problem.g_u((u + h * e)[None])[0] - problem.g_u((u - h * e)[None])[0])
                   / (2 * h) for e in np.eye(4)]).T
    np.testing.assert_allclose(J, fd, rtol=1e-5, atol=1e-9)


def test_matrix_derivatives_with_the_base_batch():
    from robustrel.sensitivities import matrix_derivatives

    problem = sp.sdof_problem("kalman", "stability")
    loop = problem.limit_state.loop
    u = np.random.default_rng(2).standard_normal((4, problem.n_random))
    p = problem.space.as_mapping(problem.space.to_physical(u))
    names = list(loop.parameter_names)

    def build(q):
        return (loop.assemble(q).A,)

    plain = matrix_derivatives(build, p, names)
    (base,), derivs = matrix_derivatives(build, p, names, with_base=True)
    np.testing.assert_array_equal(base, build(p)[0])
    for a, b in zip(plain, derivs, strict=True):
        np.testing.assert_allclose(a[0], b[0], rtol=0, atol=0)


def test_stepped_copies_of_every_column_are_those_of_each_column():
    # the product-and-sum copies of the rule (every column stepped) are the column-by-column
    # ones bit for bit, and a non-finite value steps only its own column
    from robustrel.sensitivities import _step_signs, _stepped_copies, matrix_derivatives_x

    X = np.random.default_rng(5).standard_normal((3, 4)) * [1.0, 1e-5, 30.0, 2.0]
    steps = 1e-6 * np.maximum(np.abs(X), 1e-3)
    for b in (0, 1):
        np.testing.assert_array_equal(X[None] + _step_signs(4, b)[:, None, :] * steps[None],
                                      _stepped_copies(X, range(4), steps, b))
    keys = ["a", "b", "c", "d"]

    def build(q):
        return (np.stack([q[k] for k in keys], axis=1) ** 2,)

    Y = np.where(np.arange(4) == 2, np.inf, X)  # column c is infinite
    (base,), (d,) = matrix_derivatives_x(build, keys, Y, range(4), with_base=True,
                                         stacked=True)  # d: (parameter, sample, column)
    np.testing.assert_array_equal(base, Y ** 2)
    for k in (0, 1, 3):
        np.testing.assert_allclose(d[k][:, k], 2 * Y[:, k], rtol=1e-6)
        assert not np.delete(d[k], [k, 2], axis=1).any()  # the others untouched
    assert np.isnan(d[2][:, 2]).all()  # (inf - inf): never read, a non-finite sample


def test_eigenvalue_derivatives_small_and_large_loop_paths_agree(monkeypatch):
    import robustrel.sensitivities as sens

    rng = np.random.default_rng(4)
    A = rng.standard_normal((3, 7, 7))
    dA = [rng.standard_normal((3, 7, 7)) * (rng.random((1, 7, 1)) < 0.5) for _ in range(4)]
    lam, V = np.linalg.eig(A)
    small = sens.eigenvalue_derivatives(lam, V, dA)
    # the derivatives as one (P, N, n, n) array: the same numbers
    np.testing.assert_array_equal(sens.eigenvalue_derivatives(lam, V, np.stack(dA)), small)
    monkeypatch.setattr(sens, "_SMALL_LOOP", 0)
    rows = sens.eigenvalue_derivatives(lam, V, dA)
    np.testing.assert_allclose(small, rows, rtol=1e-12, atol=1e-12)
    # and against the definition w_k dA v_k
    W = np.linalg.inv(V)
    k = 2
    np.testing.assert_allclose(small[1, k, 3], W[1, k] @ dA[3][1] @ V[1, :, k], rtol=1e-12)
    # real eigenvalues only (real eigenvectors): still complex derivatives
    sym = A + np.swapaxes(A, 1, 2)
    lam_r, V_r = np.linalg.eig(sym)
    assert np.iscomplexobj(sens.eigenvalue_derivatives(lam_r, V_r, dA))


@pytest.mark.parametrize(("example", "controller"), [("sdof", "kalman"),
                                                      ("3dof", "accel_feedback_g200")])
def test_untracked_stability_gradient_matches_central_differences(example, controller):
    """Every eigenvalue's ``-Re lambda`` with its exact derivative, no tracking: the values
    are the eigenvalues' (their minimum is the series-system value), and each derivative
    matches central differences of the eigenvalue nearest to it; counted once in u-space."""
    make = sp.sdof_problem if example == "sdof" else sp.threedof_problem
    problem = make(controller, "stability").counted()
    ls = problem.limit_state
    u = np.random.default_rng(4).standard_normal(problem.n_random) * 0.5
    x = problem.space.to_physical(u[None])
    p = problem.space.as_mapping(x)
    g, G = ls.untracked_gradient(p)
    lam = np.linalg.eigvals(ls.loop.assemble(p).A[0])
    np.testing.assert_allclose(np.sort(g[0]), np.sort(-lam.real), rtol=1e-12)
    assert g[0].min() == pytest.approx(ls.evaluate_system(p)[0], rel=1e-12)
    assert g[0].min() == pytest.approx(ls.evaluate(p)[0].min(), rel=1e-12)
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
    g_u, J_u = problem.untracked_gradient_u(u)
    assert problem.n_evaluations == 1
    np.testing.assert_allclose(g_u, g[0])
    assert J_u.shape == (len(lam), problem.n_random)


@pytest.mark.parametrize("space_kind", ["independent normal", "correlated", "lognormal", "unread"])
def test_exact_gradient_to_u_space_on_every_route(space_kind):
    """The chain rule to u-space: the closed form of independent normal marginals, and the
    general Jacobian of correlated or non-normal ones (and parameters the limit state does not
    read), against central differences in u."""
    from robustrel import LimitState, ParameterSpace, ReliabilityProblem, lognormal, normal

    class Quadratic(LimitState):
        has_gradient = True
        parameter_names = ("b", "a")  # not the space's order

        def evaluate(self, p):
            a, b = np.asarray(p["a"]), np.asarray(p["b"])
            return np.column_stack([a * b - 0.3 * a ** 2, 4.0 - b])

        def gradient(self, p):
            a, b = np.asarray(p["a"]), np.asarray(p["b"])
            G = np.zeros((len(a), 2, 2))
            G[:, 0, 0], G[:, 0, 1], G[:, 1, 0] = a, b - 0.6 * a, -1.0
            return self.evaluate(p), G

    spec = {"a": normal(2.0, 0.4), "c": normal(1.0, 1.0), "b": normal(3.0, 0.5)}
    corr = None
    if space_kind == "correlated":
        corr = [[1.0, 0.3, 0.5], [0.3, 1.0, 0.2], [0.5, 0.2, 1.0]]
    elif space_kind == "lognormal":
        spec["b"] = lognormal(3.0, 0.5)
    elif space_kind == "unread":
        spec = {"a": normal(2.0, 0.4), "b": normal(3.0, 0.5), "z": normal(0.0, 1.0)}
    problem = ReliabilityProblem(ParameterSpace(spec, corr), Quadratic())
    u = np.array([0.4, -0.3, 0.8])
    _, J = problem.gradient_u(u)
    h = 1e-6
    fd = np.stack([(problem.g_u((u + h * e)[None])[0] - problem.g_u((u - h * e)[None])[0])
                   / (2 * h) for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-8)
