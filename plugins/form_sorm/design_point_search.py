"""Every design point of a limit state: the strategies of a FORM analysis in their order.

:func:`search_design_points` runs, on one :class:`~.search_context.SearchContext`, the
per-component searches (with the pilot), then the screen for further design points of one
function, the saddle restarts, the probe restarts, the nested probes and the directional
check, each adding the design points it finds; in a terminal a progress bar names the strategy
running and the evaluations so far (``robustrel.plugin.progress``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from robustrel.plugin import ReliabilityProblem, progress

from .ihlrf import Search, SearchOptions
from .multiple_design_points import multiple_design_points
from .restart_strategies import (
    AXES_MAX,
    AxisBatch,
    InnerSearch,
    directional_check,
    nested_probes,
    probe_restarts,
    saddle_restarts,
)
from .search_context import SearchContext, StrategyOptions
from .search_strategies import component_searches

__all__ = ["search_design_points"]

#: Steps of the progress bar: one as each strategy after the component searches starts (five)
#: and one at the end.
BAR_STEPS = 6


class _NoBar:
    """The bar of a nested search: none (it runs inside a step of the outer search's)."""

    def describe(self, text: str) -> None:
        """Nothing to label.

        Parameters
        ----------
        text : str
            Ignored.
        """

    def update(self, n: float = 1) -> None:
        """Nothing to advance.

        Parameters
        ----------
        n : float
            Ignored.
        """


def _nested_search(search: SearchOptions) -> InnerSearch:
    """The search a nested probe runs on the nested problem: these tolerances, its own
    strategy and bound."""
    def run(inner: ReliabilityProblem, strategy: StrategyOptions,
            best: float) -> list[tuple[int, Search]]:
        return search_design_points(inner, search, strategy, best=best).found
    return run


def nested_design_points(ctx: SearchContext, search: SearchOptions,
                         strategy: StrategyOptions) -> list[tuple[int, Search]]:
    """The design points of the components that are nested failure modes (an RMS limit
    state's instability components), searched as the nested limit state's own analysis would
    (its strategies, from its mean, without a bound: a bound from this problem's points
    abandons the searches whose road to an unstable mode starts away from it).

    A component search from the mean alone can miss them (the road to an unstable mode rarely
    runs straight from the mean); found here, they enter the series system, so that the answer
    holds the nested failure set's probability by construction.

    Parameters
    ----------
    ctx : SearchContext
        The search of the whole problem, after its component searches.
    search : SearchOptions
        Tolerances and budgets of each search.
    strategy : StrategyOptions
        The strategies' options.

    Returns
    -------
    list of (component, Search)
        The converged points, with the components' indices in the whole problem.
    """
    nested = ctx.problem.nested_components
    inner = ctx.problem.nested()
    if inner is None or inner.n_components != len(nested):
        return []
    found = search_design_points(inner, search, replace(strategy, use_nested=False),
                                 show_progress=False).found
    kept = [(nested[j], s) for j, s in found if s.converged and s.beta > 0]
    if kept:
        ctx.log.note(f"searched the {len(nested)} nested failure modes "
                     f"({inner.limit_state.name}) as that limit state's analysis: beta = "
                     + ", ".join(f"{s.beta:.4g}" for _, s in kept))
    return kept


def search_design_points(problem: ReliabilityProblem, search: SearchOptions,
                         strategy: StrategyOptions, *, best: float = np.inf,
                         show_progress: bool = True) -> SearchContext:
    """Search every design point of ``problem`` that matters.

    Parameters
    ----------
    problem : ReliabilityProblem
        The analysis' problem (counts every evaluation).
    search : SearchOptions
        Tolerances and budgets of each search.
    strategy : StrategyOptions
        Which strategies run, and their options.
    best : float
        A bound on the best index known already (a nested search's caller has one).
    show_progress : bool
        Whether a search without a bound shows its progress bar (not when it runs inside
        another search's).

    Returns
    -------
    SearchContext
        With every search kept (``found``) and the log of what was done.
    """
    # a bar for the outer search only (a nested search runs inside one of its steps)
    bars = (progress(BAR_STEPS, "FORM", unit="strategy") if np.isinf(best) and show_progress
            else contextlib.nullcontext(_NoBar()))
    with bars as bar:
        def step(name: str) -> None:
            bar.describe(f"FORM: {name} ({problem.n_evaluations} evaluations)")
            bar.update(1)

        ctx = SearchContext.at_mean(problem, search, strategy)
        bar.describe("FORM: component searches")
        component_searches(ctx, best=best)
        if problem.nested_components and np.isinf(best):
            bar.describe("FORM: the nested failure modes' design points")
            ctx.found += nested_design_points(ctx, search, strategy)
        step("several points of one function")
        ctx.found += multiple_design_points(ctx)
        step("saddle restarts")
        if strategy.saddle_check:
            ctx.found += saddle_restarts(ctx)
        step("axis probes")
        _restarts(ctx, problem, search, strategy, step)
    return ctx


def _restarts(ctx: SearchContext, problem: ReliabilityProblem, search: SearchOptions,
              strategy: StrategyOptions, step: Callable[[str], None]) -> None:
    """The probe restarts, the nested probes and the directional check."""
    screened = {r["component"] for r in ctx.log.multiple_points or ()}
    q_big = problem.n_random > AXES_MAX
    directional = (strategy.n_directions is None and not q_big) or bool(strategy.n_directions)
    if strategy.n_directions is None and q_big:
        ctx.log.directional_check = {"skipped": f"{problem.n_random} random variables > "
                                                f"{AXES_MAX}; give n_directions to run it"}
    best_found = ctx.best_beta()
    axes = (AxisBatch.probing(problem, best_found)
            if np.isfinite(best_found) and (strategy.n_probes or directional) and not q_big
            else None)
    if strategy.n_probes:  # the screen's half-axes cover the probes of its components
        ctx.found += probe_restarts(ctx, axes, skip=screened)
    step("nested probes")
    if strategy.use_nested:
        ctx.found += nested_probes(ctx, _nested_search(search))
    step("directional check")
    if directional:
        ctx.found += directional_check(ctx, axes)
    step("done")
