"""System direction and importance factors of a series system."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from robustrel.plugin import series_probability, series_system, standard_normal


def phi2(h, k, rho):
    """P(Z1 <= h, Z2 <= k) for standard normals of correlation ``rho``, as one minus the union
    of two linearised components (what the series system integrates)."""
    a2 = [rho, np.sqrt(max(0.0, 1.0 - rho * rho))]
    return 1.0 - series_probability([h, k], [[1.0, 0.0], a2])


def tail_term(b1, b2, rho):
    """``P(Z2 >= b2, Z1 < b1)``: the union of the components ``b1 < b2`` less ``P(Z1 >= b1)``."""
    a2 = [rho, np.sqrt(1.0 - rho * rho)]
    return series_probability([b1, b2], [[1.0, 0.0], a2]) - stats.norm.sf(b1)


def test_two_independent_identical_components_share_importance():
    r = series_system([3.0, 3.0], [[1.0, 0.0], [0.0, 1.0]])
    assert r.probability == pytest.approx(1 - (1 - stats.norm.sf(3.0)) ** 2, rel=1e-6)
    np.testing.assert_allclose(r.alpha ** 2, [0.5, 0.5], atol=1e-4)


def test_one_component_system_direction_is_its_own():
    a = np.array([0.6, -0.8])
    r = series_system([2.5], [a])
    np.testing.assert_allclose(r.alpha, a)


def test_dominant_component_dominates_the_system_direction():
    r = series_system([2.0, 4.5], [[1.0, 0.0], [0.0, 1.0]])
    # d p / d delta_k = phi(beta_k) P(other safe): the ratio of the two directions is known
    w1 = stats.norm.pdf(2.0) * (1 - stats.norm.sf(4.5))
    w2 = stats.norm.pdf(4.5) * (1 - stats.norm.sf(2.0))
    expected = np.array([w1, w2]) / np.hypot(w1, w2)
    np.testing.assert_allclose(r.alpha, expected, rtol=1e-3, atol=1e-6)


@pytest.mark.parametrize(("b", "a", "tol"), [
    ([2.2, 2.4], [[0.8, 0.6, 0.0], [0.0, 0.6, 0.8]], 1e-7),  # bivariate: exact to rounding
    # three: the difference quotient of SciPy's randomised trivariate integral is the noisy one
    ([2.2, 2.4, 2.9], [[0.8, 0.6, 0.0], [0.0, 0.6, 0.8], [0.6, 0.0, -0.8]], 1e-3),
])
def test_system_direction_matches_a_finite_difference_of_the_exact_probability(b, a, tol):
    """The direction is the analytic gradient (d p / d beta_i = -phi(beta_i) times the
    conditional probability that the others are safe); here against central differences of
    the probability itself."""
    a, b = np.array(a), np.array(b)
    r = series_system(b, a)
    h = 1e-4 if len(b) == 2 else 1e-2
    grad = []
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        up = series_system(b - a @ d, a).probability
        dn = series_system(b + a @ d, a).probability
        grad.append((up - dn) / (2 * h))
    grad = np.array(grad)
    np.testing.assert_allclose(r.alpha, grad / np.linalg.norm(grad), atol=tol)


def test_bivariate_orthant_against_scipy_and_tail_quadrature():
    """Owen's formula: within rounding of SciPy's (tight) multinormal CDF over the plane, and in
    the far tails of a union's disjoint term ``P(Z1 >= b2, Z2 <= b1)`` within a few ulps of
    ``1 - Phi(b1)`` (the union it enters is at least that), against adaptive quadrature."""
    from scipy import integrate

    rng = np.random.default_rng(0)
    for i in range(60):
        h, k = rng.uniform(-4, 4, 2)
        h = 0.0 if i % 10 == 0 else h
        rho = rng.uniform(-0.99, 0.99)
        ref = stats.multivariate_normal.cdf([h, k], cov=[[1, rho], [rho, 1]], abseps=1e-12,
                                            releps=1e-10, rng=1)
        assert phi2(h, k, rho) == pytest.approx(ref, abs=1e-11)
    assert phi2(0.0, 0.0, 0.5) == pytest.approx(1.0 / 3.0, rel=1e-14)
    for b1, b2, rho in [(3.0, 6.0, 0.3), (5.0, 7.0, -0.5), (6.0, 6.5, 0.99), (3.0, 6.0, 0.95)]:
        s = np.sqrt(1 - rho ** 2)
        ref = integrate.quad(lambda z, b1=b1, rho=rho, s=s:
                             stats.norm.pdf(z) * stats.norm.cdf((b1 - rho * z) / s),
                             b2, np.inf, epsabs=0, epsrel=1e-12)[0]
        got = tail_term(b1, b2, rho)
        assert abs(got - ref) <= 1e-13 * stats.norm.sf(b1), (b1, b2, rho, got, ref)


def test_a_component_beyond_double_precision_adds_nothing_and_no_warning():
    import warnings

    a = np.eye(3) + 0.1
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no NaN inside the multinormal integral
        far = series_system([1.2, 2.0, 102.0], a)
    near = series_system([1.2, 2.0], a[:2])
    assert far.probability == pytest.approx(near.probability, rel=1e-12)
    assert far.lower_bound == pytest.approx(near.lower_bound, rel=1e-12)
    assert far.upper_bound == pytest.approx(near.upper_bound, rel=1e-12)
    assert far.correlation.shape == (3, 3)


def test_degenerate_systems_keep_their_direction_and_bounds():
    """Identical components (correlation exactly 1), a component beyond double precision among
    three, and arguments at the edges of Owen's formula."""
    pair = series_system([2.0, 2.5], [[1, 0, 0], [0, 1, 0]])
    doubled = series_system([2.0, 2.0, 2.5, 2.5], [[1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 1, 0]])
    np.testing.assert_allclose(doubled.alpha, pair.alpha, atol=1e-9)
    assert doubled.probability == pytest.approx(pair.probability, rel=1e-9)
    far = series_system([2.0, 2.5, np.inf], np.eye(3))
    np.testing.assert_allclose(far.alpha, pair.alpha, atol=1e-9)
    same = series_system([2.0, 2.0], [[1.0, 0.0], [1.0, 0.0]])
    p1 = stats.norm.sf(2.0)
    assert same.probability == pytest.approx(p1, rel=1e-14)
    assert same.lower_bound <= same.probability * (1 + 1e-14) <= same.upper_bound * (1 + 1e-14)
    # Owen's delta by signs, infinite arguments, correlation exactly +-1
    expected = 0.25 + np.arcsin(0.3) / (2 * np.pi)
    assert phi2(1e-200, -1e-200, 0.3) == pytest.approx(expected, rel=1e-12)
    assert phi2(-1e-200, -1e-200, 0.3) == pytest.approx(expected, rel=1e-12)
    assert phi2(np.inf, 1.0, 0.3) == pytest.approx(stats.norm.cdf(1.0), rel=1e-14)
    assert phi2(0.0, -np.inf, 0.5) == pytest.approx(0.0, abs=1e-15)
    assert phi2(1.0, 2.0, 1.0) == pytest.approx(stats.norm.cdf(1.0), rel=1e-14)
    assert phi2(1.0, 2.0, -1.0) == pytest.approx(
        stats.norm.cdf(1.0) - stats.norm.cdf(-2.0), rel=1e-14)


