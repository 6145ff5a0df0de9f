"""The loop delay ``exp(-tau s)`` as a Pade approximation whose entries are closed-form in tau.

The Pade approximant of a delay tau is the tau = 1 approximant with time scaled by tau:
``H_tau(s) = H_1(tau s)``.  With ``(A1, B1, C1, D1)`` a realisation of ``H_1`` (built once with
``control.pade`` and ``control.tf2ss``), ``(A1 / tau, B1 / tau, C1, D1)`` realises ``H_tau``, so a
batch of random delays costs two divisions and no python-control object per sample.
"""

from __future__ import annotations

import math
import numbers
from typing import NamedTuple

import control
import numpy as np

from .errors import ModelError

__all__ = ["Delay", "DelayBatch"]


class DelayBatch(NamedTuple):
    """Stacked realisation of the Pade block for N delays."""

    A: np.ndarray  # (N, p, p)
    B: np.ndarray  # (N, p, 1)
    C: np.ndarray  # (1, p)
    D: np.ndarray  # (1, 1)


class Delay:
    """Random loop delay modelled by a Pade approximation of order ``order``.

    Parameters
    ----------
    parameter : str
        Name of the delay parameter (seconds) in the ParameterSpace.
    order : int
        Pade order p >= 1 (the paper uses 3); numerator and denominator both of degree p.
    """

    def __init__(self, parameter: str = "tau", *, order: int = 3) -> None:
        if not isinstance(parameter, str) or not parameter.isidentifier():
            raise ModelError(f"the delay's parameter must be the name of a parameter (a Python "
                             f"identifier such as 'tau'), got {parameter!r}; the delay's value "
                             "belongs in the ParameterSpace")
        whole = (isinstance(order, numbers.Real) and not isinstance(order, bool)
                 and math.isfinite(order) and int(order) == order)
        if not whole or order < 1:
            raise ModelError(
                f"Pade order must be an integer >= 1, got {order!r}; the paper uses order=3"
            )
        self.parameter = parameter
        self.order = int(order)
        num, den = control.pade(1.0, self.order)
        unit = control.tf2ss(num, den)
        self._A1 = np.asarray(unit.A, dtype=float)
        self._B1 = np.asarray(unit.B, dtype=float)
        self._C1 = np.asarray(unit.C, dtype=float)
        self._D1 = np.asarray(unit.D, dtype=float)

    def __repr__(self) -> str:
        return f"Delay({self.parameter!r}, order={self.order})"

    @property
    def n_states(self) -> int:
        """Number of Pade states (= order)."""
        return self.order

    @property
    def feedthrough(self) -> np.ndarray:
        """The Pade block's feedthrough ``D`` (1, 1), the same for every delay."""
        return self._D1

    def realize(self, tau: np.ndarray) -> DelayBatch:
        """Pade block for a batch of delays (seconds), shape (N,).

        Parameters
        ----------
        tau : (N,) array
            Delays in seconds.
        """
        tau = np.asarray(tau, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / tau
        return DelayBatch(self._A1[None] * inv[:, None, None], self._B1[None] * inv[:, None, None],
                          self._C1, self._D1)

    def system(self, tau: float) -> control.StateSpace:
        """The Pade block for one delay as a python-control ``StateSpace``.

        Parameters
        ----------
        tau : float
            The delay in seconds (> 0).
        """
        if not isinstance(tau, numbers.Real) or not tau > 0 or not math.isfinite(tau):
            raise ModelError(f"delay {self.parameter!r} must be a finite number > 0 s, got {tau!r}")
        return control.ss(self._A1 / tau, self._B1 / tau, self._C1, self._D1)
