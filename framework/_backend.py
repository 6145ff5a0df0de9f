"""The back-end base class: the one seam between the core and every uncertainty propagator.

A back-end receives a :class:`~robustrel._problem.ReliabilityProblem` and returns a
:class:`~robustrel._results.ReliabilityResult`.  Subclasses implement ``_analyze``; the public
:meth:`Backend.analyze` (template method) validates, seeds, counts evaluations, times the run and
stamps the bookkeeping, so every back-end is measured the same way.
"""

from __future__ import annotations

import dataclasses
import inspect
import time
from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np

from ._problem import ReliabilityProblem
from ._results import ReliabilityResult
from .errors import AnalysisError, CapabilityError, ModelError

__all__ = ["Backend", "Capabilities"]


@dataclasses.dataclass(frozen=True)
class Capabilities:
    """What a back-end can do.

    Attributes
    ----------
    design_point : finds design points (FORM-like).
    importance_factors : reports squared importance factors.
    rare_events : resolves probabilities far below 1e-3 at a modest cost.
    cdf : produces the distribution function of a scalar response.
    correlated_inputs : handles a ParameterSpace with a copula correlation.
    series_systems : answers for a series system as such (every component's design point, or
        sampling of the exact union); a back-end without it still accepts several components
        but sees only the scalar system value ``min_j g_j``.
    """

    design_point: bool = False
    importance_factors: bool = False
    rare_events: bool = False
    cdf: bool = False
    correlated_inputs: bool = True
    series_systems: bool = False

    def as_list(self) -> list[str]:
        """Names of the capabilities that are present."""
        return [f.name for f in dataclasses.fields(self) if getattr(self, f.name)]


class Backend(ABC):
    """Base class of every back-end.

    Subclasses set the class attributes ``name`` (lower-case id), ``method`` (what is computed)
    and ``capabilities``, take their options as keyword-only ``__init__`` arguments that are only
    stored (as attributes of the same name), and implement :meth:`_analyze`.
    """

    name: ClassVar[str] = ""
    method: ClassVar[str] = ""
    capabilities: ClassVar[Capabilities] = Capabilities()

    def get_options(self) -> dict[str, Any]:
        """The options of this instance, read from the ``__init__`` signature."""
        sig = inspect.signature(type(self).__init__)
        return {n: getattr(self, n) for n in sig.parameters if n != "self"}

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self.get_options().items())
        return f"{type(self).__name__}({opts})"

    def require(self, capability: str) -> None:
        """Raise :class:`CapabilityError` unless this back-end has ``capability``.

        Parameters
        ----------
        capability : str
            A field of :class:`Capabilities`.
        """
        known = [f.name for f in dataclasses.fields(Capabilities)]
        if capability not in known:
            raise CapabilityError(f"unknown capability {capability!r}; use one of {known}")
        if not getattr(self.capabilities, capability):
            raise CapabilityError(
                f"back-end {self.name!r} cannot provide {capability!r}; it offers "
                f"{self.capabilities.as_list()}"
            )

    def analyze(self, problem: ReliabilityProblem, *, seed: int | None = None) -> ReliabilityResult:
        """Run the analysis and return its frozen, fully stamped result.

        Parameters
        ----------
        problem : ReliabilityProblem
        seed : int, optional
            Seed of the random generator handed to ``_analyze`` (sampling back-ends).

        Raises
        ------
        CapabilityError
            If the problem needs something the back-end does not declare.
        AnalysisError
            If the back-end could not produce an answer; ``.result`` holds what it had.
        """
        if not isinstance(problem, ReliabilityProblem):
            raise ModelError(f"analyze expects a ReliabilityProblem, got {type(problem).__name__}")
        if problem.space.correlation is not None and not self.capabilities.correlated_inputs:
            raise CapabilityError(f"back-end {self.name!r} does not handle correlated inputs")
        counted = problem.fresh()  # this analysis' own counter and limit-state memory
        rng = np.random.default_rng(seed)
        t0 = time.perf_counter()
        try:
            result = self._analyze(counted, rng)
        except AnalysisError as exc:
            if exc.result is not None:
                exc.result = self._stamp(exc.result, counted, t0, seed)
            raise
        return self._stamp(result, counted, t0, seed)

    def _stamp(self, result: ReliabilityResult, problem: ReliabilityProblem, t0: float,
               seed: int | None) -> ReliabilityResult:
        return dataclasses.replace(
            result, backend=self.name, n_evaluations=problem.n_evaluations,
            elapsed_s=time.perf_counter() - t0, seed=seed,
            options={k: _plain(v) for k, v in self.get_options().items()},
        )

    @abstractmethod
    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        """Compute the answer.  ``problem`` counts its evaluations; bookkeeping is stamped later."""


def _plain(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    return v
