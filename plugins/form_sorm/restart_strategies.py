"""The strategies of a FORM analysis after the component searches: restarts that look for
further design points, and the directional check for failure nearer the mean.

- **Saddle restarts**: a converged point where a principal curvature has ``1 + beta kappa <= 0``
  is a saddle of ``|u|`` on its surface, not a minimum: searches start on either side of it.
- **Probe restarts**: several local minima of ``|u|`` on one surface (one mode destabilised in
  two ways): searches start from the lowest values at the design point's radius along the
  coordinate half-axes that do not point at a known point.
- **Nested probes**: searches start where the road to the limit state's nested failure modes
  (an RMS limit state's instability) crosses ``g = 0``.
- **Directional check**: the limit state at 0.95 times the best index along the half-axes (and
  quasi-random directions); a failing point there proves a nearer design point exists.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from scipy import stats

from robustrel.plugin import ReliabilityProblem, standard_normal

from .curvatures import hessian, principal_curvatures, smallest_curvature
from .ihlrf import Search, find_design_point
from .search_context import SearchContext, StrategyOptions
from .search_strategies import pilot_search

__all__ = [
    "AxisBatch",
    "directional_check",
    "nested_probes",
    "probe_restarts",
    "saddle_restarts",
    "same_point",
    "sphere_directions",
]

#: Above this many random variables FORM's saddle check finds the most negative curvature by
#: Lanczos iteration instead of taking the whole Hessian (SORM takes it anyway).
FULL_HESSIAN_MAX = 100
#: Above this many random variables the 2 q half-axes of the directional check and of the probes
#: cost more than the searches they guard: the check runs only when asked for, and the probes
#: evaluate values only.
AXES_MAX = 50
#: A direction within this angle of a known design point's leads to that point.
_SAME_DIRECTION = np.cos(np.deg2rad(30.0))
#: Share of a design point's index at which the half-axes are probed (the probe restarts and
#: the directional check): 5 % inside its sphere, so that a failing probe proves a nearer
#: design point beyond the search's tolerance, near enough to see the surface there.
PROBE_SHARE = 0.95
#: Two indices within this relative difference are one for the probes (a design point found
#: twice, or a second one of the same index, differs by round-off): the batch probing below
#: one serves the other.
SAME_INDEX = 1e-9
#: Two searches that end within this share of the index (at least 1) of each other found the
#: same point: far above the searches' tolerances, far below the distance of two minima.
SAME_POINT = 1e-2
#: A design point nearer the mean than this lies on the surface through the mean: it has no
#: sphere to probe.
ON_THE_MEAN = 1e-8
#: Tolerance in ``t`` of :func:`crossing` (13 bisections where there is no slope: 2^-13 <
#: 2.4e-4 < 2^-12): a start that close to the surface is all a search needs.
CROSSING_TOL = 2.4e-4
#: A pilot point on a nested surface is moved out by this share to where it fails.
BEYOND_THE_SURFACE = 1e-3
#: Uniform quantiles of the quasi-random directions are kept this far inside (0, 1) (a Sobol
#: point at 0 has no finite normal quantile).
QUANTILE_CLIP = 1e-12


def same_point(u: np.ndarray, v: np.ndarray) -> bool:
    """Two searches that ended within :data:`SAME_POINT` (1 %) of the index of each other
    found the same point.

    Parameters
    ----------
    u, v : (q,) arrays
        The points.

    Returns
    -------
    bool
    """
    return bool(np.linalg.norm(u - v) <= SAME_POINT * max(1.0, float(np.linalg.norm(u))))


@dataclass(frozen=True)
class AxisBatch:
    """The limit state along the ``2 q`` coordinate half-axes at :data:`PROBE_SHARE` times
    the index ``index`` of a design point, evaluated once for both the probe restarts and the
    directional check (with Jacobians when exact gradients cost no more than values, so that a
    search started at one of the points needs nothing more)."""

    index: float
    radius: float
    points: np.ndarray  # (2q, q)
    g: np.ndarray  # (2q, m)
    jacobian: np.ndarray | None  # (2q, m, q)

    @classmethod
    def probing(cls, problem: ReliabilityProblem, index: float) -> AxisBatch:
        """The batch that probes below the index ``index`` (one call)."""
        q = problem.n_random
        radius = PROBE_SHARE * index
        pts = radius * np.vstack([np.eye(q), -np.eye(q)])
        if problem.has_exact_gradient and q <= AXES_MAX:
            g, J = problem.gradient_u(pts)
            return cls(index, radius, pts, g, J)
        return cls(index, radius, pts, problem.g_u(pts), None)

    def serves(self, index: float) -> bool:
        """Whether this batch probes below the index ``index`` (one within
        :data:`SAME_INDEX` of its own).

        Parameters
        ----------
        index : float
            A design point's index.
        """
        return abs(self.index - index) <= SAME_INDEX * index

    def start(self, ctx: SearchContext, i: int, j: int) -> tuple[np.ndarray, float, np.ndarray]:
        """Point ``i`` with component ``j``'s value and gradient there."""
        if self.jacobian is not None:
            return self.points[i], float(self.g[i, j]), self.jacobian[i, j]
        g, grad = ctx.gradient_at(self.points[i], j)
        return self.points[i], g, grad


