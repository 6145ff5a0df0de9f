"""The ``[structure]`` table of a problem file: a shear building or a general ``M, C, K``
structure with its devices, checked into a plain record and then built: a
:class:`~robustrel.ShearBuilding` called with the table's keys, or a
:class:`~robustrel.LinearStructure`."""

from __future__ import annotations

import dataclasses
from collections.abc import Collection
from dataclasses import dataclass
from typing import Any

import numpy as np

from robustrel.problem_files.checks import Checker, Entry
from robustrel.problem_files.expressions import Expression
from robustrel.problem_files.matrices import EntryParts, build_matrix, entry_parts
from robustrel.problem_files.state_space import (
    STATE_SPACE_KEYS,
    StateSpaceRecord,
    build_state_space,
    check_state_space,
)
from robustrel.problem_files.text import Path
from robustrel.structures.damping import ModalDamping, RayleighDamping
from robustrel.structures.devices import ActiveBrace, ActiveMassDriver, ActiveTendon, Device
from robustrel.structures.linear_structure import LinearStructure
from robustrel.structures.shear_building import ShearBuilding
from robustrel.structures.structure import Structure
from robustrel.uncertainty.domains import Domain

__all__ = ["DEVICES", "STRUCTURE_KINDS", "StructureRecord", "build_structure",
           "check_structure"]

Parts = EntryParts

#: The kinds of structure and their keys.
STRUCTURE_KINDS: dict[str, tuple[str, ...]] = {
    "shear_building": ("kind", "mass", "stiffness", "damping", "devices", "dof_labels"),
    "linear": ("kind", "mass", "stiffness", "damping", "actuators", "excitation", "ground",
               "devices", "dof_labels"),
    "state_space": STATE_SPACE_KEYS,
}
#: The kinds of device: required keys, optional keys with their defaults.
DEVICES: dict[str, tuple[tuple[str, ...], dict[str, Any]]] = {
    "active_tendon": (("floor",), {"stiffness": "k_c", "angle": "alpha"}),
    "active_mass_driver": (("floor", "mass"), {"stiffness": 0.0, "damping": 0.0}),
    "active_brace": (("lower", "upper", "stiffness"), {"angle": 0.0}),
}
_DEVICE_CLASSES: dict[str, type[Device]] = {
    "active_tendon": ActiveTendon, "active_mass_driver": ActiveMassDriver,
    "active_brace": ActiveBrace}
_FLOORS = ("floor", "lower", "upper")


@dataclass(frozen=True)
class StructureRecord:
    """A checked ``[structure]`` table (numbers, checked expressions, names; nothing built):
    of a shear building its story values as written (``mass``, ``stiffness`` and story
    ``damping`` lists of entries), of a linear structure its matrices' terms."""

    kind: str
    n_dof: int
    mass: Parts | list[Entry]
    stiffness: Parts | list[Entry]
    damping: Parts | list[Entry] | tuple[Any, ...] | None = None
    actuators: Parts | None = None
    n_forces: int = 0
    excitation: Parts | None = None
    n_excitations: int = 0
    ground: list[float] | None = None
    devices: tuple[tuple[str, dict[str, Any], Path], ...] = ()
    dof_labels: tuple[str, ...] | None = None


def _stories(ck: Checker, table: dict[str, Any], key: str, path: Path, n: int | None,
             parameters: Collection[str]) -> list[Entry] | None:
    value = table.get(key)
    if not isinstance(value, list) or not value or any(isinstance(v, list) for v in value):
        ck.error((*path, key), "must be an array of story values from the ground up, each a "
                                "number, a parameter name or an expression (e.g. "
                                "[\"m1\", \"m2\", \"m3\"])")
        return None
    if n is not None and len(value) != n:
        ck.error((*path, key), f"has {len(value)} story values but mass has {n}; give one per "
                                "story")
        return None
    out = [ck.expression(v, (*path, key, i), parameters) for i, v in enumerate(value)]
    return None if None in out else out  # type: ignore[return-value]


