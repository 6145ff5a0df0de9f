"""Any first-order structure ``z' = A z + B u + E w`` whose matrices depend on named parameters.

For a model that is not second order (a structure with actuator dynamics, a reduced model from
a finite-element program, a model identified from tests): :class:`StateSpaceStructure` takes
``A``, ``B`` and ``E`` each as an :class:`~robustrel.Affine` matrix, a constant or a callable of
the batch, and names its responses as rows ``y = C z + D u``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from robustrel.errors import ModelError
from robustrel.structures.affine import Affine, MatrixSpec, as_matrix_spec
from robustrel.structures.structure import Batch, PlantBatch, Structure
from robustrel.uncertainty.domains import Domain
from robustrel.uncertainty.names import check_distinct, check_name

__all__ = ["StateSpaceStructure"]


def _size(spec: MatrixSpec, given: int | None, what: str) -> tuple[int, int] | None:
    if isinstance(spec, Affine):
        return spec.shape
    if given is None:
        raise ModelError(f"a callable {what} needs its size: give n_states and n_inputs")
    return None


class StateSpaceStructure(Structure):
    """``z' = A z + B u + E w`` with named responses ``y = C z + D u``.

    Parameters
    ----------
    A, B, E : Affine, callable or array_like
        The state matrix (n, n), the actuators' input matrix (n, r) and the excitation's (n, l):
        an :class:`~robustrel.Affine` in named parameters, a constant, or a callable of the
        batch returning the stacked matrices.
    outputs : mapping name -> row or (row, feedthrough), optional
        Responses by name: a row ``C`` (n,) (an Affine of shape (1, n), a constant or a
        callable returning (N, 1, n)), optionally with its feedthrough ``D`` (r,) from the
        actuators.  Every state is also a response, ``z1 .. zn``.
    parameters : sequence of str
        The parameters the callables read (an Affine names its own).
    n_states, n_inputs : int, optional
        Sizes, needed only when ``A`` or ``B`` is a callable.
    domains : mapping name -> Domain, optional
        Physical domains of the parameters.
    mode_shape_states : mapping label -> state index, optional
        The coordinates a mode shape is read from (every state by default).
    """

    def __init__(self, A: Any, B: Any, E: Any, *, outputs: Mapping[str, Any] | None = None,
                 parameters: Sequence[str] = (), n_states: int | None = None,
                 n_inputs: int | None = None, domains: Mapping[str, Domain] | None = None,
                 mode_shape_states: Mapping[str, int] | None = None) -> None:
        self.A, self.B, self.E = as_matrix_spec(A), as_matrix_spec(B), as_matrix_spec(E)
        if self.A is None or self.B is None or self.E is None:
            raise ModelError("a StateSpaceStructure needs A, B and E (E: how the excitation "
                             "enters, e.g. a column of ones on the accelerations)")
        shape_a = _size(self.A, n_states, "A")
        shape_b = _size(self.B, n_inputs, "B")
        n = shape_a[0] if shape_a else int(n_states)  # type: ignore[arg-type]
        r = shape_b[1] if shape_b else int(n_inputs)  # type: ignore[arg-type]
        if shape_a and shape_a != (n, n):
            raise ModelError(f"A must be square, got shape {shape_a}")
        if shape_b and shape_b[0] != n:
            raise ModelError(f"B has {shape_b[0]} rows for {n} states")
        if isinstance(self.E, Affine) and self.E.shape[0] != n:
            raise ModelError(f"E has {self.E.shape[0]} rows for {n} states")
        self._n, self._r = n, r
        self._rows = {f"z{i + 1}": (_unit_row(n, i), None) for i in range(n)}
        for name, spec in (outputs or {}).items():
            if name in self._rows:
                raise ModelError(f"output {name!r} is the name of a state's own response "
                                 f"(z1 .. z{n}); give the output another name")
            self._rows[name] = self._output(name, spec)
        check_distinct(self._rows, "output name")
        names: list[str] = [check_name(v, "parameter name") for v in
                            ((parameters,) if isinstance(parameters, str) else parameters)]
        specs = [self.A, self.B, self.E] + [s for row in self._rows.values() for s in row]
        for spec in specs:
            names += [check_name(v, "parameter name")
                      for v in getattr(spec, "parameter_names", ())]
        self._parameter_names = tuple(dict.fromkeys(names))
        check_distinct(self._parameter_names, "parameter name")
        self._domains = {check_name(k, "parameter name of a domain"): v
                         for k, v in (domains or {}).items()}
        shape = dict(mode_shape_states) if mode_shape_states is not None else None
        for label in shape or {}:
            check_name(label, "mode-shape label", identifier=False)
        check_distinct(shape or {}, "mode-shape label")
        if shape is not None and any(not 0 <= int(i) < n for i in shape.values()):
            raise ModelError(f"mode_shape_states must index the {n} states, got {shape}")
        self._shape = shape

    def _output(self, name: str, spec: Any) -> tuple[MatrixSpec, MatrixSpec | None]:
        check_name(name, "output name")
        row, feed = spec if isinstance(spec, tuple) else (spec, None)
        row_spec, feed_spec = _row_spec(row), _row_spec(feed)
        if isinstance(row_spec, Affine) and row_spec.shape != (1, self._n):
            raise ModelError(f"output {name!r}: its row must have {self._n} entries, got shape "
                             f"{row_spec.shape}")
        if isinstance(feed_spec, Affine) and feed_spec.shape != (1, self._r):
            raise ModelError(f"output {name!r}: its feedthrough must have {self._r} entries, got "
                             f"shape {feed_spec.shape}")
        return row_spec, feed_spec

    def __repr__(self) -> str:
        return f"StateSpaceStructure(n_states={self._n}, n_inputs={self._r})"

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return self._parameter_names

    @property
    def n_states(self) -> int:
        return self._n

    @property
    def n_inputs(self) -> int:
        return self._r

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(self._rows)

    @property
    def domains(self) -> dict[str, Domain]:
        return dict(self._domains)

    @property
    def mode_shape_states(self) -> dict[str, int]:
        return super().mode_shape_states if self._shape is None else dict(self._shape)

    def matrices(self, p: Batch) -> PlantBatch:
        A, B, E = self.A(p), self.B(p), self.E(p)
        N = max(len(A), len(B), len(E))
        A, B = np.broadcast_to(A, (N, self._n, self._n)), np.broadcast_to(B, (N, self._n, self._r))
        E = np.broadcast_to(E, (N, self._n, E.shape[2]))
        if B.shape[1:] != (self._n, self._r):
            raise ModelError(f"B returned shape {B.shape[1:]}, expected {(self._n, self._r)}")
        return PlantBatch(np.array(A), np.array(B), np.array(E))

    def outputs(self, p: Batch, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        self.check_outputs(names)
        N = max((np.size(v) for v in p.values()), default=1)
        C = np.zeros((N, len(names), self._n))
        D = np.zeros((N, len(names), self._r))
        for k, name in enumerate(names):
            row, feed = self._rows[name]
            C[:, k, :] = row(p)[:, 0, :]
            if feed is not None:
                D[:, k, :] = feed(p)[:, 0, :]
        return C, D


def _row_spec(value: Any) -> MatrixSpec | None:
    """An output row (or feedthrough) as a spec: an Affine or a callable as it is, a constant
    vector as a one-row Affine, None as None."""
    if value is None or callable(value) or isinstance(value, Affine):
        return as_matrix_spec(value)
    return as_matrix_spec(np.atleast_2d(value))


def _unit_row(n: int, i: int) -> Affine:
    row = np.zeros((1, n))
    row[0, i] = 1.0
    return Affine(constant=row)
