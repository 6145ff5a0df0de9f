"""LinearStructure: any M q'' + C q' + K q = B_u u + E w, checked against the shear building."""

from __future__ import annotations

import numpy as np
import pytest

import robustrel as rr
from robustrel.paper import spencer1994 as sp


def _story_terms(prefix: str, n: int) -> dict[str, np.ndarray]:
    """The shear frame's story springs (or dashpots): story i joins floors i-1 and i."""
    terms = {}
    for i in range(n):
        T = np.zeros((n, n))
        T[i, i] = 1.0
        if i > 0:
            T[i - 1, i - 1] += 1.0
            T[i - 1, i] = T[i, i - 1] = -1.0
        terms[f"{prefix}{'' if n == 1 else i + 1}"] = T
    return terms


def tendon_frame(n: int) -> rr.LinearStructure:
    """The paper's shear building with the tendon on floor 1, written as a LinearStructure."""
    sfx = [""] if n == 1 else [str(i + 1) for i in range(n)]
    mass = rr.Affine(**{f"m{s}": np.diag(np.eye(n)[i]) for i, s in enumerate(sfx)})

    def tendon(p):
        force = -4.0 * np.asarray(p["k_c"]) * np.cos(np.deg2rad(np.asarray(p["alpha"])))
        B = np.zeros((len(force), n, 1))
        B[:, 0, 0] = force
        return B

    domains = {k: rr.positive("mass") for k in mass.parameter_names}
    return rr.LinearStructure(mass, rr.Affine(**_story_terms("k", n)), tendon,
                              damping=rr.Affine(**_story_terms("c", n)),
                              parameters=("k_c", "alpha"), n_actuators=1, domains=domains)


