"""The ShearBuilding class as it was before it became a LinearStructure (robustrel 0.1.0),
kept verbatim so that tests can hold the rebuilt class to its matrices and betas."""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence

import numpy as np

from robustrel import Structure
from robustrel.arrays.blocks import stack_columns
from robustrel.errors import ModelError
from robustrel.structures.structure import PlantBatch
from robustrel.uncertainty.domains import Domain, nonnegative, positive

Batch = Mapping[str, np.ndarray]


def _whole_number(name: str, value: object, what: str) -> int:
    """``value`` as an int if it is a whole number (``3``, ``3.0``, ``np.int64(3)``); otherwise a
    :class:`ModelError` naming ``name``, the value and what to give (``what``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ModelError(f"{name} must be {what}, got {value!r} ({type(value).__name__})")
    if not math.isfinite(value) or int(value) != value:
        raise ModelError(f"{name} must be {what}, got {value!r}, which is not a whole number")
    return int(value)


class LegacyShearBuilding(Structure):
    """Shear frame with an active tendon on one floor, excited by ground acceleration.

    ``M x'' + C x' + K x = b (-4 k_c cos(alpha)) u - M 1 xg''`` with the state ``z = [x, x']``
    (displacements relative to the ground, then velocities), as in Eqs. (18)-(23) of Spencer et al.
    (1994).  Parameters are named ``m, c, k`` for one story and ``m1.., c1.., k1..`` otherwise,
    plus ``k_c`` (tendon stiffness) and ``alpha`` (tendon angle, degrees).

    Responses: ``x<i>`` (floor displacement), ``v<i>`` (floor velocity), ``a<i>`` (absolute floor
    acceleration, which has a direct feed-through from the actuator); ``x``, ``v``, ``a`` for a
    single story.

    Parameters
    ----------
    n_stories : int
        Number of floors (>= 1).
    actuator_floor : int
        Floor (1-based) on which the tendon acts; 1 in the paper.
    """

    def __init__(self, n_stories: int = 1, *, actuator_floor: int = 1) -> None:
        self.n_stories = _whole_number("n_stories", n_stories, "a positive integer (1 for the "
                                       "single-story structure, 3 for the paper's building)")
        if self.n_stories < 1:
            raise ModelError(f"n_stories must be a positive integer, got {n_stories!r}")
        floors = f"1..{self.n_stories}"
        self.actuator_floor = _whole_number(
            "actuator_floor", actuator_floor, f"the number of a floor in {floors} (1 in the paper)")
        if not 1 <= self.actuator_floor <= self.n_stories:
            raise ModelError(f"actuator_floor must be in {floors}, got {actuator_floor!r}")
        n = self.n_stories
        sfx = [""] if n == 1 else [str(i + 1) for i in range(n)]
        self.mass_names = tuple(f"m{s}" for s in sfx)
        self.damping_names = tuple(f"c{s}" for s in sfx)
        self.stiffness_names = tuple(f"k{s}" for s in sfx)
        self._outputs = tuple(f"{kind}{i + 1}" for kind in "xva" for i in range(n))
        if n == 1:
            self._outputs += ("x", "v", "a")
        self._story_names = (*self.mass_names, *self.damping_names, *self.stiffness_names)
        self._parameter_names = (*self._story_names, "k_c", "alpha")

    def __repr__(self) -> str:
        return f"ShearBuilding(n_stories={self.n_stories}, actuator_floor={self.actuator_floor})"

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return self._parameter_names

    @property
    def n_states(self) -> int:
        return 2 * self.n_stories

    @property
    def output_names(self) -> tuple[str, ...]:
        return self._outputs

    def _stack(self, p: Batch, names: Sequence[str]) -> np.ndarray:
        try:
            return stack_columns(p, names)
        except KeyError:
            missing = [n for n in names if n not in p]
            raise ModelError(
                f"{self!r} needs parameters {missing}; add them to the ParameterSpace "
                "(deterministic(value) for fixed ones)"
            ) from None

    def _story_matrix(self, vals: np.ndarray) -> np.ndarray:
        """Tridiagonal shear-frame matrix from story values (N, n)."""
        N, n = vals.shape
        if n == 1:
            return vals[:, :, None].copy()
        K = np.zeros((N, n, n))
        idx = np.arange(n)
        K[:, idx, idx] = vals
        K[:, idx[:-1], idx[:-1]] += vals[:, 1:]
        K[:, idx[:-1], idx[1:]] = -vals[:, 1:]
        K[:, idx[1:], idx[:-1]] = -vals[:, 1:]
        return K

    def _parts(self, p: Batch) -> tuple[np.ndarray, ...]:
        n = self.n_stories
        every = self._stack(p, self._parameter_names)  # one array, then its column groups
        m, c, k = every[:, :n], every[:, n:2 * n], every[:, 2 * n:3 * n]
        kc, alpha = every[:, 3 * n], every[:, 3 * n + 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            minv = 1.0 / m
        force = -4.0 * kc * np.cos(np.deg2rad(alpha))  # tendon force per unit actuator stroke
        return m, minv, self._story_matrix(c), self._story_matrix(k), force

    def matrices(self, p: Batch) -> PlantBatch:
        m, minv, C, K, force = self._parts(p)
        N, n = m.shape
        A = np.zeros((N, 2 * n, 2 * n))
        A[:, :n, n:] = np.eye(n)
        A[:, n:, :n] = -minv[:, :, None] * K
        A[:, n:, n:] = -minv[:, :, None] * C
        B = np.zeros((N, 2 * n, 1))
        f = self.actuator_floor - 1
        B[:, n + f, 0] = force * minv[:, f]
        E = np.zeros((N, 2 * n, 1))
        E[:, n:, 0] = -1.0
        return PlantBatch(A, B, E)

    def outputs(self, p: Batch, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        self.check_outputs(names)
        n = self.n_stories
        need_accel = any(nm[0] == "a" for nm in names)
        N = len(np.asarray(next(iter(p.values()))))
        C = np.zeros((N, len(names), 2 * n))
        D = np.zeros((N, len(names), 1))
        if need_accel:
            plant = self.matrices(p)
        for row, nm in enumerate(names):
            floor = int(nm[1:]) - 1 if len(nm) > 1 else 0
            if nm[0] == "x":
                C[:, row, floor] = 1.0
            elif nm[0] == "v":
                C[:, row, n + floor] = 1.0
            else:  # absolute acceleration = relative acceleration + ground acceleration
                C[:, row, :] = plant.A[:, n + floor, :]
                D[:, row, :] = plant.B[:, n + floor, :]
        return C, D

    @property
    def domains(self) -> dict[str, Domain]:
        """Masses, stiffnesses and the tendon's stiffness > 0, damping >= 0."""
        out = {n: positive("mass") for n in self.mass_names}
        out.update({n: nonnegative("damping") for n in self.damping_names})
        out.update({n: positive("stiffness") for n in self.stiffness_names})
        out["k_c"] = positive("tendon stiffness")
        return out
