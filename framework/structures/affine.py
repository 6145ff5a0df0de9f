"""Matrices of a structure as functions of its parameters: an :class:`Affine` matrix (a constant
plus named-parameter terms, ``M = M0 + sum_i theta_i M_i``) or a callable returning the batched
matrices (:data:`MatrixSpec`), for the mass, damping, stiffness and input matrices alike.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from robustrel.arrays.blocks import stack_columns
from robustrel.arrays.real_numbers import real_array
from robustrel.errors import ModelError
from robustrel.structures.structure import Batch
from robustrel.uncertainty.names import check_distinct, check_name

__all__ = ["Affine", "MatrixSpec", "as_matrix_spec"]


class Affine:
    """A matrix affine in named parameters: ``constant + sum_i p[name_i] * terms[name_i]``.

    Parameters
    ----------
    constant : array_like, optional
        The part that no parameter scales (zeros of the terms' shape by default).
    **terms : array_like
        One matrix per parameter name, all of one shape.

    Examples
    --------
    >>> K = Affine(k1=[[1, -1], [-1, 1]], k2=[[0, 0], [0, 1]])  # two springs in series
    """

    def __init__(self, constant: Any = None, **terms: Any) -> None:
        mats = {check_name(k, "an Affine term's parameter name"):
                real_array(f"term {k!r}", v, "a matrix of real numbers") for k, v in terms.items()}
        check_distinct(mats, "an Affine term's parameter name")
        shapes = {m.shape for m in mats.values()}
        if constant is not None:
            shapes.add(real_array("constant", constant, "a matrix of real numbers").shape)
        if len(shapes) != 1 or len(next(iter(shapes))) != 2:
            raise ModelError(f"an Affine matrix needs its constant and terms as 2-D arrays of one "
                             f"shape, got shapes {sorted(shapes)}")
        shape = next(iter(shapes))
        self.constant = (np.zeros(shape) if constant is None
                         else real_array("constant", constant, "a matrix of real numbers"))
        for k, m in {"constant": self.constant, **mats}.items():
            if not np.all(np.isfinite(m)):
                raise ModelError(f"an Affine matrix's {k} has entries that are not finite: "
                                 f"{m.tolist()}")
        self.terms = mats
        self.shape: tuple[int, int] = (int(shape[0]), int(shape[1]))

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """The parameters the matrix reads."""
        return tuple(self.terms)

    def __call__(self, p: Batch) -> np.ndarray:
        """The batched matrices (N, rows, columns).

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        """
        names = self.parameter_names
        N = max((np.size(p[n]) for n in names), default=1)
        if not names:
            return np.broadcast_to(self.constant, (N, *self.shape)).copy()
        theta = stack_columns(p, names)  # (N, P)
        stack = np.array([self.terms[n] for n in names])  # (P, rows, columns)
        return self.constant + np.tensordot(theta, stack, axes=1)


MatrixSpec = Affine | Callable[[Batch], np.ndarray]


def as_matrix_spec(value: Any) -> MatrixSpec | None:
    """An Affine or a callable as it is, a constant matrix as an Affine, None as None."""
    if value is None or isinstance(value, Affine) or callable(value):
        return value
    return Affine(constant=value)
