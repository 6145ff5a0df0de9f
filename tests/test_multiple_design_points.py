"""Several design points of one black-box limit-state function: series
systems written as one ``min()``, mirror-image regions, branches meeting at a kink, regions of
unequal weight, and a controlled building whose ``-max Re lambda`` has a far local design point.
Every reference is crude Monte Carlo computed here."""

from __future__ import annotations

import control
import numpy as np
import pytest

from robustrel import FunctionLimitState, ParameterSpace, ReliabilityProblem, analyze, normal
from robustrel.plugins.form_sorm.design_point_search import search_design_points
from robustrel.plugins.form_sorm.ihlrf import SearchOptions
from robustrel.plugins.form_sorm.multiple_design_points import (
    cluster_centres,
    critical_angle,
    screen_radius,
)
from robustrel.plugins.form_sorm.restart_strategies import sphere_directions
from robustrel.plugins.form_sorm.search_context import StrategyOptions

S2 = np.sqrt(2.0)


def _problem(fn, q: int) -> ReliabilityProblem:
    """One black-box function of ``q`` standard normal variables ``u1 .. uq``."""
    names = [f"u{i + 1}" for i in range(q)]

    def g(**p):
        return fn(np.column_stack([p[n] for n in names]))

    space = ParameterSpace({n: normal(0.0, 1.0) for n in names})
    return ReliabilityProblem(space, FunctionLimitState(g, names))


def _mcs(fn, q: int, n: int = 1_000_000, seed: int = 20240514) -> tuple[float, float]:
    """Crude Monte Carlo of ``P[fn(u) <= 0]`` with its coefficient of variation."""
    u = np.random.default_rng(seed).standard_normal((n, q))
    p = float(np.mean(fn(u) <= 0))
    return p, float(np.sqrt((1.0 - p) / (n * p)))


def four_branch(U):
    """The classic series system of four branches (Waarts; Schueremans and Van Gemert)."""
    u1, u2 = U[:, 0], U[:, 1]
    return np.minimum.reduce([3 + 0.1 * (u1 - u2) ** 2 - (u1 + u2) / S2,
                              3 + 0.1 * (u1 - u2) ** 2 + (u1 + u2) / S2,
                              (u1 - u2) + 6 / S2, (u2 - u1) + 6 / S2])


#: A fixed rotation of four dimensions: the branches are oblique to every axis.
Q4 = np.linalg.qr(np.random.default_rng(5).standard_normal((4, 4)))[0]
#: A fixed rotation of three dimensions for the mirror-image regions.
Q3 = np.linalg.qr(np.random.default_rng(7).standard_normal((3, 3)))[0]


def mirror(U):
    """Two mirror-image curved regions, oblique to the axes: ``|w1| >= 2.8 + 0.15 w2^2``."""
    W = U @ Q3.T
    return 2.8 + 0.15 * W[:, 1] ** 2 - np.abs(W[:, 0])


def kink(U):
    """Two planes meeting at a kink (a V-shaped failure domain): design points at
    ``(2.56, +-1.28)``, ``beta = 3.2 / sqrt(1.25)``; the kink at ``(3.2, 0)`` is no minimum."""
    return 3.2 - U[:, 0] - 0.5 * np.abs(U[:, 1])


def three_regions(U):
    """Three regions of unequal weight: beta 3, 3.2 (curved) and 4.3 (under 1 % of p)."""
    return np.minimum.reduce([3.0 - U[:, 0], 3.2 + U[:, 0] + 0.05 * U[:, 1] ** 2,
                              4.3 - U[:, 1]])


# ------------------------------------------------------------------- the screen's pieces
def test_screen_radius_is_where_a_point_carries_a_thousandth_within_the_window():
    r = screen_radius(3.0, 3.0)
    from scipy import stats
    assert stats.norm.sf(r) == pytest.approx(1e-3 * stats.norm.sf(3.0), rel=1e-9)
    assert screen_radius(3.0, 0.7) == pytest.approx(3.7)  # never beyond the window
    assert screen_radius(40.0, 3.0) == pytest.approx(40.5)  # at least half a unit out


def test_cluster_centres_are_the_local_minima_of_the_distance_over_directions():
    # two mirror-image planes |u1| = 3: reach 3 / |cos theta|, minima at 0 and 180 degrees
    d = sphere_directions(2, 36)
    with np.errstate(divide="ignore"):
        reach = np.where(np.abs(d[:, 0]) > 0, 3.0 / np.abs(d[:, 0]), np.inf)
    centres = cluster_centres(d, reach, critical_angle(2, len(d), 4.0), 4)
    np.testing.assert_allclose(np.abs(d[centres, 0]), [1.0, 1.0])
    assert critical_angle(2, 36, 4.0) == pytest.approx(np.pi * 4 / 36 / 2 * 2)


