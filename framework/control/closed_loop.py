"""The closed loop of structure, loop delay and controller, assembled for a batch of parameters.

State ordering: plant states ``z`` (n), Pade states ``q`` (p), controller states ``xk`` (nk).
Signals: ``u_c = Ck xk + Dk y`` (controller command), ``u = Cq q + Dq u_c`` (actuator position
after the delay), ``y = Cy z + Dy u`` (sensors).  When sensors have a feed-through (absolute
accelerations) the algebraic loop through ``Dq Dk Dy`` is solved exactly.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from robustrel.arrays.real_numbers import real_array
from robustrel.control.controllers import Controller
from robustrel.control.delay import Delay
from robustrel.control.spectral_density import spectral_density_values
from robustrel.errors import ModelError
from robustrel.structures.structure import Structure
from robustrel.uncertainty.domains import Domain, physical_mask, positive

__all__ = ["ClosedLoop", "ClosedLoopBatch", "ClosedLoopMatrices"]

#: Names of the control signals of a one-actuator loop besides the structure's responses
#: (with r actuators: ``u1 .. ur`` and ``u_command1 .. u_commandr``).
CONTROL_OUTPUTS = ("u", "u_command")


def control_outputs(r: int) -> dict[str, tuple[str, int]]:
    """The control signals of a loop of ``r`` actuators: name -> (``"U"`` for the actuator
    position after the delay or ``"Uc"`` for the command before it, channel).

    Parameters
    ----------
    r : int
        Actuator channels.
    """
    if r == 1:
        return {"u": ("U", 0), "u_command": ("Uc", 0)}
    out = {f"u{j + 1}": ("U", j) for j in range(r)}
    out.update({f"u_command{j + 1}": ("Uc", j) for j in range(r)})
    return out


@dataclass(frozen=True)
class ClosedLoopMatrices:
    """The closed-loop matrices of one sample, or of a batch, as a user checks a model with them.

    The closed loop is ``z' = A z + E w (+ G v)``, and its responses are ``y = C z``, where
    ``z`` stacks the structure's states, the delay's Pade states and the controller's states (in
    that order), ``w`` is the excitation and ``v`` the sensor noise.  Arrays are read-only.

    Attributes
    ----------
    A : ndarray
        ``A_cl``: (n, n) for one sample, (N, n, n) for a batch.
    E : ndarray
        ``E_cl``: (n, l) or (N, n, l), the excitation's input.
    C : ndarray
        (k, n) or (N, k, n): one row per name of ``outputs``.
    outputs : tuple of str
        The responses of the rows of ``C`` (the structure's and the control signals).
    G : ndarray or None
        (n, n_y) or (N, n, n_y), the sensor noise's input; None for a loop without sensor noise.
    """

    A: np.ndarray
    E: np.ndarray
    C: np.ndarray
    outputs: tuple[str, ...]
    G: np.ndarray | None = None


@dataclass(frozen=True)
class ClosedLoopBatch:
    """Stacked closed-loop matrices for N parameter vectors.

    Attributes
    ----------
    A : (N, n_cl, n_cl) closed-loop state matrices ``A_cl``.
    E : (N, n_cl, l) disturbance input ``E_cl``.
    U : (N, r, n_cl) map from state to actuator position (after the delay).
    Uc : (N, r, n_cl) map from state to controller command (before the delay).
    G : (N, n_cl, n_y) input of the sensor noise (into the controller's states), or None for a
        loop without sensor noise (its spectral density is ``loop.sensor_noise``).
    """

    A: np.ndarray
    E: np.ndarray
    U: np.ndarray
    Uc: np.ndarray
    loop: ClosedLoop
    params: Mapping[str, np.ndarray]
    G: np.ndarray | None = None

    def output_map(self, names: Sequence[str]) -> np.ndarray:
        """Rows ``C_cl`` (N, len(names), n_cl) giving the named responses from the state."""
        rows = []
        signals = control_outputs(self.U.shape[1])
        plant_names = [n for n in names if n not in signals]
        if plant_names:
            Co, Do = self.loop.structure.outputs(self.params, plant_names)
            n = self.loop.structure.n_states
            full = np.zeros((Co.shape[0], len(plant_names), self.A.shape[1]))
            full[:, :, :n] = Co
            full = full + Do @ self.U
            if len(plant_names) == len(names):  # responses of the structure only: in order
                return full
            plant_rows = dict(zip(plant_names, np.swapaxes(full, 0, 1), strict=True))
        for nm in names:
            if nm in signals:
                which, j = signals[nm]
                rows.append(getattr(self, which)[:, j])
            else:
                rows.append(plant_rows[nm])
        return np.stack(rows, axis=1)


def _sensor_noise(value: Any, sensors: Sequence[str], D: np.ndarray) -> np.ndarray | None:
    """The sensor noise's spectral density as an (n_y, n_y) matrix (None for none), checked."""
    if value is None:
        return None

    ny = len(sensors)
    hint = (f"give a spectral density: a number >= 0 for every sensor, one per sensor "
            f"{tuple(sensors)} or a symmetric positive semi-definite ({ny}, {ny}) matrix")
    arr = real_array("sensor_noise", value, hint)
    if arr.ndim == 0:
        arr = float(arr) * np.eye(ny)
    elif arr.shape == (ny,):
        arr = np.diag(arr)
    if arr.shape != (ny, ny):
        raise ModelError(f"sensor_noise {value!r} has shape {arr.shape}; {hint}")
    arr = spectral_density_values(arr, "sensor_noise", hint)
    if arr.any() and np.any(D):
        raise ModelError("sensor noise through a controller with a direct feedthrough (D != 0, "
                         "a static gain) puts white noise into the command, whose RMS is "
                         "infinite; give a strictly proper controller (an observer-based LQG) "
                         "or no sensor_noise")
    return arr


def _read_only(stack: np.ndarray | None, single: bool) -> np.ndarray | None:
    """A read-only copy of a stack of matrices (of its one matrix for one sample)."""
    if stack is None:
        return None
    out = np.array(stack[0] if single else stack)
    out.flags.writeable = False
    return out


def _check_parts(structure: object, controller: object, delay: object) -> None:
    """A :class:`ModelError` for a part of the wrong type, naming it and what to give."""
    if not isinstance(structure, Structure):
        raise ModelError(f"structure must be a Structure (e.g. ShearBuilding(1)), got "
                         f"{structure!r} ({type(structure).__name__})")
    if not isinstance(controller, Controller):
        raise ModelError(f"controller must be a Controller (e.g. StaticGain(K, ('x', 'v')) or "
                         f"LTIController(system, sensors)), got {controller!r} "
                         f"({type(controller).__name__})")
    if delay is not None and not isinstance(delay, Delay):
        hint = ("the delay's value belongs in the ParameterSpace: give Delay('tau') and "
                "'tau': deterministic(value) or a distribution" if isinstance(delay, int | float)
                else "give Delay('tau') (its parameter named in the ParameterSpace)")
        raise ModelError(f"delay must be a Delay or None, got {delay!r} "
                         f"({type(delay).__name__}); {hint}")


class ClosedLoop:
    """A structure under feedback control through a (random) loop delay.

    Parameters
    ----------
    structure : Structure
    controller : Controller
        Its sensors must be responses of the structure.
    delay : Delay, optional
        Pade model of the loop delay between controller and actuators (one Pade block per
        actuator channel); None for no delay.
    sensor_noise : float, (n_y,) or (n_y, n_y) array, optional
        Two-sided spectral density of white noise added to the sensors' signals (the same
        convention as the excitation's: it enters the covariance as ``2 pi G S_v G^T``); a
        number is the same for every sensor.  The noise drives the controller's states, so the
        RMS responses count it; the controller must be strictly proper.  None (default): none.

    Notes
    -----
    Any number of actuators and sensors: the controller maps the sensors' responses to one
    command per actuator of the structure.  The control signals are ``u`` and ``u_command``
    with one actuator, ``u1 .. ur`` and ``u_command1 .. u_commandr`` with r.
    """

    def __init__(self, structure: Structure, controller: Controller,
                 delay: Delay | None = None, *, sensor_noise: Any = None) -> None:
        _check_parts(structure, controller, delay)
        structure.check_outputs(controller.sensors)
        real = controller.realization()
        self._sensor_noise = _sensor_noise(sensor_noise, controller.sensors, real.D)
        if real.D.shape[0] != structure.n_inputs:
            raise ModelError(
                f"controller has {real.D.shape[0]} outputs but the structure has "
                f"{structure.n_inputs} actuator inputs"
            )
        r = structure.n_inputs
        if delay is not None:
            delay.channel_names(r)  # one delay or one per channel
        self._structure, self._controller, self._delay = structure, controller, delay
        self._real = real
        # the delay's feedthrough is the same for every delay: Dq Dk and Dq Ck once
        Dq = delay.feedthrough(r) if delay is not None else np.eye(r)
        self._delayed_gains = (Dq @ real.D, Dq @ real.C)
        # fixed with the parts (read on every evaluation)
        extra = delay.parameters if delay is not None else ()
        self._parameter_names = tuple(dict.fromkeys((*structure.parameter_names, *extra)))
        self._n_states = (structure.n_states + (r * delay.order if delay is not None else 0)
                          + real.A.shape[0])

    def __repr__(self) -> str:
        noise = "" if self._sensor_noise is None else ", sensor_noise=..."
        return f"ClosedLoop({self.structure!r}, {self.controller!r}, {self.delay!r}{noise})"

    @property
    def sensor_noise(self) -> np.ndarray | None:
        """Spectral density (n_y, n_y) of the noise on the sensors, or None (fixed)."""
        return self._sensor_noise

    @property
    def structure(self) -> Structure:
        """The structure (fixed: build another ClosedLoop for another one)."""
        return self._structure

    @property
    def controller(self) -> Controller:
        """The controller, realised once when the loop is built (fixed)."""
        return self._controller

    @property
    def delay(self) -> Delay | None:
        """The Pade model of the loop delay, or None (fixed)."""
        return self._delay

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Every parameter the loop reads."""
        return self._parameter_names

    @property
    def n_states(self) -> int:
        """Closed-loop state dimension."""
        return self._n_states

    @property
    def output_names(self) -> tuple[str, ...]:
        """Responses whose RMS can be asked for."""
        return (*self.structure.output_names, *control_outputs(self.structure.n_inputs))

    def check_outputs(self, names: Sequence[str]) -> None:
        """Raise a :class:`ModelError` naming any unknown response.

        Parameters
        ----------
        names : sequence of str
            Response names.
        """
        bad = [n for n in names if n not in self.output_names]
        if bad:
            raise ModelError(
                f"unknown response {bad}; the closed loop has {list(self.output_names)}")

    @property
    def domains(self) -> dict[str, Domain]:
        """The structure's physical domains and, with a delay, ``delay > 0`` (the Pade block
        of a zero delay does not exist: a loop without delay has ``delay=None``)."""
        out = dict(self.structure.domains)
        if self.delay is not None:
            out.update({name: positive("delay") for name in self.delay.parameters})
        return out

    def physical(self, p: Mapping[str, np.ndarray]) -> tuple[np.ndarray, list[str]]:
        """Mask of physically meaningful samples and the reasons (see :attr:`domains`).

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        """
        ok, why = self.structure.physical(p)
        if self.delay is not None:
            ok_d, why_d = physical_mask({n: positive("delay") for n in self.delay.parameters}, p)
            ok, why = ok & ok_d, [*why, *why_d]
        return ok, why

    def matrices(self, parameters: Mapping[str, Any],
                 outputs: Sequence[str] | None = None) -> ClosedLoopMatrices:
        """The closed-loop matrices ``A_cl``, ``E_cl`` and the output rows of one sample or a
        batch of samples of the parameters.

        Parameters
        ----------
        parameters : mapping name -> float or (N,) array_like
            A value of every parameter the loop reads (:attr:`parameter_names`; other names are
            ignored): numbers give one sample's matrices, arrays of one length N a batch's.
        outputs : sequence of str, optional
            The responses whose rows ``C`` holds (:attr:`output_names`, all by default).

        Returns
        -------
        ClosedLoopMatrices

        Raises
        ------
        ModelError
            If a parameter is missing, not a finite real number, of another length than the
            others, or outside its physical domain (a mass <= 0, say), or a response is unknown.
        """
        names = self.output_names if outputs is None else tuple(outputs)
        self.check_outputs(names)
        batch, single = self._checked_batch(parameters)
        cl = self.assemble(batch)
        parts = {"A": cl.A, "E": cl.E, "C": cl.output_map(names), "G": cl.G}
        return ClosedLoopMatrices(outputs=names, **{k: _read_only(v, single)
                                                    for k, v in parts.items()})

    def _checked_batch(self, parameters: Mapping[str, Any]) -> tuple[dict[str, np.ndarray], bool]:
        """The parameters as a batch of (N,) float arrays, and whether they were one sample."""
        if not isinstance(parameters, Mapping):
            raise ModelError(f"parameters must be a mapping name -> value of "
                             f"{list(self.parameter_names)}, got {type(parameters).__name__}")
        missing = [n for n in self.parameter_names if n not in parameters]
        if missing:
            raise ModelError(f"parameters lacks {missing}: give a value of every parameter the "
                             f"loop reads, {list(self.parameter_names)}")
        values = {n: real_array(n, parameters[n], "a real number or a 1-d array of them")
                  for n in self.parameter_names}
        bad = [n for n, v in values.items() if v.ndim > 1 or not np.all(np.isfinite(v))]
        if bad:
            raise ModelError(f"parameters {bad} must be finite real numbers or 1-d arrays of "
                             "them")
        single = all(v.ndim == 0 for v in values.values())
        sizes = {v.size for v in values.values() if v.ndim == 1}
        if len(sizes) > 1:
            raise ModelError(f"parameters are arrays of lengths {sorted(sizes)}: give one length "
                             "N (a batch of N samples) or numbers (one sample)")
        n = 1 if single else sizes.pop()
        batch = {k: np.broadcast_to(v, (n,)).astype(float) for k, v in values.items()}
        ok, why = self.physical(batch)
        if not ok.all():
            raise ModelError(f"{int((~ok).sum())} of {n} samples are outside the physical "
                             f"domain ({'; '.join(why)}): the closed loop has no matrices there")
        return batch, single

    def assemble(self, p: Mapping[str, np.ndarray]) -> ClosedLoopBatch:
        """Closed-loop matrices for a batch of parameters (name -> (N,) arrays).

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        """
        plant = self.structure.matrices(p)
        Cy, Dy = self.structure.outputs(p, self.controller.sensors)
        N, n, _ = plant.A.shape
        r = plant.B.shape[2]
        Ak, Bk, Ck, Dk = self._real
        nk = Ak.shape[0]
        if self.delay is not None:
            d = self.delay.realize(p, r)
            Aq, Bq, Cq = d.A, d.B, d.C  # (its feedthrough is in _delayed_gains)
        else:
            Aq, Bq, Cq = np.zeros((N, 0, 0)), np.zeros((N, 0, r)), np.zeros((r, 0))
        nq = Aq.shape[1]
        ncl = n + nq + nk
        sz, sq, sk = slice(0, n), slice(n, n + nq), slice(n + nq, ncl)
        # u = L^{-1} (Dq Dk Cy z + Cq q + Dq Ck xk),  L = I - Dq Dk Dy
        DqDk, DqCk = self._delayed_gains
        rhs = np.zeros((N, r, ncl))
        rhs[:, :, sz] = DqDk @ Cy
        rhs[:, :, sq] = Cq
        rhs[:, :, sk] = DqCk
        # no feedthrough from the actuator to the sensors (displacement, velocity): L = I
        U = np.linalg.solve(np.eye(r) - DqDk @ Dy, rhs) if Dy.any() else rhs
        Y = Dy @ U
        Y[:, :, sz] += Cy
        Uc = Dk @ Y
        Uc[:, :, sk] += Ck
        A = np.zeros((N, ncl, ncl))
        A[:, sz, sz] = plant.A
        A[:, sz, :] += plant.B @ U
        A[:, sq, sq] = Aq
        A[:, sq, :] += Bq @ Uc
        A[:, sk, sk] = Ak
        A[:, sk, :] += Bk @ Y
        E = np.zeros((N, ncl, plant.E.shape[2]))
        E[:, sz, :] = plant.E
        G = None
        if self._sensor_noise is not None:  # y + v into the controller (D_k = 0: no further)
            G = np.zeros((N, ncl, Bk.shape[1]))
            G[:, sk, :] = Bk
        return ClosedLoopBatch(A=A, E=E, U=U, Uc=Uc, loop=self, params=p, G=G)
