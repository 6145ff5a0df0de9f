"""Every design point of a limit state: the strategies of a FORM analysis in their order.

:func:`search_design_points` runs, on one :class:`~.search_context.SearchContext`, the
per-component searches (with the pilot), then the screen for further design points of one
function, the saddle restarts, the probe restarts, the nested probes and the directional
check, each adding the design points it finds.
"""

from __future__ import annotations

import numpy as np

from robustrel.plugin import ReliabilityProblem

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


def _nested_search(search: SearchOptions) -> InnerSearch:
    """The search a nested probe runs on the nested problem: these tolerances, its own
    strategy and bound."""
    def run(inner: ReliabilityProblem, strategy: StrategyOptions,
            best: float) -> list[tuple[int, Search]]:
        return search_design_points(inner, search, strategy, best=best).found
    return run


def search_design_points(problem: ReliabilityProblem, search: SearchOptions,
                         strategy: StrategyOptions, *, best: float = np.inf) -> SearchContext:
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

    Returns
    -------
    SearchContext
        With every search kept (``found``) and the log of what was done.
    """
    ctx = SearchContext.at_mean(problem, search, strategy)
    component_searches(ctx, best=best)
    ctx.found += multiple_design_points(ctx)
    if strategy.saddle_check:
        ctx.found += saddle_restarts(ctx)
    screened = {r["component"] for r in ctx.log.multiple_points or ()}
    q_big = problem.n_random > AXES_MAX
    directional = (strategy.n_directions is None and not q_big) or bool(strategy.n_directions)
    if strategy.n_directions is None and q_big:
        ctx.log.directional_check = {"skipped": f"{problem.n_random} random variables > "
                                                f"{AXES_MAX}; give n_directions to run it"}
    best_found = ctx.best_beta()
    axes = (AxisBatch.evaluate(problem, 0.95 * best_found)
            if np.isfinite(best_found) and (strategy.n_probes or directional) and not q_big
            else None)
    if strategy.n_probes:  # the screen's half-axes cover the probes of its components
        ctx.found += probe_restarts(ctx, axes, skip=screened)
    if strategy.use_nested:
        ctx.found += nested_probes(ctx, _nested_search(search))
    if directional:
        ctx.found += directional_check(ctx, axes)
    return ctx
