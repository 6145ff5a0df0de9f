"""Several actuators and sensors: devices, per-channel delays, MIMO controllers and designs,
checked against python-control's own interconnection."""

from __future__ import annotations

import control
import numpy as np
import pytest

import robustrel as rr
from robustrel.control import design
from robustrel.structures.shear_building import story_matrices


def two_device_building() -> rr.LinearStructure:
    """3 floors, an active brace from the ground to floor 1 and a mass driver on the roof."""
    mass = rr.Affine(**{f"m{i + 1}": np.diag(np.eye(3)[i]) for i in range(3)})
    return rr.LinearStructure(
        mass, story_matrices(("k1", "k2", "k3")), damping=rr.RayleighDamping(0.3, 0.002),
        devices=[rr.ActiveBrace(0, 1, stiffness="k_b", angle=30.0),
                 rr.ActiveMassDriver(3, mass=0.5, stiffness="k_d", damping=0.8)],
        parameters=("m1", "m2", "m3", "k1", "k2", "k3"))


NOMINAL = {"m1": 10.0, "m2": 10.0, "m3": 8.0, "k1": 9000.0, "k2": 8000.0, "k3": 6000.0,
           "k_b": 2000.0, "k_d": 80.0, "tau1": 0.010, "tau2": 0.015}


def batch(values: dict[str, float]) -> dict[str, np.ndarray]:
    return {k: np.array([v]) for k, v in values.items()}


def python_control_loop(structure, controller, delay, nominal, sensors):
    """The same closed loop interconnected by python-control: plant (inputs u, w; outputs y),
    Pade blocks (u_c -> u) and controller (y -> u_c), states in that order."""
    p = batch(nominal)
    plant = structure.matrices(p)
    Cy, Dy = structure.outputs(p, sensors)
    r = structure.n_inputs
    G = control.ss(plant.A[0], np.hstack([plant.B[0], plant.E[0]]), Cy[0],
                   np.hstack([Dy[0], np.zeros((len(sensors), 1))]),
                   inputs=[f"u{j}" for j in range(r)] + ["w"],
                   outputs=[f"y{i}" for i in range(len(sensors))], name="plant")
    taus = [nominal[n] for n in delay.channel_names(r)]
    P = delay.system(taus, r)
    P = control.ss(P.A, P.B, P.C, P.D, inputs=[f"uc{j}" for j in range(r)],
                   outputs=[f"u{j}" for j in range(r)], name="pade")
    K = controller.system()
    K = control.ss(K.A, K.B, K.C, K.D, inputs=[f"y{i}" for i in range(len(sensors))],
                   outputs=[f"uc{j}" for j in range(r)], name="controller")
    return control.interconnect([G, P, K], inplist=["w"], outlist=[f"y{i}" for i in
                                                                    range(len(sensors))])


