"""A sample's closed-loop matrices through the public ``ClosedLoop.matrices``: the same loop as
one interconnected by hand with python-control, the paper's nominal RMS responses from a
Lyapunov solve on them, one sample against the rows of a batch, and clear errors for bad input.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg

import robustrel
from robustrel.paper import spencer1994 as sp

#: Table 1 means of the SDOF tendon structure (the paper's units: lbf, in, s; alpha in degrees).
MEANS = {"m": 16.69, "c": 9.02, "k": 7934.0, "tau": 0.02, "k_c": 2124.0, "alpha": 36.0}


def _by_hand(gains: tuple[float, float], p: dict[str, float]) -> control.StateSpace:
    """The paper's SDOF loop, interconnected by python-control from its equation (section 3.1):
    m x'' + c x' + k x = -(4 k_c cos alpha) u - m xg'', u = -(k_x x + k_v x') delayed."""
    m, c, k = p["m"], p["c"], p["k"]
    b = -4 * p["k_c"] * math.cos(math.radians(p["alpha"])) / m
    plant = control.ss([[0, 1], [-k / m, -c / m]], [[0], [b]], np.eye(2), np.zeros((2, 1)))
    num, den = control.pade(p["tau"], 3)
    delay = control.tf(num, den)
    gain = control.ss([], [], [], [list(gains)])
    return control.feedback(plant, delay * gain, sign=-1)


def test_the_matrices_are_the_loop_python_control_interconnects():
    gains = sp.reference()["sdof"]["table2_controllers"]["lqr"]
    cl = sp.sdof_loop("lqr").matrices(MEANS)
    ours = np.sort_complex(np.linalg.eigvals(cl.A))
    theirs = np.sort_complex(control.poles(_by_hand((gains["k_x"], gains["k_v"]), MEANS)))
    assert cl.A.shape == (5, 5)
    np.testing.assert_allclose(ours, theirs, rtol=1e-9)


@pytest.mark.parametrize("controller", ["lqr", "phase", "kalman"])
def test_a_lyapunov_solve_on_the_matrices_gives_table_3(controller):
    """sigma = sqrt(C X C^T) with A X + X A^T + 2 pi S E E^T = 0, S = 1 (the paper's
    convention), against the published nominal RMS responses of Table 3."""
    table = sp.reference()["sdof"]["table3_nominal_rms"]
    sigma_x, sigma_v, sigma_u, _ = table[controller]
    cl = sp.sdof_loop(controller).matrices(MEANS, outputs=["x", "v", "u"])
    X = scipy.linalg.solve_continuous_lyapunov(cl.A, -2 * np.pi * cl.E @ cl.E.T)
    rms = np.sqrt(np.diag(cl.C @ X @ cl.C.T))
    assert cl.outputs == ("x", "v", "u")
    np.testing.assert_allclose(rms, [sigma_x, sigma_v, sigma_u], rtol=2e-3)


def test_one_sample_is_the_row_of_a_batch():
    loop = sp.sdof_loop("kalman")
    rng = np.random.default_rng(3)
    batch = {n: v * (1 + 0.05 * rng.standard_normal(4)) for n, v in MEANS.items()}
    many = loop.matrices(batch)
    assert many.A.shape[0] == 4 and many.C.shape[:2] == (4, len(loop.output_names))
    for i in range(4):
        one = loop.matrices({n: float(v[i]) for n, v in batch.items()})
        np.testing.assert_array_equal(one.A, many.A[i])
        np.testing.assert_array_equal(one.E, many.E[i])
        np.testing.assert_array_equal(one.C, many.C[i])


def test_the_matrices_are_read_only_and_the_loop_unchanged():
    loop = sp.sdof_loop("lqr")
    cl = loop.matrices(MEANS)
    with pytest.raises(ValueError):
        cl.A[0, 0] = 1.0
    assert cl.G is None
    np.testing.assert_array_equal(loop.matrices(MEANS).A, cl.A)


def test_sensor_noise_has_its_input():
    loop = sp.threedof_loop("accel_feedback_g200")
    space = sp.threedof_space()
    nominal = {n: p.mean for n, p in zip(space.names, space.parameters, strict=True)}
    cl = loop.matrices(nominal)
    assert cl.G is not None and cl.G.shape == (loop.n_states, len(loop.controller.sensors))


@pytest.mark.parametrize(("change", "match"), [
    ({"m": None}, r"lacks \['m'\]"),
    ({"k": float("nan")}, "finite"),
    ({"k": "stiff"}, "real number"),
    ({"m": -1.0}, "physical domain"),
    ({"m": [16.0, 17.0], "k": [7900.0, 7950.0, 8000.0]}, "lengths"),
    ({"m": [[16.0]]}, "1-d"),
], ids=["missing", "nan", "text", "negative-mass", "ragged-batch", "matrix"])
def test_bad_parameters_are_refused_with_the_name_and_the_fix(change, match):
    p = {**MEANS, **{k: v for k, v in change.items() if v is not None}}
    for k, v in change.items():
        if v is None:
            del p[k]
    with pytest.raises(robustrel.ModelError, match=match):
        sp.sdof_loop("lqr").matrices(p)


def test_an_unknown_response_is_refused():
    with pytest.raises(robustrel.ModelError, match="unknown response"):
        sp.sdof_loop("lqr").matrices(MEANS, outputs=["drift"])
