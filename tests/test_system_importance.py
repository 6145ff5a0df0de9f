"""System direction and importance factors of a series system."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from robustrel import series_system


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


def test_system_direction_matches_a_finite_difference_of_the_exact_probability():
    a = np.array([[0.8, 0.6, 0.0], [0.0, 0.6, 0.8]])
    b = np.array([2.2, 2.4])
    r = series_system(b, a)
    h = 1e-3
    grad = []
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        up = series_system(b - a @ d, a).probability
        dn = series_system(b + a @ d, a).probability
        grad.append((up - dn) / (2 * h))
    grad = np.array(grad)
    np.testing.assert_allclose(r.alpha, grad / np.linalg.norm(grad), atol=2e-3)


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
