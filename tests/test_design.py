"""Controller design helpers against Spencer et al. (1994): Table 2 controllers, Table 3 RMS,
the three-story building's controllers and the error messages."""

from __future__ import annotations

import numpy as np
import pytest

from robustrel import ClosedLoop, Delay, LTIController, ModelError, ShearBuilding, StaticGain, rms
from robustrel.control import design as dz
from robustrel.paper import spencer1994 as sp

REF = sp.reference()
TABLE2 = REF["sdof"]["table2_controllers"]
TABLE3 = REF["sdof"]["table3_nominal_rms"]
ACCEL = ("a1", "a2", "a3")


@pytest.fixture(scope="module")
def sdof_means() -> dict[str, float]:
    return {k: v["mean"] for k, v in REF["sdof"]["table1_parameters"].items()}


@pytest.fixture(scope="module")
def building_means() -> dict[str, float]:
    return {k: v["mean"] for k, v in REF["three_dof"]["table7_parameters"].items()}


def _batch(p: dict[str, float]) -> dict[str, np.ndarray]:
    return {k: np.array([v]) for k, v in p.items()}


def _paper_polynomials(ctrl: LTIController) -> tuple[np.ndarray, list[np.ndarray]]:
    """Monic denominator and numerators of k_j(s), u = -sum_j k_j(s) y_j, from the realisation.

    Uses ``c (sI - A)^{-1} b = [det(sI - A + b c) - det(sI - A)] / det(sI - A)`` (D = 0).
    """
    A, B, C, D = ctrl.realization()  # sign applied: C = -K
    assert np.all(D == 0)
    den = np.poly(A)
    nums = [(den - np.poly(A - B[:, [j]] @ C))[1:] for j in range(B.shape[1])]
    return den, nums


def _rel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(np.asarray(a) - np.asarray(b)) / np.abs(np.asarray(b))


# ----------------------------------------------------------------------------------------- LQR

def test_lqr_reproduces_table2(sdof_means):
    ctrl = dz.lqr(ShearBuilding(1), sdof_means, gamma=1.0)
    assert isinstance(ctrl, StaticGain)
    assert ctrl.sensors == ("x", "v")
    np.testing.assert_allclose(ctrl.gain[0], [TABLE2["lqr"]["k_x"], TABLE2["lqr"]["k_v"]],
                               rtol=2e-4)


def test_lqr_default_weights_are_the_paper_index(sdof_means):
    S = ShearBuilding(1)
    default = dz.lqr(S, sdof_means, gamma=3.0)
    explicit = dz.lqr(S, sdof_means, state_weight=np.diag([sdof_means["k"], 0.0]), gamma=1.0,
                      control_weight=3.0 * sdof_means["k_c"])
    np.testing.assert_allclose(default.gain, explicit.gain, rtol=1e-10)


def test_lqr_three_story_sensors_and_stiffness(building_means):
    S = ShearBuilding(3)
    ctrl = dz.lqr(S, building_means, gamma=200.0)
    assert ctrl.sensors == ("x1", "x2", "x3", "v1", "v2", "v3")
    Ks = dz.stiffness_matrix(S, building_means)
    k1, k2, k3 = (building_means[f"k{i}"] for i in (1, 2, 3))
    np.testing.assert_allclose(Ks, [[k1 + k2, -k2, 0], [-k2, k2 + k3, -k3], [0, -k3, k3]],
                               rtol=1e-12)
    A = S.matrices(_batch(building_means)).A[0]
    B = S.matrices(_batch(building_means)).B[0]
    assert np.linalg.eigvals(A - B @ ctrl.gain).real.max() < 0


# ----------------------------------------------------------------------------- phase correction

def test_phase_correction_reproduces_table2():
    lqr_pair = (TABLE2["lqr"]["k_x"], TABLE2["lqr"]["k_v"])
    pc = dz.phase_corrected(lqr_pair, tau=0.020, frequency=dz.PAPER_PHASE_FREQUENCY)
    np.testing.assert_allclose(pc.gain[0], [TABLE2["phase"]["k_x"], TABLE2["phase"]["k_v"]],
                               rtol=3e-4)


