"""Control devices of a :class:`~robustrel.LinearStructure`: how an actuator loads the structure.

A device is one actuator channel.  It may add degrees of freedom of its own (an active mass
driver's moving mass) and springs, dashpots and masses to ``M, C, K``; it gives its column of
the input matrix ``B_u`` and the two responses every actuator has, its force and its stroke, as
rows on the state and the actuator signal.  The paper's active tendon (Spencer et al. 1994,
Eqs. (18)-(23)), an active mass driver on any floor and an active brace between two floors are
built in; degrees of freedom are numbered from 1, floor 0 being the ground.
"""

from __future__ import annotations

import math
import numbers
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from robustrel.errors import ModelError
from robustrel.uncertainty.domains import Domain, nonnegative, positive
from robustrel.uncertainty.names import name_problem

__all__ = ["ActiveBrace", "ActiveMassDriver", "ActiveTendon", "Device", "DeviceRows"]

Batch = Mapping[str, np.ndarray]
Coefficient = float | str


class DeviceRows(NamedTuple):
    """A response of a device as ``y = cq q + cv q' + d u`` for N samples."""

    cq: np.ndarray  # (N, n) on the displacements of every degree of freedom
    cv: np.ndarray  # (N, n) on the velocities
    d: np.ndarray  # (N,) on the device's own actuator signal


def _coefficient(name: str, value: Any, *, what: str) -> Coefficient:
    """A number (finite) or a parameter name, as given; a ModelError naming ``name`` else."""
    if isinstance(value, str):
        problem = name_problem(value, f"{name}, the name of a parameter,")
        if problem:
            raise ModelError(f"{name} must be a number or the name of a parameter: {problem}")
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ModelError(f"{name} must be {what} or the name of a parameter, got {value!r}")
    return float(value)


def _floor(name: str, value: Any, *, ground: bool = False) -> int:
    low = 0 if ground else 1
    if (isinstance(value, bool) or not isinstance(value, numbers.Integral)) or value < low:
        raise ModelError(f"{name} must be a whole number >= {low} (degrees of freedom count from "
                         f"1{', 0 is the ground' if ground else ''}), got {value!r}")
    return int(value)


def _values(p: Batch, v: Coefficient, N: int) -> np.ndarray:
    """The coefficient for every sample (N,)."""
    if isinstance(v, str):
        if v not in p:
            raise ModelError(f"a device needs parameter {v!r}; add it to the ParameterSpace "
                             "(deterministic(value) for a fixed one)")
        return np.broadcast_to(np.asarray(p[v], dtype=float), (N,))
    return np.full(N, v)


class Device(ABC):
    """One actuator channel of a :class:`~robustrel.LinearStructure`."""

    #: Degrees of freedom the device adds (after the structure's own).
    extra_dofs: int = 0
    #: Label of each added degree of freedom (for mode shapes).
    extra_labels: tuple[str, ...] = ()

    @property
    @abstractmethod
    def coefficients(self) -> dict[str, Coefficient]:
        """The device's coefficients by role (each a number or a parameter name)."""

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """The parameters the device reads."""
        return tuple(v for v in self.coefficients.values() if isinstance(v, str))

    @property
    def domains(self) -> dict[str, Domain]:
        """Physical domains of the parameters the device reads (none by default)."""
        return {}

    @abstractmethod
    def floors(self) -> tuple[int, ...]:
        """The structure's degrees of freedom (from 1; 0 the ground) the device acts on."""

    def check(self, n_dof: int) -> None:
        """A ModelError when the device's floors are not degrees of freedom of the structure.

        Parameters
        ----------
        n_dof : int
            The structure's own degrees of freedom.
        """
        bad = [f for f in self.floors() if f > n_dof]
        if bad:
            raise ModelError(f"{self!r} acts on degree of freedom {bad[0]}, but the structure has "
                             f"{n_dof} (numbered from 1)")

    def add_terms(self, p: Batch, M: np.ndarray, C: np.ndarray, K: np.ndarray,
                  own: tuple[int, ...]) -> None:
        """Add the device's masses, dashpots and springs to the (N, n, n) matrices in place.

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        M, C, K : (N, n, n) arrays
            Mass, damping and stiffness of every degree of freedom (the device's included).
        own : tuple of int
            Indices (from 0) of the device's own degrees of freedom.
        """
        return None  # a device without masses, springs or dashpots adds nothing

    @abstractmethod
    def input_column(self, p: Batch, N: int, n: int, own: tuple[int, ...]) -> np.ndarray:
        """The device's column of ``B_u`` (N, n): generalised forces per unit actuator signal.

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        N, n : int
            Samples and degrees of freedom.
        own : tuple of int
            Indices of the device's own degrees of freedom.
        """

    @abstractmethod
    def force(self, p: Batch, N: int, n: int, own: tuple[int, ...]) -> DeviceRows:
        """The actuator's force as rows on the state and the signal.

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        N, n : int
            Samples and degrees of freedom.
        own : tuple of int
            Indices of the device's own degrees of freedom.
        """

    @abstractmethod
    def stroke(self, p: Batch, N: int, n: int, own: tuple[int, ...]) -> DeviceRows:
        """The actuator's stroke (its displacement) as rows on the state and the signal.

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        N, n : int
            Samples and degrees of freedom.
        own : tuple of int
            Indices of the device's own degrees of freedom.
        """


