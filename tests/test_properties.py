"""Property-based tests (hypothesis): answers robustrel must get right on *random* problems
whose exact answer is known, not only on the paper's.

- FORM is exact on linear limit states of Gaussian variables, correlated or not.
- The Nataf transforms round-trip, reproduce each marginal and the Gaussian copula.
- Stationary (Lyapunov) covariances of random stable systems are symmetric, positive
  semi-definite and solve their equation.
- Importance sampling is unbiased on problems with known answers (linear, two opposite
  half-planes, a paraboloid integrated here with SciPy).
- Results round-trip through JSON; beta and p agree over many decades; a series system's
  probability lies between its largest component's and their sum.

Every test runs a fixed number of examples from a fixed seed (``derandomize=True``), so CI sees
the same examples every time; ``ROBUSTREL_HYPOTHESIS_SCALE=10`` multiplies the example budgets
for a deeper search by hand.  The settings are applied per test (no global hypothesis profile is
loaded, so other test modules are not affected).
"""

from __future__ import annotations

import json
import math
import os
import warnings

import numpy as np
import pytest
import scipy.linalg
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy import integrate, stats

import robustrel as rr
from robustrel.limit_states import lyapunov  # no public route takes a bare (A, E, S)
from robustrel.plugin import (
    STATUSES,
    beta_from_probability,
    series_probability,
    series_system,
    standard_normal,
)

_SCALE = float(os.environ.get("ROBUSTREL_HYPOTHESIS_SCALE", "1"))
_CI = settings(derandomize=True, deadline=None, database=None, print_blob=True,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
_EPS = np.finfo(float).eps


def budget(n: int) -> settings:
    """The CI settings with ``n`` examples (times ``ROBUSTREL_HYPOTHESIS_SCALE``)."""
    return settings(_CI, max_examples=max(1, round(n * _SCALE)))


# ---------------------------------------------------------------------------- strategies
def _floats(lo: float, hi: float, subnormal: bool | None = None) -> st.SearchStrategy[float]:
    """Finite floats in [lo, hi]; subnormal ones where the range has them unless
    ``subnormal=False``."""
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False, allow_subnormal=subnormal)


def _vector(n: int, lo: float, hi: float,
            subnormal: bool | None = None) -> st.SearchStrategy[np.ndarray]:
    return st.lists(_floats(lo, hi, subnormal), min_size=n, max_size=n).map(np.array)


@st.composite
def correlations(draw: st.DrawFn, n: int, min_eig: float = 0.02) -> np.ndarray:
    """A random valid correlation matrix: ``W W^T + d I`` normalised to a unit diagonal,
    kept away from singular (smallest eigenvalue >= ``min_eig``)."""
    if n == 1:
        return np.eye(1)
    W = draw(_vector(n * n, -1.0, 1.0)).reshape(n, n)
    d = draw(_floats(0.05, 1.0))
    C = W @ W.T + d * np.eye(n)
    s = np.sqrt(np.diag(C))
    R = C / np.outer(s, s)
    R = 0.5 * (R + R.T)
    np.fill_diagonal(R, 1.0)
    assume(np.linalg.eigvalsh(R).min() >= min_eig)
    return R


@st.composite
def unit_vectors(draw: st.DrawFn, n: int) -> np.ndarray:
    v = draw(_vector(n, -1.0, 1.0))
    if np.linalg.norm(v) < 0.1:  # (not assume(): a list of cases would be rejected too often)
        v[draw(st.integers(0, n - 1))] = 1.0
    return v / np.linalg.norm(v)


def _names(n: int, prefix: str = "x") -> list[str]:
    return [f"{prefix}{i}" for i in range(n)]


def _linear_fn(b: float, a: np.ndarray, names: list[str]):
    def g(**kw: np.ndarray) -> np.ndarray:
        return b + sum(a[i] * kw[nm] for i, nm in enumerate(names))
    return g


# ---------------------------------------------------------------------------- 1. FORM
@st.composite
def linear_gaussian_problems(draw: st.DrawFn) -> dict:
    """``g = b + a . x`` with x ~ N(mu, D R D), |beta| <= 8, every coefficient non-zero."""
    n = draw(st.integers(1, 6))
    mu = draw(_vector(n, -10.0, 10.0))
    sd = draw(_vector(n, 0.1, 5.0))
    mag = draw(_vector(n, 0.1, 3.0))
    sign = np.where(draw(st.lists(st.booleans(), min_size=n, max_size=n)), 1.0, -1.0)
    a = mag * sign
    b = draw(_floats(-20.0, 20.0))
    R = draw(correlations(n)) if draw(st.booleans()) and n > 1 else None
    Rm = np.eye(n) if R is None else R
    grad_u = np.linalg.cholesky(Rm).T @ (sd * a)  # g(u) = g0 + grad_u . u
    s = float(np.linalg.norm(grad_u))
    beta = (b + a @ mu) / s
    assume(abs(beta) <= 8.0)
    return {"n": n, "mu": mu, "sd": sd, "a": a, "b": b, "R": R, "beta": beta,
            "alpha": -grad_u / s}