def _report(ctx: SearchContext, origin: str, extra: list[tuple[int, Search]]) -> None:
    if extra:
        ctx.log.note(f"restarts from {origin} found further design points: beta = "
                     + ", ".join(f"{s.beta:.4g} (component {j})" for j, s in extra))


def saddle_restarts(ctx: SearchContext) -> list[tuple[int, Search]]:
    """Searches from either side of every converged point within the window that is a saddle
    of ``|u|`` on its surface; each point's Hessian is kept on its search (SORM reuses it).

    Parameters
    ----------
    ctx : SearchContext
        The search.

    Returns
    -------
    list of (component, Search)
        The new design points found.
    """
    converged = ctx.converged()
    if not converged:
        return []
    problem, h = ctx.problem, ctx.strategy.hessian_step
    best = ctx.best_beta()
    extra: list[tuple[int, Search]] = []
    report: list[dict] = []
    for j, s in converged:
        beta = s.beta
        if beta > best + ctx.strategy.window or beta == 0 or not np.all(np.isfinite(s.grad)):
            continue
        if ctx.g0[j] <= 0:
            # the mean fails: the point belongs to the safe set, and several safe-set points
            # do not combine as a union of failure half-spaces (the series system); such a
            # component keeps its one point
            continue
        # beyond FULL_HESSIAN_MAX variables Lanczos' products cost far less than the whole
        # Hessian, whether the gradient is exact or by differences
        if s.hessian is None and (ctx.strategy.needs_hessian
                                  or problem.n_random <= FULL_HESSIAN_MAX):
            s.hessian = hessian(problem, s.u, j, s.grad, h)
        if s.hessian is not None:
            kappa, dirs = principal_curvatures(s.grad, s.hessian)
        else:
            kappa, dirs = smallest_curvature(problem, s.u, j, s.grad, h)
        for k, d in zip(kappa, dirs, strict=True):
            if 1.0 + beta * k > 0:
                continue
            for sign in (1.0, -1.0):
                start = s.u + sign * beta * d
                gs, Js = ctx.gradient_at(start, j)
                s2 = find_design_point(problem, j, start, gs, Js, ctx.scale(j), ctx.search)
                new = s2.converged and not any(same_point(s2.u, o.u)
                                               for _, o in ctx.found + extra)
                report.append({"component": j, "saddle_beta": beta, "kappa": float(k),
                               "beta": s2.beta, "converged": s2.converged, "new": bool(new)})
                if new:
                    extra.append((j, s2))
    ctx.log.saddle_restarts = report
    _report(ctx, "saddle points of |u|", extra)
    return extra


