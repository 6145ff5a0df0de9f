"""What the result records share: read-only values, their JSON form (non-finite floats as the
strings ``"inf"``, ``"-inf"``, ``"nan"``, and back), equality by value, and the names of a
point's coordinates.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np

__all__ = ["ValueRecord", "frozen_array", "frozen_mapping", "jsonable", "names_of", "unjson",
           "unjson_float"]


class ValueRecord:
    """A record that is equal to another of its type when their JSON records are equal (a
    dataclass's own ``==`` would compare arrays and fail)."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        raise NotImplementedError

    def __eq__(self, other: object) -> bool:
        """Equal when the two records hold the same values (arrays entry by entry), as their
        JSON records show them.

        Parameters
        ----------
        other : object
            Another record.
        """
        if type(other) is not type(self):
            return NotImplemented
        return self.to_dict() == other.to_dict()  # type: ignore[attr-defined]


def frozen_array(a: Any) -> np.ndarray:
    """``a`` as a read-only float array."""
    arr = np.array(a, dtype=float)
    arr.setflags(write=False)
    return arr


def frozen_mapping(m: Mapping[str, Any] | None) -> Mapping[str, Any]:
    """``m`` as a read-only mapping (empty for None)."""
    return MappingProxyType(dict(m or {}))


def jsonable(v: Any) -> Any:
    """Turn numpy objects, mappings and non-finite floats into JSON-safe values."""
    if isinstance(v, np.ndarray):
        return [jsonable(x) for x in v.tolist()]
    if isinstance(v, Mapping):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [jsonable(x) for x in v]
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, complex):
        return [jsonable(v.real), jsonable(v.imag)]
    if hasattr(v, "to_dict"):
        return v.to_dict()
    return v


def unjson_float(v: Any) -> Any:
    """A float for the strings :func:`jsonable` writes for non-finite floats; ``v`` otherwise."""
    if isinstance(v, str) and v in ("inf", "-inf", "nan"):
        return float(v)
    return v


def unjson(v: Any) -> Any:
    """Inverse of the non-finite-float encoding of :func:`jsonable`, through nested values."""
    if isinstance(v, Mapping):
        return {k: unjson(x) for k, x in v.items()}
    if isinstance(v, list):
        return [unjson(x) for x in v]
    return unjson_float(v)


def names_of(importance: Mapping[str, float], n: int, letter: str) -> tuple[str, ...]:
    """The random parameters' names (the keys of ``importance``) where there are ``n`` of
    them, else ``letter[i]``."""
    names = tuple(importance)
    return names if len(names) == n else tuple(f"{letter}[{i}]" for i in range(n))