def test_phase_correction_at_natural_frequency_is_not_the_paper(sdof_means):
    """The obvious reading (structural natural frequency) misses the paper by 17 % in k_x."""
    w = dz.natural_frequencies(ShearBuilding(1), sdof_means)[0]
    assert w == pytest.approx(np.sqrt(7934.0 / 16.69))
    pc = dz.phase_corrected((TABLE2["lqr"]["k_x"], TABLE2["lqr"]["k_v"]), tau=0.02, frequency=w)
    assert pc.gain[0, 0] == pytest.approx(-0.33406, rel=1e-4)
    assert abs(pc.gain[0, 0] / TABLE2["phase"]["k_x"] - 1) > 0.1


def test_phase_correction_undoes_the_delay_at_its_frequency(building_means):
    ctrl = dz.lqr(ShearBuilding(3), building_means, gamma=200.0)
    w, tau = 30.0, 0.036
    pc = dz.phase_corrected(ctrl, tau=tau, frequency=w)
    assert pc.sensors == ctrl.sensors
    n = 3
    original = ctrl.gain[0, :n] + 1j * w * ctrl.gain[0, n:]
    delayed = (pc.gain[0, :n] + 1j * w * pc.gain[0, n:]) * np.exp(-1j * w * tau)
    np.testing.assert_allclose(delayed, original, rtol=1e-12)


def test_phase_correction_table3_rms(sdof_means):
    pc = dz.phase_corrected(dz.lqr(ShearBuilding(1), sdof_means), tau=0.02,
                            frequency=dz.PAPER_PHASE_FREQUENCY)
    got = rms(ClosedLoop(ShearBuilding(1), pc, Delay("tau")), sdof_means, ["x", "v", "u"])[0]
    np.testing.assert_allclose(got, TABLE3["phase"][:3], rtol=1e-3)


# ------------------------------------------------------------------------ Kalman filter, SDOF

@pytest.mark.parametrize(
    ("gamma", "noise_ratio", "rtol", "rtol_lead"),
    [
        (0.207, dz.TABLE2_NOISE_RATIO, 2e-3, 1.2e-2),  # as printed: achieved 1.7e-3 and 0.91 %
        (0.20745, 3.591e5, 2e-4, 1e-2),  # gamma matching sigma_u: achieved 1.2e-4 and 0.74 %
    ],
)
def test_lqg_sdof_reproduces_table2(sdof_means, gamma, noise_ratio, rtol, rtol_lead):
    ctrl = dz.lqg(ShearBuilding(1), sdof_means, ("x", "v"), gamma=gamma, delay=Delay("tau"),
                  noise_ratio=noise_ratio)
    assert ctrl.n_states == 5
    den, (num_x, num_v) = _paper_polynomials(ctrl)
    kal = TABLE2["kalman"]
    assert np.all(_rel(den[1:], kal["den"][1:]) < rtol)
    assert np.all(_rel(num_v, kal["k_v_num"]) < rtol)
    assert np.all(_rel(num_x[1:], kal["k_x_num"][1:]) < rtol)
    # the s^4 coefficient of k_x(s) is the one entry off (the design gives about -1.477)
    assert _rel(num_x[0], kal["k_x_num"][0]) < rtol_lead


def test_lqg_polynomials_agree_with_python_control(sdof_means):
    import control

    ctrl = dz.lqg(ShearBuilding(1), sdof_means, ("x", "v"), gamma=0.207, delay=Delay("tau"),
                  noise_ratio=dz.TABLE2_NOISE_RATIO)
    den, nums = _paper_polynomials(ctrl)
    tf = control.tf(-ctrl.system())
    for j in range(2):
        d = np.asarray(tf.den[0][j], float)
        n = np.asarray(tf.num[0][j], float)
        np.testing.assert_allclose(d / d[0], den, rtol=1e-8)
        np.testing.assert_allclose(n / d[0], nums[j], rtol=1e-6)