def _plain(v: Entry) -> str | None:
    """The parameter an entry names, when it is just a name."""
    if isinstance(v, Expression) and v.text.strip().isidentifier():
        return v.text.strip()
    return None


def _check_shear(ck: Checker, t: dict[str, Any], path: Path,
                 parameters: Collection[str]) -> StructureRecord | None:
    """The story values as they are written (ShearBuilding builds their matrices, the
    parameters' order and their default domains)."""
    before = ck.count()
    mass = _stories(ck, t, "mass", path, None, parameters)
    n = len(mass) if mass else None
    stiffness = _stories(ck, t, "stiffness", path, n, parameters)
    damping: Any = None
    if isinstance(t.get("damping"), dict) and n is not None:  # Rayleigh or modal
        damping = _damping(ck, t["damping"], (*path, "damping"), n, parameters)
    elif "damping" in t:
        damping = _stories(ck, t, "damping", path, n, parameters)
    if ck.count() > before or mass is None or stiffness is None or n is None:
        return None
    return StructureRecord(kind="shear_building", n_dof=n, mass=mass, stiffness=stiffness,
                           damping=damping)


def _damping(ck: Checker, value: Any, path: Path, n: int,
             parameters: Collection[str]) -> Parts | tuple[Any, ...] | None:
    """A damping matrix, or Rayleigh's ``a0 M + a1 K``, or modal ratios."""
    if isinstance(value, list):
        entries = ck.matrix(value, path, parameters, rows=n, columns=n,
                            what=f"the ({n}, {n}) damping matrix")
        return None if entries is None else entry_parts(entries)
    t = ck.table(value, path, allowed=("kind", "a0", "a1", "ratios"), required=("kind",),
                 what="a damping matrix, or a table with kind = 'rayleigh' or 'modal'")
    if t is None:
        return None
    kind = ck.string(t.get("kind"), (*path, "kind"), choices=("rayleigh", "modal"),
                     what="kind of damping")
    if kind == "rayleigh":
        for k in ("ratios",):
            if k in t:
                ck.error((*path, k), "belongs to modal damping; Rayleigh damping takes a0, a1")
        coefs = []
        for k in ("a0", "a1"):
            v = t.get(k, 0.0)
            coefs.append(ck.name(v, (*path, k), parameters, what="parameter")
                         if isinstance(v, str) else ck.number(v, (*path, k)))
        return None if None in coefs else ("rayleigh", *coefs)
    if kind == "modal":
        for k in ("a0", "a1"):
            if k in t:
                ck.error((*path, k), "belongs to Rayleigh damping; modal damping takes ratios")
        v = t.get("ratios")
        ratios = ([ck.number(v, (*path, "ratios"), low=0.0)] if isinstance(v, int | float)
                  else ck.vector(v, (*path, "ratios"), low=0.0, what="damping ratios >= 0"))
        if ratios is not None and None not in ratios and len(ratios) not in (1, n):
            ck.error((*path, "ratios"), f"has {len(ratios)} ratios for {n} modes; give one "
                                         "for every mode or one per mode")
            return None
        return None if ratios is None or None in ratios else ("modal", ratios)
    return None