@pytest.mark.parametrize("n, space", [(1, sp.sdof_space()), (3, sp.threedof_space())])
def test_the_shear_building_as_a_linear_structure_has_its_matrices(n, space):
    general, shear = tendon_frame(n), rr.ShearBuilding(n)
    assert general.n_states == shear.n_states and general.n_inputs == 1
    _, x = space.sample(50, np.random.default_rng(0))
    p = space.as_mapping(x)
    a, b = general.matrices(p), shear.matrices(p)
    for name in ("A", "B", "E"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-13, atol=1e-13)
    names = ["x", "x1", "v1", "a1"] if n == 1 else ["x2", "v3", "a1"]
    Cg, Dg = general.outputs(p, names)
    Cs, Ds = shear.outputs(p, names)
    np.testing.assert_allclose(Cg, Cs, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(Dg, Ds, rtol=1e-13, atol=1e-13)


def test_the_paper_sdof_stability_beta_is_the_same_through_a_linear_structure():
    gain = sp.sdof_controller("lqr")
    loops = [rr.ClosedLoop(s, gain, rr.Delay("tau"))
             for s in (tendon_frame(1), rr.ShearBuilding(1))]
    betas = [rr.analyze(rr.ReliabilityProblem(sp.sdof_space(), rr.Stability(loop)),
                        "sorm").beta for loop in loops]
    assert betas[0] == pytest.approx(betas[1], rel=1e-9)


def test_rayleigh_and_modal_damping_give_the_ratios_they_promise():
    """Two degrees of freedom: modal damping of 5 % gives every mode 5 %; Rayleigh damping
    with a0, a1 fitted to 2 % at both frequencies gives 2 % at both."""
    M = rr.Affine(m=np.eye(2))
    K = rr.Affine(k=[[2.0, -1.0], [-1.0, 1.0]])
    p = {"m": np.array([2.0]), "k": np.array([800.0])}
    B = [[1.0], [0.0]]
    w = np.sqrt(np.linalg.eigvalsh(np.linalg.solve(np.diag([2.0, 2.0]),
                                                   800.0 * np.array([[2.0, -1], [-1, 1]]))))
    a1 = 2 * 0.02 / (w[0] + w[1])
    cases = [(rr.ModalDamping(0.05), [0.05, 0.05]),
             (rr.RayleighDamping(a0=a1 * w[0] * w[1], a1=a1), [0.02, 0.02])]
    for damping, ratios in cases:
        s = rr.LinearStructure(M, K, B, damping=damping)
        lam = np.linalg.eigvals(s.matrices(p).A[0])
        lam = lam[lam.imag > 0]
        zeta = -lam.real / np.abs(lam)
        np.testing.assert_allclose(np.sort(zeta), ratios, rtol=1e-8)


def test_a_force_excitation_and_drift_outputs():
    s = rr.LinearStructure(np.eye(2), [[2.0, -1.0], [-1.0, 1.0]], [[0.0], [1.0]],
                           excitation=[[1.0], [0.0]])
    plant = s.matrices({})
    np.testing.assert_allclose(plant.E[0, 2:, 0], [1.0, 0.0])
    assert "a1" not in s.output_names  # absolute accelerations need a ground excitation
    C, _ = s.outputs({}, ["d2"])
    np.testing.assert_allclose(C[0, 0], [-1.0, 1.0, 0.0, 0.0])


@pytest.mark.parametrize("build, match", [
    (lambda: rr.Affine(k=[[1.0, 0.0]], m=np.eye(2)), "one shape"),
    (lambda: rr.Affine(k="stiff"), "real numbers"),
    (lambda: rr.LinearStructure(lambda p: p, np.eye(2), [[1.0], [0.0]]), "n_dof"),
    (lambda: rr.LinearStructure(np.eye(2), np.eye(2), [[1.0], [0.0]], excitation=[[1.0], [0.0]],
                                ground=[1.0, 1.0]), "not both"),
    (lambda: rr.ModalDamping(-0.1), ">= 0"),
])
def test_bad_input_is_a_model_error_naming_it(build, match):
    with pytest.raises(rr.ModelError, match=match):
        build()


# ------------------------------------------------- ShearBuilding rebuilt on LinearStructure
# The class as it was before the rebuild, verbatim: the rebuilt one must give its matrices
# and, under any controller and any search, its betas.
from legacy_shear_building import LegacyShearBuilding  # noqa: E402


@pytest.mark.parametrize("n, space", [(1, sp.sdof_space()), (3, sp.threedof_space())])
def test_shear_building_has_the_matrices_it_had_before_it_was_a_linear_structure(n, space):
    building, legacy = rr.ShearBuilding(n), LegacyShearBuilding(n)
    assert isinstance(building, rr.LinearStructure)
    assert building.parameter_names == legacy.parameter_names
    p = space.as_mapping(space.sample(40, np.random.default_rng(7))[1])
    new, old = building.matrices(p), legacy.matrices(p)
    for name in "ABE":  # bitwise: the same arithmetic
        np.testing.assert_array_equal(getattr(new, name), getattr(old, name))
    names = ["x", "v", "a"] if n == 1 else ["x1", "x3", "v2", "a1", "a3"]
    for a, b in zip(building.outputs(p, names), legacy.outputs(p, names), strict=True):
        np.testing.assert_array_equal(a, b)
    assert building.domains == legacy.domains


def _both_problems(example: str, controller: str, limit_state: str):
    """The problem with the rebuilt building and with the old class, under one controller."""
    out = []
    for building in (rr.ShearBuilding, LegacyShearBuilding):
        if example == "sdof":
            loop = rr.ClosedLoop(building(1), sp.sdof_controller(controller), rr.Delay("tau"))
            limit = sp.sdof_limit_state(limit_state, loop)
            out.append(rr.ReliabilityProblem(sp.sdof_space(), limit))
        else:
            loop = rr.ClosedLoop(building(3), sp.threedof_controller(controller),
                                 rr.Delay("tau"))
            limit = sp.threedof_limit_state(limit_state, loop, controller)
            out.append(rr.ReliabilityProblem(sp.threedof_space(), limit))
    return out


CASES = [("sdof", c, ls) for c in sp.SDOF_CONTROLLERS for ls in sp.SDOF_LIMIT_STATES]
CASES += [pytest.param("3dof", c, "stability", marks=pytest.mark.slow)
          for c in ("state_feedback_g200", "accel_feedback_g200")]
CASES += [pytest.param("3dof", "state_feedback_g200", "rms_displacement",
                       marks=pytest.mark.slow)]


@pytest.mark.parametrize("example, controller, limit_state", CASES)
def test_shear_building_gives_the_betas_it_gave_before(example, controller, limit_state):
    new, old = _both_problems(example, controller, limit_state)
    for method in ("form", "sorm"):
        a = rr.analyze(new, method, sample_check=0)
        b = rr.analyze(old, method, sample_check=0)
        assert a.beta == pytest.approx(b.beta, rel=1e-12, abs=1e-12), method
        assert a.n_evaluations == b.n_evaluations


@pytest.mark.parametrize("build, fragment", [
    (lambda: rr.LinearStructure(np.ones((2, 3)), np.eye(2), np.ones((2, 1))), "mass has shape"),
    (lambda: rr.LinearStructure(np.eye(2), np.eye(3), np.ones((2, 1))), "stiffness has shape"),
    (lambda: rr.LinearStructure(np.eye(2), np.eye(2), np.ones((3, 1))), "actuators has shape"),
    (lambda: rr.LinearStructure(np.eye(2), np.eye(2), np.ones((2, 1)), damping=np.eye(3)),
     "damping has shape"),
    (lambda: rr.LinearStructure([[np.nan, 0], [0, 1]], np.eye(2), np.ones((2, 1))),
     "not finite"),
    (lambda: rr.LinearStructure(-np.eye(2), np.eye(2), np.ones((2, 1))),
     "symmetric positive definite"),
    (lambda: rr.LinearStructure(np.eye(2), np.eye(2)), "needs actuators"),
    (lambda: rr.LinearStructure(lambda p: np.ones((1, 3, 3)), np.eye(2), np.ones((2, 1)),
                                n_dof=2).matrices({"a": np.ones(1)}),
     "mass matrix came out with shape"),
])
def test_a_malformed_structure_is_refused_naming_the_matrix(build, fragment):
    with pytest.raises(rr.ModelError, match=fragment):
        build()


def test_samples_with_an_indefinite_mass_are_not_physical():
    structure = rr.LinearStructure(rr.Affine(constant=np.eye(2), m=[[0, 1], [1, 0]]), np.eye(2),
                                   np.ones((2, 1)))
    ok, why = structure.physical({"m": np.array([0.5, 2.0])})
    assert ok.tolist() == [True, False] and "not positive definite" in why[0]
    loop = rr.ClosedLoop(structure, rr.StaticGain([[1.0]], ("x1",)), rr.Delay("tau"))
    ok, why = loop.physical({"m": np.array([0.5, 0.5]), "tau": np.array([0.01, -0.01])})
    assert ok.tolist() == [True, False] and any("delay" in w for w in why)