def test_standard_normal_functions_are_scipy_stats_norm():
    x = np.concatenate([np.linspace(-40.0, 40.0, 20001), [0.0]])
    for name in ("cdf", "sf", "pdf", "logpdf", "logsf"):
        np.testing.assert_allclose(getattr(standard_normal, name)(x),
                                   getattr(stats.norm, name)(x), rtol=1e-14, atol=0,
                                   err_msg=name)
    for name, ends in (("cdf", (0.0, 1.0)), ("sf", (1.0, 0.0)), ("pdf", (0.0, 0.0))):
        np.testing.assert_allclose(getattr(standard_normal, name)(np.array([-np.inf, np.inf])),
                                   ends, err_msg=name)
    p = np.concatenate([np.logspace(-300, 0, 3001), [0.5]])
    np.testing.assert_allclose(standard_normal.ppf(p), stats.norm.ppf(p), rtol=1e-14)
    assert standard_normal.ppf(0.0) == -np.inf and standard_normal.ppf(1.0) == np.inf


def test_series_probability_is_the_series_systems_probability():
    rng = np.random.default_rng(0)
    for m in (1, 2, 3):
        for _ in range(10):
            b, a = rng.uniform(1.0, 5.0, m), rng.standard_normal((m, 4))
            full = series_system(b, a).probability
            if m <= 2:  # exact formulas: the same number
                assert series_probability(b, a) == pytest.approx(full, rel=1e-14)
            else:  # SciPy's randomised multinormal integral: to its tolerance
                assert abs(series_probability(b, a) - full) <= 1e-5 * full


def test_the_series_integral_of_many_components_is_reproducible():
    from robustrel.plugin import series_system

    rng = np.random.default_rng(4)
    alphas = rng.normal(size=(5, 6))
    alphas /= np.linalg.norm(alphas, axis=1, keepdims=True)
    betas = [2.2, 2.7, 3.1, 3.4, 2.9]
    first = series_system(betas, list(alphas))
    again = series_system(betas, list(alphas))
    assert first.probability == again.probability  # Genz's QMC on one fixed stream
