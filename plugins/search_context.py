"""What the design-point strategies share while they run: the problem, the options, the
values at the mean, the searches so far and the log of what was done.

One :class:`SearchContext` goes through every strategy of one analysis (the pilot, the
component searches, the restarts and the directional check) instead of lists and dicts passed
around to be filled in; :meth:`SearchLog.to_diagnostics` turns the log into the JSON-ready
diagnostics of the result.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robustrel.plugin import ReliabilityProblem

from .ihlrf import Search, SearchOptions

__all__ = ["SearchContext", "SearchLog", "StrategyOptions"]


@dataclass(frozen=True)
class StrategyOptions:
    """The options of the strategies around the searches (see :class:`FORMBackend` for what
    each does)."""

    max_components: int | None = None
    n_restarts: int = 2
    screening_iterations: int = 10
    window: float = 3.0
    n_directions: int | None = None
    use_nested: bool = True
    n_probes: int = 2
    saddle_check: bool = True
    hessian_step: float = 1e-3
    pilot: bool = True
    #: Screen for further design points of a component (see
    #: :mod:`~robustrel.plugins.multiple_design_points`): ``"auto"`` for a limit state that is
    #: one black-box function, ``"all"`` for every component, ``"off"``.
    multiple_points: str = "auto"
    #: Whether the analysis takes the whole Hessian at the design points anyway (SORM).
    needs_hessian: bool = False


@dataclass
class SearchLog:
    """What the strategies did, for the result's messages and diagnostics."""

    messages: list[str] = field(default_factory=list)
    #: Component label -> linearised reliability index at the mean.
    linearised_beta: dict[str, float] = field(default_factory=dict)
    g_mean: list[float] = field(default_factory=list)
    pilot: dict[str, Any] | None = None
    nested_pilot: dict[str, Any] | None = None
    saddle_restarts: list[dict[str, Any]] | None = None
    probe_restarts: list[dict[str, Any]] | None = None
    nested_probes: list[dict[str, Any]] | None = None
    directional_check: dict[str, Any] | None = None
    multiple_points: list[dict[str, Any]] | None = None

    def note(self, message: str) -> None:
        """Add a plain-language message.

        Parameters
        ----------
        message : str
            The message.
        """
        self.messages.append(message)

    def to_diagnostics(self) -> dict[str, Any]:
        """The JSON-ready diagnostics (the records that were made, by name)."""
        out: dict[str, Any] = {}
        for name in ("pilot", "nested_pilot"):
            if getattr(self, name) is not None:
                out[name] = getattr(self, name)
        out["linearised_beta"] = dict(self.linearised_beta)
        out["g_mean"] = list(self.g_mean)
        for name in ("saddle_restarts", "multiple_points", "probe_restarts", "nested_probes",
                     "directional_check"):
            if getattr(self, name) is not None:
                out[name] = getattr(self, name)
        return out


@dataclass
class SearchContext:
    """One analysis' design-point search in progress.

    Attributes
    ----------
    problem : ReliabilityProblem
        The analysis' problem (counts every evaluation).
    search : SearchOptions
        Tolerances and budgets of each search.
    strategy : StrategyOptions
        The options of the strategies.
    g0, J0 : (m,) and (m, q) arrays
        The components' values and u-space Jacobian at the mean.
    found : list of (component, Search)
        Every search kept so far, in the order found.
    log : SearchLog
        What was done.
    """

    problem: ReliabilityProblem
    search: SearchOptions
    strategy: StrategyOptions
    g0: np.ndarray
    J0: np.ndarray
    found: list[tuple[int, Search]] = field(default_factory=list)
    log: SearchLog = field(default_factory=SearchLog)

    @classmethod
    def at_mean(cls, problem: ReliabilityProblem, search: SearchOptions,
                strategy: StrategyOptions) -> SearchContext:
        """A context with the values and Jacobian at the mean (one gradient evaluation).

        Parameters
        ----------
        problem : ReliabilityProblem
            The analysis' problem.
        search : SearchOptions
            Tolerances and budgets.
        strategy : StrategyOptions
            The options of the strategies.

        Returns
        -------
        SearchContext
        """
        g0, J0 = problem.gradient_u(np.zeros(problem.n_random), step=search.gradient_step)
        return cls(problem, search, strategy, np.asarray(g0, dtype=float),
                   np.asarray(J0, dtype=float))

    def label(self, j: int) -> str:
        """What component ``j`` is."""
        return self.problem.component_labels[j]

    def scale(self, j: int) -> float:
        """Scale of component ``j``'s relative residual: ``|g_j(0)|``."""
        return max(abs(float(self.g0[j])), 1e-300)

    def converged(self) -> list[tuple[int, Search]]:
        """The converged searches so far."""
        return [(j, s) for j, s in self.found if s.converged]

    def best_beta(self) -> float:
        """The smallest index of a converged search so far (inf if none)."""
        return min((s.beta for _, s in self.found if s.converged), default=float("inf"))

    def known(self, j: int) -> list[np.ndarray]:
        """The converged points of component ``j`` so far."""
        return [s.u for jj, s in self.found if jj == j and s.converged]

    def gradient_at(self, u: np.ndarray, j: int) -> tuple[float, np.ndarray]:
        """Component ``j``'s value and gradient at ``u``."""
        g, J = self.problem.gradient_u(u, step=self.search.gradient_step, components=[j])
        return float(g[0]), J[0]
