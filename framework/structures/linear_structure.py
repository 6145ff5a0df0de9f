"""Any linear second-order structure ``M q'' + C q' + K q = B_u u + E w`` with named parameters.

:class:`LinearStructure` takes its mass, damping and stiffness matrices, the actuators' input
matrix and the excitation each as an :class:`Affine` matrix (a constant plus named-parameter
terms, ``M = M0 + sum_i theta_i M_i``) or as a callable returning the batched matrices, so that a
frame from a finite-element program, a building with a mass driver or any shear building can be
posed without a new class.  Damping may also be Rayleigh's (``a0 M + a1 K``) or modal ratios
(:mod:`robustrel.structures.damping`), both of the building with its braces' springs (the
modes the structure has), a mass driver's own spring and dashpot apart.  A mass matrix that
can never be positive definite is refused when the structure is built
(:mod:`robustrel.structures.masses`); a sample whose mass matrix is not lies outside the
physical domain (:meth:`LinearStructure.physical`).  The state is ``z = [q, q']``, as for
:class:`~robustrel.ShearBuilding`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from robustrel.arrays.real_numbers import real_array
from robustrel.errors import ModelError
from robustrel.structures.affine import Affine, MatrixSpec, as_matrix_spec
from robustrel.structures.damping import ModalDamping, RayleighDamping
from robustrel.structures.devices import Device
from robustrel.structures.masses import check_fixed_mass, lowest_mass, singular_mass
from robustrel.structures.structure import Batch, PlantBatch, Structure
from robustrel.uncertainty.domains import Domain
from robustrel.uncertainty.names import check_distinct, check_name

__all__ = ["LinearStructure"]


class LinearStructure(Structure):
    """``M q'' + C q' + K q = B_u u + E w`` with the state ``z = [q, q']``.

    Parameters
    ----------
    mass, stiffness : Affine, callable or array_like
        ``M`` and ``K`` (n, n): an :class:`Affine` in named parameters, a constant matrix, or a
        callable of the batch returning (N, n, n).
    actuators : Affine, callable or array_like, optional
        ``B_u`` (n, r) of r force actuators: how their inputs load the degrees of freedom.
    damping : Affine, callable, array_like, RayleighDamping or ModalDamping, optional
        ``C``; none by default.
    excitation : Affine, callable or array_like, optional
        ``E`` (n, l) for a force excitation ``w``.  Without it the excitation is a ground
        acceleration with influence vector ``ground`` (``E = -M r``, the displacements relative
        to the ground).
    ground : array_like, optional
        The influence vector ``r`` (n,) of a ground acceleration (ones by default).
    devices : sequence of Device, optional
        Control devices (:class:`~robustrel.ActiveTendon`, :class:`~robustrel.ActiveMassDriver`,
        :class:`~robustrel.ActiveBrace`), each one more actuator channel after those of
        ``actuators``; a device's own degrees of freedom come after the structure's (a mass
        driver's moves with the ground under a ground acceleration).
    parameters : sequence of str
        The parameters the callables read (an :class:`Affine` names its own), first in
        :attr:`parameter_names`.
    n_dof, n_actuators : int, optional
        Sizes, needed only when the mass or the actuators are callables.
    domains : mapping name -> Domain, optional
        Physical domains of the parameters (masses > 0, ...); the devices add theirs.
    dof_labels : sequence of str, optional
        A name for each of the structure's degrees of freedom (``"1"``, ``"2"``, ... by
        default), used in mode shapes.

    Notes
    -----
    Responses by name: ``x{i}``, ``v{i}`` (displacement and velocity of degree of freedom
    ``i``, from 1, relative to the ground), ``d{i}`` (``x{i} - x{i-1}``, the drift of story
    ``i`` when the degrees of freedom are floors, ``d1 = x1``), under a ground acceleration
    ``a{i}`` (absolute acceleration), and for actuator ``j`` (from 1) its force ``f{j}`` and,
    for a device, its stroke ``s{j}``; a single degree of freedom also answers to ``x``, ``v``,
    ``d`` and ``a``.
    """

    def __init__(self, mass: Any, stiffness: Any, actuators: Any = None, *, damping: Any = None,
                 excitation: Any = None, ground: Any = None, devices: Sequence[Device] = (),
                 parameters: Sequence[str] = (), n_dof: int | None = None,
                 n_actuators: int | None = None, domains: Mapping[str, Domain] | None = None,
                 dof_labels: Sequence[str] | None = None) -> None:
        self.mass, self.stiffness = as_matrix_spec(mass), as_matrix_spec(stiffness)
        self.actuators = as_matrix_spec(actuators)
        self.damping = (damping if isinstance(damping, RayleighDamping | ModalDamping)
                        else as_matrix_spec(damping))
        self.excitation = as_matrix_spec(excitation)
        n = self.mass.shape[0] if isinstance(self.mass, Affine) else n_dof
        if n is None:
            raise ModelError("a callable mass needs n_dof, the number of degrees of freedom")
        self.n_dof = int(n)
        self.devices = _checked_devices(devices, self.n_dof)
        r = (0 if self.actuators is None else self.actuators.shape[1]
             if isinstance(self.actuators, Affine) else n_actuators)
        if r is None:
            raise ModelError("callable actuators need n_actuators, the number of inputs")
        self._n_forces = int(r)
        self._n_inputs = self._n_forces + len(self.devices)
        if self._n_inputs == 0:
            raise ModelError("a LinearStructure needs actuators (a matrix B_u) or devices")
        _check_shapes(self, self.n_dof, self._n_forces)
        self._own = _own_dofs(self.devices, self.n_dof)
        self.n_total_dof = self.n_dof + sum(d.extra_dofs for d in self.devices)
        if excitation is not None and ground is not None:
            raise ModelError("give excitation (a force input) or ground (an influence vector), "
                             "not both")
        self.ground = None if excitation is not None else _ground(ground, self.n_dof,
                                                                  self.n_total_dof)
        self._parameter_names = _parameter_names(
            parameters, (self.mass, self.stiffness, self.actuators, self.damping,
                         self.excitation, *self.devices))
        self._domains = {k: v for d in self.devices for k, v in d.domains.items()}
        self._domains.update({check_name(k, "parameter name of a domain"): v
                              for k, v in (domains or {}).items()})
        self.dof_labels = _labels(dof_labels, self.n_dof, self.devices)
        if isinstance(self.mass, Affine):
            check_fixed_mass(self.mass, self.dof_labels[:self.n_dof])
        self._outputs = _output_names(self.n_total_dof, self.ground is not None,
                                      self._n_forces, len(self.devices))

    def __repr__(self) -> str:
        devices = f", devices={list(self.devices)}" if self.devices else ""
        return f"LinearStructure(n_dof={self.n_dof}, n_actuators={self._n_inputs}{devices})"

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return self._parameter_names

    @property
    def n_states(self) -> int:
        return 2 * self.n_total_dof

    @property
    def n_inputs(self) -> int:
        return self._n_inputs

    @property
    def output_names(self) -> tuple[str, ...]:
        return self._outputs

    @property
    def domains(self) -> dict[str, Domain]:
        return dict(self._domains)

    def physical(self, p: Batch) -> tuple[np.ndarray, list[str]]:
        """The samples inside the parameters' domains whose mass matrix (devices' included) is
        positive definite, and what is wrong with the others.

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        """
        ok, why = super().physical(p)
        if isinstance(self.mass, Affine) and not self.mass.terms:
            return ok, why  # a constant mass was checked when the structure was built
        rows = np.flatnonzero(ok)
        if rows.size:
            sub = {k: (np.asarray(v)[rows] if np.size(v) == ok.size else v)
                   for k, v in p.items()}
            lowest = lowest_mass(self.mass_matrices(sub), _diagonal(self.mass))
            bad = ~(lowest > 0)
            if bad.any():
                ok = ok.copy()
                ok[rows[bad]] = False
                shown = np.nanmin(lowest[bad]) if np.isfinite(lowest[bad]).any() else np.nan
                why = [*why, f"mass matrix not positive definite (smallest eigenvalue "
                             f"{shown:.3g})" if np.isfinite(shown)
                       else "mass matrix with entries that are not finite"]
        return ok, why

    def mass_matrices(self, p: Batch) -> np.ndarray:
        """The mass matrices (N, n, n) of a batch, the devices' masses included (nothing else
        is computed: no damping model, no solve).

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        """
        n, nt = self.n_dof, self.n_total_dof
        M0 = _shaped("mass", self.mass(p), (n, n))
        M = np.zeros((len(M0), nt, nt))
        M[:, :n, :n] = M0
        spare = np.zeros_like(M)
        for device, own in zip(self.devices, self._own, strict=True):
            device.add_terms(p, M, spare, spare, own)
        return M

    @property
    def mode_shape_states(self) -> dict[str, int]:
        """Each degree of freedom's label and the index of its displacement in the state."""
        return {lb: i for i, lb in enumerate(self.dof_labels)}

    def second_order(self, p: Batch) -> tuple[np.ndarray, ...]:
        """``M, C, K`` (N, n, n) and ``B_u`` (N, n, r) of a batch, the devices' degrees of
        freedom and terms included, and ``E`` (N, n, l), or None under a ground acceleration.

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        """
        n, nt = self.n_dof, self.n_total_dof
        M0 = _shaped("mass", self.mass(p), (n, n))
        K0 = _shaped("stiffness", self.stiffness(p), (n, n))
        N = M0.shape[0]
        M, C, K = (np.zeros((N, nt, nt)) for _ in range(3))
        M[:, :n, :n], K[:, :n, :n] = M0, K0
        attached = [(d, own) for d, own in zip(self.devices, self._own, strict=True)
                    if d.extra_dofs]
        for device, own in zip(self.devices, self._own, strict=True):
            if not device.extra_dofs:  # a brace's spring is the building's: damped with it
                device.add_terms(p, M, C, K, own)
        C[:, :n, :n] += self._damping_matrices(p, M[:, :n, :n], K[:, :n, :n])
        for device, own in attached:  # a mass driver brings its own spring and dashpot
            device.add_terms(p, M, C, K, own)
        Bu = np.zeros((N, nt, self._n_inputs))
        if self.actuators is not None:
            Bu[:, :n, :self._n_forces] = _shaped("actuators", self.actuators(p),
                                                 (n, self._n_forces))
        for j, (device, own) in enumerate(zip(self.devices, self._own, strict=True)):
            Bu[:, :, self._n_forces + j] = device.input_column(p, N, nt, own)
        E = None
        if self.excitation is not None:
            E0 = self.excitation(p)
            _shaped("excitation", E0, (n, E0.shape[-1] if E0.ndim == 3 else -1))
            E = np.zeros((E0.shape[0], nt, E0.shape[2]))
            E[:, :n] = E0
        return M, C, K, Bu, E

    def _damping_matrices(self, p: Batch, M: np.ndarray, K: np.ndarray) -> np.ndarray:
        """The damping matrices (N, n, n) of the structure's own degrees of freedom, Rayleigh's
        and modal from the mass and stiffness ``M, K`` the modes see (a brace's included)."""
        n = self.n_dof
        if self.damping is None:
            return np.zeros_like(M)
        if not isinstance(self.damping, RayleighDamping | ModalDamping):
            return _shaped("damping", self.damping(p), (n, n))
        try:
            return self.damping.matrix(p, M, K)
        except np.linalg.LinAlgError:  # a mass matrix that is not positive definite
            raise singular_mass(M, p, self.mass_parameters, self.dof_labels) from None

    @property
    def mass_parameters(self) -> tuple[str, ...]:
        """The parameters the mass matrix reads (the devices' masses included)."""
        names = list(getattr(self.mass, "parameter_names", ()))
        for d in self.devices:
            if d.extra_dofs:
                names += [v for k, v in d.coefficients.items() if k == "mass" and
                          isinstance(v, str)]
        return tuple(dict.fromkeys(names))

    def matrices(self, p: Batch) -> PlantBatch:
        M, C, K, Bu, E = self.second_order(p)
        N, n, r = M.shape[0], self.n_total_dof, self._n_inputs
        try:
            sol = np.linalg.solve(M, np.concatenate([K, C, Bu] + ([E] if E is not None else []),
                                                    axis=2))
        except np.linalg.LinAlgError:
            raise singular_mass(M, p, self.mass_parameters, self.dof_labels) from None
        A = np.zeros((N, 2 * n, 2 * n))
        A[:, :n, n:] = np.eye(n)
        A[:, n:, :n] = -sol[:, :, :n]
        A[:, n:, n:] = -sol[:, :, n:2 * n]
        B = np.zeros((N, 2 * n, r))
        B[:, n:, :] = sol[:, :, 2 * n:2 * n + r]
        if E is None:  # M^-1 (-M r) = -r, exactly
            Ez = np.zeros((N, 2 * n, 1))
            Ez[:, n:, 0] = -self.ground
        else:
            Ez = np.zeros((N, 2 * n, E.shape[2]))
            Ez[:, n:, :] = sol[:, :, 2 * n + r:]
        return PlantBatch(A, B, Ez)

    def outputs(self, p: Batch, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        self.check_outputs(names)
        n = self.n_total_dof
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
            elif nm[0] == "a":  # absolute = relative acceleration + r_i xg'' (the w terms cancel)
                C[:, row, :] = plant.A[:, n + i, :]
                D[:, row, :] = plant.B[:, n + i, :]
            elif i < self._n_forces:  # a force actuator: f{j} = u_j
                D[:, row, i] = 1.0
            else:  # a device's force or stroke
                k = i - self._n_forces
                device, own = self.devices[k], self._own[k]
                rows = (device.force if nm[0] == "f" else device.stroke)(p, N, n, own)
                C[:, row, :n], C[:, row, n:], D[:, row, i] = rows.cq, rows.cv, rows.d
        return C, D


def _parameter_names(given: Sequence[str], specs: Sequence[Any]) -> tuple[str, ...]:
    """The parameters given and those every spec and device reads, each name checked, no two
    folding to one."""
    if isinstance(given, str):
        given = (given,)
    names = [check_name(v, "parameter name") for v in given]
    for spec in specs:
        names += [check_name(v, "parameter name")
                  for v in getattr(spec, "parameter_names", ())]
    out = tuple(dict.fromkeys(names))
    check_distinct(out, "parameter name")
    return out


def _labels(dof_labels: Sequence[str] | None, n: int,
            devices: Sequence[Device]) -> tuple[str, ...]:
    """The labels of the structure's degrees of freedom and then of the devices' own, each one
    that prints, no two folding to one."""
    labels = (tuple(str(i + 1) for i in range(n)) if dof_labels is None
              else tuple(check_name(v, "degree-of-freedom label", identifier=False)
                         if not isinstance(v, int | np.integer) else str(v)
                         for v in dof_labels))
    if len(labels) != n:
        raise ModelError(f"dof_labels has {len(labels)} names for {n} degrees of freedom")
    out = labels + tuple(lb for d in devices for lb in d.extra_labels)
    dup = [lb for i, lb in enumerate(out) if lb in out[:i]]
    if dup:
        raise ModelError(f"degree-of-freedom label {dup[0]!r} is given twice (the devices' "
                         f"own are {[lb for d in devices for lb in d.extra_labels]}); give each "
                         "degree of freedom its own label")
    check_distinct(out, "degree-of-freedom label")
    return out


def _checked_devices(devices: Sequence[Device], n_dof: int) -> tuple[Device, ...]:
    """The devices as a tuple, each a Device acting on the structure's degrees of freedom."""
    if isinstance(devices, Device):
        devices = (devices,)
    out = tuple(devices)
    for d in out:
        if not isinstance(d, Device):
            raise ModelError(f"devices must be Device objects (ActiveTendon, ActiveMassDriver, "
                             f"ActiveBrace), got {d!r} ({type(d).__name__})")
        d.check(n_dof)
    return out


def _own_dofs(devices: Sequence[Device], n_dof: int) -> tuple[tuple[int, ...], ...]:
    """The indices (from 0) of each device's own degrees of freedom, after the structure's."""
    out, nxt = [], n_dof
    for d in devices:
        out.append(tuple(range(nxt, nxt + d.extra_dofs)))
        nxt += d.extra_dofs
    return tuple(out)


def _ground(ground: Any, n_dof: int, n_total: int) -> np.ndarray:
    """The influence vector of a ground acceleration over every degree of freedom (a device's
    own move with the ground)."""
    r = (np.ones(n_dof) if ground is None
         else real_array("ground", ground, f"a vector of {n_dof} numbers").ravel())
    if r.shape != (n_dof,):
        raise ModelError(f"ground must have {n_dof} entries, got {r.shape}")
    return np.concatenate([r, np.ones(n_total - n_dof)])


def _output_names(n: int, ground: bool, n_forces: int, n_devices: int) -> tuple[str, ...]:
    kinds = "xvd" + ("a" if ground else "")
    out = tuple(f"{k}{i + 1}" for k in kinds for i in range(n))
    if n == 1:  # a single degree of freedom answers to x, v, d, a as well
        out += tuple(kinds)
    out += tuple(f"f{j + 1}" for j in range(n_forces + n_devices))
    return out + tuple(f"s{n_forces + j + 1}" for j in range(n_devices))


def _shaped(name: str, value: Any, shape: tuple[int, int]) -> np.ndarray:
    """A batch of matrices (N, rows, columns) from a spec's evaluation, or a ModelError naming
    the matrix when it has another shape (a column count of -1 is not checked)."""
    arr = np.asarray(value, dtype=float)
    rows, cols = shape
    if arr.ndim != 3 or arr.shape[1] != rows or (cols >= 0 and arr.shape[2] != cols):
        want = f"(N, {rows}, {cols if cols >= 0 else 'l'})"
        raise ModelError(f"the {name} matrix came out with shape {arr.shape}; it must be {want} "
                         "for a batch of N samples")
    return arr


def _check_shapes(structure: LinearStructure, n: int, r: int) -> None:
    """A ModelError for an Affine or constant matrix of the wrong shape."""
    expected = {"mass": (n, n), "stiffness": (n, n), "damping": (n, n), "actuators": (n, r),
                "excitation": (n, None)}
    for name, want in expected.items():
        spec = getattr(structure, name)
        if not isinstance(spec, Affine):
            continue
        if spec.shape[0] != want[0] or (want[1] is not None and spec.shape[1] != want[1]):
            shown = f"({want[0]}, {want[1] if want[1] is not None else 'l'})"
            raise ModelError(f"{name} has shape {spec.shape}; with {n} degrees of freedom (the "
                             f"mass matrix's size) it must be {shown}")


def _diagonal(spec: MatrixSpec) -> bool:
    """Whether an Affine matrix is diagonal for every parameter value (then, with the devices'
    diagonal masses, positive definite exactly when its diagonal is positive)."""
    if not isinstance(spec, Affine):
        return False
    return all(np.count_nonzero(m - np.diag(np.diag(m))) == 0
               for m in (spec.constant, *spec.terms.values()))
