"""``[structure]`` of kind ``"state_space"``: a first-order model ``z' = A z + B u + E w`` with
named output rows ``y = C z + D u``, its entries numbers or expressions of parameter names,
checked into a record and built as a :class:`~robustrel.StateSpaceStructure`."""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, field
from typing import Any

from robustrel.problem_files.checks import Checker
from robustrel.problem_files.matrices import EntryParts, build_matrix, entry_parts
from robustrel.problem_files.text import Path
from robustrel.structures.state_space import StateSpaceStructure

__all__ = ["STATE_SPACE_KEYS", "StateSpaceRecord", "build_state_space", "check_state_space"]

Parts = EntryParts
#: The keys of a state-space structure.
STATE_SPACE_KEYS = ("kind", "A", "B", "E", "outputs")


@dataclass(frozen=True)
class StateSpaceRecord:
    """A checked state-space ``[structure]``: its matrices' terms and output rows."""

    n_states: int
    n_inputs: int
    n_excitations: int
    A: Parts
    B: Parts
    E: Parts
    outputs: dict[str, tuple[Parts, Parts | None]] = field(default_factory=dict)


def _row(ck: Checker, value: Any, path: Path, parameters: Collection[str],
         n: int) -> Parts | None:
    if not isinstance(value, list):
        ck.error(path, f"must be an array of {n} entries (a row on the states)")
        return None
    entries = ck.matrix([value], path, parameters, columns=n,
                        what=f"a row of {n} entries on the states")
    return None if entries is None else entry_parts(entries)


def _outputs(ck: Checker, value: Any, path: Path, parameters: Collection[str], n: int,
             r: int) -> dict[str, tuple[Parts, Parts | None]] | None:
    if not isinstance(value, dict):
        ck.error(path, "must be a table of responses, each a row on the states or a table "
                       "{ row = [...], feedthrough = [...] }")
        return None
    out: dict[str, tuple[Parts, Parts | None]] = {}
    before = ck.count()
    ck.distinct([*(f"z{i + 1}" for i in range(n)), *value], path, what="response name")
    for name, spec in value.items():
        p = (*path, name)
        if not ck.label(name, p, what="response name", identifier=True):
            continue
        if name.startswith("_") or name in {f"z{i + 1}" for i in range(n)}:
            ck.error(p, f"response name {name!r} must be an identifier not starting with '_' "
                        f"and not a state's own response (z1 .. z{n})")
            continue
        if isinstance(spec, dict):
            t = ck.table(spec, p, allowed=("row", "feedthrough"), required=("row",))
            if t is None or "row" not in t:
                continue
            row = _row(ck, t["row"], (*p, "row"), parameters, n)
            feed = (None if "feedthrough" not in t else
                    ck.matrix([t["feedthrough"]] if isinstance(t["feedthrough"], list)
                              else t["feedthrough"], (*p, "feedthrough"), parameters,
                              columns=r, what=f"a feedthrough of {r} entries on the actuators"))
            if row is not None:
                out[name] = (row, None if feed is None else entry_parts(feed))
        else:
            row = _row(ck, spec, p, parameters, n)
            if row is not None:
                out[name] = (row, None)
    return None if ck.count() > before else out


def check_state_space(ck: Checker, t: dict[str, Any], path: Path,
                      parameters: Collection[str]) -> StateSpaceRecord | None:
    """A state-space ``[structure]`` table as a record, or None after recording its errors.

    Parameters
    ----------
    ck : Checker
        Where the errors go.
    t : dict
        The table.
    path : tuple of str or int
        Its key path.
    parameters : collection of str
        The file's parameter names.
    """
    A = ck.matrix(t.get("A"), (*path, "A"), parameters, what="the state matrix A")
    if A is None:
        return None
    n = len(A)
    if len(A[0]) != n:
        ck.error((*path, "A"), f"has shape ({n}, {len(A[0])}); the state matrix is square")
        return None
    B = ck.matrix(t.get("B"), (*path, "B"), parameters, rows=n,
                  what=f"the actuators' input matrix B ({n} rows, one column per actuator)")
    E = ck.matrix(t.get("E"), (*path, "E"), parameters, rows=n,
                  what=f"the excitation's input matrix E ({n} rows)")
    if B is None or E is None:
        return None
    r = len(B[0])
    outputs = (_outputs(ck, t["outputs"], (*path, "outputs"), parameters, n, r)
               if "outputs" in t else {})
    if outputs is None:
        return None
    return StateSpaceRecord(n, r, len(E[0]), entry_parts(A), entry_parts(B), entry_parts(E),
                            outputs)


def build_state_space(record: StateSpaceRecord, domains: dict[str, Any]) -> StateSpaceStructure:
    """The structure of a checked state-space record.

    Parameters
    ----------
    record : StateSpaceRecord
        The checked table.
    domains : mapping name -> Domain
        The physical domains the file gives.
    """
    n, r = record.n_states, record.n_inputs
    where = "structure.outputs"
    outputs = {name: (build_matrix(row, (1, n), f"{where}.{name}"),
                      None if feed is None else build_matrix(feed, (1, r),
                                                             f"{where}.{name}.feedthrough"))
               for name, (row, feed) in record.outputs.items()}
    return StateSpaceStructure(
        build_matrix(record.A, (n, n), "structure.A"), build_matrix(record.B, (n, r),
                                                                    "structure.B"),
        build_matrix(record.E, (n, record.n_excitations), "structure.E"), outputs=outputs,
        n_states=n, n_inputs=r, domains=domains)
