"""Hostile structures and delays (issue 23, items 10 and 11): a zero, negative or missing mass,
a singular mass matrix drawn at random, damping of a braced building, and a Pade order beyond
what its realisation holds.  Everything goes through the public API.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
import scipy.linalg

import robustrel as rr

#: One sample of a three-story building with an active brace from the ground to floor 1.
SAMPLE = {"m1": 10.0, "m2": 9.0, "m3": 8.0, "k1": 9000.0, "k2": 8000.0, "k3": 6000.0,
          "k_b": 5000.0}


def _batch(values: dict[str, float]) -> dict[str, np.ndarray]:
    return {k: np.array([v]) for k, v in values.items()}


def _braced(damping) -> rr.ShearBuilding:
    return rr.ShearBuilding(mass=["m1", "m2", "m3"], stiffness=["k1", "k2", "k3"],
                            damping=damping,
                            devices=[rr.ActiveBrace(0, 1, stiffness="k_b", angle=30.0)])


def _modal_ratios(structure: rr.LinearStructure) -> tuple[np.ndarray, np.ndarray]:
    """Damping ratio and undamped frequency of every mode of the plant (the uncontrolled
    structure, its brace's spring included), from the eigenvalues of its state matrix."""
    lam = np.linalg.eigvals(structure.matrices(_batch(SAMPLE)).A[0])
    lam = lam[lam.imag > 0]
    order = np.argsort(abs(lam))
    lam = lam[order]
    return -lam.real / abs(lam), abs(lam)


# ----------------------------------------------------------------------------- damping
def test_modal_damping_gives_every_braced_mode_the_ratio_asked():
    zeta, _ = _modal_ratios(_braced(rr.ModalDamping(0.02)))
    np.testing.assert_allclose(zeta, 0.02, rtol=0, atol=1e-9)
    zeta, _ = _modal_ratios(_braced(rr.ModalDamping([0.02, 0.03, 0.05])))
    np.testing.assert_allclose(zeta, [0.02, 0.03, 0.05], rtol=0, atol=1e-9)


def test_rayleigh_damping_is_proportional_to_the_braced_stiffness():
    a0, a1 = 0.3, 0.002
    zeta, omega = _modal_ratios(_braced(rr.RayleighDamping(a0, a1)))
    np.testing.assert_allclose(zeta, a0 / (2 * omega) + a1 * omega / 2, rtol=1e-9)


def test_the_damped_modes_are_the_modes_of_the_braced_building():
    structure = _braced(rr.ModalDamping(0.02))
    M, _, K, _, _ = structure.second_order(_batch(SAMPLE))
    omega = np.sqrt(scipy.linalg.eigh(K[0], M[0], eigvals_only=True))
    np.testing.assert_allclose(_modal_ratios(structure)[1], omega, rtol=1e-9)  # |lambda|


# ------------------------------------------------------------------------------ masses
@pytest.mark.parametrize("build, fragments", [
    (lambda: rr.ShearBuilding(mass=[0.0, "m2"], stiffness=["k1", "k2"],
                              devices=[rr.ActiveTendon(1)]), ("mass[0]", "floor 1", "0.0")),
    (lambda: rr.ShearBuilding(mass=["m1", -5.0], stiffness=["k1", "k2"],
                              devices=[rr.ActiveTendon(1)]), ("mass[1]", "floor 2", "-5.0")),
    (lambda: rr.LinearStructure(rr.Affine(constant=np.diag([1.0, 0.0]), m=np.diag([1.0, 0.0])),
                                np.eye(2), np.ones((2, 1)), dof_labels=["deck", "roof"]),
     ("'roof'", "mass[1][1]", "fixed at 0.0")),
    (lambda: rr.LinearStructure(np.ones((2, 2)), np.eye(2), np.ones((2, 1))),
     ("singular", "degree of freedom '1'")),
    (lambda: rr.LinearStructure([[1.0, 2.0], [1.0, 1.0]], np.eye(2), np.ones((2, 1))),
     ("mass[0][1] = 2.0", "symmetric")),
])
def test_a_fixed_mass_that_is_not_positive_is_refused_naming_its_story(build, fragments):
    with pytest.raises(rr.ModelError) as info:
        build()
    for fragment in fragments:
        assert fragment in str(info.value)


def _sdof_space(mass) -> rr.ParameterSpace:
    return rr.ParameterSpace({
        "m": mass, "c": rr.normal(9.02, 0.902), "k": rr.normal(7934.0, 793.4),
        "tau": rr.normal(0.020, 0.002), "k_c": rr.deterministic(2124.0),
        "alpha": rr.deterministic(36.0)})


def _sdof_loop(structure=None) -> rr.ClosedLoop:
    return rr.ClosedLoop(structure or rr.ShearBuilding(1),
                         rr.StaticGain([-1.0969, -0.07169], sensors=("x", "v")),
                         rr.Delay("tau", order=3))


def test_a_fixed_zero_mass_is_a_model_error_naming_the_degree_of_freedom():
    with pytest.raises(rr.ModelError) as info:
        rr.ReliabilityProblem(_sdof_space(rr.deterministic(0.0)), rr.Stability(_sdof_loop()))
    message = str(info.value)
    assert "m = 0" in message and "degree of freedom '1'" in message
    assert not isinstance(info.value, np.linalg.LinAlgError)


def _indefinite_mass_building(damping) -> rr.LinearStructure:
    """Two degrees of freedom whose mass matrix I + m [[1, 1], [1, 1]] is singular at m = -1/2
    and indefinite below: a random m crosses it (its domain does not forbid it)."""
    mass = rr.Affine(constant=np.eye(2), m=[[1.0, 1.0], [1.0, 1.0]])
    return rr.LinearStructure(mass, [[2000.0, -1000.0], [-1000.0, 1000.0]], [[1.0], [0.0]],
                              damping=damping)


@pytest.mark.parametrize("damping", [rr.ModalDamping(0.02), rr.RayleighDamping(0.1, 0.001),
                                     None])
def test_a_sample_with_a_singular_mass_matrix_is_outside_the_physical_domain(damping):
    structure = _indefinite_mass_building(damping)
    p = {"m": np.array([0.5, -0.5, -2.0, np.nan])}
    ok, why = structure.physical(p)
    assert ok.tolist() == [True, False, False, False]
    assert any("not positive definite" in w for w in why)
    with pytest.raises(rr.ModelError) as info:
        structure.matrices(p)
    assert "sample 1" in str(info.value) and "m = -0.5" in str(info.value)


def test_an_analysis_counts_singular_mass_samples_as_outside_not_as_an_exception():
    structure = _indefinite_mass_building(rr.ModalDamping(0.02))
    space = rr.ParameterSpace({"m": rr.normal(0.0, 0.4), "tau": rr.normal(0.01, 0.001)})
    loop = rr.ClosedLoop(structure, rr.StaticGain([[0.5]], ("v1",)), rr.Delay("tau"))
    problem = rr.ReliabilityProblem(space, rr.Stability(loop))
    x = space.to_physical(np.array([[0.0, 0.0], [-2.0, 0.0], [-3.0, 0.0]]))
    g = problem.g_x(x)
    assert np.all(g[1:] == 0) and np.all(g[0] > 0)  # m = -0.8, -1.2: outside, failures
    result = rr.analyze(problem, "mcs", max_samples=4000, batch_size=1000, seed=2)
    p_outside = float(rr.normal(0.0, 0.4).cdf(-0.5))
    assert result.failure_probability >= p_outside * 0.8


# ---------------------------------------------------------------------------- the delay
def _highest_pade_order() -> int:
    n = 1
    while n < 200:
        try:
            rr.Delay("tau", order=n + 1)
        except rr.ModelError as exc:
            assert f"Pade order {n + 1} is above {n}" in str(exc)
            return n
        n += 1
    raise AssertionError("no Pade order is refused")


def test_the_pade_orders_accepted_are_realised_stably_and_well_conditioned():
    highest = _highest_pade_order()
    assert 3 <= highest <= 20
    for order in range(1, highest + 1):
        delay = rr.Delay("tau", order=order)
        for tau in np.logspace(-4, 1, 6):
            A = np.asarray(delay.system(float(tau)).A)
            lam, left, right = scipy.linalg.eig(A, left=True, right=True)
            condition = 1 / abs(np.sum(left.conj() * right, axis=0))
            assert np.all(lam.real < 0), (order, tau)
            assert condition.max() < 1e6, (order, tau, condition.max())


def test_a_pade_order_beyond_the_bound_is_refused_and_its_realisation_would_be_worse():
    highest = _highest_pade_order()
    with pytest.raises(rr.ModelError, match=re.escape(f"use an order of 1 to {highest}")):
        rr.Delay("tau", order=highest + 1)
    import control  # what the bound guards against: python-control's own realisation

    num, den = control.pade(1.0, 80)
    assert np.linalg.eigvals(np.asarray(control.tf2ss(num, den).A)).real.max() > 0
