"""Closed loop: assembly against independent constructions, Lyapunov solves, stationary RMS,
mode tracking; all through robustrel's public API."""

from __future__ import annotations

from typing import NamedTuple

import control
import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import linear_sum_assignment

from robustrel import (
    ClosedLoop,
    Delay,
    ModelError,
    ParameterSpace,
    ReliabilityProblem,
    RMSControl,
    RMSResponse,
    ShearBuilding,
    Stability,
    StaticGain,
    Structure,
    normal,
    rms,
)
from robustrel.paper import spencer1994 as sp


class _Plant(NamedTuple):
    A: np.ndarray
    B: np.ndarray
    E: np.ndarray


class TableStructure(Structure):
    """A structure whose plant is read from a table of matrices: parameter ``i`` (rounded)
    picks ``A[i]``, ``E[i]`` and the output rows ``C[i]``; the actuator input is zero, so under
    a zero gain the closed loop is the plant itself."""

    def __init__(self, A, E, C):
        self.A, self.E, self.C = np.asarray(A, float), np.asarray(E, float), np.asarray(C, float)

    parameter_names = ("i",)

    @property
    def n_states(self):
        return self.A.shape[1]

    @property
    def output_names(self):
        return tuple(f"y{k}" for k in range(self.C.shape[1]))

    def matrices(self, p):
        i = np.rint(np.asarray(p["i"], dtype=float)).astype(int)
        return _Plant(self.A[i], np.zeros((len(i), self.n_states, 1)), self.E[i])

    def outputs(self, p, names):
        i = np.rint(np.asarray(p["i"], dtype=float)).astype(int)
        rows = [self.output_names.index(n) for n in names]
        return self.C[i][:, rows, :], np.zeros((len(i), len(rows), 1))


def table_variances(A, E, C, S=1.0):
    """The stationary output variances of each system of a table, through robustrel.rms."""
    structure = TableStructure(A, E, C)
    loop = ClosedLoop(structure, StaticGain([[0.0]], sensors=("y0",)))
    sigma = rms(loop, {"i": np.arange(len(A), dtype=float)}, list(structure.output_names),
                spectral_density=S)
    return sigma ** 2


def lyapunov_variances(A, E, C, S):
    """The same from SciPy's Lyapunov solver, one system at a time."""
    out = []
    for Ai, Ei, Ci in zip(A, E, C, strict=True):
        X = scipy.linalg.solve_continuous_lyapunov(Ai, -2 * np.pi * Ei @ np.atleast_2d(S) @ Ei.T)
        out.append(np.einsum("kj,jl,kl->k", Ci, X, Ci))
    return np.array(out)


@pytest.fixture(scope="module")
def means() -> dict[str, float]:
    space = sp.sdof_space()
    return dict(zip(space.names, (float(v) for v in space.means), strict=True))


def _batch(p: dict[str, float]) -> dict[str, np.ndarray]:
    return {k: np.array([v]) for k, v in p.items()}


def _assert_same_spectrum(actual: np.ndarray, expected: np.ndarray, rtol: float) -> None:
    """Eigenvalues equal as multisets (optimal one-to-one matching)."""
    actual, expected = np.asarray(actual), np.asarray(expected)
    assert actual.shape == expected.shape
    D = np.abs(actual[:, None] - expected[None, :])
    rows, cols = linear_sum_assignment(D)
    err = D[rows, cols] / np.abs(expected[cols])
    assert err.max() < rtol, (np.sort_complex(actual), np.sort_complex(expected))