def _check_linear(ck: Checker, t: dict[str, Any], path: Path,
                  parameters: Collection[str]) -> StructureRecord | None:
    before = ck.count()
    mass = ck.matrix(t.get("mass"), (*path, "mass"), parameters, what="the mass matrix")
    if mass is None:
        return None
    n = len(mass)
    if len(mass[0]) != n:
        ck.error((*path, "mass"), f"has shape ({n}, {len(mass[0])}); the mass matrix is square")
        return None
    stiffness = ck.matrix(t.get("stiffness"), (*path, "stiffness"), parameters, rows=n,
                          columns=n, what=f"the ({n}, {n}) stiffness matrix")
    damping = _damping(ck, t["damping"], (*path, "damping"), n, parameters) \
        if "damping" in t else None
    actuators = excitation = None
    if "actuators" in t:
        actuators = ck.matrix(t["actuators"], (*path, "actuators"), parameters, rows=n,
                              what=f"the actuators' input matrix B_u ({n} rows, one column per "
                                   "actuator)")
    if "excitation" in t:
        excitation = ck.matrix(t["excitation"], (*path, "excitation"), parameters, rows=n,
                               what=f"the excitation matrix E ({n} rows)")
        if "ground" in t:
            ck.error((*path, "ground"), "give excitation (a force input) or ground (the "
                                         "influence vector of a ground acceleration), not both")
    ground = ck.vector(t["ground"], (*path, "ground"), length=n,
                       what=f"the influence vector of the ground acceleration ({n} numbers)") \
        if "ground" in t else None
    if "actuators" not in t and not t.get("devices"):
        ck.error((*path, "actuators"), "the structure needs actuators (a matrix B_u) or "
                                        "devices ([[structure.devices]])")
    if ck.count() > before or stiffness is None:
        return None
    return StructureRecord(
        kind="linear", n_dof=n, mass=entry_parts(mass), stiffness=entry_parts(stiffness),
        damping=damping, actuators=None if actuators is None else entry_parts(actuators),
        n_forces=0 if actuators is None else len(actuators[0]),
        excitation=None if excitation is None else entry_parts(excitation),
        n_excitations=0 if excitation is None else len(excitation[0]), ground=ground)


def _check_device(ck: Checker, value: Any, path: Path, n: int,
                  parameters: Collection[str]) -> tuple[str, dict[str, Any], Path] | None:
    kinds = tuple(DEVICES)
    kind = value.get("kind") if isinstance(value, dict) else None
    if kind not in DEVICES:
        if isinstance(value, dict):
            ck.string(kind, (*path, "kind"), choices=kinds, what="kind of device")
        else:
            ck.table(value, path, allowed=(), what="a device")
        return None
    required, optional = DEVICES[kind]
    t = ck.table(value, path, allowed=("kind", *required, *optional), required=required)
    if t is None:
        return None
    before = ck.count()
    args: dict[str, Any] = {}
    for key in (*required, *optional):
        v = t.get(key, optional.get(key))
        p = (*path, key)
        if key in _FLOORS:
            low = 0 if key == "lower" else 1
            f = ck.number(v, p, low=low, high=n, integer=True,
                          what=f"a degree of freedom, 1..{n}" + (", 0 the ground" if low == 0
                                                                 else ""))
            args[key] = None if f is None else int(f)
        elif isinstance(v, str):
            args[key] = ck.name(v, p, parameters, what="parameter")
        else:
            args[key] = ck.number(v, p, what="a number or the name of a parameter")
    return None if ck.count() > before else (kind, args, path)


def check_structure(ck: Checker, value: Any, parameters: Collection[str]
                    ) -> StructureRecord | StateSpaceRecord | None:
    """The ``[structure]`` table as a record, or None after recording its errors.

    Parameters
    ----------
    ck : Checker
        Where the errors go.
    value : object
        The table.
    parameters : collection of str
        The file's parameter names.
    """
    path: Path = ("structure",)
    kinds = tuple(STRUCTURE_KINDS)
    if not isinstance(value, dict):
        ck.table(value, path, allowed=(), what="the structure")
        return None
    kind = ck.string(value.get("kind"), (*path, "kind"), choices=kinds, what="kind of structure")
    if kind is None:
        return None
    required = ("A", "B", "E") if kind == "state_space" else ("mass", "stiffness")
    t = ck.table(value, path, allowed=STRUCTURE_KINDS[kind], required=required)
    if t is None or any(k not in t for k in required):
        return None
    if kind == "state_space":
        return check_state_space(ck, t, path, parameters)
    before = ck.count()
    record = (_check_shear if kind == "shear_building" else _check_linear)(ck, t, path,
                                                                           parameters)
    if record is None:
        return None
    n = record.n_dof
    devices = t.get("devices", [])
    if not isinstance(devices, list):
        ck.error((*path, "devices"), "must be an array of tables ([[structure.devices]])")
        devices = []
    checked = [_check_device(ck, d, (*path, "devices", i), n, parameters)
               for i, d in enumerate(devices)]
    labels = None
    if "dof_labels" in t:
        v = t["dof_labels"]
        p = (*path, "dof_labels")
        if not isinstance(v, list) or len(v) != n or not all(isinstance(s, str) for s in v):
            ck.error(p, f"must be an array of {n} strings, one per degree of freedom")
        elif all([ck.label(s, (*p, i), what="degree-of-freedom label")
                  for i, s in enumerate(v)]) and ck.distinct(v, p, what="degree-of-freedom "
                                                                     "label"):
            labels = tuple(v)
    if ck.count() > before:
        return None
    return dataclasses.replace(record, devices=tuple(checked), dof_labels=labels)


