"""What the design-point strategies share while they run: the problem, the options, the
values at the mean, the searches so far and the log of what was done.

One :class:`SearchContext` goes through every strategy of one analysis (the pilot, the
component searches, the restarts and the directional check) instead of lists and dicts passed
around to be filled in; :meth:`SearchLog.to_diagnostics` turns the log into the JSON-ready
diagnostics of the result.  :meth:`SearchContext.search_from` is the search the strategies run
when a bound on the index may end it: iHL-RF one iteration at a time, so that the tangent
planes of successive iterates are kept and a search is given up for them only where they
agree (:func:`far_verdict`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robustrel.plugin import ReliabilityProblem

from .ihlrf import Search, SearchOptions, find_design_point
from .options import NOT_AN_OPTION
from .stopping_rules import checks, plane_index

__all__ = ["SearchContext", "SearchLog", "SteppedSearch", "StrategyOptions", "far_verdict"]

#: An iterate's radius ``|u|`` and the index of its tangent plane (where the plane puts the
#: design point).
Plane = tuple[float, float]


def far_verdict(previous: Plane, current: Plane, limit: float) -> str | None:
    """Whether the tangent planes of two successive iterates put the design point beyond
    ``limit``: both do, and the planes are not closing in on the iterates fast enough to meet
    them inside it.

    A search's iterates move out while their planes' indices ``r`` come in; the design point
    is where the two meet, ``r(rho) = rho``.  Two planes seen from iterates well inside the
    limit extrapolate the surface over more than the distance they were sampled across: a
    lightly damped mode's ``-Re lambda`` bends towards the mean, so its planes overshoot by
    far (a plane at the mean at 14.7, at ``|u| = 1.3`` at 7.4, a design point at 2.75).  The
    secant through ``(rho, r - rho)`` of the two iterates estimates where they meet; the
    verdict stands where ``r - rho`` does not fall between them (the planes recede), where the
    later iterate is no farther out (the merit function holds the search back), or where the
    secant meets zero beyond ``limit``.  At the limit's radius itself the secant always agrees
    with the planes, so this only overrules verdicts extrapolated from inside.

    Parameters
    ----------
    previous, current : (float, float)
        ``(|u|, plane index)`` of the earlier and the later iterate.
    limit : float
        The index beyond which a design point does not matter.

    Returns
    -------
    str or None
        The reason to stop, or None to go on.
    """
    (rho0, r0), (rho1, r1) = previous, current
    if not (r0 > limit and r1 > limit):
        return None
    f0, f1 = r0 - rho0, r1 - rho1
    reason = (f"abandoned: the tangent planes at two iterates up to |u| = {rho1:.3g} put the "
              f"design point at beta = {r1:.3g} > {limit:.3g}")
    if f1 >= f0 or rho1 <= rho0:  # the planes recede, or the search is not moving out
        return reason
    meet = rho1 + f1 * (rho1 - rho0) / (f0 - f1)
    return reason + f" (their secant at {meet:.3g})" if meet > limit else None


@dataclass(frozen=True)
class StrategyOptions:
    """The options of the strategies around the searches (see
    :class:`~robustrel.plugins.form_sorm.form.FORMBackend` for what each does): the defaults
    of FORM's options, but for ``needs_hessian``, which the back-end sets itself."""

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
    #: :mod:`~robustrel.plugins.form_sorm.multiple_design_points`): ``"auto"`` for a limit state
    #: that is one black-box function, ``"all"`` for every component, ``"off"``.
    multiple_points: str = "auto"
    #: Whether the analysis takes the whole Hessian at the design points anyway (SORM).
    needs_hessian: bool = field(default=False, metadata=NOT_AN_OPTION)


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

    def search_from(self, j: int, u: np.ndarray, g: float, grad: np.ndarray, *,
                    max_iterations: int | None = None, fallback: bool = True,
                    limit: float = np.inf, avoid: list[np.ndarray] | None = None) -> Search:
        """Component ``j``'s design-point search from ``u`` (value and gradient known), given
        up where its tangent planes put the design point beyond ``limit``
        (:class:`SteppedSearch`, then the constrained fallback from its best iterate when
        asked for, as in one call of :func:`~robustrel.plugins.form_sorm.ihlrf.find_design_point`).

        Parameters
        ----------
        j : int
            The component.
        u, g, grad : (q,) array, float, (q,) array
            The start with its value and gradient.
        max_iterations : int, optional
            HL-RF iterations (``search.max_iterations`` by default).
        fallback : bool
            Whether the constrained optimiser follows an unconverged HL-RF run.
        limit : float
            The index beyond which a design point does not matter (inf: no bound).
        avoid : list of (q,) arrays, optional
            Known design points: a search converging on one of them stops.

        Returns
        -------
        Search
        """
        budget = self.search.max_iterations if max_iterations is None else max_iterations
        run = SteppedSearch(self, j, u, g, grad, avoid=avoid)
        while not run.finished and run.iterations < budget:
            run.step(limit)
        s = run.outcome()
        if not fallback or s.converged or s.outside or s.abandoned:
            return s
        # the constrained optimiser from the best iterate, after one more HL-RF iteration
        # from there (which is how one call reaches it)
        _, ub, gb, gradb = run.best
        f = find_design_point(self.problem, j, ub, gb, gradb, self.scale(j), self.search,
                              max_iterations=1, fallback=True, abandon_beyond=limit,
                              avoid=avoid)
        f.iterations += s.iterations
        f.messages = s.messages + [m for m in f.messages if m != _ONE_STEP]
        return f


