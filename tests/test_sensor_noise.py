"""Sensor noise in the closed loop: white noise on the sensors drives the compensator, and the
RMS responses count it (the reading that reproduces the paper's three-story Tables 9 and 10)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

import robustrel as rr
from robustrel.paper import spencer1994 as sp
from robustrel.reliability.registry import get_registry


def _point(space: rr.ParameterSpace) -> dict[str, np.ndarray]:
    x = space.means * (1 + 0.05 * np.sin(np.arange(space.n_parameters) + 1.0))
    return {n: np.array([v]) for n, v in zip(space.names, x, strict=True)}


def test_rms_with_sensor_noise_is_the_covariance_of_the_noise_driven_loop():
    # the loop's RMS against a covariance built by hand: the sensor noise v enters the
    # compensator's states through B_k (y + v is what it reads), 2 pi G S_v G^T in Lyapunov
    base = sp.threedof_loop("accel_feedback_g200", sensor_noise=None)
    noisy = sp.threedof_loop("accel_feedback_g200")
    p = _point(sp.threedof_space())
    batch = base.assemble(p)
    real = base.controller.realization()
    nk = real.A.shape[0]
    G = np.zeros((batch.A.shape[1], real.B.shape[1]))
    G[-nk:, :] = real.B
    Q = 2 * np.pi * (batch.E[0] @ batch.E[0].T + G @ (np.eye(3) / 25.0) @ G.T)
    X = scipy.linalg.solve_continuous_lyapunov(batch.A[0], -Q)
    C = batch.output_map(["x3", "u"])[0]
    expected = np.sqrt(np.diag(C @ X @ C.T))
    assert rr.rms(noisy, p, ["x3", "u"])[0] == pytest.approx(expected, rel=1e-9)
    without = rr.rms(base, p, ["x3", "u"])[0]
    assert np.all(rr.rms(noisy, p, ["x3", "u"])[0] > without)
    # the stability of the loop does not depend on the noise
    assert np.array_equal(noisy.assemble(p).A, batch.A)


def test_per_sensor_and_matrix_noise_densities_agree_with_a_number():
    loop = sp.threedof_loop("accel_feedback_g5000", sensor_noise=None)
    p = _point(sp.threedof_space())
    values = [rr.rms(rr.ClosedLoop(loop.structure, loop.controller, loop.delay,
                                   sensor_noise=s), p, ["u"])[0, 0]
              for s in (0.04, [0.04, 0.04, 0.04], 0.04 * np.eye(3))]
    assert values[1] == pytest.approx(values[0], rel=1e-12)
    assert values[2] == pytest.approx(values[0], rel=1e-12)


def test_the_rms_gradient_counts_the_noise():
    # SORM's analytic gradients of ln(threshold / sigma) against central differences
    loop = sp.threedof_loop("state_feedback_g200")
    ls = rr.RMSControl(loop, 8.5e-3)
    problem = rr.ReliabilityProblem(sp.threedof_space(), ls)
    p = _point(problem.space)
    _, grad = ls.gradient(p)
    quiet = rr.RMSControl(sp.threedof_loop("state_feedback_g200", sensor_noise=None), 8.5e-3)
    rr.ReliabilityProblem(problem.space, quiet)
    _, grad_quiet = quiet.gradient(p)
    for i, name in enumerate(ls.parameter_names):
        h = 1e-4 * abs(float(p[name][0]))  # (smaller steps lose digits to rounding)
        up = {**p, name: p[name] + h}
        down = {**p, name: p[name] - h}
        fd = (ls.evaluate(up)[0, 0] - ls.evaluate(down)[0, 0]) / (2 * h)
        # as test_sensitivities checks gradients: 1e-4 relative, against the largest entry
        assert grad[0, 0, i] == pytest.approx(fd, rel=1e-4, abs=1e-6 * np.abs(grad).max()), name
    # and the noise matters to them: the masses' derivatives differ by more than that
    assert np.abs(grad - grad_quiet).max() > 1e-2 * np.abs(grad).max()


@pytest.mark.parametrize("noise, match", [
    (-0.1, "positive semi-definite"),
    ([0.04, 0.04], "one per sensor"),
    (np.nan, "finite"),
    ("loud", "sensor_noise"),
    ([[0.04, 0.1, 0], [0, 0.04, 0], [0, 0, 0.04]], "symmetric"),
])
def test_bad_sensor_noise_is_refused_by_name(noise, match):
    loop = sp.threedof_loop("accel_feedback_g200", sensor_noise=None)
    with pytest.raises(rr.ModelError, match=match):
        rr.ClosedLoop(loop.structure, loop.controller, loop.delay, sensor_noise=noise)


def test_noise_through_a_static_gain_is_refused():
    # white noise straight into the command: its RMS would be infinite
    with pytest.raises(rr.ModelError, match="strictly proper"):
        rr.ClosedLoop(rr.ShearBuilding(1), sp.sdof_controller("lqr"), rr.Delay("tau"),
                      sensor_noise=0.01)


def test_a_problem_file_states_the_sensor_noise(tmp_path):
    text = Path(__file__).resolve().parents[1] / "examples" / "spencer1994_3dof.toml"
    pf = rr.load_problem_file(text)
    p = _point(pf.space)
    for name in sp.THREEDOF_CONTROLLERS:
        assert np.allclose(pf.loops[name].sensor_noise, np.eye(3 if "accel" in name else 6)
                           / 25.0)
        ours = rr.rms(sp.threedof_loop(name), p, ["x3", "u"])
        assert rr.rms(pf.loops[name], p, ["x3", "u"]) == pytest.approx(ours, rel=1e-12)
    bad = tmp_path / "bad.toml"
    src = text.read_text().replace("sensor_noise = 0.04", "sensor_noise = -1.0", 1)
    bad.write_text(src)
    with pytest.raises(rr.RobustrelError, match="sensor_noise"):
        rr.load_problem_file(bad)


def test_sorm_with_the_noise_finds_the_papers_table10_state_feedback_point():
    res = get_registry().create("sorm").analyze(
        sp.threedof_problem("state_feedback_g200", "rms_control"), seed=0)
    ref = sp.reference()["three_dof"]["table10_rms_control"]["state_feedback_g200"]
    assert res.beta == pytest.approx(ref["beta"], rel=5e-3)
