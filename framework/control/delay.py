"""The loop delay ``exp(-tau s)`` as a Pade approximation whose entries are closed-form in tau.

The Pade approximant of a delay tau is the tau = 1 approximant with time scaled by tau:
``H_tau(s) = H_1(tau s)``.  With ``(A1, B1, C1, D1)`` a realisation of ``H_1`` (built once with
``control.pade`` and ``control.tf2ss``), ``(A1 / tau, B1 / tau, C1, D1)`` realises ``H_tau``, so a
batch of random delays costs two divisions and no python-control object per sample.  With
several actuator channels each has its own Pade block, the delay shared by all of them or one
delay parameter per channel.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from robustrel.errors import ModelError
from robustrel.uncertainty.names import check_distinct, name_problem

if TYPE_CHECKING:  # python-control is imported where it is used: it loads matplotlib
    import control

__all__ = ["MAX_PADE_ORDER", "Delay", "DelayBatch"]


class DelayBatch(NamedTuple):
    """Stacked realisation of the Pade blocks of r channels for N delays."""

    A: np.ndarray  # (N, r p, r p)
    B: np.ndarray  # (N, r p, r)
    C: np.ndarray  # (r, r p)
    D: np.ndarray  # (r, r)


#: The highest Pade order: the highest whose realisation (``control.pade`` then
#: ``control.tf2ss``) keeps every pole in the left half plane with an eigenvalue condition number
#: below 1e6 (poles to 1e-10, relative) for delays from 1e-4 s to 10 s; order 13 passes 5e6, by
#: order 20 the poles are wrong in the sixth digit and by order 80 some are in the right half
#: plane (measured in tests/test_structures_hostile.py).
MAX_PADE_ORDER = 12


def _name(value: object) -> str:
    problem = name_problem(value, "the delay's parameter")
    if problem is not None:
        raise ModelError(f"{problem}; the delay's parameter must be the name of a parameter "
                         "(a Python identifier such as 'tau'), the delay's value belongs in the "
                         "ParameterSpace")
    return value  # type: ignore[return-value]


class Delay:
    """Random loop delay between controller and actuators, modelled by a Pade approximation.

    Parameters
    ----------
    parameter : str or sequence of str
        Name of the delay parameter (seconds) in the ParameterSpace, shared by every actuator
        channel, or one name per channel (in the order of the actuators).
    order : int
        Pade order p, 1 to :data:`MAX_PADE_ORDER` (the paper uses 3); numerator and
        denominator both of degree p.
    """

    def __init__(self, parameter: str | Sequence[str] = "tau", *, order: int = 3) -> None:
        import control

        names = (parameter,) if isinstance(parameter, str) or not isinstance(
            parameter, Sequence) else tuple(parameter)
        if not names:
            raise ModelError("a Delay needs a parameter name, or one per actuator channel")
        self.parameters = tuple(_name(v) for v in names)
        check_distinct(dict.fromkeys(self.parameters), "delay parameter")
        whole = (isinstance(order, numbers.Real) and not isinstance(order, bool)
                 and math.isfinite(order) and int(order) == order)
        if not whole or order < 1:
            raise ModelError(
                f"Pade order must be an integer >= 1, got {order!r}; the paper uses order=3"
            )
        if order > MAX_PADE_ORDER:
            raise ModelError(
                f"Pade order {order!r} is above {MAX_PADE_ORDER}, the highest whose realisation "
                "has well-conditioned poles in the left half plane (higher ones are realised "
                "with wrong, eventually unstable, poles); use an order of 1 to "
                f"{MAX_PADE_ORDER} (the paper uses 3)")
        self.order = int(order)
        num, den = control.pade(1.0, self.order)
        unit = control.tf2ss(num, den)
        self._A1 = np.asarray(unit.A, dtype=float)
        self._B1 = np.asarray(unit.B, dtype=float)
        self._C1 = np.asarray(unit.C, dtype=float)
        self._D1 = np.asarray(unit.D, dtype=float)

    def __repr__(self) -> str:
        name = self.parameters[0] if len(self.parameters) == 1 else list(self.parameters)
        return f"Delay({name!r}, order={self.order})"

    @property
    def parameter(self) -> str:
        """The one delay parameter shared by every channel (a ModelError for one per channel:
        read :attr:`parameters`)."""
        if len(self.parameters) != 1:
            raise ModelError(f"{self!r} has one delay per channel; read its parameters")
        return self.parameters[0]

    @property
    def n_states(self) -> int:
        """Number of Pade states of one channel (= order)."""
        return self.order

    def channel_names(self, channels: int) -> tuple[str, ...]:
        """The delay parameter of each of ``channels`` actuator channels.

        Parameters
        ----------
        channels : int
            Actuator channels of the loop.
        """
        if len(self.parameters) == 1:
            return self.parameters * channels
        if len(self.parameters) != channels:
            raise ModelError(f"{self!r} names {len(self.parameters)} delays for {channels} "
                             "actuator channels; give one per channel or one shared name")
        return self.parameters

    def feedthrough(self, channels: int = 1) -> np.ndarray:
        """The Pade blocks' feedthrough ``D`` (r, r), the same for every delay.

        Parameters
        ----------
        channels : int
            Actuator channels r.
        """
        return self._D1[0, 0] * np.eye(channels)

    def realize(self, tau: np.ndarray | Mapping[str, np.ndarray],
                channels: int = 1) -> DelayBatch:
        """The Pade blocks of ``channels`` channels for a batch of delays (seconds).

        Parameters
        ----------
        tau : (N,) or (N, channels) array, or mapping name -> (N,) array
            The delays: shared, one column per channel, or the batch of parameters.
        channels : int
            Actuator channels r; block j (states ``j p .. j p + p - 1``) delays channel j.
        """
        if isinstance(tau, Mapping):
            missing = [n for n in self.parameters if n not in tau]
            if missing:
                raise ModelError(f"the delay needs parameter {missing[0]!r}")
            tau = np.column_stack([np.asarray(tau[n], dtype=float)
                                   for n in self.channel_names(channels)])
        t = np.asarray(tau, dtype=float)
        t = np.broadcast_to(t[:, None] if t.ndim == 1 else t, (t.shape[0], channels))
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / t  # (N, r)
        N, p = t.shape[0], self.order
        A = np.zeros((N, channels * p, channels * p))
        B = np.zeros((N, channels * p, channels))
        for j in range(channels):
            s = slice(j * p, (j + 1) * p)
            A[:, s, s] = self._A1[None] * inv[:, j, None, None]
            B[:, s, j] = self._B1[None, :, 0] * inv[:, j, None]
        C = np.kron(np.eye(channels), self._C1)
        return DelayBatch(A, B, C, self.feedthrough(channels))

    def system(self, tau: float | Sequence[float], channels: int = 1) -> control.StateSpace:
        """The Pade blocks for one delay (or one per channel) as a python-control
        ``StateSpace`` with ``channels`` inputs and outputs.

        Parameters
        ----------
        tau : float or sequence of float
            The delay in seconds (> 0), or one per channel.
        channels : int
            Actuator channels.
        """
        import control

        many = isinstance(tau, Sequence) and not isinstance(tau, str)
        taus = list(tau) if many else [tau] * channels
        if len(taus) != channels:
            raise ModelError(f"give one delay or {channels}, got {tau!r}")
        for t in taus:
            if not isinstance(t, numbers.Real) or not t > 0 or not math.isfinite(t):
                raise ModelError(f"delay {self.parameters[0]!r} must be a finite number > 0 s, "
                                 f"got {t!r}")
        d = self.realize(np.array([taus], dtype=float), channels)
        return control.ss(d.A[0], d.B[0], d.C, d.D)