def probe_restarts(ctx: SearchContext, axes: AxisBatch | None,
                   skip: set[int] | frozenset[int] = frozenset()) -> list[tuple[int, Search]]:
    """Further design points of the components already solved.

    For each component with a design point within the window of the best, the component is
    evaluated, in one batch, at :data:`PROBE_SHARE` (0.95) times its design-point radius (for
    the best component: the batch ``axes`` the directional check uses too) along every
    coordinate half-axis that does not point towards a design point already known (angle
    above 30 degrees), and searches start from the ``n_probes`` lowest values.  A search that
    comes near a known design point stops there; a converged point within the window that is
    new is kept.

    Parameters
    ----------
    ctx : SearchContext
        The search.
    axes : AxisBatch or None
        The half-axes probing below the best index, when evaluated already.
    skip : set of int
        Components not probed (the screen of
        :mod:`~robustrel.plugins.form_sorm.multiple_design_points` covered them).

    Returns
    -------
    list of (component, Search)
        The new design points found.
    """
    converged = [(j, s) for j, s in ctx.converged() if j not in skip]
    if not converged or ctx.strategy.n_probes < 1:
        return []
    best, window = ctx.best_beta(), ctx.strategy.window
    extra: list[tuple[int, Search]] = []
    report: list[dict] = []
    for j in dict.fromkeys(j for j, s in converged if s.beta <= best + window):
        known = [s.u for jj, s in converged if jj == j]
        radius = min(float(np.linalg.norm(c)) for c in known)
        if radius <= ON_THE_MEAN:  # the mean lies on the surface: no sphere to probe
            continue
        batch = (axes if axes is not None and axes.serves(radius)
                 else AxisBatch.probing(ctx.problem, radius))
        dirs = np.array([c / np.linalg.norm(c) for c in known])
        unit = batch.points / batch.radius
        fresh = np.flatnonzero((unit @ dirs.T).max(axis=1) < _SAME_DIRECTION)
        # the lowest values near the design-point radius along the other half-axes
        for i in fresh[np.argsort(batch.g[fresh, j])][: ctx.strategy.n_probes]:
            start, g_start, J_start = batch.start(ctx, int(i), j)
            s = ctx.search_from(j, start, g_start, J_start, fallback=False, avoid=known,
                                limit=best + window)
            new = s.converged and s.beta <= best + window and not any(
                same_point(s.u, c) for c in known)
            report.append({"component": j, "start": start.tolist(), "beta": s.beta,
                           "converged": s.converged, "new": bool(new)})
            if new:
                known.append(s.u)
                extra.append((j, s))
    ctx.log.probe_restarts = report
    _report(ctx, "axis probes", extra)
    return extra


def crossing(problem: ReliabilityProblem, up: np.ndarray, j: int, g_mean: float,
             step: float, tol: float = CROSSING_TOL) -> tuple[float, float, np.ndarray | None]:
    """Where component ``j`` crosses zero on the segment ``t up`` from the mean (safe) to the
    failing ``up``, to ``tol`` in ``t``, with the value and gradient there (gradient None if
    not taken).

    Near the road to instability an RMS surface bends sharply, so a search must start close to
    it.  With an exact gradient each evaluation gives value and slope, and Newton steps from
    the latest point with a slope (bisection whenever a step leaves the bracket, or the point
    is flat, as an unstable sample of an RMS limit state is) converge in a few evaluations;
    without one this is bisection, ending on the safe side.

    Parameters
    ----------
    problem : ReliabilityProblem
        Counts the evaluations.
    up : (q,) array
        A failing point.
    j : int
        The component.
    g_mean : float
        Its value at the mean.
    step : float
        Difference step of a gradient without an exact one.
    tol : float
        Tolerance in ``t``.

    Returns
    -------
    t, g, gradient
    """
    lo, hi = 0.0, 1.0  # g(lo up) > 0 >= g(hi up)
    best = (0.0, g_mean, None)
    newton_from: tuple[float, float, float] | None = None  # (t, g, slope)
    exact = problem.has_exact_gradient
    while hi - lo > tol:
        t = 0.5 * (lo + hi)
        if newton_from is not None:
            t0, g_0, s0 = newton_from
            cand = t0 - g_0 / s0
            if lo < cand < hi:
                t = cand
        if exact:
            gv, J = problem.gradient_u(t * up, step=step, components=[j])
            g_t, J_t = float(gv[0]), J[0]
            slope = float(J_t @ up)
        else:
            g_t, J_t, slope = float(problem.g_u((t * up)[None, :])[0, j]), None, 0.0
        if g_t > 0:
            lo = t
        else:
            hi = t
        if g_t > 0 or (exact and slope != 0):
            best = (t, g_t, J_t)
        newton_from = (t, g_t, slope) if slope < 0 else None
        if newton_from is not None and abs(g_t / slope) <= tol:
            break  # the next Newton step would be shorter than the tolerance
    return best


