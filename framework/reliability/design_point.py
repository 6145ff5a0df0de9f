"""A design point: where a search found the most probable failure of a limit-state component,
in standard and physical space, with its squared importance factors.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from robustrel.errors import ResultError
from robustrel.reliability.records import (
    ValueRecord,
    frozen_array,
    frozen_mapping,
    jsonable,
    names_of,
    unjson,
    unjson_float,
)

__all__ = ["DesignPoint"]


@dataclass(frozen=True, kw_only=True, eq=False)
class DesignPoint(ValueRecord):
    """A most probable failure point of one limit-state component.

    Attributes
    ----------
    u, x : ndarray
        The point in standard normal space (n_random,) and in physical space (n_parameters,).
    alpha : ndarray
        Unit vector from the origin towards failure, ``u = beta * alpha`` at convergence.
    beta : float
        Distance of the design point from the origin (FORM reliability index).
    importance : mapping name -> float
        Squared importance factors ``alpha_i**2`` of the random parameters (they sum to 1).
    component : int
        Index of the limit-state component this point belongs to.
    label : str
        What the component is (for a stability limit state: the mode it destabilises).
    probability : float
        FORM probability ``Phi(-beta)`` of this component, or its SORM value where SORM ran.
    residual : float
        ``|g(u*)|`` relative to ``|g(0)|``.
    alignment : float
        ``1 - |alpha . u*| / |u*|``; 0 when u* is parallel to the gradient.
    converged : bool
        Whether both checks passed.
    physical : bool
        False when x lies outside the physical domain of the model (e.g. a negative mass).
    details : mapping
        Anything else the back-end wants a reader to see (curvatures, mode frequency, ...).
    names : tuple of str
        Names of the parameters in the order of ``x`` (empty in records written without them);
        :attr:`coordinates` pairs them with ``x``.
    """

    u: np.ndarray
    x: np.ndarray
    alpha: np.ndarray
    beta: float
    importance: Mapping[str, float]
    component: int = 0
    label: str = ""
    probability: float = float("nan")
    residual: float = 0.0
    alignment: float = 0.0
    converged: bool = True
    physical: bool = True
    details: Mapping[str, Any] = field(default_factory=dict)
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in ("u", "x", "alpha"):
            object.__setattr__(self, name, frozen_array(getattr(self, name)))
        object.__setattr__(self, "importance", frozen_mapping(self.importance))
        object.__setattr__(self, "details", frozen_mapping(self.details))
        object.__setattr__(self, "beta", float(self.beta))
        names = (self.names,) if isinstance(self.names, str) else self.names
        object.__setattr__(self, "names", tuple(str(n) for n in names))
        if self.names and len(self.names) != self.x.size:
            raise ResultError(f"design point: {len(self.names)} names {self.names} for "
                              f"{self.x.size} physical coordinates x; give one name per entry")

    def __repr__(self) -> str:
        return (f"DesignPoint(component={self.component}, label={self.label!r}, "
                f"beta={self.beta:.4f}, converged={self.converged})")

    @property
    def coordinates(self) -> dict[str, float]:
        """Physical coordinates ``x`` by parameter name (``x[i]`` where names are unknown)."""
        names = self.names or names_of(self.importance, self.x.size, "x")
        return dict(zip(names, map(float, self.x), strict=True))

    @property
    def standard_coordinates(self) -> dict[str, float]:
        """Standard normal coordinates ``u`` by random parameter name."""
        return dict(zip(names_of(self.importance, self.u.size, "u"), map(float, self.u),
                        strict=True))

    def describe(self) -> str:
        """Several lines: where the point lies (by name), its importance factors and the
        details' scalar values (long arrays such as gradients and Hessians only by name)."""
        from robustrel.reliability.result_text import describe_point

        return describe_point(self)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return {f.name: jsonable(getattr(self, f.name)) for f in fields(self)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> DesignPoint:
        """Inverse of :meth:`to_dict` (a record without ``names`` gets none).

        Parameters
        ----------
        d : mapping
            A record as :meth:`to_dict` writes it.
        """
        kw = dict(d)
        for k in ("beta", "probability", "residual", "alignment"):
            if k in kw:
                kw[k] = unjson_float(kw[k])
        if "details" in kw:
            kw["details"] = unjson(kw["details"])
        return cls(**kw)