def _sdof_plant(p: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
    m, c, k = p["m"], p["c"], p["k"]
    A = np.array([[0.0, 1.0], [-k / m, -c / m]])
    B = np.array([[0.0], [-4.0 * p["k_c"] * np.cos(np.deg2rad(p["alpha"])) / m]])
    return A, B


def _lqr_gain() -> np.ndarray:
    g = sp.reference()["sdof"]["table2_controllers"]["lqr"]
    return np.array([[g["k_x"], g["k_v"]]])


def _hand_lqr_loop(p: dict[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A_cl, E_cl and the actuator-position row, built by hand: states [z, q]."""
    A, B = _sdof_plant(p)
    num, den = control.pade(p["tau"], 3)
    P = control.tf2ss(num, den)
    Aq, Bq, Cq, Dq = (np.asarray(M, dtype=float) for M in (P.A, P.B, P.C, P.D))
    K = _lqr_gain()
    # u_c = -K z (controller command), u = Cq q + Dq u_c (actuator, after the delay)
    Acl = np.block([[A - B @ Dq @ K, B @ Cq], [-Bq @ K, Aq]])
    E = np.zeros((Acl.shape[0], 1))
    E[1, 0] = -1.0
    Urow = np.hstack([-Dq @ K, Cq])
    return Acl, E, Urow


# ---------------------------------------------------------------------------------- eigenvalues
def test_sdof_lqr_nominal_eigenvalues_match_python_control_feedback(means):
    A, B = _sdof_plant(means)
    G = control.ss(A, B, np.eye(2), np.zeros((2, 1)))
    num, den = control.pade(means["tau"], 3)
    P = control.tf2ss(num, den)
    K = control.ss([], [], [], _lqr_gain())
    cl = control.feedback(G * P, K, sign=-1)
    expected = np.linalg.eigvals(cl.A)
    hand = np.linalg.eigvals(_hand_lqr_loop(means)[0])
    _assert_same_spectrum(hand, expected, 1e-9)

    loop = sp.sdof_loop("lqr")
    assert loop.n_states == 5
    lam = np.linalg.eigvals(loop.assemble(_batch(means)).A[0])
    _assert_same_spectrum(lam, expected, 1e-9)
    assert lam.real.max() < 0

    prob = ReliabilityProblem(sp.sdof_space(), Stability(loop))
    g = prob.g_x(sp.sdof_space().means)
    assert g.min() == pytest.approx(-expected.real.max(), rel=1e-9)


def test_sdof_kalman_eigenvalues_match_characteristic_polynomial(means):
    # (m s^2 + c s + k) dP dK + b nP (nKx + s nKv) = 0, independent of any state-space code
    kal = sp.reference()["sdof"]["table2_controllers"]["kalman"]
    b = -4.0 * means["k_c"] * np.cos(np.deg2rad(means["alpha"]))
    nP, dP = (np.asarray(v, dtype=float) for v in control.pade(means["tau"], 3))
    nKx, nKv, dK = (np.asarray(kal[key], dtype=float) for key in ("k_x_num", "k_v_num", "den"))
    char = np.polyadd(np.polymul(np.polymul([means["m"], means["c"], means["k"]], dP), dK),
                      b * np.polymul(nP, np.polyadd(nKx, np.polymul([1.0, 0.0], nKv))))
    expected = np.roots(char)
    loop = sp.sdof_loop("kalman")
    lam = np.linalg.eigvals(loop.assemble(_batch(means)).A[0])
    _assert_same_spectrum(lam, expected, 1e-7)


def test_stability_components_agree_with_system_value(means):
    loop = sp.sdof_loop("lqr")
    ls = Stability(loop)
    prob = ReliabilityProblem(sp.sdof_space(), ls)
    space = prob.space
    u = np.array([[0.0, 0.0, 0.0, 0.0], [1.5, -1.0, 0.3, 2.0], [-2.0, 0.5, 0.0, 3.5]])
    G = prob.g_u(u)
    assert G.shape == (3, prob.n_components)
    gsys = prob.system_g_u(u)
    np.testing.assert_allclose(G.min(axis=1), gsys, rtol=1e-9)
    x = space.to_physical(u)
    for i in range(len(u)):
        p = dict(zip(space.names, x[i], strict=True))
        hand = np.linalg.eigvals(_hand_lqr_loop(p)[0])
        assert gsys[i] == pytest.approx(-hand.real.max(), rel=1e-8)
    assert gsys[2] < 0 < gsys[0]  # tau at +3.5 std destabilises the LQR loop


def test_stability_components_need_the_problem_and_the_untracked_functions_do_not():
    ls = Stability(sp.sdof_loop("kalman"))
    with pytest.raises(ModelError, match="ReliabilityProblem"):
        _ = ls.component_labels
    with pytest.raises(ModelError, match="ReliabilityProblem"):
        ls.evaluate({k: np.array([v]) for k, v in sp.sdof_problem("kalman", "stability")
                     .nominal.items()})
    prob = ReliabilityProblem(sp.sdof_space(), ls)
    u = np.array([0.3, -1.0, 0.5, 1.2])
    g, J = prob.untracked_gradient_u(u)
    assert np.all(np.isfinite(J)) and prob.n_evaluations == 1
    assert prob.n_components == 5 and len(set(prob.component_labels)) == 5
    G = prob.g_u(u[None, :])
    assert G.min() == pytest.approx(g.min(), rel=1e-12)


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")  # the tau = 0 assembly
@pytest.mark.parametrize("limit_state", ["stability", "rms_displacement"])
def test_gradient_of_a_batch_with_a_non_finite_loop_in_the_middle(limit_state):
    # tau = 0 gives a closed loop with non-finite entries: that row fails (stability: -inf;
    # RMS: unstable) with a zero gradient, and the rows after it keep their own answers
    prob = sp.sdof_problem("lqr", limit_state)
    space = prob.space
    mean = space.means
    rows = np.tile(mean, (3, 1))
    rows[1, space.names.index("tau")] = 0.0
    rows[2, space.names.index("k")] *= 1.3
    u = space.to_standard(rows)
    g, G = prob.gradient_u(u)
    for i in (0, 2):
        gi, Gi = prob.fresh().gradient_u(u[i:i + 1])
        np.testing.assert_allclose(g[i], gi[0], rtol=1e-12)
        np.testing.assert_allclose(G[i], Gi[0], rtol=1e-9, atol=1e-12)
    assert np.all(g[1] <= 0) and not G[1].any()
    if limit_state == "stability":
        ls = prob.limit_state
        batch = space.as_mapping(rows)
        v, V = ls.untracked_gradient(batch)
        assert np.all(v[1] == -np.inf) and not V[1].any()
        for i in (0, 2):
            vi, _ = ls.untracked_gradient(space.as_mapping(rows[i:i + 1]))
            np.testing.assert_allclose(v[i], vi[0], rtol=1e-12)


class PathStructure(Structure):
    """A structure whose plant matrix is ``path(t)`` of one parameter ``t`` (no actuator):
    under a zero gain the closed loop follows the path, and Stability's continuation from the
    mean ``t = 0`` to a point ``t`` follows it too."""

    def __init__(self, path, n):
        self.path, self.n = path, n

    parameter_names = ("t",)

    @property
    def n_states(self):
        return self.n

    output_names = ("y",)

    def matrices(self, p):
        t = np.atleast_1d(np.asarray(p["t"], dtype=float))
        A = np.stack([self.path(tt) for tt in t])
        return _Plant(A, np.zeros((len(t), self.n, 1)), np.zeros((len(t), self.n, 1)))

    def outputs(self, p, names):
        t = np.atleast_1d(np.asarray(p["t"], dtype=float))
        C = np.zeros((len(t), 1, self.n))
        C[:, 0, 0] = 1.0
        return C, np.zeros((len(t), 1, 1))


def path_problem(path, n):
    loop = ClosedLoop(PathStructure(path, n), StaticGain([[0.0]], sensors=("y",)))
    return ReliabilityProblem(ParameterSpace({"t": normal(0.0, 1.0)}), Stability(loop))


def dip(depth):
    """``diag(-1 - 4 depth t (1 - t) - t / 2, -3)``: the first eigenvalue dips towards the
    second, to ``-1.25 - depth`` at ``t = 1/2``, and comes back to -1.5."""
    return lambda t: np.diag([-1.0 - 4.0 * depth * t * (1.0 - t) - 0.5 * t, -3.0])


def rotating(t):
    """A complex pair forming from two real eigenvalues."""
    return np.array([[-1.0 - t, 3.0 * t], [-3.0 * t, -3.0 + t]])


def test_stability_follows_a_mode_past_a_close_approach():
    prob = path_problem(dip(0.5), 2)  # approaches to 0.25 of the other eigenvalue
    g = prob.g_x([[1.0]])
    np.testing.assert_allclose(g[0], [1.5, 3.0], rtol=1e-12)
    assert prob.n_evaluations > 1  # the continuation took steps, and they are counted
    # a touching path still gives the one value of the system
    touching = path_problem(dip(1.75), 2)
    assert touching.g_x([[1.0]]).min() == pytest.approx(1.5, rel=1e-12)


@pytest.mark.parametrize("path", [rotating, dip(1.75), dip(1.0)])
def test_a_batch_of_points_is_tracked_as_each_point_alone(path):
    # paths of different lengths in one batch (the last ones may finish one by one), and a
    # complex pair forming from a real start: the same values and the same cost as one point
    # at a time in fresh problems
    t = np.array([[1.0], [0.6], [0.35], [-0.8], [1.4]])
    batch = path_problem(path, 2)
    g = batch.g_x(t)
    alone = []
    cost = 0
    for row in t:
        one = path_problem(path, 2)
        alone.append(one.g_x(row[None])[0])
        cost += one.n_evaluations
    np.testing.assert_allclose(g, np.array(alone), rtol=1e-12)
    assert batch.n_evaluations == cost


def test_a_nearly_double_pair_moves_as_a_whole():
    # -10 +- sqrt(e(t)), e = 1e-6 + 4 t, beside an isolated -3: the pair's own derivatives at
    # the mean are +-1000 per unit t while it moves by 2; the continuation predicts the pair by
    # their mean and reaches t = 1 in one step
    def path(t):
        return np.array([[-10.0, 1.0, 0.0], [1e-6 + 4.0 * t, -10.0, 0.0], [0.0, 0.0, -3.0]])

    prob = path_problem(path, 3)
    assert prob.n_components == 2
    g = prob.g_x([[1.0]])
    assert prob.n_evaluations == 1
    np.testing.assert_allclose(np.sort(g[0]), [3.0, 10.0 - np.sqrt(4.0 + 1e-6)], rtol=1e-12)


def test_stability_warm_starts_cut_the_cost_of_nearby_points():
    prob = sp.sdof_problem("kalman", "stability")
    space = prob.space
    u = np.random.default_rng(3).standard_normal((200, space.n_random)) * 4.0
    G = prob.g_u(u)
    # every point's components make up its system value
    np.testing.assert_allclose(G.min(axis=1), prob.system_g_u(u), rtol=1e-10)
    inside = u[prob.is_physical(u * (1.0 + 1e-4))[0]]  # (the others are not evaluated)
    near = inside[-3:] * (1.0 + 1e-4)
    before = prob.n_evaluations
    prob.g_u(near)
    warm = prob.n_evaluations - before
    cold = prob.fresh()
    cold.g_u(near)
    assert warm == 3 < cold.n_evaluations  # one solve each from the points tracked before


# ---------------------------------------------------------------------------------- Lyapunov
def _stable_stack(rng, N, n, margin=(0.1, 2.0)):
    A = rng.standard_normal((N, n, n))
    shift = np.linalg.eigvals(A).real.max(axis=1) + rng.uniform(*margin, N)
    return A - shift[:, None, None] * np.eye(n)


@pytest.mark.parametrize("n_noise", [1, 2])
def test_stationary_variances_against_scipy_lyapunov(n_noise):
    # a stack that spans several blocks, with unstable and non-finite samples and a defective
    # (Jordan) matrix whose modal formula must give way to a Lyapunov solve
    rng = np.random.default_rng(7)
    N, n, m = 2600, 5, 3
    A = _stable_stack(rng, N, n, (-0.3, 2.0))
    A[5] = -np.eye(n) + np.diag(np.ones(n - 1), 1)  # Jordan block: V singular
    A[6, 0, 0] = np.nan
    E = rng.standard_normal((N, n, n_noise))
    C = rng.standard_normal((N, m, n))
    F = rng.standard_normal((n_noise, n_noise))
    S = F @ F.T + np.eye(n_noise)
    with np.errstate(invalid="ignore"):
        var = table_variances(A, E, C, S)
    stable = np.isfinite(A).all(axis=(1, 2))
    stable[stable] = np.linalg.eigvals(A[stable]).real.max(axis=1) < 0
    assert 0 < (~stable).sum() < N // 2
    assert np.isinf(var[~stable]).all()
    check = [*np.flatnonzero(stable)[:40], 5]
    np.testing.assert_allclose(var[check], lyapunov_variances(A[check], E[check], C[check], S),
                               rtol=1e-8)


def test_stationary_variances_of_defective_and_near_defective_systems():
    # a Jordan block next to a diagonal matrix, and 2x2 matrices next to one (eigenvector
    # condition numbers 2e7 .. 5e7, where the modal terms cancel)
    J = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -1.0]])
    A = np.stack([J, np.diag([-0.5, -2.0, -3.0])])
    E = np.stack([np.eye(3)[:, :1] + np.eye(3)[:, 2:]] * 2)
    C = np.stack([np.eye(3)] * 2)
    np.testing.assert_allclose(table_variances(A, E, C), lyapunov_variances(A, E, C, 1.0),
                               rtol=1e-8)
    d = np.geomspace(1e-7, 4e-8, 12)
    A = np.zeros((len(d), 2, 2))
    A[:, 0, 0], A[:, 0, 1], A[:, 1, 1] = -1.0, 1.0, -1.0 + d
    E = np.ones((len(A), 2, 1))
    C = np.array([[[1.0, 0.3], [0.0, 1.0]]]).repeat(len(A), axis=0)
    np.testing.assert_allclose(table_variances(A, E, C), lyapunov_variances(A, E, C, 1.0),
                               rtol=1e-6)


def test_blocked_kernels_do_not_depend_on_the_thread_count(monkeypatch):
    rng = np.random.default_rng(3)
    A = _stable_stack(rng, 5000, 6)
    E = rng.standard_normal((5000, 6, 1))
    C = rng.standard_normal((5000, 2, 6))
    monkeypatch.setenv("ROBUSTREL_THREADS", "1")
    one = table_variances(A, E, C)
    monkeypatch.setenv("ROBUSTREL_THREADS", "2")
    two = table_variances(A, E, C)
    np.testing.assert_allclose(one, two, rtol=1e-13)


# ---------------------------------------------------------------------------------- RMS
def test_rms_against_hand_built_loop_and_scipy(means):
    Acl, E, Urow = _hand_lqr_loop(means)
    X = scipy.linalg.solve_continuous_lyapunov(Acl, -2.0 * np.pi * E @ E.T)
    expected = np.sqrt([X[0, 0], X[1, 1], (Urow @ X @ Urow.T)[0, 0]])
    got = rms(sp.sdof_loop("lqr"), means, ["x", "v", "u"])
    assert got.shape == (1, 3)
    np.testing.assert_allclose(got[0], expected, rtol=1e-8)
    # spectral density scales the variance linearly
    got4 = rms(sp.sdof_loop("lqr"), means, ["x"], spectral_density=4.0)
    assert got4[0, 0] == pytest.approx(2.0 * expected[0], rel=1e-10)


@pytest.mark.parametrize("controller", sp.SDOF_CONTROLLERS)
def test_table3_nominal_rms(controller):
    table = sp.reference()["sdof"]["table3_nominal_rms"]
    got = sp.sdof_nominal_rms(controller)
    for name, ref in zip(table["columns"], table[controller], strict=True):
        assert got[name] == pytest.approx(ref, rel=2e-3), (controller, name, got[name], ref)


def test_unstable_sample_has_infinite_rms_and_finite_negative_limit_state(means):
    loop = sp.sdof_loop("lqr")
    batch = {**{k: np.full(3, v) for k, v in means.items()},
             "tau": np.array([means["tau"], 0.05, 0.1])}
    out = rms(loop, batch, ["x", "v", "u"])
    assert np.all(np.isfinite(out[0])) and np.all(out[0] > 0)
    assert np.all(np.isinf(out[1:])) and np.all(out[1:] > 0)

    space = sp.sdof_space()
    x = np.tile(space.means, (3, 1))
    x[:, space.names.index("tau")] = [means["tau"], 0.05, 0.1]
    for ls in (RMSResponse(loop, "x", 0.018), RMSControl(loop, 0.055)):
        g = ReliabilityProblem(space, ls).g_x(x)[:, 0]
        assert not np.isnan(g).any()
        assert np.all(np.isfinite(g))
        assert g[1] < 0 and g[2] < 0
        # the value of an unstable sample is that of an RMS twice the target
        assert g[1] == pytest.approx(-np.log(2.0))
        assert g[0] == pytest.approx(np.log(ls.threshold / out[0, 0 if ls.output == "x" else 2]),
                                     rel=1e-12)


# ---------------------------------------------------------------------------------- structures
def test_absolute_acceleration_has_direct_feedthrough():
    s = ShearBuilding(1)
    rng = np.random.default_rng(3)
    N = 4
    p = {"m": rng.uniform(10, 20, N), "c": rng.uniform(5, 10, N), "k": rng.uniform(7e3, 9e3, N),
         "k_c": np.full(N, 2124.0), "alpha": np.full(N, 36.0)}
    plant = s.matrices(p)
    C, D = s.outputs(p, ["x", "v", "a"])
    assert C.shape == (N, 3, 2) and D.shape == (N, 3, 1)
    z = rng.standard_normal((N, 2))
    u = rng.standard_normal((N, 1))
    a = np.einsum("bj,bj->b", C[:, 2], z) + D[:, 2, 0] * u[:, 0]
    zdot = np.einsum("bij,bj->bi", plant.A, z) + np.einsum("bij,bj->bi", plant.B, u)
    np.testing.assert_allclose(a, zdot[:, 1], rtol=1e-13)
    hand = (-p["k"] * z[:, 0] - p["c"] * z[:, 1]
            - 4.0 * p["k_c"] * np.cos(np.deg2rad(p["alpha"])) * u[:, 0]) / p["m"]
    np.testing.assert_allclose(a, hand, rtol=1e-12)
    assert np.all(np.abs(D[:, 2, 0]) > 100)  # direct feed-through from the actuator
    np.testing.assert_array_equal(D[:, :2], 0.0)
    np.testing.assert_array_equal(C[:, 0], [[1.0, 0.0]] * N)
    np.testing.assert_array_equal(C[:, 1], [[0.0, 1.0]] * N)


def test_closed_loop_acceleration_row_is_velocity_row_of_a_cl(means):
    batch = sp.sdof_loop("lqr").assemble(_batch(means))
    # absolute acceleration = d(velocity)/dt + ground acceleration, and E_cl = -1 on velocity
    Ca = batch.output_map(["a"])[:, 0]
    np.testing.assert_allclose(Ca, batch.A[:, 1], rtol=1e-13)
    assert batch.E[0, 1, 0] == -1.0


def test_acceleration_feedback_algebraic_loop(means):
    g = 1e-3
    loop = ClosedLoop(ShearBuilding(1), StaticGain([g], ("a",)))
    A, B = _sdof_plant(means)
    # u = -g (A[1] z + B[1] u)  =>  u = -g A[1] z / (1 + g B[1])
    Acl = A + B @ (-g * A[1:2] / (1.0 + g * B[1, 0]))
    got = loop.assemble(_batch(means)).A[0]
    np.testing.assert_allclose(got, Acl, rtol=1e-12)


def test_three_story_stiffness_matrix():
    s = ShearBuilding(3)
    vals = {"m1": 5.0, "m2": 6.0, "m3": 7.0, "c1": 1.0, "c2": 2.0, "c3": 3.0,
            "k1": 100.0, "k2": 200.0, "k3": 300.0, "k_c": 2124.0, "alpha": 36.0}
    plant = s.matrices(_batch(vals))
    K = np.array([[300.0, -200.0, 0.0], [-200.0, 500.0, -300.0], [0.0, -300.0, 300.0]])
    C = np.array([[3.0, -2.0, 0.0], [-2.0, 5.0, -3.0], [0.0, -3.0, 3.0]])
    Minv = np.diag(1.0 / np.array([5.0, 6.0, 7.0]))
    np.testing.assert_allclose(plant.A[0, 3:, :3], -Minv @ K, rtol=1e-14)
    np.testing.assert_allclose(plant.A[0, 3:, 3:], -Minv @ C, rtol=1e-14)
    np.testing.assert_allclose(plant.A[0, :3, 3:], np.eye(3))
    b = np.zeros(6)
    b[3] = -4.0 * 2124.0 * np.cos(np.deg2rad(36.0)) / 5.0
    np.testing.assert_allclose(plant.B[0, :, 0], b, rtol=1e-14)
    np.testing.assert_array_equal(plant.E[0, :, 0], [0, 0, 0, -1, -1, -1])


def test_delay_realisation_is_pade_of_tau():
    d = Delay("tau", order=3)
    for tau in (0.02, 0.5):
        num, den = control.pade(tau, 3)
        ref = control.tf(num, den)
        got = control.ss2tf(d.system(tau))
        w = np.array([0.3, 3.0, 30.0, 300.0]) * 1j
        np.testing.assert_allclose(got(w), ref(w), rtol=1e-9)
        # and approximates exp(-tau s) at low frequency
        assert abs(got(0.1j / tau) - np.exp(-0.1j)) < 1e-8


def test_blocked_kernels_work_in_a_forked_child(monkeypatch):
    # the parent's thread pool has no threads in a forked child: the child must make its own
    import multiprocessing as mp

    monkeypatch.setenv("ROBUSTREL_THREADS", "2")
    rng = np.random.default_rng(5)
    A, E, C = _stable_stack(rng, 3000, 4), rng.standard_normal((3000, 4, 1)), np.ones((3000, 1, 4))
    ref = table_variances(A, E, C)  # the pool is made here
    ctx = mp.get_context("fork")
    with ctx.Pool(1) as pool:
        out = pool.apply_async(table_variances, (A, E, C)).get(timeout=60)
    np.testing.assert_allclose(out, ref, rtol=1e-13)
