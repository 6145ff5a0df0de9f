"""Controllers: a fixed, deterministic map from measured responses to the actuator command.

A controller is realised once as ``xk' = Ak xk + Bk y``, ``u_c = Ck xk + Dk y`` with the feedback
sign already applied, so the closed-loop assembly never builds a python-control object per sample.
The paper's convention is negative feedback, ``u_c = -(k_x(s) x + k_v(s) x')``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from robustrel.arrays.real_numbers import real_array
from robustrel.errors import ModelError
from robustrel.uncertainty.names import check_name

if TYPE_CHECKING:  # python-control is imported where it is used: it loads matplotlib
    import control

__all__ = ["Controller", "ControllerRealization", "LTIController", "StaticGain"]


class ControllerRealization(NamedTuple):
    """Matrices of a controller with the feedback sign applied."""

    A: np.ndarray  # (nk, nk)
    B: np.ndarray  # (nk, ny)
    C: np.ndarray  # (r, nk)
    D: np.ndarray  # (r, ny)


def _check_sign(feedback: str) -> float:
    if feedback not in ("negative", "positive"):
        raise ModelError(f"feedback must be 'negative' or 'positive', got {feedback!r}")
    return -1.0 if feedback == "negative" else 1.0


def _check_sensors(sensors: Sequence[str]) -> tuple[str, ...]:
    if isinstance(sensors, str):  # one name, not its letters
        sensors = (sensors,)
    try:
        sensors = tuple(sensors)
    except TypeError:
        raise ModelError(f"sensors must be a non-empty sequence of response names, e.g. "
                         f"('x', 'v'), got {sensors!r}") from None
    if not sensors or not all(isinstance(s, str) for s in sensors):
        raise ModelError(f"sensors must be a non-empty sequence of response names, got {sensors!r}")
    for s in sensors:
        check_name(s, "sensor (a response name)", identifier=False)
    return sensors


class Controller(ABC):
    """A linear time-invariant controller fed by named responses of the structure."""

    sensors: tuple[str, ...]

    @abstractmethod
    def realization(self) -> ControllerRealization:
        """State-space matrices with the feedback sign applied."""

    @property
    def n_states(self) -> int:
        """Number of controller states."""
        return self.realization().A.shape[0]

    def system(self) -> control.StateSpace:
        """The controller, sign included, as a python-control ``StateSpace``."""
        import control

        r = self.realization()
        return control.ss(r.A, r.B, r.C, r.D)


class StaticGain(Controller):
    """Constant-gain feedback ``u = -K y`` (``feedback="negative"``, the LQR convention).

    Parameters
    ----------
    gain : array_like, shape (r, ny) or (ny,)
        The gain K.
    sensors : sequence of str
        Responses fed back, e.g. ``("x", "v")`` for full state feedback of the SDOF structure.
    feedback : {"negative", "positive"}
    """

    def __init__(self, gain: Any, sensors: Sequence[str], *, feedback: str = "negative") -> None:
        self.sensors = _check_sensors(sensors)
        K = real_array("gain", gain, "finite numbers, one column per sensor, e.g. "
                         "[[31.6, 5.2]] for sensors ('x', 'v')")
        if K.ndim > 2:
            raise ModelError(f"gain has shape {K.shape}; give an (r, ny) or (ny,) array")
        K = np.atleast_2d(K)
        if K.shape[1] != len(self.sensors):
            raise ModelError(
                f"gain has {K.shape[1]} columns but {len(self.sensors)} sensors {self.sensors}"
            )
        if not np.all(np.isfinite(K)):
            raise ModelError(f"gain {K.tolist()} has non-finite entries; give finite numbers")
        self.gain = K
        self.feedback = feedback
        self._sign = _check_sign(feedback)

    def __repr__(self) -> str:
        return (f"StaticGain({self.gain.tolist()}, sensors={self.sensors}, "
                f"feedback={self.feedback!r})")

    def realization(self) -> ControllerRealization:
        r, ny = self.gain.shape
        return ControllerRealization(np.zeros((0, 0)), np.zeros((0, ny)), np.zeros((r, 0)),
                                     self._sign * self.gain)


def _realize_tf(tf: control.TransferFunction) -> control.StateSpace:
    """State-space realisation of a (MIMO) transfer function.

    python-control needs Slycot for a minimal MIMO realisation; without it each input column is
    realised on its own and the columns are stacked (exact, but not minimal).
    """
    import control

    try:
        return control.ss(tf)
    except control.ControlMIMONotImplemented:
        cols = [control.ss(tf[:, j]) for j in range(tf.ninputs)]
        A = np.zeros((0, 0))
        B = np.zeros((0, tf.ninputs))
        C = np.zeros((tf.noutputs, 0))
        D = np.zeros((tf.noutputs, tf.ninputs))
        for j, s in enumerate(cols):
            n0 = A.shape[0]
            A = np.block([[A, np.zeros((n0, s.nstates))], [np.zeros((s.nstates, n0)), s.A]])
            Bj = np.zeros((s.nstates, tf.ninputs))
            Bj[:, j:j + 1] = s.B
            B = np.vstack([B, Bj])
            C = np.hstack([C, s.C])
            D[:, j:j + 1] = s.D
        return control.ss(A, B, C, D)


class LTIController(Controller):
    """Dynamic compensator ``u = -K(s) y`` given as a python-control system.

    Parameters
    ----------
    system : control.StateSpace or control.TransferFunction
        K(s), from the sensors to the actuator command (``r`` outputs, ``ny`` inputs).
    sensors : sequence of str
        Names of the responses that feed the controller, in the order of its inputs.
    feedback : {"negative", "positive"}
    """

    def __init__(self, system: Any, sensors: Sequence[str], *, feedback: str = "negative") -> None:
        import control

        self.sensors = _check_sensors(sensors)
        if isinstance(system, control.TransferFunction):
            ss = _realize_tf(system)
        elif isinstance(system, control.StateSpace):
            ss = system
        else:
            raise ModelError(
                f"system must be a control.StateSpace or control.TransferFunction, got "
                f"{type(system).__name__}"
            )
        if not ss.isctime():
            raise ModelError("the controller must be a continuous-time system (dt = 0)")
        if ss.ninputs != len(self.sensors):
            raise ModelError(
                f"controller has {ss.ninputs} inputs but {len(self.sensors)} sensors {self.sensors}"
            )
        self.feedback = feedback
        sign = _check_sign(feedback)
        A, B, C, D = (real_array(f"the controller's {m} matrix", getattr(ss, m),
                                   "real numbers (a system with complex coefficients is not a "
                                   "physical controller)") for m in "ABCD")
        self._real = ControllerRealization(A, B, sign * C, sign * D)

    @classmethod
    def from_polynomials(
        cls, numerators: Sequence[Sequence[float]], denominator: Sequence[float],
        sensors: Sequence[str], *, feedback: str = "negative",
    ) -> LTIController:
        """Single-output controller ``u = -sum_i n_i(s)/d(s) y_i`` from polynomial coefficients."""
        import control

        what = "a sequence of real coefficients, highest power first, e.g. [1.0, 2.0, 3.0]"
        nums = [[real_array("numerator", n, what).ravel().tolist() for n in numerators]]
        den = real_array("denominator", denominator, what).ravel().tolist()
        dens = [[den for _ in numerators]]
        return cls(control.tf(nums, dens), sensors, feedback=feedback)

    def __repr__(self) -> str:
        return f"LTIController(n_states={self.n_states}, sensors={self.sensors})"

    def realization(self) -> ControllerRealization:
        return self._real