@budget(40)
@given(linear_gaussian_problems())
def test_form_is_exact_on_linear_gaussian_limit_states(case: dict) -> None:
    n, mu, sd, a, b, R = (case[k] for k in ("n", "mu", "sd", "a", "b", "R"))
    beta, alpha = case["beta"], case["alpha"]
    names = _names(n)
    space = rr.ParameterSpace({nm: rr.normal(m, s) for nm, m, s in zip(names, mu, sd,
                                                                        strict=True)}, R)
    problem = rr.ReliabilityProblem(space, rr.FunctionLimitState(_linear_fn(b, a, names), names))
    res = rr.analyze(problem, method="form")

    assert res.status == "converged", res.messages
    assert res.beta == pytest.approx(beta, rel=1e-6, abs=1e-6)
    assert res.failure_probability == pytest.approx(standard_normal.sf(beta), rel=1e-4,
                                                     abs=1e-12)
    dp = res.design_points[0]
    assert dp.beta == pytest.approx(beta, rel=1e-6, abs=1e-6)
    np.testing.assert_allclose(dp.u, beta * alpha, atol=1e-6 * (1 + abs(beta)))
    # the design point lies on g = 0 (in physical units: relative to |a| |x|)
    g_star = b + a @ dp.x
    assert abs(g_star) <= 1e-6 * (abs(b) + np.abs(a) @ (np.abs(dp.x) + sd))
    # importance factors: alpha_i^2 (for correlated inputs, of the copula's standard variables
    # u = L^-1 z with L the Cholesky factor of R, the transform robustrel documents)
    if abs(beta) > 1e-3:  # (at beta = 0 the direction is still the gradient's, kept anyway)
        imp = np.array([res.importance[nm] for nm in names])
        np.testing.assert_allclose(imp, alpha ** 2, atol=1e-6)
        assert imp.sum() == pytest.approx(1.0, abs=1e-9)


@budget(15)
@given(linear_gaussian_problems(), st.integers(-6, 6))
def test_form_does_not_depend_on_the_units_of_g(case: dict, decades: int) -> None:
    """c g has the failure set of g: FORM's answer must not change with c = 10^k (units)."""
    n, mu, sd, a, b, R = (case[k] for k in ("n", "mu", "sd", "a", "b", "R"))
    c = 10.0 ** decades
    names = _names(n)
    space = rr.ParameterSpace({nm: rr.normal(m, s) for nm, m, s in zip(names, mu, sd,
                                                                        strict=True)}, R)
    problem = rr.ReliabilityProblem(space, rr.FunctionLimitState(_linear_fn(c * b, c * a, names),
                                                                 names))
    res = rr.analyze(problem, method="form")
    assert res.status == "converged", res.messages
    assert res.beta == pytest.approx(case["beta"], rel=1e-6, abs=1e-6)


def test_form_at_beta_zero_is_clean() -> None:
    space = rr.ParameterSpace({"a": rr.normal(1.0, 2.0), "b": rr.normal(-1.0, 1.0)})
    problem = rr.ReliabilityProblem(space, rr.FunctionLimitState(lambda a, b: a + 2 * b + 1.0,
                                                                 ["a", "b"]))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        res = rr.analyze(problem, method="form")
    assert res.status == "converged"
    assert res.beta == 0.0


# ---------------------------------------------------------------------------- 2. transforms
_MARGINALS = ("normal", "lognormal", "uniform", "truncated_normal", "gumbel_r", "weibull_min",
              "deterministic")


@st.composite
def marginals(draw: st.DrawFn, allow_fixed: bool = True):
    kind = draw(st.sampled_from(_MARGINALS if allow_fixed else _MARGINALS[:-1]))
    loc = draw(_floats(-5.0, 5.0))
    scale = draw(_floats(0.1, 3.0))
    if kind == "normal":
        return rr.normal(loc, scale)
    if kind == "lognormal":
        mean = draw(_floats(0.5, 20.0))
        return rr.lognormal(mean, mean * draw(_floats(0.02, 1.0)))
    if kind == "uniform":
        return rr.uniform(loc, loc + scale)
    if kind == "truncated_normal":
        lo = loc - scale * draw(_floats(0.3, 4.0))
        hi = loc + scale * draw(_floats(0.3, 4.0))
        if draw(st.booleans()):  # one side open
            lo, hi = (-np.inf, hi) if draw(st.booleans()) else (lo, np.inf)
        return rr.truncated_normal(loc, scale, lo, hi)
    if kind == "gumbel_r":
        return rr.marginal("gumbel_r", loc, scale)
    if kind == "weibull_min":
        return rr.marginal("weibull_min", draw(_floats(0.8, 5.0)), loc, scale)
    return rr.deterministic(loc)


@st.composite
def spaces(draw: st.DrawFn, correlated: bool | None = None) -> tuple[rr.ParameterSpace, list]:
    n = draw(st.integers(1, 5))
    dists = [draw(marginals()) for _ in range(n)]
    if all(isinstance(d, type(rr.deterministic(0.0))) for d in dists):
        dists[0] = draw(marginals(allow_fixed=False))
    n_random = sum(hasattr(d, "ppf") for d in dists)
    use_corr = draw(st.booleans()) if correlated is None else correlated
    R = draw(correlations(n_random, min_eig=0.05)) if use_corr and n_random > 1 else None
    space = rr.ParameterSpace({nm: d for nm, d in zip(_names(n), dists, strict=True)}, R)
    return space, dists