def _device(kind: str, args: dict[str, Any]) -> Device:
    cls = _DEVICE_CLASSES[kind]
    floors = [args[k] for k in _FLOORS if k in args]
    return cls(*floors, **{k: v for k, v in args.items() if k not in _FLOORS})


def _story_value(v: Entry, where: str) -> Any:
    """A story value as :class:`~robustrel.ShearBuilding` takes it: a number, a parameter name,
    or an expression as a (1, 1) matrix (an Affine when it is affine in the parameters)."""
    if not isinstance(v, Expression):
        return float(v)
    return _plain(v) or build_matrix([(v, np.ones((1, 1)))], (1, 1), where)


def _stories_of(values: list[Entry], role: str) -> list[Any]:
    return [_story_value(v, f"structure.{role}[{i}]") for i, v in enumerate(values)]


def _damping_spec(damping: Any, n: int) -> Any:
    if damping is None or isinstance(damping, EntryParts):
        return None if damping is None else build_matrix(damping, (n, n), "structure.damping")
    if damping[0] == "rayleigh":
        return RayleighDamping(damping[1], damping[2])
    return ModalDamping(damping[1])


def build_structure(record: StructureRecord | StateSpaceRecord,
                    domains: dict[str, Domain]) -> Structure:
    """The structure of a checked record.

    Parameters
    ----------
    record : StructureRecord or StateSpaceRecord
        The checked ``[structure]`` table.
    domains : mapping name -> Domain
        The physical domains the file gives (they override the shear building's defaults).
    """
    if isinstance(record, StateSpaceRecord):
        return build_state_space(record, domains)
    n = record.n_dof
    devices = tuple(_device(kind, args) for kind, args, _ in record.devices)
    if record.kind == "shear_building":
        damping = record.damping
        return ShearBuilding(
            mass=_stories_of(record.mass, "mass"),  # type: ignore[arg-type]
            stiffness=_stories_of(record.stiffness, "stiffness"),  # type: ignore[arg-type]
            damping=(_stories_of(damping, "damping") if isinstance(damping, list)
                     else _damping_spec(damping, n)),
            devices=devices, dof_labels=record.dof_labels, domains=domains)
    return LinearStructure(
        build_matrix(record.mass, (n, n), "structure.mass"),  # type: ignore[arg-type]
        build_matrix(record.stiffness, (n, n), "structure.stiffness"),  # type: ignore[arg-type]
        None if record.actuators is None else build_matrix(record.actuators,
                                                           (n, record.n_forces),
                                                           "structure.actuators"),
        damping=_damping_spec(record.damping, n),
        excitation=None if record.excitation is None
        else build_matrix(record.excitation, (n, record.n_excitations), "structure.excitation"),
        ground=record.ground, devices=devices, n_dof=n, n_actuators=record.n_forces,
        domains=domains, dof_labels=record.dof_labels)