#: The message of a call of one iteration that took its step.
_ONE_STEP = "HL-RF reached 1 iterations"


class SteppedSearch:
    """One component's iHL-RF search, taken an iteration at a time.

    Each :meth:`step` is one call of :func:`~robustrel.plugins.form_sorm.ihlrf.find_design_point` of
    one iteration from the current iterate (the same step, evaluations and stopping rules
    within it: the first trial cut at the limit's radius, an iterate beyond the limit, a
    rejected first trial whose plane overshoots too, a known point rejoined, the physical
    domain), and the planes of successive iterates are judged by :func:`far_verdict` instead
    of by two planes in a row alone.  Several searches in progress can so share one bound,
    each stepped when its turn comes (:func:`~robustrel.plugins.form_sorm.search_strategies.
    component_searches`).

    Parameters
    ----------
    ctx : SearchContext
        The search it belongs to.
    j : int
        The component.
    u, g, grad : (q,) array, float, (q,) array
        The start with its value and gradient.
    avoid : list of (q,) arrays, optional
        Known design points: a search converging on one of them stops.
    """

    def __init__(self, ctx: SearchContext, j: int, u: np.ndarray, g: float, grad: np.ndarray,
                 *, avoid: list[np.ndarray] | None = None) -> None:
        self.ctx, self.j, self.avoid = ctx, j, avoid
        self.u, self.g = np.array(u, dtype=float), float(g)
        self.grad = np.array(grad, dtype=float)
        self.iterations = 0
        #: (residual + alignment, u, g, gradient) of the best iterate so far.
        self.best: tuple[float, np.ndarray, float, np.ndarray] = (np.inf, self.u, self.g,
                                                                  self.grad)
        #: The finished search (converged, stopped by a rule, stalled), None while going on.
        self.result: Search | None = None
        self._latest: Search | None = None

    @property
    def finished(self) -> bool:
        """Whether the search has ended (converged, given up, stalled or outside)."""
        return self.result is not None

    @property
    def estimate(self) -> float:
        """Where the current iterate's tangent plane puts the design point (inf if flat)."""
        r = plane_index(self.u, self.g, self.grad)
        return r if np.isfinite(r) else float("inf")

    def step(self, limit: float) -> None:
        """One iteration, given up where the planes put the design point beyond ``limit``.

        Parameters
        ----------
        limit : float
            The index beyond which a design point does not matter.
        """
        ctx, opts = self.ctx, self.ctx.search
        plane = (float(np.linalg.norm(self.u)), self.estimate)
        s = find_design_point(ctx.problem, self.j, self.u, self.g, self.grad, ctx.scale(self.j),
                              opts, max_iterations=1, fallback=False, abandon_beyond=limit,
                              avoid=self.avoid)
        self.iterations += 1
        s.messages = [m for m in s.messages if m != _ONE_STEP]
        if (s.converged or s.outside or s.abandoned or s.stalled
                or np.array_equal(s.u, self.u)):  # (the last: a flat point)
            self.result = _with_iterations(s, self.iterations)
            return
        self.u, self.g, self.grad, self._latest = s.u, s.g, s.grad, s
        if s.residual + s.alignment < self.best[0]:
            self.best = (s.residual + s.alignment, s.u, s.g, s.grad)
        if s.residual < opts.tol_residual and s.alignment < opts.tol_alignment:
            s.converged = True  # (the next iteration's check, which costs nothing)
            self.iterations += 1
            self.result = _with_iterations(s, self.iterations)
            return
        why = far_verdict(plane, (s.beta, s.predicted_beta), limit)
        if why:
            s.abandoned, s.messages = True, [why]
            self.result = _with_iterations(s, self.iterations)

    def outcome(self) -> Search:
        """The search as it stands: the finished one, or the latest iterate (unconverged)."""
        if self.result is not None:
            return self.result
        if self._latest is None:  # no iteration taken
            residual, alignment = checks(self.u, self.g, self.grad, self.ctx.scale(self.j))
            return Search(self.u, self.g, self.grad, 0, False, residual, alignment, "iHL-RF",
                          ["no iteration taken"])
        return _with_iterations(self._latest, self.iterations,
                                [f"HL-RF reached {self.iterations} iterations"])


def _with_iterations(s: Search, iterations: int, messages: list[str] | None = None) -> Search:
    """``s`` as the outcome of a whole stepped search."""
    s.iterations = iterations
    if messages is not None:
        s.messages = messages
    return s