# ------------------------------------------------------------------- series written as min()
def test_four_branch_series_as_one_min_sorm_within_10_percent_of_monte_carlo():
    p_mc, cov = _mcs(four_branch, 2)
    assert 4e-3 < p_mc < 5e-3 and cov < 0.03
    form = analyze(_problem(four_branch, 2), method="form")
    # FORM reports all four design points, one per branch, each at beta = 3
    assert len(form.design_points) == 4
    np.testing.assert_allclose([dp.beta for dp in form.design_points], 3.0, rtol=1e-4)
    dirs = np.array([dp.u / dp.beta for dp in form.design_points])
    np.testing.assert_allclose(sorted(np.round(dirs @ [1, 1] / S2, 3)), [-1, 0, 0, 1], atol=0.02)
    sorm = analyze(_problem(four_branch, 2), method="sorm")
    assert sorm.status == "converged"
    assert len(sorm.design_points) == 4
    assert sorm.failure_probability == pytest.approx(p_mc, rel=0.10)
    # the screen did it, and its evaluations are counted with the rest
    record = form.diagnostics["multiple_points"][0]
    assert sum(s["new"] for s in record["searches"]) == 3
    assert form.n_evaluations > record["directions"]


def test_rotated_four_branch_in_four_dimensions():
    fn = lambda U: four_branch(U @ Q4.T)  # noqa: E731
    p_mc, _ = _mcs(fn, 4)
    sorm = analyze(_problem(fn, 4), method="sorm")
    assert len(sorm.design_points) == 4
    assert sorm.status == "converged"
    assert sorm.failure_probability == pytest.approx(p_mc, rel=0.10)


def test_the_screen_is_what_finds_the_other_branches():
    # without it (multiple_points="off") the searches around the first point miss some
    fn = lambda U: four_branch(U @ Q4.T)  # noqa: E731
    found = {}
    for mode in ("auto", "off"):
        ctx = search_design_points(_problem(fn, 4), SearchOptions(),
                                   StrategyOptions(multiple_points=mode))
        found[mode] = len([s for _, s in ctx.found if s.converged])
    assert found["auto"] == 4 > found["off"]


# ------------------------------------------------------------------- mirror-image regions
def test_two_mirror_image_regions_sorm_within_10_percent_of_monte_carlo():
    p_mc, cov = _mcs(mirror, 3)
    assert 2e-3 < p_mc < 1e-2 and cov < 0.03
    sorm = analyze(_problem(mirror, 3), method="sorm")
    assert sorm.status == "converged"
    (a, b) = sorm.design_points
    np.testing.assert_allclose([a.beta, b.beta], 2.8, rtol=1e-5)
    np.testing.assert_allclose(a.u, -b.u, atol=1e-3)  # mirror images
    assert sorm.failure_probability == pytest.approx(p_mc, rel=0.10)


# ------------------------------------------------------------------- kinks
def test_branches_meeting_at_a_kink():
    p_mc, _ = _mcs(kink, 2)
    beta = 3.2 / np.sqrt(1.25)
    form = analyze(_problem(kink, 2), method="form")
    near = [dp for dp in form.design_points if dp.beta < beta + 0.01]
    assert len(near) == 2
    np.testing.assert_allclose([dp.beta for dp in near], beta, rtol=1e-4)
    # one on either side of the kink (to the search's alignment tolerance)
    np.testing.assert_allclose(sorted(dp.u[1] for dp in near), [-1.28, 1.28], atol=0.03)
    sorm = analyze(_problem(kink, 2), method="sorm")
    assert sorm.status == "converged"
    assert sorm.failure_probability == pytest.approx(p_mc, rel=0.10)


# ------------------------------------------------------------------- hostile
def test_three_regions_of_unequal_weight():
    # the third region (beta 4.3) carries under 1 % and may be skipped; the other two not
    p_mc, _ = _mcs(three_regions, 2)
    sorm = analyze(_problem(three_regions, 2), method="sorm")
    betas = sorted(dp.beta for dp in sorm.design_points)
    np.testing.assert_allclose(betas[:2], [3.0, 3.2], rtol=1e-5)
    assert sorm.failure_probability == pytest.approx(p_mc, rel=0.10)


def test_a_single_region_gets_no_spurious_points():
    # one plane, oblique: the screen must not add anything (nor change the answer)
    a = np.array([0.6, -0.8, 0.0])
    res = analyze(_problem(lambda U: 3.0 - U @ a, 3), method="form")
    assert len(res.design_points) == 1
    assert res.beta == pytest.approx(3.0, rel=1e-6)


def test_importance_sampling_centres_on_every_design_point():
    p_mc, _ = _mcs(four_branch, 2)
    res = analyze(_problem(four_branch, 2), method="is", target_cov=0.03, max_samples=40_000,
                  seed=3)
    assert len(res.design_points) == 4
    assert res.diagnostics["n_centres"] == 4 + 1  # four design points and the defensive one
    assert res.failure_probability == pytest.approx(p_mc, rel=0.10)