def test_two_actuator_closed_loop_equals_python_controls_interconnection():
    structure = two_device_building()
    delay = rr.Delay(("tau1", "tau2"))
    sensors = ("a1", "a3", "s2")
    controller = design.lqg(structure, NOMINAL, sensors, gamma=1e-3, delay=delay,
                            noise_ratio=50.0, control_weight=[[1.0, 0.0], [0.0, 4.0]])
    assert controller.realization().D.shape == (2, 3)
    loop = rr.ClosedLoop(structure, controller, delay)
    ours = loop.assemble(batch(NOMINAL))
    theirs = python_control_loop(structure, controller, delay, NOMINAL, sensors)
    assert ours.A.shape[1:] == theirs.A.shape == (8 + 6 + 14, 8 + 6 + 14)
    scale = np.abs(theirs.A).max()
    np.testing.assert_allclose(ours.A[0], theirs.A, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(ours.E[0], theirs.B, rtol=0, atol=1e-10 * np.abs(theirs.B).max())
    # the sensors' responses of the closed loop: python-control's outputs
    np.testing.assert_allclose(ours.output_map(sensors)[0], theirs.C, rtol=0,
                               atol=1e-10 * np.abs(theirs.C).max())


def test_mimo_static_gain_loop_equals_feedback():
    structure = two_device_building()
    gain = design.lqr(structure, NOMINAL, gamma=1e-2, control_weight=1.0)
    assert gain.gain.shape == (2, 8) and gain.sensors[:2] == ("x1", "x2")
    plant = structure.matrices(batch(NOMINAL))
    K, _, _ = control.lqr(plant.A[0], plant.B[0], np.diag([*np.zeros(8)]) + np.block(
        [[design.stiffness_matrix(structure, NOMINAL), np.zeros((4, 4))],
         [np.zeros((4, 8))]]), 1e-2 * np.eye(2))
    np.testing.assert_allclose(gain.gain, K, rtol=1e-10)
    loop = rr.ClosedLoop(structure, gain)
    G = control.ss(plant.A[0], plant.B[0], np.eye(8), 0)
    closed = control.feedback(G, control.ss([], [], [], K))
    np.testing.assert_allclose(loop.assemble(batch(NOMINAL)).A[0], closed.A, rtol=0,
                               atol=1e-10 * np.abs(closed.A).max())
    assert np.linalg.eigvals(closed.A).real.max() < 0
    assert {"u1", "u2", "u_command1", "u_command2"} <= set(loop.output_names)


def test_per_channel_delays_are_parameters_with_their_domains():
    structure = two_device_building()
    loop = rr.ClosedLoop(structure, rr.StaticGain(np.zeros((2, 1)), ("x1",)),
                         rr.Delay(("tau1", "tau2"), order=2))
    assert loop.parameter_names[-2:] == ("tau1", "tau2")
    assert loop.n_states == 8 + 2 * 2
    assert loop.domains["tau2"].describe() == "> 0"
    shared = rr.ClosedLoop(structure, rr.StaticGain(np.zeros((2, 1)), ("x1",)), rr.Delay("tau"))
    assert shared.parameter_names.count("tau") == 1 and shared.n_states == 8 + 6
    with pytest.raises(rr.ModelError, match="3 delays for 2 actuator channels"):
        rr.ClosedLoop(structure, rr.StaticGain(np.zeros((2, 1)), ("x1",)),
                      rr.Delay(("a", "b", "c")))


def test_device_responses():
    structure = two_device_building()
    p = batch(NOMINAL)
    names = ["f1", "s1", "f2", "s2", "x4", "d4"]
    C, D = structure.outputs(p, names)
    kb_cos = NOMINAL["k_b"] * np.cos(np.deg2rad(30.0))
    # brace: force k_b cos(theta) (u - cos(theta) x1), stroke u
    np.testing.assert_allclose(C[0, 0, :4], [-kb_cos * np.cos(np.deg2rad(30.0)), 0, 0, 0])
    np.testing.assert_allclose(D[0, 0], [kb_cos, 0.0])
    np.testing.assert_allclose(D[0, 1], [1.0, 0.0])
    # driver: force u2, stroke x_driver - x_roof (its own degree of freedom is the fourth)
    np.testing.assert_allclose(D[0, 2], [0.0, 1.0])
    np.testing.assert_allclose(C[0, 3, :4], [0, 0, -1, 1])
    np.testing.assert_allclose(C[0, 3], C[0, 5])
    assert structure.mode_shape_states == {"1": 0, "2": 1, "3": 2, "AMD on 3": 3}
    M, Cd, K, Bu, _ = structure.second_order(p)
    assert M[0, 3, 3] == 0.5 and K[0, 3, 3] == 80.0 and K[0, 2, 3] == -80.0
    assert Cd[0, 3, 3] == 0.8  # the driver's dashpot; Rayleigh damping is the building's own
    assert K[0, 0, 0] == pytest.approx(9000.0 + 8000.0 + 2000.0 * np.cos(np.deg2rad(30)) ** 2)
    np.testing.assert_allclose(Bu[0, :, 1], [0, 0, -1, 1])


@pytest.mark.parametrize("device, fragment", [
    (lambda: rr.ActiveMassDriver(5, mass=1.0), "acts on degree of freedom 5"),
    (lambda: rr.ActiveMassDriver(1, mass=-1.0), "mass must be > 0"),
    (lambda: rr.ActiveBrace(2, 2, stiffness=1.0), "two different floors"),
    (lambda: rr.ActiveTendon(0), "floor must be a whole number >= 1"),
    (lambda: rr.ActiveTendon(1, stiffness="k c"), "number or the name of a parameter"),
])
def test_bad_devices_are_refused_by_name(device, fragment):
    with pytest.raises(rr.ModelError, match=fragment):
        rr.LinearStructure(np.eye(3), np.eye(3), devices=[device()])


def test_sdof_as_a_state_space_structure_has_the_shear_buildings_answer():
    from robustrel.paper import spencer1994 as sp
    def a(p):
        m, c, k = (np.asarray(p[n], dtype=float) for n in "mck")
        out = np.zeros((len(m), 2, 2))
        out[:, 0, 1] = 1.0
        out[:, 1, 0], out[:, 1, 1] = -k / m, -c / m
        return out

    def b(p):
        m, kc, al = (np.asarray(p[n], dtype=float) for n in ("m", "k_c", "alpha"))
        out = np.zeros((len(m), 2, 1))
        out[:, 1, 0] = -4.0 * kc * np.cos(np.deg2rad(al)) / m
        return out

    structure = rr.StateSpaceStructure(a, b, [[0.0], [-1.0]], outputs={"x": [1, 0], "v": [0, 1]},
                                       parameters=("m", "c", "k", "k_c", "alpha"),
                                       n_states=2, n_inputs=1,
                                       domains=rr.ShearBuilding(1).domains)
    loop = rr.ClosedLoop(structure, sp.sdof_controller("lqr"), rr.Delay("tau"))
    shear = sp.sdof_loop("lqr")
    p = sp.sdof_space().as_mapping(sp.sdof_space().sample(20, np.random.default_rng(3))[1])
    np.testing.assert_allclose(loop.assemble(p).A, shear.assemble(p).A, rtol=1e-13, atol=1e-12)
    ours = rr.analyze(rr.ReliabilityProblem(sp.sdof_space(), rr.Stability(loop)), "form",
                      sample_check=0)
    theirs = rr.analyze(sp.sdof_problem("lqr", "stability"), "form", sample_check=0)
    assert ours.beta == pytest.approx(theirs.beta, rel=1e-9)
    assert structure.output_names[:2] == ("z1", "z2")
    with pytest.raises(rr.ModelError, match="2 entries"):
        rr.StateSpaceStructure(a, b, [[0.0], [-1.0]], outputs={"x": [1, 0, 0]}, n_states=2,
                               n_inputs=1)


def test_a_mimo_transfer_function_controller_keeps_its_frequency_response():
    num = [[[1.0, 2.0], [0.5]], [[3.0], [1.0, 0.0, 4.0]]]
    den = [[[1.0, 3.0], [1.0, 1.0]], [[1.0, 2.0, 5.0], [1.0, 4.0, 4.0]]]
    tf = control.tf(num, den)
    controller = rr.LTIController(tf, ("x1", "x4"))
    real = controller.realization()
    assert real.D.shape == (2, 2)
    for s in (0.3j, 2.0j, 1.0 + 5.0j):
        ours = real.C @ np.linalg.solve(s * np.eye(len(real.A)) - real.A, real.B) + real.D
        np.testing.assert_allclose(-ours, tf(s), rtol=1e-10, atol=1e-12)  # u = -K(s) y
    loop = rr.ClosedLoop(two_device_building(), controller, rr.Delay("tau"))
    assert loop.n_states == 8 + 6 + len(real.A)