@pytest.mark.parametrize(("gamma", "noise_ratio"),
                         [(0.207, dz.TABLE2_NOISE_RATIO), (0.20745, 3.591e5)])
def test_lqg_sdof_reproduces_table3(sdof_means, gamma, noise_ratio):
    ctrl = dz.lqg(ShearBuilding(1), sdof_means, ("x", "v"), gamma=gamma, delay=Delay("tau"),
                  noise_ratio=noise_ratio)
    got = rms(ClosedLoop(ShearBuilding(1), ctrl, Delay("tau")), sdof_means, ["x", "v", "u"])[0]
    np.testing.assert_allclose(got, TABLE3["kalman"][:3], rtol=1e-3)  # achieved <= 7.5e-4
    J = sdof_means["k"] * got[0] ** 2 + sdof_means["k_c"] * got[2] ** 2
    assert J == pytest.approx(TABLE3["kalman"][3], rel=1.5e-3)


def test_lqg_sdof_ratio_25_is_not_table2(sdof_means):
    """The building's noise ratio 25 gives a far weaker SDOF controller than Table 2's."""
    ctrl = dz.lqg(ShearBuilding(1), sdof_means, ("x", "v"), gamma=0.207, delay=Delay("tau"),
                  noise_ratio=25.0)
    sx, _, su = rms(ClosedLoop(ShearBuilding(1), ctrl, Delay("tau")), sdof_means,
                    ["x", "v", "u"])[0]
    assert sx > 2 * TABLE3["kalman"][0]
    assert su < 0.5 * TABLE3["kalman"][2]


def test_lqg_sdof_closed_loop_poles_match_the_paper(sdof_means):
    """Regulator pair and the two real estimator poles of the paper's printed compensator."""
    p = _batch(sdof_means)
    paper = np.linalg.eigvals(sp.sdof_loop("kalman").assemble(p).A[0])
    ours = dz.lqg(ShearBuilding(1), sdof_means, ("x", "v"), gamma=0.20745, delay=Delay("tau"),
                  noise_ratio=3.591e5)
    mine = np.linalg.eigvals(ClosedLoop(ShearBuilding(1), ours, Delay("tau")).assemble(p).A[0])
    for lam in paper[(np.abs(paper) < 100) | (np.abs(paper.real) > 400)]:
        assert np.min(np.abs(mine - lam)) / abs(lam) < 2e-4, lam


def _separation_spectrum(structure, nominal, sensors, gamma, delay, noise_ratio):
    """Regulator and estimator poles of the augmented design model, built independently."""
    import control
    from scipy.linalg import block_diag

    p = _batch(nominal)
    plant = structure.matrices(p)
    A, B, E = plant.A[0], plant.B[0], plant.E[0]
    Cy, Dy = (M[0] for M in structure.outputs(p, sensors))
    if delay is None:
        Aa, Ba, Ea, Ca = A, B, E, Cy
    else:
        d = delay.system(nominal[delay.parameter])
        Aq, Bq, Cq, Dq = (np.asarray(M, float) for M in (d.A, d.B, d.C, d.D))
        Aa = block_diag(A, Aq)
        Aa[: A.shape[0], A.shape[0]:] = B @ Cq
        Ba = np.vstack([B @ Dq, Bq])
        Ea = np.vstack([E, np.zeros((Aq.shape[0], 1))])
        Ca = np.hstack([Cy, Dy @ Cq])
    n = A.shape[0] // 2
    Q = np.zeros_like(Aa)
    Q[:n, :n] = dz.stiffness_matrix(structure, nominal)
    _, _, reg = control.lqr(Aa, Ba, Q, gamma * nominal["k_c"])
    _, _, est = control.lqe(Aa, Ea, Ca, np.eye(1), np.eye(len(sensors)) / noise_ratio)
    return np.concatenate([reg, est])