def _random_marginals(space: rr.ParameterSpace) -> list:
    return [p.distribution for p in space.parameters if p.is_random]


def _z_of_x(dists: list, x: np.ndarray) -> np.ndarray:
    """Phi^-1(F_i(x_i)) column by column, from SciPy alone (tails through survival functions)."""
    cols = []
    for i, d in enumerate(dists):
        xi = x[:, i]
        upper = xi > d.median()
        cols.append(np.where(upper, stats.norm.isf(d.sf(xi)), stats.norm.ppf(d.cdf(xi))))
    return np.column_stack(cols)


def _lower_cholesky(space: rr.ParameterSpace) -> np.ndarray:
    R = space.correlation
    return np.eye(space.n_random) if R is None else np.linalg.cholesky(R)


@budget(60)
@given(spaces(), st.data())
def test_transforms_round_trip_from_standard_space(case, data) -> None:
    space, dists = case
    q = space.n_random
    u = data.draw(_vector(3 * q, -6.0, 6.0)).reshape(3, q)
    x = space.to_physical(u)
    assert x.shape == (3, space.n_parameters)
    assert np.isfinite(x).all()
    for j, d in enumerate(dists):  # deterministic parameters keep their value
        if not hasattr(d, "ppf"):
            assert np.all(x[:, j] == d.value)
    back = space.to_standard(x)
    # what rounding x costs in u: |dz_i| ~ eps |x_i| f_i(x_i) / phi(z_i), times |L^-1|
    rand = [j for j, d in enumerate(dists) if hasattr(d, "ppf")]
    z = u @ _lower_cholesky(space).T
    xr = x[:, rand]
    pdf = np.column_stack([d.pdf(xr[:, i]) for i, d in enumerate(_random_marginals(space))])
    dz = 64 * _EPS * (np.abs(xr) + 1.0) * pdf / stats.norm.pdf(z)
    Linv = np.linalg.inv(_lower_cholesky(space))
    tol = 1e-8 + np.linalg.norm(Linv, 2) * np.linalg.norm(dz, axis=1)[:, None]
    assert np.all(np.abs(back - u) <= tol), (u, back, tol)


@budget(60)
@given(spaces(), st.data())
def test_transforms_round_trip_from_physical_space(case, data) -> None:
    space, dists = case
    rand = _random_marginals(space)
    # x inside each support: between the 1e-9 and 1 - 1e-9 quantiles (SciPy's, not robustrel's)
    t = data.draw(_vector(3 * len(rand), 0.0, 1.0)).reshape(3, len(rand))
    x = np.empty((3, space.n_parameters))
    i = 0
    for j, d in enumerate(dists):
        if hasattr(d, "ppf"):
            lo, hi = float(d.ppf(1e-9)), float(d.isf(1e-9))
            x[:, j] = lo + t[:, i] * (hi - lo)
            i += 1
        else:
            x[:, j] = d.value
    u = space.to_standard(x)
    assert u.shape == (3, space.n_random)
    assert np.isfinite(u).all()
    again = space.to_physical(u)
    xr = x[:, [j for j, d in enumerate(dists) if hasattr(d, "ppf")]]
    z = _z_of_x(rand, xr)
    pdf = np.column_stack([d.pdf(xr[:, k]) for k, d in enumerate(rand)])
    L = _lower_cholesky(space)
    cond = np.linalg.cond(L)
    # |dx| ~ |dz| phi(z) / f(x), with |dz| ~ cond(L) eps (1 + |z|) from the copula's solve
    tol = (1e-9 * (np.abs(xr) + 1.0)
           + 64 * cond * _EPS * (1.0 + np.abs(z)) * stats.norm.pdf(z) / pdf)
    got = again[:, [j for j, d in enumerate(dists) if hasattr(d, "ppf")]]
    assert np.all(np.abs(got - xr) <= tol), (xr, got, tol)
    np.testing.assert_array_equal(again[:, [j for j, d in enumerate(dists)
                                            if not hasattr(d, "ppf")]],
                                  x[:, [j for j, d in enumerate(dists) if not hasattr(d, "ppf")]])


@budget(40)
@given(spaces(correlated=False), st.data())
def test_each_marginal_is_phi_of_its_standard_variable(case, data) -> None:
    """Without correlation, x_i = F_i^-1(Phi(u_i)): F_i(x_i) = Phi(u_i) in both tails."""
    space, _ = case
    rand = _random_marginals(space)
    q = space.n_random
    u = data.draw(_vector(4 * q, -6.0, 6.0)).reshape(4, q)
    x = space.to_physical(u)[:, [j for j, p in enumerate(space.parameters) if p.is_random]]
    for i, d in enumerate(rand):
        ui, xi = u[:, i], x[:, i]
        tail = np.where(ui > 0, d.sf(xi), d.cdf(xi))  # the smaller side, accurately
        expect = stats.norm.sf(np.abs(ui))
        # rounding x_i to a double moves the tail by eps |x_i| f(x_i)
        tol = 1e-9 * expect + 64 * _EPS * (np.abs(xi) + 1.0) * d.pdf(xi)
        assert np.all(np.abs(tail - expect) <= tol), (d.dist.name, ui, xi, tail, expect)