def _spring(T: np.ndarray, i: int, j: int | None, value: np.ndarray) -> None:
    """Add a spring (or dashpot) of (N,) values between degrees of freedom i and j (None: the
    ground) to the (N, n, n) matrices T."""
    T[:, i, i] += value
    if j is not None:
        T[:, j, j] += value
        T[:, i, j] -= value
        T[:, j, i] -= value


def _unit(N: int, n: int, entries: Mapping[int, Any]) -> np.ndarray:
    out = np.zeros((N, n))
    for i, v in entries.items():
        out[:, i] += v
    return out


class ActiveTendon(Device):
    """The paper's active tendon on one floor: the actuator's position ``u`` pulls the floor with
    the force ``-4 k_c cos(alpha) u`` (Eq. (18) of Spencer et al. 1994; the tendons' stiffness
    is in the story's).

    Parameters
    ----------
    floor : int
        The floor (from 1) the tendons pull.
    stiffness : float or str
        ``k_c``, the tendons' stiffness, or its parameter's name (default ``"k_c"``).
    angle : float or str
        ``alpha``, the tendons' angle to the floor in degrees, or its parameter's name.
    """

    def __init__(self, floor: int = 1, *, stiffness: Coefficient = "k_c",
                 angle: Coefficient = "alpha") -> None:
        self.floor = _floor("floor", floor)
        self.stiffness = _coefficient("stiffness", stiffness, what="a stiffness > 0")
        self.angle = _coefficient("angle", angle, what="an angle in degrees")

    def __repr__(self) -> str:
        return f"ActiveTendon(floor={self.floor}, stiffness={self.stiffness!r}, " \
               f"angle={self.angle!r})"

    @property
    def coefficients(self) -> dict[str, Coefficient]:
        return {"stiffness": self.stiffness, "angle": self.angle}

    @property
    def domains(self) -> dict[str, Domain]:
        return ({self.stiffness: positive("tendon stiffness")}
                if isinstance(self.stiffness, str) else {})

    def floors(self) -> tuple[int, ...]:
        return (self.floor,)

    def _gain(self, p: Batch, N: int) -> np.ndarray:
        return -4.0 * _values(p, self.stiffness, N) * np.cos(np.deg2rad(_values(p, self.angle, N)))

    def input_column(self, p: Batch, N: int, n: int, own: tuple[int, ...]) -> np.ndarray:
        return _unit(N, n, {self.floor - 1: self._gain(p, N)})

    def force(self, p: Batch, N: int, n: int, own: tuple[int, ...]) -> DeviceRows:
        zero = np.zeros((N, n))
        return DeviceRows(zero, zero, self._gain(p, N))

    def stroke(self, p: Batch, N: int, n: int, own: tuple[int, ...]) -> DeviceRows:
        zero = np.zeros((N, n))
        return DeviceRows(zero, zero, np.ones(N))


class ActiveMassDriver(Device):
    """An active mass driver on one floor: a mass on a spring and a dashpot to the floor, moved by
    an actuator force ``u`` acting between the mass and the floor.

    The driver adds one degree of freedom, its displacement relative to the ground (label
    ``"AMD on <floor>"``); its stroke is ``x_driver - x_floor``, its force ``u``.

    Parameters
    ----------
    floor : int
        The floor (from 1) the driver stands on.
    mass : float or str
        The moving mass, or its parameter's name.
    stiffness, damping : float or str
        Spring and dashpot between the mass and the floor (numbers or parameter names; 0 for
        none).
    """

    extra_dofs = 1

    def __init__(self, floor: int, *, mass: Coefficient, stiffness: Coefficient = 0.0,
                 damping: Coefficient = 0.0) -> None:
        self.floor = _floor("floor", floor)
        self.mass = _coefficient("mass", mass, what="a mass > 0")
        self.stiffness = _coefficient("stiffness", stiffness, what="a stiffness >= 0")
        self.damping = _coefficient("damping", damping, what="a damping coefficient >= 0")
        for role, v in self.coefficients.items():
            if isinstance(v, float) and (v < 0 or (role == "mass" and v == 0)):
                raise ModelError(f"the mass driver's {role} must be "
                                 f"{'> 0' if role == 'mass' else '>= 0'}, got {v!r}")
        self.extra_labels = (f"AMD on {self.floor}",)

    def __repr__(self) -> str:
        return (f"ActiveMassDriver(floor={self.floor}, mass={self.mass!r}, "
                f"stiffness={self.stiffness!r}, damping={self.damping!r})")

    @property
    def coefficients(self) -> dict[str, Coefficient]:
        return {"mass": self.mass, "stiffness": self.stiffness, "damping": self.damping}

    @property
    def domains(self) -> dict[str, Domain]:
        rules = {"mass": positive("driver mass"), "stiffness": nonnegative("driver stiffness"),
                 "damping": nonnegative("driver damping")}
        return {v: rules[role] for role, v in self.coefficients.items() if isinstance(v, str)}

    def floors(self) -> tuple[int, ...]:
        return (self.floor,)

    def add_terms(self, p: Batch, M: np.ndarray, C: np.ndarray, K: np.ndarray,
                  own: tuple[int, ...]) -> None:
        N, d, f = len(M), own[0], self.floor - 1
        M[:, d, d] += _values(p, self.mass, N)
        _spring(K, d, f, _values(p, self.stiffness, N))
        _spring(C, d, f, _values(p, self.damping, N))

    def input_column(self, p: Batch, N: int, n: int, own: tuple[int, ...]) -> np.ndarray:
        return _unit(N, n, {own[0]: 1.0, self.floor - 1: -1.0})

    def force(self, p: Batch, N: int, n: int, own: tuple[int, ...]) -> DeviceRows:
        zero = np.zeros((N, n))
        return DeviceRows(zero, zero, np.ones(N))

    def stroke(self, p: Batch, N: int, n: int, own: tuple[int, ...]) -> DeviceRows:
        return DeviceRows(_unit(N, n, {own[0]: 1.0, self.floor - 1: -1.0}), np.zeros((N, n)),
                          np.zeros(N))


