"""Closed loop: assembly against independent constructions, Lyapunov solves, stationary RMS."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import linear_sum_assignment

from robustrel import (
    ClosedLoop,
    Delay,
    ReliabilityProblem,
    RMSControl,
    RMSResponse,
    ShearBuilding,
    Stability,
    StaticGain,
    linalg,
    rms,
)
from robustrel.errors import ModelError
from robustrel.examples import spencer1994 as sp
from robustrel.linalg import (
    ModeTracker,
    eig_stack,
    eigenvalues_one,
    map_chunks,
    output_variance_batch,
    solve_lyapunov_batch,
)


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

    ls = Stability(loop)
    prob = ReliabilityProblem(sp.sdof_space(), ls)
    _assert_same_spectrum(ls.nominal_eigenvalues, expected, 1e-9)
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


def test_stability_sets_its_modes_up_at_their_first_use(monkeypatch):
    ls = Stability(sp.sdof_loop("kalman"))
    with pytest.raises(ModelError, match="once the problem is built"):
        _ = ls.component_labels
    set_ups = []
    modes = Stability._modes

    def spy(self):
        set_ups.append(self._tracker is None)
        return modes(self)

    monkeypatch.setattr(Stability, "_modes", spy)
    prob = ReliabilityProblem(sp.sdof_space(), ls)
    u = np.array([0.3, -1.0, 0.5, 1.2])
    g, J = prob.untracked_gradient_u(u)  # the untracked functions need no modes
    assert set_ups == [] and np.all(np.isfinite(J))
    assert prob.n_components == 5 and set_ups == [True]  # set up once, when asked
    G = prob.g_u(u[None, :])
    assert set_ups[1:] and not any(set_ups[1:])
    assert G.min() == pytest.approx(g.min(), rel=1e-12)
    ls.prepare(dict(zip(prob.space.names, prob.space.means, strict=True)))  # again: afresh
    assert ls._tracker is None and ls._cache is None


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")  # the tau = 0 assembly
@pytest.mark.parametrize("limit_state", ["stability", "rms_displacement"])
def test_gradient_of_a_batch_with_a_non_finite_loop_in_the_middle(limit_state):
    # tau = 0 gives a closed loop with non-finite entries: that row fails (stability: -inf;
    # RMS: unstable) with a zero gradient, and the rows after it keep their own answers
    prob = sp.sdof_problem("lqr", limit_state)
    ls, names = prob.limit_state, prob.space.names
    mean = dict(zip(names, prob.space.means, strict=True))
    rows = [mean, {**mean, "tau": 0.0}, {**mean, "k": 1.3 * mean["k"]}]

    def batch(rs):
        return {k: np.array([r[k] for r in rs]) for k in names}

    g, G = ls.gradient(batch(rows))
    for i in (0, 2):
        gi, Gi = ls.gradient(batch([rows[i]]))
        np.testing.assert_allclose(g[i], gi[0], rtol=1e-12)
        np.testing.assert_allclose(G[i], Gi[0], rtol=1e-9, atol=1e-12)
    assert np.all(g[1] <= 0) and not G[1].any()
    if limit_state == "stability":
        u, U = ls.untracked_gradient(batch(rows))
        assert np.all(u[1] == -np.inf) and not U[1].any()
        for i in (0, 2):
            ui, _ = ls.untracked_gradient(batch([rows[i]]))
            np.testing.assert_allclose(u[i], ui[0], rtol=1e-12)


def _diagonal_paths(depth: np.ndarray):
    """``matrices_at`` of paths ``diag(-1 - 4 depth t (1 - t) - t / 2, -3)``: the first
    eigenvalue dips towards the second, to ``-1.25 - depth`` at ``t = 1/2``, and comes back
    to -1.5."""

    def matrices_at(idx, t):
        d = -1.0 - 4.0 * depth[idx] * t * (1.0 - t) - 0.5 * t
        return np.stack([np.diag([a, -3.0]) for a in d])

    return matrices_at


def test_eigenvalues_one_is_numpy_eigvals_bit_for_bit():
    rng = np.random.default_rng(3)
    for n in (1, 2, 7, 10, 31, 40):
        for _ in range(20):
            A = rng.standard_normal((n, n)) * rng.uniform(1e-3, 1e3)
            lam = eigenvalues_one(A)
            assert lam.dtype == complex
            np.testing.assert_array_equal(lam, np.linalg.eigvals(A).astype(complex))
    np.testing.assert_array_equal(eigenvalues_one(np.diag([2.0, -1.0])), [2.0, -1.0])
    with pytest.raises(np.linalg.LinAlgError):  # as np.linalg.eigvals
        eigenvalues_one(np.array([[1.0, np.inf], [0.0, 1.0]]))


def test_eig_stack_agrees_with_numpy_eig():
    rng = np.random.default_rng(8)
    for n in (1, 2, 5, 10, 16, 40):  # (40: NumPy's own route)
        for N in (1, 1, 1, 3):
            A = rng.standard_normal((N, n, n)) * rng.uniform(1e-2, 1e2)
            lam, V = eig_stack(A)
            lam_np, V_np = np.linalg.eig(A)
            assert lam.dtype == V.dtype == complex and V.shape == (N, n, n)
            np.testing.assert_array_equal(lam, lam_np.astype(complex))  # the same values
            np.testing.assert_array_equal(V, V_np.astype(complex))  # bit for bit, in order
            assert V.flags.c_contiguous  # (as NumPy's: a product sums in the layout's order)
            np.testing.assert_allclose(A @ V, V * lam[:, None, :], atol=1e-10 * np.abs(A).max())
    lam, V = eig_stack(np.diag([-1.0, -2.0])[None])  # real eigenvalues: complex arrays anyway
    np.testing.assert_array_equal(lam, [[-1.0, -2.0]])
    with pytest.raises(np.linalg.LinAlgError):
        eig_stack(np.array([[[1.0, np.nan], [0.0, 1.0]]]))


def test_mode_tracker_flags_paths_through_a_collision():
    tracker = ModeTracker(np.diag([-1.0, -3.0]))
    assert tracker.n_clusters == 2
    # path 0 touches the other eigenvalue at t = 1/2, path 1 stays well apart
    depth = np.array([1.75, 0.5])
    start = tracker.start_states(2)
    paths = _diagonal_paths(depth)
    velocity = np.column_stack([-4.0 * depth - 0.5, np.zeros(2)])  # d lambda / dt at t = 0
    out, _, _, solves, forced = tracker.track(paths, start, velocity)
    assert forced.tolist() == [True, False]
    assert solves > 2
    np.testing.assert_allclose(out[1], [-1.5, -3.0])
    # handing over the end points' eigenvalues gives the same answer, ends on exactly those
    # eigenvalues, and spares the solves of later tries at t = 1 of paths whose first step
    # failed
    first = np.linalg.eigvals(paths(np.arange(2), np.ones(2)))
    again = tracker.track(paths, start, velocity, first=first)
    np.testing.assert_allclose(again[0], out)
    np.testing.assert_array_equal(again[1], first)
    assert 2 <= again[3] < solves and again[4].tolist() == forced.tolist()
    one = tracker.track(paths, (start[0][:1], start[1][:1]), velocity[:1], first=first[:1])
    np.testing.assert_array_equal(one[1], first[:1])
    assert one[4].tolist() == [True]


@pytest.mark.parametrize("one_by_one", [0, 1, 2])
def test_mode_tracker_one_path_decides_as_the_batch(monkeypatch, one_by_one):
    # a complex pair forming from a real start (the start's dtype is real), and the
    # touching path of the test above: one path at a time and all together agree, whether the
    # batched loop takes every step (0) or hands its last paths over to the one-path loop
    # part way (1, 2: the paths differ in length)
    monkeypatch.setattr(linalg, "_ONE_BY_ONE_PATHS", one_by_one)
    tracker = ModeTracker(np.diag([-1.0, -3.0]))

    def rotating(idx, t):
        return np.stack([[[-1.0 - tt, 3.0 * tt], [-3.0 * tt, -3.0 + tt]] for tt in t])

    for paths, vel, alike in ((rotating, None, True),
                              (_diagonal_paths(np.array([1.75, 0.5, 1.0])),
                               np.column_stack([-4.0 * np.array([1.75, 0.5, 1.0]) - 0.5,
                                                np.zeros(3)]), False)):
        m = 3
        start = (np.array([[-1.0, -3.0]] * m), np.array([[0, 1]] * m))
        handed = []
        track_one = ModeTracker._track_one

        def spy(self, *args, t_prev=0.0, handed=handed, track_one=track_one, **kwargs):
            handed.append(t_prev)
            return track_one(self, *args, t_prev=t_prev, **kwargs)

        monkeypatch.setattr(ModeTracker, "_track_one", spy)
        batch = tracker.track(paths, start, vel)
        monkeypatch.setattr(ModeTracker, "_track_one", track_one)
        # the last paths handed over part way along (0 < t < 1), unless all end together
        assert len(handed) == (0 if alike else one_by_one)
        assert all(0.0 < t < 1.0 for t in handed)
        total = 0
        for i in range(m):
            def one(idx, t, i=i, paths=paths):
                return paths(np.full(len(idx), i), t)
            single = tracker.track(one, (start[0][i:i + 1], start[1][i:i + 1]),
                                   None if vel is None else vel[i:i + 1])
            np.testing.assert_array_equal(single[1][0], batch[1][i])
            np.testing.assert_array_equal(single[2][0], batch[2][i])
            assert single[4][0] == batch[4][i]
            total += single[3]
        assert total == batch[3]
        assert np.iscomplexobj(batch[1])


def test_mode_tracker_one_path_matching_is_the_batch_greedy_matching():
    # small moves (mutual nearest neighbours, the short cut) and large ones (the loop)
    rng = np.random.default_rng(11)
    for trial in range(300):
        n = int(rng.integers(2, 9))
        prev = rng.standard_normal(n) + 1j * rng.standard_normal(n)
        lab = rng.integers(0, max(1, n - 2), n)
        move = 0.05 if trial % 2 else 1.5
        new = rng.permutation(prev + move * (rng.standard_normal(n)
                                            + 1j * rng.standard_normal(n)))
        pred = prev + 0.01 * rng.standard_normal(n)
        labels, src, ratio = ModeTracker._match(prev[None], lab[None], new[None], pred[None])
        sep, _ = ModeTracker._separations_and_mean(prev, lab, np.zeros(n, dtype=complex))
        one = ModeTracker._match_one(lab, sep, new, pred)
        np.testing.assert_array_equal(one[0], labels[0])
        np.testing.assert_array_equal(one[1], src[0])
        np.testing.assert_allclose(one[2], ratio[0], rtol=1e-12)


def test_mode_tracker_batch_short_cut_is_its_greedy_matching():
    # a batch of small moves takes the short cut; the same rows next to one large move go
    # through the greedy loop: the same labels, sources and ratios
    rng = np.random.default_rng(12)
    n, m = 6, 40
    prev = rng.standard_normal((m + 1, n)) + 1j * rng.standard_normal((m + 1, n))
    lab = rng.integers(0, 4, (m + 1, n))
    move = np.full((m + 1, 1), 0.03)
    move[-1] = 3.0
    new = prev + move * (rng.standard_normal((m + 1, n)) + 1j * rng.standard_normal((m + 1, n)))
    new = np.take_along_axis(new, np.argsort(rng.random((m + 1, n)), axis=1), axis=1)
    pred = prev + 0.01 * rng.standard_normal((m + 1, n))
    short = ModeTracker._match(prev[:m], lab[:m], new[:m], pred[:m])
    loop = ModeTracker._match(prev, lab, new, pred)
    for a, b in zip(short, loop, strict=True):
        np.testing.assert_array_equal(a, b[:m])


def test_mode_tracker_predicts_a_nearly_double_pair_by_its_mean():
    # -10 +- sqrt(e(t)), e = 1e-6 + 4 t, beside an isolated -3: the pair's own derivatives at
    # t = 0 are +-1000 per unit t (1/(2 sqrt(e)) times 4) while it moves by 2; predicted by
    # them the step would be halved some ten times, predicted by their mean (0) it is
    # accepted at once
    def path(idx, t):
        return np.stack([[[-10.0, 1.0, 0.0], [1e-6 + 4.0 * tt, -10.0, 0.0], [0.0, 0.0, -3.0]]
                         for tt in t])

    tracker = ModeTracker(path(None, np.zeros(1))[0])
    lam0 = tracker.eigenvalues
    pair = np.abs(lam0 + 10.0) < 0.01
    assert tracker.n_clusters == 2 and pair.sum() == 2
    velocity = np.where(pair, 4.0 / (2e-3) * np.sign(lam0.real + 10.0), 0.0)[None, :]
    start = tracker.start_states(1)
    out, _, _, solves, forced = tracker.track(path, start, velocity)
    assert solves == 1 and not forced[0]
    np.testing.assert_allclose(np.sort(out[0]), [-8.0, -3.0])
    # the mean replaces the pair's derivatives only: the isolated eigenvalue keeps its own
    mean = ModeTracker._near_mean(start[0][0], start[1][0], velocity[0] + 5.0 * ~pair)
    np.testing.assert_allclose(mean[pair], 0.0, atol=1e-9)
    np.testing.assert_allclose(mean[~pair], 5.0)


def test_stability_warm_starts_from_uncertain_labels_only_close_by(means, monkeypatch):
    import robustrel.limit_states as lsmod

    ls = Stability(sp.sdof_loop("kalman"))
    ReliabilityProblem(sp.sdof_space(), ls)  # prepares the tracker
    seen = []
    track = ModeTracker.track

    def spy(self, *args, **kwargs):
        res = track(self, *args, **kwargs)
        seen.append(res[4])
        return res

    monkeypatch.setattr(ModeTracker, "track", spy)
    space = sp.sdof_space()
    u = np.random.default_rng(3).standard_normal((200, space.n_random)) * 4.0
    x = space.to_physical(u)
    ls.evaluate(space.as_mapping(x))
    forced = seen[-1]
    assert forced.any() and not forced.all()  # this cloud has both kinds of path
    columns = np.column_stack([x[:, space.names.index(k)] for k in ls.parameter_names])
    cached_x, _, _, cached_d, uncertain = ls._cache
    np.testing.assert_array_equal(cached_x, columns[-ls.cache_size:])
    np.testing.assert_array_equal(uncertain, forced[-ls.cache_size:])
    assert not np.any(cached_d)  # cached by evaluate(): no sensitivities yet
    # an uncertain point starts a path only when four times nearer than any certain start
    i = int(np.flatnonzero(uncertain)[0])
    x0, scale = ls._x0, ls._scale
    d_nominal = np.linalg.norm((cached_x[i] - x0) / scale)
    others = np.delete(np.arange(len(cached_x)), i)

    def anchor(point):
        start = ls._anchors(point[None, :])
        return start[0][0], bool(start[3][0])

    close = cached_x[i] + 0.01 * (x0 - cached_x[i])  # 1 % of the way back to the mean
    d_other = np.linalg.norm((cached_x[others] - close) / scale, axis=1).min()
    assert 0.01 * d_nominal * lsmod._FORCED_REACH < min(0.99 * d_nominal, d_other)
    s0, inherited = anchor(close)
    np.testing.assert_array_equal(s0, cached_x[i])
    assert inherited  # and the new point's labels are uncertain in turn
    far = cached_x[i] + 0.5 * (x0 - cached_x[i])  # half-way: 2x nearer than the mean only
    s0, inherited = anchor(far)
    assert not (np.array_equal(s0, cached_x[i]))
    # later calls add their points to the latest ones, sensitivities aligned with them
    ls.cache_size = 10
    more = space.to_physical(u[:3] * 0.1)
    ls.gradient(space.as_mapping(more))
    cached_x, _, _, cached_d, uncertain = ls._cache
    assert len(cached_x) == 10
    cols = np.column_stack([more[:, space.names.index(k)] for k in ls.parameter_names])
    np.testing.assert_array_equal(cached_x[-3:], cols)
    np.testing.assert_array_equal(cached_x[:7], columns[-7:])
    assert not uncertain[-3:].any()  # near the mean: clean paths
    for i in range(3):
        q = {k: cols[i:i + 1, j] for j, k in enumerate(ls.parameter_names)}
        ref = ls._tracked_derivatives(q, ls._cache[1][7 + i][None])[0]
        np.testing.assert_allclose(cached_d[7 + i], ref, rtol=1e-9, atol=1e-9)
    assert not np.any(cached_d[:7])


# ---------------------------------------------------------------------------------- Lyapunov
def test_solve_lyapunov_batch_against_scipy():
    rng = np.random.default_rng(42)
    N, n = 25, 6
    A = rng.standard_normal((N, n, n))
    shift = np.linalg.eigvals(A).real.max(axis=1) + rng.uniform(0.1, 2.0, N)
    A -= shift[:, None, None] * np.eye(n)
    F = rng.standard_normal((N, n, 2))
    Q = F @ np.swapaxes(F, 1, 2)
    X = solve_lyapunov_batch(A, Q)
    for i in range(N):
        ref = scipy.linalg.solve_continuous_lyapunov(A[i], -Q[i])
        np.testing.assert_allclose(X[i], ref, rtol=1e-8, atol=1e-8 * np.abs(ref).max())
        res = A[i] @ X[i] + X[i] @ A[i].T + Q[i]
        assert np.abs(res).max() < 1e-8 * np.abs(Q[i]).max()
    np.testing.assert_allclose(X, np.swapaxes(X, 1, 2), rtol=0, atol=1e-12 * np.abs(X).max())


@pytest.mark.parametrize("n_noise", [1, 2])
def test_output_variance_batch_against_scipy(n_noise):
    # modal H2 formula, blocked over a stack that spans several chunks, with unstable and
    # non-finite samples and a defective (Jordan) matrix that must fall back to Lyapunov
    rng = np.random.default_rng(7)
    N, n, m = 2600, 5, 3
    A = rng.standard_normal((N, n, n))
    shift = np.linalg.eigvals(A).real.max(axis=1) + rng.uniform(-0.3, 2.0, N)
    A -= shift[:, None, None] * np.eye(n)
    A[5] = -np.eye(n) + np.diag(np.ones(n - 1), 1)  # Jordan block: V singular
    A[6, 0, 0] = np.nan
    E = rng.standard_normal((N, n, n_noise))
    C = rng.standard_normal((N, m, n))
    F = rng.standard_normal((n_noise, n_noise))
    S = F @ F.T + np.eye(n_noise)
    var = output_variance_batch(A, E, S, C)
    stable = np.isfinite(A).all(axis=(1, 2))
    stable[stable] = np.linalg.eigvals(A[stable]).real.max(axis=1) < 0
    assert 0 < (~stable).sum() < N // 2
    assert np.isinf(var[~stable]).all()
    for i in [*np.flatnonzero(stable)[:40], 5]:
        X = scipy.linalg.solve_continuous_lyapunov(A[i], -2 * np.pi * E[i] @ S @ E[i].T)
        np.testing.assert_allclose(var[i], np.einsum("kj,jl,kl->k", C[i], X, C[i]),
                                   rtol=1e-8)


def test_blocked_kernels_do_not_depend_on_the_thread_count(monkeypatch):
    rng = np.random.default_rng(3)
    A = rng.standard_normal((5000, 6, 6))

    def run():
        return map_chunks(lambda a: np.linalg.eigvals(a).real.max(axis=1), A, chunk=700)

    monkeypatch.setenv("ROBUSTREL_THREADS", "1")
    one = run()
    monkeypatch.setenv("ROBUSTREL_THREADS", "2")
    two = run()
    np.testing.assert_array_equal(one, two)
    np.testing.assert_array_equal(one, np.linalg.eigvals(A).real.max(axis=1))


def test_solve_lyapunov_batch_defective_matrix_and_shared_rhs():
    # A Jordan block (defective, eigenvectors ill-conditioned) next to a diagonalisable matrix,
    # with one Q broadcast over the stack
    J = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -1.0]])
    D = np.diag([-0.5, -2.0, -3.0])
    A = np.stack([J, D])
    Q = np.eye(3)
    X = solve_lyapunov_batch(A, Q)
    for i in range(2):
        ref = scipy.linalg.solve_continuous_lyapunov(A[i], -Q)
        np.testing.assert_allclose(X[i], ref, rtol=1e-8)
    np.testing.assert_allclose(np.diag(X[1]), 1.0 / (2.0 * np.array([0.5, 2.0, 3.0])), rtol=1e-12)


def _near_defective_stack() -> np.ndarray:
    """2x2 matrices next to a Jordan block: eigenvector condition numbers 2e7 .. 5e7."""
    d = np.geomspace(1e-7, 4e-8, 12)
    A = np.zeros((len(d), 2, 2))
    A[:, 0, 0], A[:, 0, 1], A[:, 1, 1] = -1.0, 1.0, -1.0 + d
    return A


def test_solve_lyapunov_batch_near_defective_accuracy():
    A = _near_defective_stack()
    Q = np.eye(2)
    X = solve_lyapunov_batch(A, Q)
    for i in range(len(A)):
        ref = scipy.linalg.solve_continuous_lyapunov(A[i], -Q)
        np.testing.assert_allclose(X[i], ref, rtol=1e-6)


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


def test_output_variance_batch_near_defective_accuracy():
    # the modal terms cancel there; the cancellation check must hand these to Lyapunov
    A = _near_defective_stack()
    E = np.ones((len(A), 2, 1))
    C = np.array([[[1.0, 0.3]]]).repeat(len(A), axis=0)
    var = output_variance_batch(A, E, np.eye(1), C)
    for i in range(len(A)):
        X = scipy.linalg.solve_continuous_lyapunov(A[i], -2 * np.pi * E[i] @ E[i].T)
        np.testing.assert_allclose(var[i, 0], C[i, 0] @ X @ C[i, 0], rtol=1e-8)


def test_blocked_kernels_work_in_a_forked_child(monkeypatch):
    # the parent's thread pool has no threads in a forked child: the child must make its own
    import multiprocessing as mp

    monkeypatch.setenv("ROBUSTREL_THREADS", "2")
    A = np.random.default_rng(5).standard_normal((3000, 4, 4))
    ref = map_chunks(lambda a: np.linalg.eigvals(a).real.max(axis=1), A)  # pool made here
    ctx = mp.get_context("fork")
    with ctx.Pool(1) as pool:
        out = pool.apply_async(_child_kernel, (A,)).get(timeout=60)
    np.testing.assert_array_equal(out, ref)


def _child_kernel(A):
    return map_chunks(lambda a: np.linalg.eigvals(a).real.max(axis=1), A)
