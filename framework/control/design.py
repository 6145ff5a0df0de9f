"""Controller design helpers: LQR, delay-aware Kalman-filter (LQG) compensator, phase correction.

These build the three controller families of Spencer et al. (1994) from a nominal parameter point
(usually the means), on top of ``control.lqr`` and ``control.lqe`` (python-control).  The designed
controller is deterministic; the reliability analysis then treats the structure (and delay) as
random around that point.

Conventions (the package's): the plant state is ``z = [x, x']`` (displacements, then velocities),
``u`` is the actuator position, ``u_c`` the controller command before the loop delay, and every
controller here is negative feedback, ``u_c = -K(s) y``.

How the paper's numbers are reproduced (SDOF, Table 1 means; checked in ``tests/test_design.py``)
-------------------------------------------------------------------------------------------------
LQR (Table 2, first row)
    ``A = [[0, 1], [-k/m, -c/m]]``, ``B = [0, -4 k_c cos(alpha)/m]`` (the sign of
    :class:`~robustrel.ShearBuilding`), ``Q = diag(k, 0)``, ``R = gamma k_c`` with ``gamma = 1``
    give ``k_x = -1.096879, k_v = -0.071685`` (the paper prints -1.0969 and -0.07169; relative
    differences 2e-5 and 7e-5, i.e. rounding).  No sign flip or rescaling is needed.

Kalman-filter compensator (Table 2, third row; gamma = 0.207, tau = 20 ms, sensors x, x')
    The reading that reproduces the paper:

    * design model = nominal plant in series with the *same* third-order Pade realisation that
      :class:`~robustrel.Delay` uses (``control.pade`` at the nominal delay), the controller output
      being the command ``u_c`` before the delay;
    * LQR on the augmented state ``[z, q]`` with ``Q = blockdiag(K_s, 0)`` (no weight on the Pade
      states ``q``) and ``R = gamma k_c`` on the command ``u_c``;
    * Kalman filter with the ground acceleration as the only process noise (through ``E``, none
      into the Pade states) and independent, equal-intensity white noise on every sensor channel;
    * compensator ``K(s) = K (sI - A_a + B_a K + L (C_a - D_a K))^{-1} L`` (5 states: 2 plant + 3
      Pade), zero feed-through.

    The structure of the paper's compensator confirms every item: the closed loop of its printed
    transfer functions has the LQR poles ``-25.844 +- 33.810j``, the Pade poles twice (regulator
    and estimator) and two real estimator poles ``-598.44`` and ``-1.2782``.  What does *not*
    carry over from the 3-story example is the ratio 25: the two estimator poles require a
    process-to-measurement noise intensity ratio of ``W/V = 3.59e5`` (fast pole -598.444 and slow
    pole -1.27814 against the paper's -1.27821).  Neither ``W/V = 25`` (estimator poles
    ``-2.5 +- 21.7j``; sigma_x = 0.0393, sigma_u = 0.0089, far from Table 3) nor ``2 pi S / V = 25``
    is anywhere near; no unit convention explaining 3.59e5 was found, so it is recorded here as
    the empirical reading :data:`TABLE2_NOISE_RATIO` (the paper defers the SDOF design to its
    refs. [15, 16] and states the ratio 25 only for the building).

    Achieved with ``gamma = 0.207`` (as printed) and ``noise_ratio = 3.59e5``: every normalised
    coefficient (monic denominator) within 1.7e-3 relative of Table 2 except the leading
    coefficient of the k_x numerator (-1.4660), 0.9 % off; Table 3 nominal RMS sigma_x = 0.013260,
    sigma_xdot = 0.46556, sigma_u = 0.042501 against 1.327e-2, 0.4656, 4.248e-2 (within 0.08 %).
    The printed gamma is rounded: the paper chose gamma to match the RMS control of the
    phase-corrected controller (0.042479), which happens at ``gamma = 0.20745``; with it (and
    ``noise_ratio = 3.591e5``) every coefficient agrees within 1.2e-4 -- the rounding level of the
    five printed digits -- except again the k_x leading coefficient, 0.74 % off (the design gives
    -1.4769; the printed -1.4660 is presumably a misprint, since it is the only inconsistent
    entry), and the RMS values are 0.013265, 0.46558, 0.042476.

Phase-corrected LQR (Table 2, second row; refs. [4, 11, 18] of the paper)
    The LQR gain vector is rotated by the phase lag ``theta = omega tau`` of the delay at one
    frequency omega, ``k_x' = k_x cos(theta) - omega k_v sin(theta)``,
    ``k_v' = k_v cos(theta) + k_x sin(theta) / omega`` (so that the delayed corrected law equals the
    LQR law for harmonic motion at omega).  The paper's pair (-0.28656, -0.08576) is a pure
    rotation of (-1.0969, -0.07169): it preserves ``|k_x + j omega k_v|`` only for
    ``omega = 22.4935 rad/s``, and the fitted angle is then ``omega * 0.019996 s``, i.e. exactly
    ``omega tau`` with tau = 20 ms.  That omega is ``2 pi * 3.580 Hz``
    (:data:`PAPER_PHASE_FREQUENCY`), *not* the structure's natural frequency
    ``sqrt(k/m) = 21.80 rad/s`` (3.47 Hz, which gives -0.33406, -0.08623) nor a closed-loop
    frequency (LQR 30.45 rad/s); where 3.58 Hz comes from is not stated in the paper.  With it,
    ``phase_corrected`` gives ``k_x = -0.286522, k_v = -0.0857624`` from the printed LQR gains
    (relative differences 1.3e-4 and 3e-5).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import control
import numpy as np

from robustrel.control.controllers import LTIController, StaticGain
from robustrel.control.delay import Delay
from robustrel.errors import ModelError
from robustrel.structures.linear_structure import LinearStructure
from robustrel.structures.structure import Structure

__all__ = [
    "PAPER_PHASE_FREQUENCY",
    "TABLE2_NOISE_RATIO",
    "lqg",
    "lqr",
    "natural_frequencies",
    "phase_corrected",
    "state_sensors",
    "stiffness_matrix",
]

#: Frequency (rad/s) at which the paper's phase-corrected gains rotate the LQR gains: 3.58 Hz.
PAPER_PHASE_FREQUENCY = 2.0 * np.pi * 3.58
#: Process-to-measurement noise intensity ratio that reproduces the SDOF Kalman controller of
#: Table 2 (the ratio 25 is the one the paper states for the three-story building).
TABLE2_NOISE_RATIO = 3.59e5


def _nominal_batch(structure: Structure, nominal: Mapping[str, Any]) -> dict[str, np.ndarray]:
    if not isinstance(nominal, Mapping):
        raise ModelError(f"nominal must be a mapping parameter name -> value, got "
                         f"{type(nominal).__name__}")
    missing = [n for n in structure.parameter_names if n not in nominal]
    if missing:
        raise ModelError(f"nominal is missing parameters {missing} of {structure!r}")
    p: dict[str, np.ndarray] = {}
    for name, value in nominal.items():
        arr = np.atleast_1d(np.asarray(value, dtype=float))
        if arr.shape != (1,) or not np.isfinite(arr[0]):
            raise ModelError(f"nominal[{name!r}] must be one finite number, got {value!r}")
        p[name] = arr
    ok, why = structure.physical({n: p[n] for n in structure.parameter_names})
    if not ok.all():
        raise ModelError(f"nominal parameters are not physical: {'; '.join(why)}")
    return p


def _positive(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a positive number, got {value!r}") from None
    if not (np.isfinite(v) and v > 0):
        raise ModelError(f"{name} must be a positive finite number, got {value!r}")
    return v


def _n_dof(structure: Structure) -> int:
    if structure.n_states % 2:
        raise ModelError(f"{structure!r} has an odd number of states; the design helpers need "
                         "the state [displacements, velocities]")
    return structure.n_states // 2


def state_sensors(structure: Structure) -> tuple[str, ...]:
    """Response names that measure the full state ``[x, x']`` of the structure, in state order.

    ``("x", "v")`` for a single story, ``("x1", .., "xn", "v1", .., "vn")`` otherwise.

    Parameters
    ----------
    structure : Structure
        The structure.
    """
    n = _n_dof(structure)
    names = ("x", "v") if n == 1 else (*(f"x{i + 1}" for i in range(n)),
                                        *(f"v{i + 1}" for i in range(n)))
    bad = [nm for nm in names if nm not in structure.output_names]
    if bad:
        raise ModelError(f"{structure!r} has no state responses {bad}; give the sensors yourself")
    return names


def stiffness_matrix(structure: Structure, nominal: Mapping[str, Any]) -> np.ndarray:
    """The stiffness matrix ``K_s`` (n x n) of a :class:`~robustrel.LinearStructure` (a
    :class:`~robustrel.ShearBuilding` among them) at ``nominal``, its devices' springs included.

    Parameters
    ----------
    structure : LinearStructure
        The structure.
    nominal : mapping name -> float
        The parameter values.
    """
    if not isinstance(structure, LinearStructure):
        raise ModelError(f"stiffness_matrix needs a LinearStructure, got {structure!r}; give "
                         "state_weight explicitly for other structures")
    p = _nominal_batch(structure, nominal)
    K = structure.second_order(p)[2][0]
    return 0.5 * (K + K.T)


def natural_frequencies(structure: Structure, nominal: Mapping[str, Any]) -> np.ndarray:
    """Undamped natural frequencies (rad/s, ascending) of the uncontrolled structure at ``nominal``.

    The square roots of the eigenvalues of ``-A_xv`` (= ``M^{-1} K``), with the state ``[x, x']``.

    Parameters
    ----------
    structure : Structure
        The structure.
    nominal : mapping name -> float
        The parameter values.
    """
    p = _nominal_batch(structure, nominal)
    n = _n_dof(structure)
    A = structure.matrices(p).A[0]
    lam = np.linalg.eigvals(-A[n:, :n])
    return np.sort(np.sqrt(np.abs(lam.real)))


def _weights(structure: Structure, nominal: Mapping[str, Any], state_weight: Any,
             gamma: Any, control_weight: Any) -> tuple[np.ndarray, np.ndarray]:
    """Q on the plant state (2n x 2n) and R (r x r) = gamma * control_weight."""
    n2 = structure.n_states
    if state_weight is None:
        Ks = stiffness_matrix(structure, nominal)
        Q = np.zeros((n2, n2))
        Q[: n2 // 2, : n2 // 2] = Ks
    else:
        Q = np.asarray(state_weight, dtype=float)
        if Q.shape != (n2, n2) or not np.all(np.isfinite(Q)):
            raise ModelError(f"state_weight must be a finite ({n2}, {n2}) matrix, got shape "
                             f"{np.shape(state_weight)}")
        if not np.allclose(Q, Q.T, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(Q).max())):
            raise ModelError("state_weight must be symmetric")
        Q = 0.5 * (Q + Q.T)
        if np.linalg.eigvalsh(Q).min() < -1e-10 * max(1.0, np.abs(Q).max()):
            raise ModelError("state_weight must be positive semi-definite")
    g = _positive("gamma", gamma)
    r = structure.n_inputs
    if control_weight is None:
        if "k_c" not in nominal:
            raise ModelError("the default control weight is k_c; give control_weight or put "
                             "'k_c' in nominal")
        R0 = _positive("nominal['k_c']", nominal["k_c"]) * np.eye(r)
    else:
        R0 = np.atleast_2d(np.asarray(control_weight, dtype=float))
        if R0.shape == (1, 1) and r > 1:
            R0 = R0[0, 0] * np.eye(r)
        if R0.shape != (r, r) or not np.all(np.isfinite(R0)):
            raise ModelError(f"control_weight must be a positive number or a ({r}, {r}) matrix, "
                             f"got {control_weight!r}")
        R0 = 0.5 * (R0 + R0.T)
        if np.linalg.eigvalsh(R0).min() <= 0:
            raise ModelError("control_weight must be positive definite")
    return Q, g * R0


def lqr(structure: Structure, nominal: Mapping[str, Any], *, gamma: float = 1.0,
        state_weight: Any = None, control_weight: Any = None) -> StaticGain:
    """Linear quadratic regulator on the delay-free nominal plant, as full state feedback.

    Minimises ``J = int (z^T Q z + u^T R u) dt`` for ``z' = A z + B u`` at ``nominal``; by default
    ``Q = blockdiag(K_s, 0)`` on (displacements, velocities) and ``R = gamma k_c``, the paper's
    ``J = int (x^T K_s x + gamma k_c u^2) dt``.  With the SDOF means of Table 1 and gamma = 1 this
    gives the paper's k_x = -1.0969, k_v = -0.07169.

    Parameters
    ----------
    structure : Structure
        The plant; the default weights need a :class:`~robustrel.LinearStructure`.
    nominal : mapping str -> float
        Parameter values of the design point (e.g. the means).
    gamma : float
        Control design parameter (> 0) multiplying the control weight.
    state_weight : array_like, shape (2n, 2n), optional
        State weight Q replacing ``blockdiag(K_s, 0)`` (a problem file's ``state_weight``).
    control_weight : float or array_like (r, r), optional
        Base control weight ``R0`` (default ``k_c``); ``R = gamma R0``.

    Returns
    -------
    StaticGain
        ``u = -K y`` on the state sensors (``("x", "v")`` for one story, else
        ``("x1", .., "xn", "v1", .., "vn")``).

    Raises
    ------
    ModelError
        For missing or non-physical nominal values, bad weights or ``gamma <= 0``.
    """
    p = _nominal_batch(structure, nominal)
    sensors = state_sensors(structure)
    Q, R = _weights(structure, nominal, state_weight, gamma, control_weight)
    plant = structure.matrices(p)
    try:
        K, _, _ = control.lqr(plant.A[0], plant.B[0], Q, R)
    except Exception as exc:  # python-control / slycot raise several types
        raise ModelError(f"LQR design failed for {structure!r} at nominal: {exc}") from exc
    return StaticGain(np.asarray(K, dtype=float), sensors)


def _augmented(structure: Structure, p: Mapping[str, np.ndarray], sensors: Sequence[str],
               delay: Delay | None) -> tuple[np.ndarray, ...]:
    """Plant in series with the Pade block: ``(A_a, B_a, E_a, C_a, D_a, n_q)``.

    ``z_a = [z, q]``, ``u = Cq q + Dq u_c``, ``y = C_y z + D_y u = C_a z_a + D_a u_c``.
    """
    plant = structure.matrices(p)
    A, B, E = plant.A[0], plant.B[0], plant.E[0]
    Cy, Dy = structure.outputs(p, sensors)
    Cy, Dy = Cy[0], Dy[0]
    n = B.shape[0]
    if delay is None:
        return A, B, E, Cy, Dy, 0
    names = delay.channel_names(B.shape[1])
    missing = [nm for nm in names if nm not in p]
    if missing:
        raise ModelError(f"nominal needs the delay parameter {missing[0]!r}")
    d = delay.system([float(p[nm][0]) for nm in names], B.shape[1])
    Aq, Bq, Cq, Dq = (np.asarray(M, dtype=float) for M in (d.A, d.B, d.C, d.D))
    nq = Aq.shape[0]
    Aa = np.block([[A, B @ Cq], [np.zeros((nq, n)), Aq]])
    Ba = np.vstack([B @ Dq, Bq])
    Ea = np.vstack([E, np.zeros((nq, E.shape[1]))])
    Ca = np.hstack([Cy, Dy @ Cq])
    Da = Dy @ Dq
    return Aa, Ba, Ea, Ca, Da, nq


def _checked_sensors(structure: Structure, sensors: Sequence[str]) -> tuple[str, ...]:
    """``sensors`` as a tuple of distinct responses of ``structure`` (a ModelError if not)."""
    if isinstance(sensors, str):
        raise ModelError(f"sensors must be a sequence of response names, got the string "
                         f"{sensors!r}; write ({sensors!r},)")
    sensors = tuple(sensors)
    if not sensors:
        raise ModelError("sensors must name at least one response")
    structure.check_outputs(sensors)
    if len(set(sensors)) != len(sensors):
        raise ModelError(f"sensors {sensors} repeat a response")
    return sensors


def lqg(structure: Structure, nominal: Mapping[str, Any], sensors: Sequence[str], *,
        gamma: float, delay: Delay | None = None, noise_ratio: float = 25.0,
        state_weight: Any = None, control_weight: Any = None) -> LTIController:
    """The paper's Kalman-filter (LQG) compensator, designed with the loop delay in the model.

    The design model is the nominal plant in series with the Pade model of the delay (evaluated at
    ``nominal[delay.parameter]``): ``z_a = [z, q]``, the controller output being the command
    ``u_c`` before the delay and ``u = Cq q + Dq u_c`` the actuator position.  The regulator
    minimises ``int (z^T Q z + gamma k_c u_c^2) dt`` with ``Q = blockdiag(K_s, 0)`` (Pade states
    unweighted); the Kalman filter takes the ground acceleration (through ``E``, intensity 1) as
    the process noise and independent white noise of intensity ``1 / noise_ratio`` on every
    sensor channel, with the measurement equation ``y = C_a z_a + D_a u_c`` (absolute
    accelerations have the feed-through ``D_a = D_y Dq``).  The compensator is

    ``x_k' = (A_a - B_a K - L (C_a - D_a K)) x_k + L y``,  ``u_c = -K x_k``,

    returned as ``u_c = -K(s) y`` (``feedback="negative"``).  See the module docstring for the
    reading that reproduces Table 2 (``noise_ratio = TABLE2_NOISE_RATIO`` for the SDOF example).

    Parameters
    ----------
    structure : Structure
        The plant.
    nominal : mapping str -> float
        Design point; must contain the delay parameter when ``delay`` is given.
    sensors : sequence of str
        Measured responses of the structure, e.g. ``("x", "v")`` or ``("a1", "a2", "a3")``; the
        order of the controller's inputs.
    gamma : float
        Control design parameter (> 0); ``R = gamma k_c``.
    delay : Delay, optional
        Loop delay included in the design model (its Pade realisation); None for none.
    noise_ratio : float
        Process-noise to measurement-noise intensity ratio (> 0), the same for every sensor.
    state_weight : array_like (2n, 2n), optional
        Q on the plant state, replacing ``blockdiag(K_s, 0)``; the Pade states stay unweighted.
    control_weight : float or array_like (r, r), optional
        Base control weight (default ``k_c``); ``R = gamma * control_weight``.

    Returns
    -------
    LTIController
        With ``n_states = structure.n_states + delay.order`` and inputs in the order of ``sensors``.

    Raises
    ------
    ModelError
        For an unknown sensor, ``gamma <= 0``, ``noise_ratio <= 0``, a missing or non-positive
        nominal delay, or a failed Riccati solution (e.g. an undetectable sensor set).
    """
    sensors = _checked_sensors(structure, sensors)
    if delay is not None and not isinstance(delay, Delay):
        raise ModelError(f"delay must be a robustrel Delay or None, got {delay!r}")
    ratio = _positive("noise_ratio", noise_ratio)
    p = _nominal_batch(structure, nominal)
    if delay is not None:
        for name in delay.channel_names(structure.n_inputs):
            if name not in nominal:
                raise ModelError(f"nominal needs the delay parameter {name!r}")
            _positive(f"nominal[{name!r}] (delay, s)", nominal[name])
    Q0, R = _weights(structure, nominal, state_weight, gamma, control_weight)
    Aa, Ba, Ea, Ca, Da, nq = _augmented(structure, p, sensors, delay)
    n = structure.n_states
    Q = np.zeros((n + nq, n + nq))
    Q[:n, :n] = Q0
    W = np.eye(Ea.shape[1])
    V = np.eye(len(sensors)) / ratio
    try:
        K, _, _ = control.lqr(Aa, Ba, Q, R)
    except Exception as exc:
        raise ModelError(f"LQR part of the LQG design failed: {exc}") from exc
    try:
        L, _, _ = control.lqe(Aa, Ea, Ca, W, V)
    except Exception as exc:
        raise ModelError(f"Kalman filter design failed for sensors {sensors}: {exc}") from exc
    K, L = np.asarray(K, dtype=float), np.asarray(L, dtype=float)
    Ak = Aa - Ba @ K - L @ (Ca - Da @ K)
    system = control.ss(Ak, L, K, np.zeros((K.shape[0], len(sensors))))
    return LTIController(system, sensors, feedback="negative")


def phase_corrected(gains: StaticGain | Sequence[float], *, tau: float, frequency: float,
                    sensors: Sequence[str] | None = None) -> StaticGain:
    """LQR gains rotated to compensate the phase lag of a loop delay at one frequency.

    For harmonic motion at ``omega`` the delay turns ``x(t)`` into
    ``x(t - tau) = cos(omega tau) x - sin(omega tau) / omega x'``; the corrected gains undo that
    rotation, ``k_x' = k_x cos(theta) - omega k_v sin(theta)``,
    ``k_v' = k_v cos(theta) + k_x sin(theta) / omega`` with ``theta = omega tau``, so that the
    delayed corrected law equals the original law at omega (exactly, for every pair of
    displacement and velocity gains).  The paper's phase-corrected controller is this rotation of
    its LQR gains at ``omega = PAPER_PHASE_FREQUENCY`` (3.58 Hz) and tau = 20 ms.

    Parameters
    ----------
    gains : StaticGain or (k_x, k_v)
        State-feedback gains ``u = -(k_x x + k_v x')``; a StaticGain's sensors must pair each
        displacement ``x<i>`` with its velocity ``v<i>``.
    tau : float
        Delay to compensate (s, > 0).
    frequency : float
        omega (rad/s, > 0), e.g. :data:`PAPER_PHASE_FREQUENCY` or a natural frequency from
        :func:`natural_frequencies`.
    sensors : sequence of str, optional
        Sensor names when ``gains`` is a plain pair (default ``("x", "v")``).

    Returns
    -------
    StaticGain
        The corrected gains on the same sensors (negative feedback).
    """
    tau = _positive("tau", tau)
    w = _positive("frequency", frequency)
    if isinstance(gains, StaticGain):
        if gains.feedback != "negative":
            raise ModelError("phase_corrected expects negative-feedback gains")
        if sensors is not None and tuple(sensors) != gains.sensors:
            raise ModelError(f"sensors {tuple(sensors)} differ from the gain's {gains.sensors}")
        K = gains.gain.copy()
        names = gains.sensors
    else:
        K = np.atleast_2d(np.asarray(gains, dtype=float))
        names = tuple(sensors) if sensors is not None else ("x", "v")
        if K.shape[1] != len(names):
            raise ModelError(f"gains has {K.shape[1]} entries but sensors are {names}")
        if not np.all(np.isfinite(K)):
            raise ModelError(f"gains must be finite, got {gains!r}")
    index = {nm: j for j, nm in enumerate(names)}
    pairs = []
    for nm, j in index.items():
        if not nm.startswith("x"):
            continue
        partner = "v" + nm[1:]
        if partner not in index:
            raise ModelError(f"sensor {nm!r} has no velocity partner {partner!r} in {names}")
        pairs.append((j, index[partner]))
    if 2 * len(pairs) != len(names):
        raise ModelError(f"phase_corrected needs displacement/velocity sensor pairs, got {names}")
    c, s = np.cos(w * tau), np.sin(w * tau)
    out = K.copy()
    for jx, jv in pairs:
        out[:, jx] = K[:, jx] * c - w * K[:, jv] * s
        out[:, jv] = K[:, jv] * c + K[:, jx] * s / w
    return StaticGain(out, names)
