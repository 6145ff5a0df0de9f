"""Random parameters: marginals, the u <-> x transformation (Gaussian copula / Nataf), Jacobian."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from robustrel import (
    ParameterSpace,
    deterministic,
    lognormal,
    marginal,
    normal,
    truncated_normal,
    uniform,
)

MARGINALS = {
    "normal": lambda: normal(10.0, 1.5),
    "lognormal": lambda: lognormal(2.0, 0.6),
    "uniform": lambda: uniform(-1.0, 3.0),
    "truncated_normal": lambda: truncated_normal(1.0, 0.5, 0.2, 2.5),
    "gumbel_r": lambda: marginal("gumbel_r", 10.0, 2.0),
}


def _lognormal_log_params(mean: float, std: float) -> tuple[float, float]:
    """(mu, sigma) of log X for a lognormal of the given mean and std (closed form)."""
    s2 = np.log(1.0 + (std / mean) ** 2)
    return np.log(mean) - 0.5 * s2, np.sqrt(s2)


def _reference_x(dist, u: np.ndarray) -> np.ndarray:
    """F^{-1}(Phi(u)) with scipy directly, through the survival function on the upper side."""
    return np.where(u > 0, dist.isf(stats.norm.sf(u)), dist.ppf(stats.norm.cdf(u)))


# ---------------------------------------------------------------------------------- marginals
def test_marginal_factories_have_the_requested_moments():
    assert normal(10.0, 1.5).mean() == pytest.approx(10.0, rel=1e-14)
    assert normal(10.0, 1.5).std() == pytest.approx(1.5, rel=1e-14)
    ln = lognormal(2.0, 0.6)
    assert ln.mean() == pytest.approx(2.0, rel=1e-12)
    assert ln.std() == pytest.approx(0.6, rel=1e-12)
    mu, _ = _lognormal_log_params(2.0, 0.6)
    assert ln.median() == pytest.approx(np.exp(mu), rel=1e-12)
    un = uniform(-1.0, 3.0)
    assert (un.support()) == (-1.0, 3.0)
    tn = truncated_normal(1.0, 0.5, 0.2, 2.5)
    assert tn.support() == pytest.approx((0.2, 2.5), rel=1e-14)
    g = marginal("gumbel_r", 10.0, 2.0)
    assert g.mean() == pytest.approx(10.0 + 2.0 * np.euler_gamma, rel=1e-12)
    assert g.std() == pytest.approx(2.0 * np.pi / np.sqrt(6.0), rel=1e-12)
    # zero spread gives a deterministic parameter
    assert normal(3.0, 0.0) == deterministic(3.0)
    assert marginal("lognormal", 2.0, 0.6).std() == pytest.approx(0.6, rel=1e-12)


@pytest.mark.parametrize("kind", list(MARGINALS))
def test_round_trip_single_marginal_with_deterministic(kind):
    dist = MARGINALS[kind]()
    space = ParameterSpace({"c0": deterministic(-2.0), "a": dist, "c1": deterministic(3.5)})
    assert space.random_names == ("a",)
    assert space.n_parameters == 3 and space.n_random == 1
    u = np.linspace(-5.0, 5.0, 41)[:, None]
    x = space.to_physical(u)
    assert x.shape == (41, 3)
    np.testing.assert_array_equal(x[:, 0], -2.0)
    np.testing.assert_array_equal(x[:, 2], 3.5)
    # independent reference: x = F^{-1}(Phi(u)) via scipy directly
    np.testing.assert_allclose(x[:, 1], _reference_x(dist, u[:, 0]), rtol=1e-8)
    assert np.all(np.diff(x[:, 1]) > 0)
    lo, hi = dist.support()
    assert np.all((x[:, 1] >= lo) & (x[:, 1] <= hi))
    back = space.to_standard(x)
    assert back.shape == (41, 1)
    np.testing.assert_allclose(back, u, rtol=0, atol=1e-8)


def test_round_trip_mixed_space_random_points():
    params = {name: make() for name, make in MARGINALS.items()}
    params["fixed"] = deterministic(7.25)
    space = ParameterSpace(params)
    assert space.random_names == tuple(MARGINALS)
    # |u| <= 5: beyond that, x next to a finite bound (uniform, truncated normal) is no longer
    # resolved by double precision well enough to return u to 1e-8
    u = np.clip(np.random.default_rng(11).standard_normal((2000, 5)) * 1.7, -5.0, 5.0)
    x = space.to_physical(u)
    np.testing.assert_array_equal(x[:, -1], 7.25)
    for i, name in enumerate(MARGINALS):
        np.testing.assert_allclose(x[:, i], _reference_x(params[name], u[:, i]), rtol=1e-8)
    np.testing.assert_allclose(space.to_standard(x), u, rtol=0, atol=1e-8)
    # single vectors are accepted as a batch of one
    np.testing.assert_allclose(space.to_physical(u[0]), x[:1], rtol=1e-15)


# ---------------------------------------------------------------------------------- tails
def _gumbel_x(loc: float, scale: float, z: float) -> float:
    """Exact Gumbel quantile at Phi(z), written with the tail-accurate expression for each side."""
    if z > 0:
        return loc - scale * np.log(-np.log1p(-stats.norm.sf(z)))
    return loc - scale * np.log(-stats.norm.logcdf(z))


@pytest.mark.parametrize("z", [8.0, -8.0])
def test_tails_map_to_finite_x_and_back(z):
    mu, s = _lognormal_log_params(2.0, 0.6)
    space = ParameterSpace({"n": normal(10.0, 1.5), "ln": lognormal(2.0, 0.6),
                            "g": marginal("gumbel_r", 10.0, 2.0), "d": deterministic(1.0)})
    u = np.full((1, 3), z)
    x = space.to_physical(u)
    assert np.all(np.isfinite(x))
    expected = [10.0 + 1.5 * z, np.exp(mu + s * z), _gumbel_x(10.0, 2.0, z), 1.0]
    np.testing.assert_allclose(x[0], expected, rtol=1e-11)
    np.testing.assert_allclose(space.to_standard(x), u, rtol=0, atol=1e-8)


def test_lower_tail_of_bounded_marginals():
    # Tails that end at a bound: only representable (to 1e-8 in u) where the bound is 0 or the
    # side is unbounded; a uniform's upper side near a bound is limited by double precision of x.
    space = ParameterSpace({"un": uniform(0.0, 2.0), "tn": truncated_normal(1.0, 0.5, high=3.0)})
    u = np.array([[-8.0, -8.0]])
    x = space.to_physical(u)
    assert np.all(np.isfinite(x))
    assert x[0, 0] == pytest.approx(2.0 * stats.norm.cdf(-8.0), rel=1e-12)
    assert x[0, 1] == pytest.approx(1.0 + 0.5 * -8.0, rel=1e-6)
    np.testing.assert_allclose(space.to_standard(x), u, rtol=0, atol=1e-8)
    up = space.to_physical(np.array([[8.0, 8.0]]))
    assert np.all(np.isfinite(up)) and up[0, 0] <= 2.0 and up[0, 1] <= 3.0


def test_truncated_normal_unbounded_upper_tail():
    space = ParameterSpace({"t": truncated_normal(1.0, 0.5, 0.0)})  # truncated at 0 only
    u = np.array([[7.0], [8.0], [9.0], [10.0]])
    x = space.to_physical(u)
    # exact: P(X > x) = Phi(-(x-1)/0.5) / Phi(2) = Phi(-u)
    exact = 1.0 + 0.5 * stats.norm.isf(stats.norm.sf(u[:, 0]) * stats.norm.cdf(2.0))
    np.testing.assert_allclose(x[:, 0], exact, rtol=1e-10)
    np.testing.assert_allclose(space.to_standard(x), u, rtol=0, atol=1e-8)


# ---------------------------------------------------------------------------------- copula
R3 = np.array([[1.0, 0.6, -0.3], [0.6, 1.0, 0.2], [-0.3, 0.2, 1.0]])


def _correlated_space() -> tuple[ParameterSpace, dict]:
    params = {"a": lognormal(2.0, 0.6), "d": deterministic(1.5),
              "b": marginal("gumbel_r", 10.0, 2.0), "c": normal(0.0, 3.0)}
    return ParameterSpace(params, R3), params


def test_correlated_round_trip_and_copula_sample_correlation():
    space, params = _correlated_space()
    assert space.random_names == ("a", "b", "c")
    u, x = space.sample(200_000, np.random.default_rng(2024))
    np.testing.assert_array_equal(x[:, 1], 1.5)
    np.testing.assert_allclose(space.to_standard(x), u, rtol=0, atol=1e-8)
    # z = Phi^{-1}(F(x)) column by column, computed with scipy here
    z = np.column_stack([stats.norm.ppf(params[n].cdf(x[:, i]))
                         for i, n in enumerate(space.names) if n != "d"])
    assert np.abs(np.corrcoef(z.T) - R3).max() < 0.01
    # and z is exactly L u with L the Cholesky factor of the copula matrix
    np.testing.assert_allclose(z[:1000], u[:1000] @ np.linalg.cholesky(R3).T, atol=1e-8)


def test_correlated_gaussian_space_is_multivariate_normal():
    space = ParameterSpace({"p": normal(1.0, 2.0), "q": normal(-3.0, 0.5)},
                           [[1.0, 0.7], [0.7, 1.0]])
    u = np.random.default_rng(5).standard_normal((50, 2))
    L = np.linalg.cholesky(np.array([[1.0, 0.7], [0.7, 1.0]]))
    z = u @ L.T
    np.testing.assert_allclose(space.to_physical(u), [1.0, -3.0] + z * [2.0, 0.5], rtol=1e-13)


@pytest.mark.parametrize("target", [0.5, -0.4])
def test_nataf_reproduces_pearson_correlation_of_two_lognormals(target):
    (m1, s1), (m2, s2) = (1.0, 0.3), (3.0, 1.5)
    space = ParameterSpace.nataf({"p": lognormal(m1, s1), "q": lognormal(m2, s2)},
                                 [[1.0, target], [target, 1.0]])
    # closed form for a lognormal pair: rho_x = (exp(r0 z1 z2) - 1) / (cv1 cv2)
    z1, z2 = _lognormal_log_params(m1, s1)[1], _lognormal_log_params(m2, s2)[1]
    r0 = np.log1p(target * (s1 / m1) * (s2 / m2)) / (z1 * z2)
    assert space.correlation[0, 1] == pytest.approx(r0, abs=1e-6)
    _, x = space.sample(500_000, np.random.default_rng(7))
    assert abs(np.corrcoef(x.T)[0, 1] - target) < 0.01


# ---------------------------------------------------------------------------------- Jacobian
def test_jacobian_x_u_against_finite_differences():
    space, _ = _correlated_space()
    u0 = np.array([[0.3, -1.2, 2.0], [-2.0, 0.5, 1.0], [0.0, 0.0, 0.0]])
    J = space.jacobian_x_u(u0)
    assert J.shape == (3, 4, 3)
    np.testing.assert_array_equal(J[:, 1, :], 0.0)  # deterministic parameter
    h = 1e-6
    Jfd = np.stack([(space.to_physical(u0 + h * e) - space.to_physical(u0 - h * e)) / (2 * h)
                    for e in np.eye(3)], axis=2)
    np.testing.assert_allclose(J, Jfd, rtol=0, atol=1e-6 * np.abs(Jfd).max())
    # the copula couples b to the first coordinate: a nonzero entry above the diagonal pattern
    assert abs(J[0, 2, 0]) > 0.1


def test_jacobian_uncorrelated_normal_is_diagonal_std():
    space = ParameterSpace({"p": normal(1.0, 2.0), "k": deterministic(4.0),
                            "q": normal(-3.0, 0.5)})
    J = space.jacobian_x_u(np.array([[0.4, -0.7]]))
    np.testing.assert_allclose(J[0], [[2.0, 0.0], [0.0, 0.0], [0.0, 0.5]], rtol=1e-12)


def test_all_normal_space_transforms_match_the_general_path():
    """An all-normal space takes a closed-form path (x = loc + scale L u, constant Jacobian);
    one lognormal marginal sends the same space down the general path: the normal
    coordinates must agree, and both Jacobians match central differences."""
    R = [[1.0, 0.6, -0.2], [0.6, 1.0, 0.3], [-0.2, 0.3, 1.0]]
    spec = {"p": normal(1.0, 2.0), "k": deterministic(4.0), "q": normal(-3.0, 0.5),
            "r": normal(10.0, 1.0)}
    fast = ParameterSpace(spec, R)
    slow = ParameterSpace({**spec, "r": lognormal(10.0, 1.0)}, R)
    u = np.random.default_rng(8).standard_normal((6, 3))
    xf, xs = fast.to_physical(u), slow.to_physical(u)
    np.testing.assert_allclose(xf[:, :3], xs[:, :3], rtol=1e-14)
    np.testing.assert_array_equal(xf[:, 1], 4.0)
    h = 1e-6
    for space in (fast, slow):
        J = space.jacobian_x_u(u)
        Jfd = np.stack([(space.to_physical(u + h * e) - space.to_physical(u - h * e)) / (2 * h)
                        for e in np.eye(3)], axis=2)
        np.testing.assert_allclose(J, Jfd, rtol=0, atol=1e-7 * np.abs(Jfd).max())
    np.testing.assert_allclose(fast.jacobian_x_u(u)[:, :3], slow.jacobian_x_u(u)[:, :3],
                               rtol=1e-12)