@budget(30)
@given(spaces(correlated=True))
def test_transform_is_a_gaussian_copula_with_the_given_correlation(case) -> None:
    """z = Phi^-1(F(x(u))) is linear in u, z = M u, with M M^T = R: whatever factor robustrel
    uses, the copula's correlation is the one given."""
    space, _ = case
    q = space.n_random
    R = np.eye(q) if space.correlation is None else np.asarray(space.correlation)
    rand_cols = [j for j, p in enumerate(space.parameters) if p.is_random]
    u = np.vstack([np.zeros(q), np.eye(q), -np.eye(q)])
    z = _z_of_x(_random_marginals(space), space.to_physical(u)[:, rand_cols])
    np.testing.assert_allclose(z[0], 0.0, atol=1e-8)
    M = 0.5 * (z[1:q + 1] - z[q + 1:]).T  # column j: z(e_j)
    np.testing.assert_allclose(z[1:q + 1].T, -z[q + 1:].T, atol=1e-8)  # linear, odd
    np.testing.assert_allclose(M @ M.T, R, atol=1e-7)


# ---------------------------------------------------------------------------- 3. Lyapunov
@st.composite
def stable_systems(draw: st.DrawFn) -> dict:
    """A stack of N stable systems (A, E) of one size, with a PSD spectral density S.

    A is a random matrix shifted so that max Re lambda <= -margin, or (one time in four) a
    defective one, ``-c I + N`` with N strictly upper triangular, whose eigenvectors are
    (numerically) parallel: the route around diagonalisation."""
    n = draw(st.integers(1, 8))
    n_in = draw(st.integers(1, 3))
    N = draw(st.integers(1, 4))
    As, Es = [], []
    for _ in range(N):
        M = draw(_vector(n * n, -3.0, 3.0)).reshape(n, n)
        if draw(st.integers(0, 3)) == 0:
            A = -draw(_floats(0.1, 3.0)) * np.eye(n) + np.triu(M, 1)
        else:
            margin = draw(_floats(0.1, 2.0))
            A = M - (np.linalg.eigvals(M).real.max() + margin) * np.eye(n)
        As.append(A)
        E = draw(_vector(n * n_in, -2.0, 2.0)).reshape(n, n_in)
        if np.abs(E).max() < 0.1:  # (no subnormal right-hand sides)
            E[0, 0] = 1.0
        Es.append(E)
    F = draw(_vector(n_in * n_in, -1.0, 1.0)).reshape(n_in, n_in)
    if np.abs(F).max() < 0.1:
        F[0, 0] = 1.0
    S = F @ F.T * draw(_floats(0.01, 10.0))
    return {"A": np.array(As), "E": np.array(Es), "S": S}


def _check_lyapunov(A: np.ndarray, Q: np.ndarray, X: np.ndarray) -> None:
    scale = (2 * np.linalg.norm(A, 2) * np.linalg.norm(X, 2) + np.linalg.norm(Q, 2)) or 1.0
    assert np.all(np.isfinite(X))
    assert np.linalg.norm(X - X.T, 2) <= 1e-12 * max(np.linalg.norm(X, 2), 1e-300)
    assert np.linalg.eigvalsh(0.5 * (X + X.T)).min() >= -1e-10 * max(np.linalg.norm(X, 2), 1e-300)
    residual = np.linalg.norm(A @ X + X @ A.T + Q, 2)
    assert residual <= 1e-8 * scale, residual / scale


@budget(60)
@given(stable_systems())
def test_lyapunov_covariances_are_symmetric_psd_and_solve_the_equation(case: dict) -> None:
    """Convention (robustrel.limit_states.lyapunov, _response): A X + X A^T + 2 pi E S E^T = 0."""
    A, E, S = case["A"], case["E"], case["S"]
    Q = 2 * np.pi * E @ S @ np.swapaxes(E, 1, 2)
    X = lyapunov.solve_lyapunov_batch(A, Q)
    assert X.shape == A.shape
    for k in range(len(A)):
        _check_lyapunov(A[k], Q[k], X[k])


@budget(60)
@given(stable_systems(), st.data())
def test_output_variances_are_those_of_the_covariance(case: dict, data) -> None:
    """The modal route to output variances (no covariance formed) gives diag(C X C^T) of
    SciPy's Bartels-Stewart solution, and inf for an unstable system."""
    A, E, S = case["A"], case["E"], case["S"]
    n = A.shape[1]
    m = data.draw(st.integers(1, 3))
    C = np.array([data.draw(_vector(m * n, -2.0, 2.0)).reshape(m, n) for _ in A])
    var = lyapunov.output_variance_batch(A, E, S, C)
    assert var.shape == (len(A), m)
    for k in range(len(A)):
        X = scipy.linalg.solve_continuous_lyapunov(A[k], -2 * np.pi * E[k] @ S @ E[k].T)
        expect = np.einsum("ij,jk,ik->i", C[k], X, C[k])
        size = np.einsum("ij,jk,ik->i", np.abs(C[k]), np.abs(X), np.abs(C[k]))
        assert np.all(var[k] >= 0)
        np.testing.assert_allclose(var[k], expect, rtol=1e-6, atol=1e-9 * size.max() + 1e-300)
    # one unstable system in the stack: inf there, the others unchanged
    bad = A.copy()
    bad[0] = bad[0] + (np.linalg.eigvals(bad[0]).real.max() * -1 + 0.5) * np.eye(n)
    var_bad = lyapunov.output_variance_batch(bad, E, S, C)
    assert np.all(np.isinf(var_bad[0]))
    np.testing.assert_allclose(var_bad[1:], var[1:], rtol=1e-9, atol=1e-300)