#: Searches the nested failure modes' design points: ``search(problem, strategy, best)``.
InnerSearch = Callable[[ReliabilityProblem, StrategyOptions, float], list[tuple[int, Search]]]


def _nested_probe_points(ctx: SearchContext, inner: ReliabilityProblem, best: float,
                         search: InnerSearch) -> list[np.ndarray]:
    """Failing points of the nested limit state: the pilot's point when its untracked steps
    find one, otherwise the nested design points within this one's window, found by
    component searches without their safety nets."""
    if inner.has_untracked_gradient and inner.has_exact_gradient:
        g_i, J_i = inner.untracked_gradient_u(np.zeros(ctx.problem.n_random))
        if g_i.min() > 0:
            pilot = pilot_search(inner, g_i, J_i, max(float(np.min(np.abs(g_i))), 1e-300),
                                 ctx.search, max_iterations=ctx.strategy.screening_iterations)
            ctx.log.nested_pilot = {"beta": float(np.linalg.norm(pilot.u)),
                                    "failing": pilot.failing, "converged": pilot.converged,
                                    "steps": pilot.iterations}
            if pilot.failing:
                return [pilot.u]
            if pilot.converged:  # on a surface: just beyond it, where it fails
                return [pilot.u * (1.0 + BEYOND_THE_SURFACE)]
    strategy = replace(ctx.strategy, use_nested=False, n_directions=0, n_probes=0,
                       saddle_check=False)
    return [s.u for _, s in search(inner, strategy, best) if s.converged and not s.outside]


def nested_probes(ctx: SearchContext, search: InnerSearch) -> list[tuple[int, Search]]:
    """Searches started where the segment from the mean to a failing point of the nested
    limit state crosses ``g = 0`` (see :meth:`~robustrel.LimitState.nested_failure_modes`).

    Any point that fails the nested limit state fails this one, so the road needs no
    component identity.

    Parameters
    ----------
    ctx : SearchContext
        The search.
    search : callable
        Runs the component searches on the nested problem.

    Returns
    -------
    list of (component, Search)
        The design points found.
    """
    problem = ctx.problem
    inner = problem.nested()
    if inner is None or ctx.g0.min() <= 0:
        return []
    best = ctx.best_beta()
    nested = set(problem.nested_components)  # (their points lie beyond this surface)
    known = [s.u / s.beta for j, s in ctx.found if s.converged and s.beta > 0
             and j not in nested]
    extra: list[tuple[int, Search]] = []
    report: list[dict] = []
    for up in _nested_probe_points(ctx, inner, best, search):
        direction = up / np.linalg.norm(up)
        if any(direction @ k > _SAME_DIRECTION for k in known):
            # the road to this nested point runs through a design point already known
            report.append({"probe_beta": float(np.linalg.norm(up)), "skipped":
                           "within 30 degrees of a design point found"})
            continue
        gp = problem.g_u(up[None, :])[0]
        gp[list(nested)] = np.inf  # the crossing sought is this limit state's own surface
        j = int(gp.argmin())
        if gp[j] > 0:
            continue
        t, g_start, J_start = crossing(problem, up, j, float(ctx.g0[j]), ctx.search.gradient_step)
        start = t * up
        if np.linalg.norm(start) > best + ctx.strategy.window:
            continue
        if J_start is None:
            g_start, J_start = ctx.gradient_at(start, j)
        s = ctx.search_from(j, start, g_start, J_start, limit=best + ctx.strategy.window,
                            avoid=ctx.known(j))
        if s.abandoned:
            report.append({"probe_beta": float(np.linalg.norm(up)), "skipped": s.messages[-1]})
            continue
        report.append({"probe_beta": float(np.linalg.norm(up)), "start": start.tolist(),
                       "beta": s.beta, "converged": s.converged})
        extra.append((j, s))
    ctx.log.nested_probes = report
    searched = [r for r in report if "beta" in r]
    if searched:
        ctx.log.note(f"searched from {len(searched)} crossing(s) towards the nested failure "
                     f"modes ({inner.limit_state.name}): beta = "
                     + ", ".join(f"{r['beta']:.4g}" for r in searched))
    return extra


