"""The first strategies of a FORM analysis: the pilot search and the per-component searches.

A limit state with several components (a stability limit state: one per closed-loop mode) has a
design point per component.  Each component's search starts at the mean (or, where it is flat
there, one standard deviation out); a short screening run of every component comes first, the
runs stepped best first (the next iteration to the search whose tangent plane is nearest, at
the mean the linearised index) under one bound, the best index so far plus the window; only
those that may lie within that window are pursued with the full budget, the constrained
fallback and axis restarts.  Where the limit state offers untracked functions, a cheap pilot
search first finds a failing point, which bounds the best index from the start.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robustrel.plugin import ModelError, ReliabilityProblem

from .ihlrf import Search, SearchOptions, find_design_point
from .search_context import SearchContext, SteppedSearch, StrategyOptions
from .stopping_rules import checks

__all__ = [
    "PilotPoint",
    "component_searches",
    "pilot_search",
    "same_at_mean",
    "screen",
]

#: A search's start: the point, the component's value and gradient there.
Start = tuple[np.ndarray, float, np.ndarray]

#: Two components are one written twice when their values at the mean agree to this relative
#: tolerance (a few hundred round-offs of a value of order one) ...
SAME_VALUE = 1e-10
#: ... and their gradients there to this relative and absolute one (finite differences of
#: one function agree far closer; gradients of two modes differ by far more).
SAME_GRADIENT_RTOL = 1e-6
SAME_GRADIENT_ATOL = 1e-12
#: An axis restart starts at the component's linearised index along the axis, but at least
#: this many standard deviations out (nearer, it would retrace the search from the mean).
RESTART_DISTANCE = 1.0


@dataclass(frozen=True)
class PilotPoint:
    """Outcome of :func:`pilot_search`: the last point, whether the system fails there, or
    whether the steps converged on one untracked surface there, and the steps taken (as many
    points were evaluated)."""

    u: np.ndarray
    failing: bool
    converged: bool
    iterations: int
    messages: tuple[str, ...] = ()


def pilot_search(problem: ReliabilityProblem, g0: np.ndarray, J0: np.ndarray,
                 g_scale: float, options: SearchOptions, *,
                 max_iterations: int = StrategyOptions.screening_iterations) -> PilotPoint:
    """HL-RF steps onto the nearest tangent plane of the limit state's untracked functions
    (:meth:`~robustrel.LimitState.untracked_gradient`), until a point fails or the steps
    converge on one of them.

    At each point every untracked function ``g_k`` gives a tangent plane; the step goes to the
    foot of the plane nearest the mean (of those with the mean on their safe side), so the
    iteration moves towards whichever failure surface its linearisations put nearest, without
    knowing which component each function belongs to.  The steps are cheap (for a stability
    limit state one eigenvalue problem each, no mode tracking) and the point they reach,
    failing or on a surface, bounds the index of the nearest design point from above.  The
    first step uses the components' planes at the mean (``g0``, ``J0``, known already).
    Written here: no library searches a series system over an unlabelled set of surfaces.

    Parameters
    ----------
    problem : ReliabilityProblem
        Offers :meth:`~robustrel.ReliabilityProblem.untracked_gradient_u`; counts every point
        evaluated.
    g0, J0 : (m,) and (m, q) arrays
        Values and u-space Jacobian of the components at the mean (their planes start it).
    g_scale : float
        Scale of the relative residual of the convergence test (``|g(0)|``).
    options : SearchOptions
        Convergence tolerances, and whether to stop at the physical domain's edge.
    max_iterations : int
        Most points evaluated (steps taken); by default FORM's ``screening_iterations``.

    Returns
    -------
    PilotPoint
        The last point, ``failing`` (some untracked function is <= 0 there) or ``converged``
        (on one surface), the steps taken and why it stopped otherwise.
    """
    q = problem.n_random
    u = np.zeros(q)
    g, J = np.asarray(g0, dtype=float), np.asarray(J0, dtype=float)
    for it in range(max_iterations + 1):  # it steps taken, it points evaluated
        if it:
            try:
                g, J = problem.untracked_gradient_u(u)
            except (ModelError, np.linalg.LinAlgError) as exc:  # e.g. a defective matrix
                return PilotPoint(u, False, False, it, (f"no untracked gradient: {exc}",))
            if np.min(g) <= 0:
                return PilotPoint(u, True, False, it)
        norms = np.linalg.norm(J, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            index = np.where((norms > 0) & np.isfinite(g), (g - J @ u) / norms, np.inf)
        index = np.where(index > 0, index, np.inf)  # planes with the mean on their safe side
        k = int(np.argmin(index))
        if not np.isfinite(index[k]):
            return PilotPoint(u, False, False, it, ("no tangent plane has the mean on its safe "
                                                    "side",))
        residual, alignment = checks(u, float(g[k]), J[k], g_scale)
        if it and residual < options.tol_residual and alignment < options.tol_alignment:
            return PilotPoint(u, False, True, it)
        if it == max_iterations:
            break
        u = -index[k] * J[k] / norms[k]
        if options.stop_outside_physical and not problem.is_physical(u[None, :])[0][0]:
            return PilotPoint(u, False, False, it + 1, ("left the physical domain",))
    return PilotPoint(u, False, False, max_iterations, (f"reached {max_iterations} steps",))


def same_at_mean(g0: np.ndarray, J0: np.ndarray, i: int, j: int) -> bool:
    """Whether components ``i`` and ``j`` have the same value and gradient at the mean (one
    component written twice: it is searched once).

    Parameters
    ----------
    g0, J0 : (m,) and (m, q) arrays
        The components' values and u-space Jacobian at the mean.
    i, j : int
        The components compared.
    """
    return bool(abs(g0[j] - g0[i]) <= SAME_VALUE * max(1.0, abs(g0[i]))
                and np.allclose(J0[j], J0[i], rtol=SAME_GRADIENT_RTOL, atol=SAME_GRADIENT_ATOL))


def _distinct(g0: np.ndarray, J0: np.ndarray) -> list[int]:
    """Indices of components that differ from every earlier one at the mean."""
    keep: list[int] = []
    for j in range(len(g0)):
        if not any(same_at_mean(g0, J0, i, j) for i in keep):
            keep.append(j)
    return keep


def starting_points(ctx: SearchContext) -> tuple[dict[int, Start], dict[int, float]]:
    """Where each distinct component's search starts, and its linearised index there.

    A search starts at the mean or, for a component flat there (a kink of ``min``, a
    symmetric limit state), at the lowest of its values one standard deviation out along the
    coordinate half-axes; a component flat there too is not searched (with a message).

    Parameters
    ----------
    ctx : SearchContext
        The search.

    Returns
    -------
    starts : dict component -> (u, g, gradient)
    linearised : dict component -> index
    """
    q = ctx.problem.n_random
    comps = _distinct(ctx.g0, ctx.J0)
    scale = np.max(np.abs(ctx.J0), axis=1, keepdims=True)  # (no overflow of the squares)
    with np.errstate(invalid="ignore"):
        norms = scale[:, 0] * np.linalg.norm(ctx.J0 / np.where(scale > 0, scale, 1.0), axis=1)
    start: dict[int, Start] = {}
    lin: dict[int, float] = {}
    flat = [j for j in comps if norms[j] == 0 or not np.isfinite(norms[j])]
    if flat:
        axes = np.vstack([np.eye(q), -np.eye(q)])
        G1 = ctx.problem.g_u(axes)
    for j in comps:
        if j not in flat:
            start[j] = (np.zeros(q), float(ctx.g0[j]), ctx.J0[j])
            lin[j] = ctx.g0[j] / norms[j]
            continue
        i = int(np.argmin(G1[:, j]))
        gs, Js = ctx.gradient_at(axes[i], j)
        ng = float(np.linalg.norm(Js))
        if ng == 0 or not np.isfinite(ng):
            ctx.log.note(f"component {j} ({ctx.label(j)}): zero gradient at the mean and one "
                         "standard deviation out, not searched")
            continue
        start[j] = (axes[i].copy(), gs, Js)
        lin[j] = abs(gs - float(Js @ axes[i])) / ng
        ctx.log.note(f"component {j} ({ctx.label(j)}): zero gradient at the mean; searched "
                     f"from u = {axes[i].tolist()}")
    return start, lin


def piloted(ctx: SearchContext, order: list[int], start: dict[int, Start],
            best: float) -> tuple[float, list[int]]:
    """The pilot search (see ``FORMBackend(pilot=...)``): the bound its point gives on the
    best index, and the component order with the component failing there first (its start
    moved to the point).

    Parameters
    ----------
    ctx : SearchContext
        The search (the pilot's record goes to its log).
    order : list of int
        Components in the order they would be searched.
    start : dict
        Their starts (changed in place for the component failing at the pilot's point).
    best : float
        The bound known so far.

    Returns
    -------
    best : float
    order : list of int
    """
    problem, opts = ctx.problem, ctx.search
    n0 = problem.n_evaluations
    scale = max(float(np.min(np.abs(ctx.g0))), 1e-300)
    pilot = pilot_search(problem, ctx.g0, ctx.J0, scale, opts,
                         max_iterations=ctx.strategy.screening_iterations)
    record = {"beta": float(np.linalg.norm(pilot.u)), "failing": pilot.failing,
              "converged": pilot.converged, "steps": pilot.iterations,
              "messages": list(pilot.messages)}
    ctx.log.pilot = record
    if pilot.failing or pilot.converged:
        gs, Js = problem.gradient_u(pilot.u, step=opts.gradient_step)
        j = int(np.argmin(gs))
        record["component"] = j
        if not (np.isfinite(gs[j]) and np.all(np.isfinite(Js[j]))):
            record["messages"].append("no finite value or gradient at the pilot's point")
        elif j not in order:  # max_components left it out: its point bounds nothing here
            record["messages"].append(f"component {j} fails there but is not searched")
        else:
            start[j] = (pilot.u.copy(), float(gs[j]), Js[j])
            order = [j] + [k for k in order if k != j]
            if float(gs[j]) <= opts.tol_residual * ctx.scale(j):
                best = min(best, float(np.linalg.norm(pilot.u)))  # the system fails there
    record["evaluations"] = problem.n_evaluations - n0
    return best, order


def component_searches(ctx: SearchContext, *, best: float = np.inf) -> None:
    """A design point per distinct component, added to ``ctx.found``.

    Phase 1, screening (:func:`screen`): a short HL-RF run on every candidate component, the
    runs stepped best first, each stopped before it wanders beyond the window of the best point
    so far.  None is skipped for its linearised index: the tangent plane at the mean can put a
    design point far beyond where it is, so only the search itself rules a component out, and
    only where the planes of two iterates agree on it (:func:`~.search_context.far_verdict`).
    Phase 2: the unconverged ones, nearest (tangent-plane estimate) first, resumed with the full
    budget, the fallback and, unless their planes ruled them out, restarts along the axes of
    steepest descent.

    Parameters
    ----------
    ctx : SearchContext
        The search.
    best : float
        A bound on the best index known already (the nested search's caller has one).
    """
    problem, strategy = ctx.problem, ctx.strategy
    start, lin = starting_points(ctx)
    nested = set(problem.nested_components)  # (searched as their own limit state's)
    order = sorted((j for j in lin if j not in nested), key=lambda j: abs(lin[j]))
    if strategy.max_components is not None:
        order = order[: strategy.max_components]
    if (strategy.pilot and len(order) > 1 and not np.isfinite(best)
            and problem.has_exact_gradient and problem.has_untracked_gradient
            and ctx.g0.min() > 0):
        best, order = piloted(ctx, order, start, best)
    first, best = screen(ctx, order, start, best)
    for j in sorted(first, key=lambda j: first[j].predicted_beta):
        s = _pursue(ctx, j, first[j], lin[j], best)
        if s is not None:
            ctx.found.append((j, s))
            if s.converged:
                best = min(best, s.beta)
    ctx.log.linearised_beta = {ctx.label(j): float(b) for j, b in lin.items()}
    ctx.log.g_mean = ctx.g0.tolist()


def screen(ctx: SearchContext, order: list[int], start: dict[int, Start],
           best: float) -> tuple[dict[int, Search], float]:
    """Phase 1: every component's short search, best first, under one bound.

    Every component is a search in progress (:class:`~.search_context.SteppedSearch`); the
    next iteration always goes to the one whose current tangent plane puts its design point
    nearest (at the mean, its linearised index: the least damped and fastest-moving modes of
    a stability limit state first; ties in ``order``), so the nearest point converges early
    and its index, plus the window, bounds every other search from then on.  A search ends
    converged, outside the physical domain, stalled, when its planes put its design point
    beyond the bound (:func:`~.search_context.far_verdict`), or after
    ``screening_iterations``.  The order decides only when a search's turn comes, never
    whether it has one.

    Parameters
    ----------
    ctx : SearchContext
        The search.
    order : list of int
        The components, in the order that breaks ties.
    start : dict
        Their starts.
    best : float
        The bound known so far.

    Returns
    -------
    searches : dict component -> Search
    best : float
    """
    budget, window = ctx.strategy.screening_iterations, ctx.strategy.window
    runs = {j: SteppedSearch(ctx, j, *start[j]) for j in order}
    rank = {j: i for i, j in enumerate(order)}
    active = list(order)
    first: dict[int, Search] = {}
    while active:
        j = min(active, key=lambda k: (runs[k].estimate, rank[k]))
        run = runs[j]
        run.step(best + window)
        if run.finished or run.iterations >= budget:
            active.remove(j)
            first[j] = run.outcome()
            if first[j].converged:
                best = min(best, first[j].beta)
    return {j: first[j] for j in order}, best


def _pursue(ctx: SearchContext, j: int, s: Search, lin: float, best: float) -> Search | None:
    """Phase 2 for one screened component: its search as it is when converged, resumed when
    it may matter, None (with a message) when it cannot."""
    if s.converged:
        return s
    if s.outside or s.abandoned:
        ctx.log.note(f"component {j} ({ctx.label(j)}): not pursued: {s.messages[-1]}")
        return None
    window = ctx.strategy.window
    if min(s.beta, s.predicted_beta) > best + window:  # beyond the window, and so its plane
        ctx.log.note(f"component {j} ({ctx.label(j)}): abandoned, its design point lies beyond "
                     f"beta = {s.predicted_beta:.3g} > {best:.3g} + {window:g}")
        return None
    s = ctx.search_from(j, s.u, s.g, s.grad, limit=best + window)
    if s.converged:
        return s
    if s.abandoned:  # its planes put the design point beyond the window
        ctx.log.note(f"component {j} ({ctx.label(j)}): not pursued further: {s.messages[-1]}")
        return None
    q = ctx.problem.n_random
    for axis in np.argsort(-np.abs(ctx.J0[j]))[: ctx.strategy.n_restarts]:
        u0 = np.zeros(q)
        u0[axis] = -np.sign(ctx.J0[j, axis]) * max(abs(lin), RESTART_DISTANCE)
        gs, Js = ctx.gradient_at(u0, j)
        s2 = find_design_point(ctx.problem, j, u0, gs, Js, ctx.scale(j), ctx.search,
                               max_iterations=ctx.strategy.screening_iterations,
                               fallback=False)
        if s2.converged:
            return s2
    return s