@pytest.mark.parametrize(
    ("stories", "sensors", "gamma", "delay"),
    [(1, ("a",), 1.0, None), (1, ("x", "a"), 0.5, Delay("tau")), (3, ACCEL, 200.0, Delay("tau")),
     (3, ("x3", "v1", "a2"), 5000.0, Delay("tau"))],
)
def test_lqg_closed_loop_obeys_separation(sdof_means, building_means, stories, sensors, gamma,
                                          delay):
    """At the design point the closed loop (ClosedLoop's own assembly, feed-through D included)
    has exactly the regulator and Kalman-filter poles of the augmented model."""
    means = sdof_means if stories == 1 else building_means
    S = ShearBuilding(stories)
    ctrl = dz.lqg(S, means, sensors, gamma=gamma, delay=delay, noise_ratio=25.0)
    loop = ClosedLoop(S, ctrl, delay)
    got = np.linalg.eigvals(loop.assemble(_batch(means)).A[0])
    want = _separation_spectrum(S, means, sensors, gamma, delay, 25.0)
    assert got.shape == want.shape
    # the Pade poles are double (regulator and estimator); compare as multisets
    for lam in want:
        j = np.argmin(np.abs(got - lam))
        assert abs(got[j] - lam) <= 1e-5 * max(abs(lam), 1.0), lam
        got = np.delete(got, j)


def test_lqg_sensor_order_is_the_input_order(sdof_means):
    kw = {"gamma": 0.5, "delay": Delay("tau"), "noise_ratio": 1e4}
    a = dz.lqg(ShearBuilding(1), sdof_means, ("x", "v"), **kw)
    b = dz.lqg(ShearBuilding(1), sdof_means, ("v", "x"), **kw)
    assert b.sensors == ("v", "x")
    p = _batch(sdof_means)
    ea = np.linalg.eigvals(ClosedLoop(ShearBuilding(1), a, Delay("tau")).assemble(p).A[0])
    eb = np.linalg.eigvals(ClosedLoop(ShearBuilding(1), b, Delay("tau")).assemble(p).A[0])
    np.testing.assert_allclose(np.sort_complex(ea), np.sort_complex(eb), rtol=1e-7)


def test_lqg_acceleration_feedthrough_sdof(sdof_means):
    """Absolute-acceleration feedback (with D) gives a stable loop at the means."""
    ctrl = dz.lqg(ShearBuilding(1), sdof_means, ("a",), gamma=1.0, delay=Delay("tau"))
    loop = ClosedLoop(ShearBuilding(1), ctrl, Delay("tau"))
    assert np.linalg.eigvals(loop.assemble(_batch(sdof_means)).A[0]).real.max() < 0


# ----------------------------------------------------------------------- three-story building


@pytest.fixture(scope="module")
def building_results(building_means):
    S = ShearBuilding(3)
    designs = {
        "state_feedback_g200": (dz.state_sensors(S), 200.0),
        "accel_feedback_g200": (ACCEL, 200.0),
        "accel_feedback_g5000": (ACCEL, 5000.0),
    }
    p = _batch(building_means)
    out = {}
    for name, (sensors, gamma) in designs.items():
        ctrl = dz.lqg(S, building_means, sensors, gamma=gamma, delay=Delay("tau"))
        loop = ClosedLoop(S, ctrl, Delay("tau"), sensor_noise=1 / 25)  # the filter's own noise
        eig = np.linalg.eigvals(loop.assemble(p).A[0])
        out[name] = (ctrl, eig, rms(loop, building_means, ["x3", "u"])[0])
    uncontrolled = ClosedLoop(S, StaticGain(np.zeros(6), dz.state_sensors(S)))
    out["uncontrolled_x3"] = rms(uncontrolled, building_means, ["x3"])[0, 0]
    return out


@pytest.mark.parametrize("name", ["state_feedback_g200", "accel_feedback_g200",
                                  "accel_feedback_g5000"])