# ------------------------------------------------------------------- a controlled building
N_STORY, FLOORS = 5, (0, 2)


def _shear(s: np.ndarray) -> np.ndarray:
    """Batched stiffness (or damping) matrices (N, n, n) of a shear building's stories."""
    N, n = s.shape
    K = np.zeros((N, n, n))
    i = np.arange(n)
    K[:, i, i] = s
    K[:, i[:-1], i[:-1]] += s[:, 1:]
    K[:, i[:-1], i[1:]] = K[:, i[1:], i[:-1]] = -s[:, 1:]
    return K


def _building(k0: float = 100.0, c0: float = 0.5, tau0: float = 0.0193
              ) -> tuple[ReliabilityProblem, float]:
    """A 5-story shear building, two actuators (floors 1 and 3) under an aggressive LQR
    state feedback designed at the mean, a loop delay (3rd-order Pade per channel);
    ``g = -max Re lambda`` of the closed loop as one black-box function."""
    n = N_STORY
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-_shear(np.full((1, n), k0))[0],
                                                  -_shear(np.full((1, n), c0))[0]]])
    B = np.zeros((2 * n, 2))
    B[n + FLOORS[0], 0] = B[n + FLOORS[1], 1] = 1.0
    Q = np.diag(np.r_[np.full(n, k0), np.ones(n)])
    gain, _, _ = control.lqr(A, B, Q, 1e-3 * np.eye(2))
    pade = control.ss(control.tf(*control.pade(1.0, 3)))  # time-scaled by tau below
    Ad, Bd, Cd, Dd = (np.asarray(x, dtype=float) for x in (pade.A, pade.B, pade.C, pade.D))
    nd = len(Ad)

    def g(**p):
        m = np.column_stack([p[f"m{i}"] for i in range(1, n + 1)])
        k = np.column_stack([p[f"k{i}"] for i in range(1, n + 1)])
        c = np.column_stack([p[f"c{i}"] for i in range(1, n + 1)])
        tau = p["tau"]
        Acl = np.zeros((len(m), 2 * n + 2 * nd, 2 * n + 2 * nd))
        Acl[:, :n, n:2 * n] = np.eye(n)
        Acl[:, n:2 * n, :n] = -_shear(k) / m[:, :, None]
        Acl[:, n:2 * n, n:2 * n] = -_shear(c) / m[:, :, None]
        for ch, fl in enumerate(FLOORS):
            z = slice(2 * n + ch * nd, 2 * n + (ch + 1) * nd)
            inv_m = (1.0 / m[:, fl])[:, None]
            Acl[:, n + fl, :2 * n] -= Dd[0, 0] * inv_m * gain[ch][None, :]
            Acl[:, n + fl, z] += inv_m * Cd[0][None, :]
            Acl[:, z, z] = Ad[None] / tau[:, None, None]
            Acl[:, z, :2 * n] = -(Bd[:, 0][None, :, None] / tau[:, None, None]) * gain[ch]
        return -np.linalg.eigvals(Acl).real.max(axis=1)

    dists = {**{f"m{i}": normal(1.0, 0.05) for i in range(1, n + 1)},
             **{f"k{i}": normal(k0, 0.1 * k0) for i in range(1, n + 1)},
             **{f"c{i}": normal(c0, 0.1 * c0) for i in range(1, n + 1)},
             "tau": normal(tau0, 0.1 * tau0)}
    names = list(dists)
    return ReliabilityProblem(ParameterSpace(dists),
                              FunctionLimitState(g, names, name="stability")), k0


@pytest.mark.slow
def test_building_stability_as_one_function_finds_the_near_design_point():
    """The search from the mean follows the least stable mode there to a local design point at
    beta = 10 (a story stiffness at zero, p ~ 1e-23); the delay destabilises the loop at
    beta ~ 2.8.  FORM and SORM must find it, or not say converged."""
    problem, _ = _building()
    mcs = analyze(problem, method="mcs", max_samples=100_000, batch_size=50_000, seed=11)
    p_mc = mcs.failure_probability
    lo, hi = mcs.ci
    assert 1e-3 < p_mc < 1e-2, mcs
    for method in ("form", "sorm"):
        res = analyze(problem, method=method)
        band = (min(lo, 0.75 * p_mc), max(hi, 1.25 * p_mc))
        right = band[0] <= res.failure_probability <= band[1]
        assert right or res.status != "converged", (method, res.failure_probability, p_mc)
        # and it is right: the near design point (the delay's) was found
        assert right, (method, res.failure_probability, p_mc, res.messages)
        best = res.design_points[0]
        assert best.beta < 3.5 and best.importance["tau"] > 0.5, best
