"""Structures: the uncontrolled plant ``z' = A z + B u + E w`` as a function of its parameters.

A :class:`Structure` turns a batch of parameter values into stacked state-space matrices.  The
built-in ones are :class:`~robustrel.LinearStructure` (any ``M q'' + C q' + K q = B_u u + E w``),
its builder :class:`~robustrel.ShearBuilding` (the paper's tendon-controlled shear frame) and
:class:`~robustrel.StateSpaceStructure` (any first-order model).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

from robustrel.errors import ModelError
from robustrel.uncertainty.domains import Domain, physical_mask

__all__ = ["PlantBatch", "Structure"]

Batch = Mapping[str, np.ndarray]


class PlantBatch(NamedTuple):
    """Stacked plant matrices for N parameter vectors."""

    A: np.ndarray  # (N, n, n)
    B: np.ndarray  # (N, n, r) actuator input
    E: np.ndarray  # (N, n, l) disturbance input


class Structure(ABC):
    """A linear structure whose matrices depend on named parameters."""

    @property
    @abstractmethod
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the parameters the matrices read."""

    @property
    @abstractmethod
    def n_states(self) -> int:
        """Dimension of the plant state."""

    @property
    def n_inputs(self) -> int:
        """Number of actuator inputs (default 1)."""
        return 1

    @property
    @abstractmethod
    def output_names(self) -> tuple[str, ...]:
        """Names of the responses :meth:`outputs` can produce."""

    @abstractmethod
    def matrices(self, p: Batch) -> PlantBatch:
        """Stacked ``(A, B, E)`` for a batch of parameters given as name -> (N,) arrays.

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        """

    @abstractmethod
    def outputs(self, p: Batch, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """Output maps ``y = C z + D u`` of named responses: ``C (N, ny, n)``, ``D (N, ny, r)``.

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        names : sequence of str
            Response names (:attr:`output_names`).
        """

    @property
    def domains(self) -> dict[str, Domain]:
        """The physical domain of each parameter that has one; none by default (structures
        with masses, stiffnesses and damping declare theirs)."""
        return {}

    def physical(self, p: Batch) -> tuple[np.ndarray, list[str]]:
        """Mask (N,) of physically meaningful samples and, for the others, what is wrong (from
        :attr:`domains`).

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        """
        return physical_mask(self.domains, p)

    @property
    def mode_shape_states(self) -> dict[str, int]:
        """A label and a state index for each coordinate a mode shape is read from: every state
        (``z1``, ``z2``, ...) by default; structures with degrees of freedom give their
        displacements."""
        return {f"z{i + 1}": i for i in range(self.n_states)}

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
                f"unknown response {bad} for {type(self).__name__}; "
                f"it has {list(self.output_names)}"
            )