def test_building_controllers_stable_at_the_mean(building_results, name):
    ctrl, eig, (sx3, su) = building_results[name]
    assert ctrl.n_states == 6 + 3
    assert eig.real.max() < 0
    assert np.isfinite(sx3) and np.isfinite(su)


def test_building_text_claims(building_results):
    """gamma = 5000: 47 % less top-floor RMS than uncontrolled, 65 % less RMS control."""
    x3_unc = building_results["uncontrolled_x3"]
    x3_5000, u_5000 = building_results["accel_feedback_g5000"][2]
    assert 1 - x3_5000 / x3_unc == pytest.approx(0.47, abs=0.01)  # achieved 46.8 %
    u_200 = building_results["accel_feedback_g200"][2][1]
    assert 1 - u_5000 / u_200 == pytest.approx(0.65, abs=0.01)  # achieved 64.9 %
    u_sf = building_results["state_feedback_g200"][2][1]
    assert 1 - u_5000 / u_sf == pytest.approx(0.65, abs=0.01)  # achieved 64.5 %


def test_building_nominal_rms_below_the_table_thresholds(building_results):
    """Tables 9 and 10 thresholds sit above the nominal values (positive reliability indices)."""
    for name, (x_thr, u_thr) in {"state_feedback_g200": (0.16, 8.5e-3),
                                 "accel_feedback_g200": (0.16, 8.5e-3),
                                 "accel_feedback_g5000": (0.30, 3.0e-3)}.items():
        sx3, su = building_results[name][2]
        assert sx3 < x_thr and su < u_thr, name


# ------------------------------------------------------------------------------------- errors

def test_bad_sensor_name(sdof_means, building_means):
    with pytest.raises(ModelError, match="a4"):
        dz.lqg(ShearBuilding(3), building_means, ("a1", "a4"), gamma=200.0, delay=Delay("tau"))
    with pytest.raises(ModelError, match="sensors"):
        dz.lqg(ShearBuilding(1), sdof_means, "x", gamma=1.0)
    with pytest.raises(ModelError, match="sensors"):
        dz.lqg(ShearBuilding(1), sdof_means, (), gamma=1.0)


@pytest.mark.parametrize("gamma", [0.0, -1.0, float("nan")])
def test_gamma_must_be_positive(sdof_means, gamma):
    with pytest.raises(ModelError, match="gamma"):
        dz.lqg(ShearBuilding(1), sdof_means, ("x", "v"), gamma=gamma, delay=Delay("tau"))
    with pytest.raises(ModelError, match="gamma"):
        dz.lqr(ShearBuilding(1), sdof_means, gamma=gamma)


def test_other_input_errors(sdof_means):
    S = ShearBuilding(1)
    with pytest.raises(ModelError, match="noise_ratio"):
        dz.lqg(S, sdof_means, ("x", "v"), gamma=1.0, noise_ratio=0.0)
    no_tau = {k: v for k, v in sdof_means.items() if k != "tau"}
    with pytest.raises(ModelError, match="tau"):
        dz.lqg(S, no_tau, ("x", "v"), gamma=1.0, delay=Delay("tau"))
    with pytest.raises(ModelError, match="tau"):
        dz.lqg(S, {**sdof_means, "tau": 0.0}, ("x", "v"), gamma=1.0, delay=Delay("tau"))
    with pytest.raises(ModelError, match="'m'"):
        dz.lqr(S, {k: v for k, v in sdof_means.items() if k != "m"})
    with pytest.raises(ModelError, match="state_weight"):
        dz.lqr(S, sdof_means, state_weight=np.eye(3))
    with pytest.raises(ModelError, match="frequency"):
        dz.phase_corrected((-1.0, -0.1), tau=0.02, frequency=0.0)
    with pytest.raises(ModelError, match="velocity partner"):
        dz.phase_corrected(StaticGain([1.0, 2.0], ("x", "a")), tau=0.02, frequency=20.0)