@st.composite
def controlled_buildings(draw: st.DrawFn) -> dict:
    """A shear building of 1-3 stories with random story properties and a small stabilising
    velocity feedback at floor 1."""
    n = draw(st.integers(1, 3))
    building = rr.ShearBuilding(n)
    p = {}
    for s in range(n):
        sfx = "" if n == 1 else str(s + 1)
        p[f"m{sfx}"] = draw(_floats(1.0, 20.0))
        p[f"c{sfx}"] = draw(_floats(0.1, 10.0))
        p[f"k{sfx}"] = draw(_floats(100.0, 8000.0))
    p["k_c"] = draw(_floats(0.0, 3000.0))
    p["alpha"] = draw(_floats(0.0, 40.0))
    return {"building": building, "params": p, "gain": draw(_floats(0.0, 0.2)),
            "S": draw(_floats(0.01, 10.0))}


@budget(15)
@given(controlled_buildings())
def test_public_rms_is_the_root_of_the_stationary_covariance(case: dict) -> None:
    """robustrel.rms (the public route) against SciPy's Lyapunov solution of the assembled
    closed loop, A X + X A^T + 2 pi E S E^T = 0."""
    building = case["building"]
    # (u = -K y with K < 0 on the floor-1 velocity adds damping through the tendon)
    loop = rr.ClosedLoop(building, rr.StaticGain([[-case["gain"]]], sensors=("v1",)))
    params = {k: np.array([v]) for k, v in case["params"].items()}
    batch = loop.assemble(params)
    A, E = batch.A[0], batch.E[0]
    assume(np.linalg.eigvals(A).real.max() < -1e-6)
    outputs = [o for o in loop.output_names if o != "u_command"]
    got = rr.rms(loop, params, outputs, case["S"])[0]
    S = case["S"] * np.eye(E.shape[1])
    X = scipy.linalg.solve_continuous_lyapunov(A, -2 * np.pi * E @ S @ E.T)
    _check_lyapunov(A, 2 * np.pi * E @ S @ E.T, 0.5 * (X + X.T))
    C = batch.output_map(outputs)[0]
    expect = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", C, X, C), 0.0))
    size = np.sqrt(np.einsum("ij,jk,ik->i", np.abs(C), np.abs(X), np.abs(C)))
    np.testing.assert_allclose(got, expect, rtol=1e-6, atol=1e-6 * size.max())


# ---------------------------------------------------------------------------- 4. IS
def _is_problem(betas_dirs: list[tuple[float, np.ndarray]], mu: np.ndarray, sd: np.ndarray,
                labels: bool = True) -> rr.ReliabilityProblem:
    """Components g_k = beta_k - alpha_k . u with u = (x - mu) / sd, x ~ N(mu, sd^2); without
    ``labels``, one black-box function min_k g_k."""
    n = len(mu)
    names = _names(n)
    space = rr.ParameterSpace({nm: rr.normal(m, s) for nm, m, s in zip(names, mu, sd,
                                                                        strict=True)})

    def g(**kw: np.ndarray) -> np.ndarray:
        u = np.column_stack([(kw[nm] - m) / s for nm, m, s in zip(names, mu, sd, strict=True)])
        values = np.column_stack([b - u @ a for b, a in betas_dirs])
        return values if labels else values.min(axis=1)

    lab = [f"branch{k}" for k in range(len(betas_dirs))] if labels else None
    return rr.ReliabilityProblem(space, rr.FunctionLimitState(g, names, labels=lab))


def _z_score(res: rr.ReliabilityResult, exact: float, confidence: float = 0.95) -> float:
    """(p_hat - p) / sd, sd read from the upper end of the (normal) interval."""
    half = res.ci[1] - res.failure_probability
    sd = half / stats.norm.ppf(0.5 + confidence / 2)
    assert sd > 0
    return (res.failure_probability - exact) / sd


@st.composite
def linear_is_cases(draw: st.DrawFn) -> dict:
    n = draw(st.integers(1, 4))
    return {"beta": draw(_floats(1.5, 4.5)), "alpha": draw(unit_vectors(n)),
            "mu": draw(_vector(n, -5.0, 5.0)), "sd": draw(_vector(n, 0.2, 3.0)),
            "seed": draw(st.integers(0, 2**31 - 1))}