def sphere_directions(q: int, n_dirs: int) -> np.ndarray:
    """The ``2 q`` coordinate half-axes, then quasi-random unit directions (a scrambled Sobol
    sequence, seed 0, mapped through the normal quantile and normalised), ``n_dirs`` in all.

    Parameters
    ----------
    q : int
        Dimension.
    n_dirs : int
        How many directions.

    Returns
    -------
    (n_dirs, q) array
    """
    dirs = [np.eye(q), -np.eye(q)]
    n_extra = max(0, n_dirs - 2 * q)
    if n_extra:
        m = max(1, int(np.ceil(np.log2(n_extra))))
        z = stats.qmc.Sobol(q, scramble=True, seed=0).random_base2(m)[:n_extra]
        d = standard_normal.ppf(np.clip(z, QUANTILE_CLIP, 1 - QUANTILE_CLIP))
        dirs.append(d / np.linalg.norm(d, axis=1, keepdims=True))
    return np.vstack(dirs)[:n_dirs]


def directional_check(ctx: SearchContext, axes: AxisBatch | None) -> list[tuple[int, Search]]:
    """Look for failure closer to the mean than the best design point found.

    The limit state is evaluated, in one batch, at :data:`PROBE_SHARE` (0.95) times the best
    reliability index along the coordinate axes (both signs) and along quasi-random directions
    (the series value first, which needs no component bookkeeping; components only where
    something fails).  A failing point there proves that a nearer design point exists; a search
    is started from it for the component that fails.

    Parameters
    ----------
    ctx : SearchContext
        The search.
    axes : AxisBatch or None
        The half-axes probing below the best index, when evaluated already.

    Returns
    -------
    list of (component, Search)
        The design points found.
    """
    problem, q = ctx.problem, ctx.problem.n_random
    best = ctx.best_beta()
    if not np.isfinite(best) or ctx.g0.min() <= 0:
        return []
    n_dirs = 2 * q if ctx.strategy.n_directions is None else ctx.strategy.n_directions
    radius = PROBE_SHARE * best
    pts = radius * sphere_directions(q, n_dirs)
    reuse = axes is not None and axes.serves(best) and n_dirs >= 2 * q
    G = np.full((len(pts), problem.n_components), np.inf)
    rest = np.arange(2 * q if reuse else 0, len(pts))
    if reuse:  # the half-axes were evaluated for the probes already
        G[: 2 * q] = axes.g
    if rest.size:
        G[rest, 0] = problem.system_g_u(pts[rest])
        bad = rest[G[rest, 0] <= 0]
        if bad.size:
            G[bad] = problem.g_u(pts[bad])
    fail = np.flatnonzero(G.min(axis=1) <= 0)
    ctx.log.directional_check = {"points": len(pts), "radius": [radius],
                                 "failing": int(fail.size)}
    extra: list[tuple[int, Search]] = []
    tried: set[int] = set()
    for i in fail:
        j = int(G[i].argmin())
        if j in tried:
            continue
        tried.add(j)
        if reuse and i < 2 * q:
            start, g_s, J_s = axes.start(ctx, int(i), j)
        else:
            start = pts[i]
            g_s, J_s = ctx.gradient_at(start, j)
        s = ctx.search_from(j, start, g_s, J_s, limit=best + ctx.strategy.window,
                            avoid=ctx.known(j))
        where = f"the limit state fails at |u| = {np.linalg.norm(pts[i]):.3g}"
        if s.abandoned:
            ctx.log.note(f"directional check: {where} for component {j}; the search from "
                         f"there {s.messages[-1]}")
            continue
        ctx.log.note(f"directional check: {where} < beta = {best:.4g} for component {j} "
                     f"({ctx.label(j)}); searched from there: beta = {s.beta:.4g}, "
                     f"converged = {s.converged}")
        extra.append((j, s))
    return extra
