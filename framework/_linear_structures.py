"""Any linear second-order structure ``M q'' + C q' + K q = B_u u + E w`` with named parameters.

:class:`LinearStructure` takes its mass, damping and stiffness matrices, the actuators' input
matrix and the excitation each as an :class:`Affine` matrix (a constant plus named-parameter
terms, ``M = M0 + sum_i theta_i M_i``) or as a callable returning the batched matrices, so that a
frame from a finite-element program, a building with a mass driver or any shear building can be
posed without a new class.  Damping may also be Rayleigh's (``a0 M + a1 K``) or modal ratios.
The state is ``z = [q, q']``, as for :class:`~robustrel._structures.ShearBuilding`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ._blocks import stack_columns
from ._domains import Domain
from ._numbers import real_array
from ._structures import Batch, PlantBatch, Structure
from .errors import ModelError

__all__ = ["Affine", "LinearStructure", "ModalDamping", "RayleighDamping"]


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
        mats = {k: real_array(f"term {k!r}", v, "a matrix of real numbers")
                for k, v in terms.items()}
        shapes = {m.shape for m in mats.values()}
        if constant is not None:
            shapes.add(real_array("constant", constant, "a matrix of real numbers").shape)
        if len(shapes) != 1 or len(next(iter(shapes))) != 2:
            raise ModelError(f"an Affine matrix needs its constant and terms as 2-D arrays of one "
                             f"shape, got shapes {sorted(shapes)}")
        shape = next(iter(shapes))
        self.constant = (np.zeros(shape) if constant is None
                         else real_array("constant", constant, "a matrix of real numbers"))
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


class RayleighDamping:
    """``C = a0 M + a1 K``; each coefficient a number or the name of a parameter.

    Parameters
    ----------
    a0, a1 : float or str
        Mass- and stiffness-proportional coefficients.
    """

    def __init__(self, a0: float | str = 0.0, a1: float | str = 0.0) -> None:
        for name, v in (("a0", a0), ("a1", a1)):
            if not isinstance(v, str):
                real_array(name, v, "a number or the name of a parameter")
        self.a0, self.a1 = a0, a1

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """The coefficients given as parameter names."""
        return tuple(v for v in (self.a0, self.a1) if isinstance(v, str))

    def matrix(self, p: Batch, M: np.ndarray, K: np.ndarray) -> np.ndarray:
        """The damping matrices of a batch (N, n, n).

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        M, K : (N, n, n) arrays
            Its mass and stiffness matrices.
        """
        def coef(v: float | str) -> Any:
            return np.asarray(p[v], dtype=float)[:, None, None] if isinstance(v, str) else v
        return coef(self.a0) * M + coef(self.a1) * K


class ModalDamping:
    """Classical damping with given modal ratios: ``C = M Phi diag(2 zeta_j omega_j) Phi^T M``
    with the mass-normalised modes ``Phi`` of each sample (one batched symmetric eigenproblem).

    Parameters
    ----------
    ratios : float or sequence of float
        The damping ratio of every mode, or one per mode (lowest first).
    """

    def __init__(self, ratios: Any) -> None:
        r = np.atleast_1d(real_array("ratios", ratios, "damping ratios (numbers >= 0)"))
        if r.ndim != 1 or np.any(r < 0) or not np.all(np.isfinite(r)):
            raise ModelError(f"modal damping ratios must be finite numbers >= 0, got {ratios!r}")
        self.ratios = r

    parameter_names: tuple[str, ...] = ()

    def matrix(self, p: Batch, M: np.ndarray, K: np.ndarray) -> np.ndarray:
        """The damping matrices of a batch (N, n, n).

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch (unused: the ratios are fixed).
        M, K : (N, n, n) arrays
            Its mass and stiffness matrices.
        """
        n = M.shape[1]
        zeta = np.broadcast_to(self.ratios, (n,)) if self.ratios.size == 1 else self.ratios
        if zeta.size != n:
            raise ModelError(f"ModalDamping has {zeta.size} ratios for {n} modes")
        L = np.linalg.cholesky(M)  # M = L L^T
        Linv = np.linalg.inv(L)
        lam, V = np.linalg.eigh(Linv @ K @ np.swapaxes(Linv, 1, 2))
        phi = np.swapaxes(Linv, 1, 2) @ V  # mass-normalised modes
        omega = np.sqrt(np.maximum(lam, 0.0))
        MP = M @ phi
        return MP @ ((2.0 * zeta * omega)[:, :, None] * np.swapaxes(MP, 1, 2))


MatrixSpec = Affine | Callable[[Batch], np.ndarray]


def _as_spec(value: Any) -> MatrixSpec | None:
    """An Affine or a callable as it is, a constant matrix as an Affine, None as None."""
    if value is None or isinstance(value, Affine) or callable(value):
        return value
    return Affine(constant=value)


class LinearStructure(Structure):
    """``M q'' + C q' + K q = B_u u + E w`` with the state ``z = [q, q']``.

    Parameters
    ----------
    mass, stiffness : Affine, callable or array_like
        ``M`` and ``K`` (n, n): an :class:`Affine` in named parameters, a constant matrix, or a
        callable of the batch returning (N, n, n).
    actuators : Affine, callable or array_like
        ``B_u`` (n, r): how the r actuator inputs load the degrees of freedom.
    damping : Affine, callable, array_like, RayleighDamping or ModalDamping, optional
        ``C``; none by default.
    excitation : Affine, callable or array_like, optional
        ``E`` (n, l) for a force excitation ``w``.  Without it the excitation is a ground
        acceleration with influence vector ``ground`` (``E = -M r``, the displacements relative
        to the ground).
    ground : array_like, optional
        The influence vector ``r`` (n,) of a ground acceleration (ones by default).
    parameters : sequence of str
        The parameters the callables read (an :class:`Affine` names its own).
    n_dof, n_actuators : int, optional
        Sizes, needed only when the mass or the actuators are callables.
    domains : mapping name -> Domain, optional
        Physical domains of the parameters (masses > 0, ...).

    Notes
    -----
    Responses by name: ``x{i}``, ``v{i}`` (displacement and velocity of degree of freedom
    ``i``, from 1, relative to the ground), ``d{i}`` (``x{i} - x{i-1}``, the drift of story
    ``i`` when the degrees of freedom are floors, ``d1 = x1``) and, under a ground acceleration,
    ``a{i}`` (absolute acceleration); a single degree of freedom also answers to ``x``, ``v``,
    ``d`` and ``a``.
    """

    def __init__(self, mass: Any, stiffness: Any, actuators: Any, *, damping: Any = None,
                 excitation: Any = None, ground: Any = None, parameters: Sequence[str] = (),
                 n_dof: int | None = None, n_actuators: int | None = None,
                 domains: Mapping[str, Domain] | None = None) -> None:
        self.mass, self.stiffness = _as_spec(mass), _as_spec(stiffness)
        self.actuators = _as_spec(actuators)
        self.damping = (damping if isinstance(damping, RayleighDamping | ModalDamping)
                        else _as_spec(damping))
        self.excitation = _as_spec(excitation)
        n = self.mass.shape[0] if isinstance(self.mass, Affine) else n_dof
        if n is None:
            raise ModelError("a callable mass needs n_dof, the number of degrees of freedom")
        self.n_dof = int(n)
        r = self.actuators.shape[1] if isinstance(self.actuators, Affine) else n_actuators
        self._n_inputs = int(r if r is not None else 1)
        if excitation is not None and ground is not None:
            raise ModelError("give excitation (a force input) or ground (an influence vector), "
                             "not both")
        self.ground = (None if excitation is not None else
                       np.ones(self.n_dof) if ground is None else
                       real_array("ground", ground, f"a vector of {self.n_dof} numbers").ravel())
        if self.ground is not None and self.ground.shape != (self.n_dof,):
            raise ModelError(f"ground must have {self.n_dof} entries, got {self.ground.shape}")
        names = [*parameters]
        for spec in (self.mass, self.stiffness, self.actuators, self.damping, self.excitation):
            names += list(getattr(spec, "parameter_names", ()))
        self._parameter_names = tuple(dict.fromkeys(names))
        self._domains = dict(domains or {})
        kinds = "xvd" + ("a" if self.ground is not None else "")
        self._outputs = tuple(f"{k}{i + 1}" for k in kinds for i in range(self.n_dof))
        if self.n_dof == 1:  # a single degree of freedom answers to x, v, d, a as well
            self._outputs += tuple(kinds)

    def __repr__(self) -> str:
        return f"LinearStructure(n_dof={self.n_dof}, n_actuators={self._n_inputs})"

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return self._parameter_names

    @property
    def n_states(self) -> int:
        return 2 * self.n_dof

    @property
    def n_inputs(self) -> int:
        return self._n_inputs

    @property
    def output_names(self) -> tuple[str, ...]:
        return self._outputs

    @property
    def domains(self) -> dict[str, Domain]:
        return dict(self._domains)

    def _second_order(self, p: Batch) -> tuple[np.ndarray, ...]:
        """M, C, K, B_u, E (or None for a ground acceleration) of a batch."""
        M, K = self.mass(p), self.stiffness(p)
        N, n = M.shape[0], self.n_dof
        if self.damping is None:
            C = np.zeros_like(M)
        elif isinstance(self.damping, RayleighDamping | ModalDamping):
            C = self.damping.matrix(p, M, K)
        else:
            C = self.damping(p)
        Bu = np.broadcast_to(self.actuators(p), (N, n, self._n_inputs))
        E = None if self.excitation is None else self.excitation(p)
        return M, np.broadcast_to(C, M.shape), np.broadcast_to(K, M.shape), Bu, E

    def matrices(self, p: Batch) -> PlantBatch:
        M, C, K, Bu, E = self._second_order(p)
        N, n = M.shape[0], self.n_dof
        sol = np.linalg.solve(M, np.concatenate([K, C, Bu] + ([E] if E is not None else []),
                                                axis=2))
        A = np.zeros((N, 2 * n, 2 * n))
        A[:, :n, n:] = np.eye(n)
        A[:, n:, :n] = -sol[:, :, :n]
        A[:, n:, n:] = -sol[:, :, n:2 * n]
        B = np.zeros((N, 2 * n, self._n_inputs))
        B[:, n:, :] = sol[:, :, 2 * n:2 * n + self._n_inputs]
        if E is None:  # M^-1 (-M r) = -r, exactly
            Ez = np.zeros((N, 2 * n, 1))
            Ez[:, n:, 0] = -self.ground
        else:
            Ez = np.zeros((N, 2 * n, E.shape[2]))
            Ez[:, n:, :] = sol[:, :, 2 * n + self._n_inputs:]
        return PlantBatch(A, B, Ez)

    def outputs(self, p: Batch, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        self.check_outputs(names)
        n = self.n_dof
        N = max(np.size(v) for v in p.values()) if p else 1
        C = np.zeros((N, len(names), 2 * n))
        D = np.zeros((N, len(names), self._n_inputs))
        plant = self.matrices(p) if any(nm[0] == "a" for nm in names) else None
        for row, nm in enumerate(names):
            i = int(nm[1:]) - 1 if len(nm) > 1 else 0
            if nm[0] == "x":
                C[:, row, i] = 1.0
            elif nm[0] == "v":
                C[:, row, n + i] = 1.0
            elif nm[0] == "d":
                C[:, row, i] = 1.0
                if i > 0:
                    C[:, row, i - 1] = -1.0
            else:  # absolute = relative acceleration + r_i xg'' (the w terms cancel)
                C[:, row, :] = plant.A[:, n + i, :]
                D[:, row, :] = plant.B[:, n + i, :]
        return C, D