@budget(25)
@given(linear_is_cases())
def test_is_interval_contains_the_exact_probability_at_four_sigma(case: dict) -> None:
    """Linear limit state: the 99.994 % (4 sigma) interval contains Phi(-beta)."""
    problem = _is_problem([(case["beta"], case["alpha"])], case["mu"], case["sd"])
    exact = float(standard_normal.sf(case["beta"]))
    res = rr.analyze(problem, method="is", seed=case["seed"], confidence=0.99994)
    assert res.status == "converged", res.messages
    assert res.ci[0] <= exact <= res.ci[1], (res.failure_probability, res.ci, exact)
    assert res.failure_probability == pytest.approx(exact, rel=0.5)


@budget(3)
@given(st.lists(linear_is_cases(), min_size=20, max_size=20))
def test_is_standardised_errors_are_centred(cases: list[dict]) -> None:
    """Across 20 problems, each with a seed of its own, (p_hat - p) / sd has mean near 0
    (|mean| <= 3.5 / sqrt(20): P ~ 5e-4 for unbiased estimates) and at most 4 of 20 beyond +-2
    (5 % expected; P(>= 5) ~ 0.3 %).  The seeds are fixed here, not drawn: hypothesis would
    otherwise repeat one seed (dependent errors) or hunt for an unlucky set of seeds."""
    zs = []
    for k, case in enumerate(cases):
        problem = _is_problem([(case["beta"], case["alpha"])], case["mu"], case["sd"])
        res = rr.analyze(problem, method="is", seed=20_000 + k)
        zs.append(_z_score(res, float(standard_normal.sf(case["beta"]))))
    zs = np.array(zs)
    assert abs(zs.mean()) <= 3.5 / math.sqrt(len(zs)), zs
    assert np.count_nonzero(np.abs(zs) > 2) <= 4, zs


@budget(15)
@given(st.data())
def test_is_on_two_opposite_half_planes(data) -> None:
    """A series system of two parallel half-planes on opposite sides of the origin:
    p = Phi(-beta1) + Phi(-beta2) (disjoint events), as labelled components and as one
    black-box min()."""
    n = data.draw(st.integers(1, 4))
    alpha = data.draw(unit_vectors(n))
    b1, b2 = data.draw(_floats(1.5, 4.5)), data.draw(_floats(1.5, 4.5))
    if data.draw(st.booleans()):
        b2 = b1  # the symmetric case, p = 2 Phi(-beta)
    mu, sd = data.draw(_vector(n, -5.0, 5.0)), data.draw(_vector(n, 0.2, 3.0))
    seed = data.draw(st.integers(0, 2**31 - 1))
    labelled = data.draw(st.booleans())
    problem = _is_problem([(b1, alpha), (b2, -alpha)], mu, sd, labels=labelled)
    exact = float(standard_normal.sf(b1) + standard_normal.sf(b2))
    res = rr.analyze(problem, method="is", seed=seed, confidence=0.99994)
    assert res.status == "converged", res.messages
    assert res.ci[0] <= exact <= res.ci[1], (res.failure_probability, res.ci, exact)
    form = rr.analyze(problem, method="form")
    # labelled, each half-plane is a component and both are found; as one black-box min(), a
    # region carrying less than 1e-3 of the nearest one's probability is not screened for
    share = float(standard_normal.sf(max(b1, b2)) / standard_normal.sf(min(b1, b2)))
    rel = 1e-5 if labelled or share >= 1e-3 else 1e-5 + share
    assert form.failure_probability == pytest.approx(exact, rel=rel)


def _paraboloid_exact(beta: float, kappa: float, n: int) -> float:
    """P(v_n >= beta + kappa/2 sum_{i<n} v_i^2), v standard normal: E[Phi(-beta - kappa r^2/2)]
    over the radius r ~ chi(n - 1) of the other coordinates, by SciPy's quadrature."""
    if n == 1:
        return float(stats.norm.sf(beta))
    chi = stats.chi(n - 1)
    val, _ = integrate.quad(lambda r: stats.norm.sf(beta + 0.5 * kappa * r * r) * chi.pdf(r),
                            0.0, np.inf, epsabs=0.0, epsrel=1e-10, limit=200)
    return float(val)


@budget(20)
@given(st.data())
def test_is_on_a_paraboloid(data) -> None:
    """g = beta - v_n + kappa/2 sum_{i<n} v_i^2 with v = Q u (a random rotation): the IS
    interval at 4 sigma contains the probability integrated here."""
    n = data.draw(st.integers(2, 4))
    beta = data.draw(_floats(1.5, 4.0))
    kappa = data.draw(_floats(-0.3, 0.6))
    assume(1 + beta * kappa >= 0.3)  # the apex is the (only) design point
    rot, _ = np.linalg.qr(data.draw(_vector(n * n, -1.0, 1.0)).reshape(n, n))
    assume(abs(np.linalg.det(rot)) > 0.5)
    mu, sd = data.draw(_vector(n, -5.0, 5.0)), data.draw(_vector(n, 0.2, 3.0))
    seed = data.draw(st.integers(0, 2**31 - 1))
    names = _names(n)
    space = rr.ParameterSpace({nm: rr.normal(m, s) for nm, m, s in zip(names, mu, sd,
                                                                        strict=True)})

    def g(**kw: np.ndarray) -> np.ndarray:
        u = np.column_stack([(kw[nm] - m) / s for nm, m, s in zip(names, mu, sd, strict=True)])
        v = u @ rot.T
        return beta - v[:, -1] + 0.5 * kappa * (v[:, :-1] ** 2).sum(axis=1)

    problem = rr.ReliabilityProblem(space, rr.FunctionLimitState(g, names))
    exact = _paraboloid_exact(beta, kappa, n)
    res = rr.analyze(problem, method="is", seed=seed, confidence=0.99994)
    assert res.status == "converged", res.messages
    assert res.ci[0] <= exact <= res.ci[1], (res.failure_probability, res.ci, exact)
    assert res.design_points[0].beta == pytest.approx(beta, rel=1e-5)