class ActiveBrace(Device):
    """A brace between two floors with an actuator in series: the actuator's stroke ``u``
    lengthens the brace.

    A brace of axial stiffness ``k_b`` at ``angle`` theta to the floors adds the story spring
    ``k_b cos^2 theta`` between them and pushes the upper floor with ``k_b cos theta u`` (the
    lower one back); its force is the brace's horizontal force
    ``k_b cos theta (u - cos theta (x_upper - x_lower))``, its stroke ``u``.

    Parameters
    ----------
    lower, upper : int
        The floors it joins (from 1; ``lower = 0`` is the ground).
    stiffness : float or str
        ``k_b``, the brace's axial stiffness, or its parameter's name.
    angle : float or str
        theta in degrees (0: a horizontal actuator between the floors), or a parameter's name.
    """

    def __init__(self, lower: int, upper: int, *, stiffness: Coefficient,
                 angle: Coefficient = 0.0) -> None:
        self.lower = _floor("lower", lower, ground=True)
        self.upper = _floor("upper", upper)
        if self.upper == self.lower:
            raise ModelError(f"an active brace joins two different floors, got lower = upper = "
                             f"{upper}")
        self.stiffness = _coefficient("stiffness", stiffness, what="a stiffness > 0")
        self.angle = _coefficient("angle", angle, what="an angle in degrees")

    def __repr__(self) -> str:
        return (f"ActiveBrace(lower={self.lower}, upper={self.upper}, "
                f"stiffness={self.stiffness!r}, angle={self.angle!r})")

    @property
    def coefficients(self) -> dict[str, Coefficient]:
        return {"stiffness": self.stiffness, "angle": self.angle}

    @property
    def domains(self) -> dict[str, Domain]:
        return ({self.stiffness: positive("brace stiffness")}
                if isinstance(self.stiffness, str) else {})

    def floors(self) -> tuple[int, ...]:
        return (self.lower, self.upper)

    def _parts(self, p: Batch, N: int) -> tuple[np.ndarray, np.ndarray]:
        kb = _values(p, self.stiffness, N)
        cos = np.cos(np.deg2rad(_values(p, self.angle, N)))
        return kb * cos, cos

    def _drift(self, N: int, n: int, scale: Any) -> np.ndarray:
        entries = {self.upper - 1: scale}
        if self.lower:
            entries[self.lower - 1] = -scale
        return _unit(N, n, entries)

    def add_terms(self, p: Batch, M: np.ndarray, C: np.ndarray, K: np.ndarray,
                  own: tuple[int, ...]) -> None:
        kc, cos = self._parts(p, len(M))
        _spring(K, self.upper - 1, self.lower - 1 if self.lower else None, kc * cos)

    def input_column(self, p: Batch, N: int, n: int, own: tuple[int, ...]) -> np.ndarray:
        return self._drift(N, n, self._parts(p, N)[0])

    def force(self, p: Batch, N: int, n: int, own: tuple[int, ...]) -> DeviceRows:
        kc, cos = self._parts(p, N)
        return DeviceRows(self._drift(N, n, -kc * cos), np.zeros((N, n)), kc)

    def stroke(self, p: Batch, N: int, n: int, own: tuple[int, ...]) -> DeviceRows:
        zero = np.zeros((N, n))
        return DeviceRows(zero, zero, np.ones(N))