# ---------------------------------------------------------------------------- 5. more trust
@st.composite
def results(draw: st.DrawFn) -> rr.ReliabilityResult:
    """A random valid result: p in [0, 1], beta = -Phi^-1(p), NaN only when failed."""
    status = draw(st.sampled_from(STATUSES))
    if status == "failed" and draw(st.booleans()):
        p = beta = float("nan")
    else:
        p = draw(st.one_of(st.sampled_from([0.0, 1.0, 0.5, 5e-324]), _floats(0.0, 1.0),
                           _floats(-300.0, 0.0).map(lambda e: 10.0 ** e)))
        beta = beta_from_probability(p)
    q = draw(st.integers(1, 4))
    names = _names(q, "v")
    dps = []
    for k in range(draw(st.integers(0, 3))):
        u = draw(_vector(q, -8.0, 8.0))
        b = float(np.linalg.norm(u))
        assume(b > 1e-3)
        a = u / b
        dps.append(rr.DesignPoint(
            u=u, x=draw(_vector(q + 1, -1e6, 1e6)), alpha=a, beta=b,
            importance=dict(zip(names, (a ** 2).tolist(), strict=True)), component=k,
            label=draw(st.text(max_size=12)), probability=float(standard_normal.sf(b)),
            residual=draw(_floats(0.0, 1e-3)), alignment=draw(_floats(0.0, 1e-3)),
            converged=draw(st.booleans()), physical=draw(st.booleans()),
            details={"iterations": draw(st.integers(0, 1000)),
                     "curvatures": draw(st.lists(_floats(-10, 10), max_size=3))}))
    ci = None
    if draw(st.booleans()) and math.isfinite(p):
        lo, hi = sorted([draw(_floats(0.0, p)), draw(_floats(p, 1.0))])
        ci = (lo, hi)
    return rr.ReliabilityResult(
        method=draw(st.sampled_from(["FORM", "SORM", "IS", "MCS", "PCE"])),
        backend=draw(st.sampled_from(["form", "sorm", "is", "mcs", "third-party"])),
        status=status, failure_probability=p, beta=beta, ci=ci,
        n_evaluations=draw(st.integers(0, 10**9)), elapsed_s=draw(_floats(0.0, 1e5)),
        seed=draw(st.one_of(st.none(), st.integers(0, 2**63 - 1))),
        options={"tol": draw(_floats(1e-12, 1.0)), "name": draw(st.text(max_size=8))},
        design_points=tuple(dps), importance=dict(dps[0].importance) if dps else {},
        approximations={"breitung": draw(st.one_of(st.none(), _floats(0.0, 1.0))),
                        "far": draw(st.sampled_from([0.0, 1e-300, None]))},
        messages=tuple(draw(st.lists(st.text(max_size=30), max_size=3))),
        diagnostics={"n_samples": draw(st.integers(0, 10**7)),
                     "cov": draw(st.sampled_from([float("inf"), 0.1])),
                     "nested": {"bounds": [draw(_floats(0.0, 1.0)), float("-inf"),
                                           float("nan")]}})


def _same(a, b) -> bool:
    """Equality of JSON-like trees with NaN equal to NaN."""
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


@budget(50)
@given(results())
def test_results_round_trip_through_json(res: rr.ReliabilityResult) -> None:
    text = res.to_json()

    def no_constant(name: str) -> None:
        raise AssertionError(f"to_json wrote the non-standard JSON constant {name}")

    json.loads(text, parse_constant=no_constant)  # strict JSON: no NaN or Infinity literals
    back = rr.ReliabilityResult.from_json(text)
    assert back.to_json() == text
    assert _same(back.to_dict(), res.to_dict())
    assert _same(back.failure_probability, res.failure_probability)
    assert _same(back.beta, res.beta)
    assert back.ci == res.ci
    for d0, d1 in zip(res.design_points, back.design_points, strict=True):
        np.testing.assert_array_equal(d0.u, d1.u)
        np.testing.assert_array_equal(d0.x, d1.x)
        assert dict(d0.importance) == dict(d1.importance)


@budget(200)
@given(st.one_of(_floats(-320.0, -0.31).map(lambda e: 10.0 ** e), _floats(1e-300, 0.5)))
def test_beta_and_probability_agree_over_many_decades(p: float) -> None:
    assume(p > 0)
    beta = beta_from_probability(p)
    assert math.isfinite(beta) and beta >= 0
    assert float(standard_normal.sf(beta)) == pytest.approx(p, rel=1e-9 if p > 1e-300 else 1e-6)
    assert float(standard_normal.cdf(-beta)) == pytest.approx(p, rel=1e-9 if p > 1e-300
                                                              else 1e-6)
    if p >= 1e-15:  # mirror: beta(1 - p) = -beta(p), up to rounding 1 - p (eps / phi(beta))
        tol = 1e-9 + 2 * _EPS / float(standard_normal.pdf(beta))
        assert beta_from_probability(1.0 - p) == pytest.approx(-beta, rel=1e-9, abs=tol)
    # monotone: a smaller probability has a larger index
    assert beta_from_probability(p * 0.5) > beta


@budget(100)
@given(_floats(-8.0, 37.0))
def test_probability_of_beta_inverts(beta: float) -> None:
    # below beta = 0, p = Phi(-beta) is near 1 and rounding it costs eps / phi(beta) in beta
    tol = 1e-9 + (4 * _EPS / float(standard_normal.pdf(beta)) if beta < 0 else 0.0)
    assert beta_from_probability(float(standard_normal.sf(beta))) == pytest.approx(
        beta, rel=1e-9, abs=tol)
    assert beta_from_probability(0.0) == math.inf
    assert beta_from_probability(1.0) == -math.inf


@st.composite
def series_cases(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    q = draw(st.integers(1, 4))
    m = draw(st.integers(1, 3))  # (SciPy's multivariate normal CDF for 3+ costs ~0.1 s)
    betas = draw(_vector(m, -1.0, 6.0, subnormal=False))  # (subnormal: tested below)
    alphas = np.array([draw(unit_vectors(q)) for _ in range(m)])
    return betas, alphas


@budget(40)
@given(series_cases())
def test_series_probability_lies_between_its_bounds(case) -> None:
    betas, alphas = case
    p_i = standard_normal.sf(betas)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # SciPy's mvn in degenerate cases
        p = series_probability(betas, alphas)
        sysr = series_system(betas, alphas)
    # the sum-of-disjoint-events union is clipped to [max p_i, min(1, sum p_i)]: exact
    assert p_i.max() <= p <= min(1.0, p_i.sum()), (p, p_i)
    # with 3 components the orthants come from SciPy's (randomised) Genz integration: some 1e-7
    # relative in general, but up to ~3e-5 where the components' covariance is singular
    # (coincident directions, more components than variables)
    rel = 1e-9 if len(betas) <= 2 else 1e-4
    tol = rel * p_i.max() + 1e-300
    assert sysr.probability == pytest.approx(p, rel=rel, abs=tol)
    assert sysr.beta == pytest.approx(beta_from_probability(sysr.probability), rel=1e-9,
                                      abs=1e-9)
    assert sysr.lower_bound - tol <= sysr.probability <= sysr.upper_bound + tol
    np.testing.assert_allclose(np.linalg.norm(sysr.alpha), 1.0, atol=1e-9)
    # the order of the components does not matter
    perm = np.arange(len(betas))[::-1]
    assert series_probability(betas[perm], alphas[perm]) == pytest.approx(p, rel=rel, abs=tol)


@budget(60)
@given(_floats(-1.0, 6.0, subnormal=False), _floats(-1.0, 6.0, subnormal=False), st.data())
def test_two_component_series_probability_is_exact(b1: float, b2: float, data) -> None:
    """Two components: P1 + P2 - P(both), with P(both) from SciPy's bivariate normal; and the
    closed forms for identical directions (the larger p) and opposite ones (disjoint)."""
    q = data.draw(st.integers(2, 4))
    a1, a2 = data.draw(unit_vectors(q)), data.draw(unit_vectors(q))
    rho = float(np.clip(a1 @ a2, -1, 1))
    if abs(rho) < 0.999:  # (SciPy's bivariate CDF is unreliable next to rho = +-1)
        both = stats.multivariate_normal(mean=[0, 0], cov=[[1, rho], [rho, 1]]).cdf([-b1, -b2])
        exact = stats.norm.sf(b1) + stats.norm.sf(b2) - both
        p = series_probability([b1, b2], [a1, a2])
        assert p == pytest.approx(exact, rel=1e-5, abs=1e-8)
    # (a rounded unit vector's a.a is 1 - O(eps), an angle of O(1e-8) between "identical"
    # directions: p is that sensitive there, by a few 1e-9)
    same = series_probability([b1, b2], [a1, a1])
    assert same == pytest.approx(stats.norm.sf(min(b1, b2)), rel=1e-9, abs=1e-8)
    if b1 + b2 > 0:  # {a.U >= b1} and {-a.U >= b2} cannot both happen
        opposite = series_probability([b1, b2], [a1, -a1])
        assert opposite == pytest.approx(stats.norm.sf(b1) + stats.norm.sf(b2), rel=1e-9,
                                         abs=1e-8)


@pytest.mark.parametrize("a2", [(0.4472136, 0.89442719), (0.89442719, 0.4472136)])
def test_series_probability_with_a_subnormal_index(a2: tuple[float, float]) -> None:
    """Two half-planes through (next to) the origin: p = 1/2 + angle / (2 pi)."""
    a2 = np.array(a2) / np.linalg.norm(a2)
    exact = 0.5 + math.acos(a2[0]) / (2 * math.pi)
    assert series_probability([0.0, 5e-324], [[1.0, 0.0], a2]) == pytest.approx(exact, rel=1e-9)
