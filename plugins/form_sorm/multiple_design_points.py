"""Several design points of one limit-state function: a space-filling screen of directions,
clustered by multi-level single linkage, and a search from each cluster.

A limit state given as one black-box function (``min`` of the branches of a series system, a
symmetric limit state, branches meeting at kinks) has several local minima of ``|u|`` on its
surface, each a design point; a search from the mean finds one of them.  After the other
strategies, the function is evaluated (one batch, values only) at the radius ``R`` where a
FORM point would carry ``SHARE`` of the best point's probability, along ``2 q`` half-axes and
quasi-random directions.  Along each direction ``d`` the linear interpolation between the mean
and ``R d`` gives where the ray crosses ``g = 0`` (``reach``, infinite where ``g`` does not
fall); the design points are the local minima of the distance to the surface over directions,
so the directions whose reach is the lowest among their ``k`` nearest neighbours (multi-level
single linkage, Rinnooy Kan and Timmer, 1987) are the clusters' centres.  Centres within half
the angular footprint of a known design point are that point; from each other one, nearest
first, an iHL-RF search starts at the estimated crossing, and a search that comes near a known
point stops there (the rejoin rule), which keeps each search to its own region as Der
Kiureghian and Dakessian's (1998) bulges do.  When a nearer point is found, the screen is
repeated at the new radius.  See ``docs/decisions/0021-several-design-points-of-one-function.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import special

from robustrel.plugin import standard_normal

from .ihlrf import Search
from .restart_strategies import SAME_POINT, same_point, sphere_directions
from .search_context import SearchContext

__all__ = ["MODES", "Screen", "cluster_centres", "critical_angle", "multiple_design_points",
           "n_directions", "ray_crossing", "screen", "screen_radius", "searched_components"]

#: The values of ``StrategyOptions.multiple_points``: ``"auto"`` screens a limit state that
#: tells FORM nothing about its structure (one component, no nested failure modes, no
#: untracked functions), in place of the probe restarts (so ``n_probes=0``, no restarts
#: towards further points of a component, switches it off too); ``"all"`` screens every
#: component; ``"off"`` none.
MODES = ("auto", "all", "off")
#: The screen lies where a FORM point carries this share of the best point's probability
#: (ten times below the 1 % that matters, for curvature and the screen's coarseness).
SHARE = 1e-3
#: Screens at most this many times per component (again after a nearer point is found).
MAX_ROUNDS = 3
#: Searches per screen, and consecutive ones that find nothing new before the screen is left.
MAX_STARTS = 8
MAX_MISSES = 2
#: Newton steps and relative tolerance of the screen's radius (the function is smooth and
#: nearly linear there: a handful of steps reach round-off).
RADIUS_NEWTON_STEPS = 20
RADIUS_TOL = 1e-12
#: The screen lies at least this far beyond the best index (the SHARE radius comes within
#: ``-log(SHARE) / beta`` of it, which for a large index leaves no room between them).
MIN_SCREEN_MARGIN = 0.5
#: Quasi-random directions of a screen, about this many per dimension (a batch of values,
#: cheap beside a search, that still puts several directions in each failure region at the
#: screen's radius), and the powers of two between which their number is kept (32 to 512).
DIRECTIONS_PER_DIMENSION = 16
MIN_LOG2_DIRECTIONS, MAX_LOG2_DIRECTIONS = 5, 9
#: Neighbours per dimension of multi-level single linkage: the expected directions within
#: its critical angle, and the nearest ones compared besides (``2 q``: one per half-axis).
NEIGHBOURS_PER_DIMENSION = 2
#: A failure along a direction is a known point's within this share of the point's angular
#: footprint at the screen's radius (half: the region's core), and at least this angle.
FOOTPRINT_SHARE = 0.5
MIN_FOOTPRINT = np.deg2rad(5.0)
#: ... or within the whole footprint where the ray fails no sooner than this share of where
#: the point's tangent plane puts the surface (3 % for the curvature of the surface).
PLANE_SHARE = 0.97
#: Tolerance in ``t`` and budget of :func:`ray_crossing`: a search's start needs the crossing
#: to 1 %, which regula falsi reaches in a few evaluations.
RAY_TOL = 1e-2
RAY_EVALUATIONS = 12
#: Each regula-falsi point is kept this share of the bracket inside it (so that the bracket
#: keeps shrinking from both ends).
RAY_SAFEGUARD = 0.01


def searched_components(ctx: SearchContext) -> list[int]:
    """The components whose further design points are screened for.

    Parameters
    ----------
    ctx : SearchContext
        The search (its option ``multiple_points``: one of :data:`MODES`).

    Returns
    -------
    list of int
        Components with a converged design point and a safe mean.
    """
    mode, problem = ctx.strategy.multiple_points, ctx.problem
    if mode not in MODES:
        raise ValueError(f"multiple_points must be one of {MODES}, got {mode!r}")
    if mode == "off":
        return []
    if mode == "auto" and (ctx.strategy.n_probes < 1 or problem.n_components > 1
                           or problem.has_untracked_gradient or problem.nested() is not None):
        return []
    return sorted({j for j, _ in ctx.converged() if ctx.g0[j] > 0})


def screen_radius(best: float, window: float) -> float:
    """Where a FORM design point carries :data:`SHARE` of the probability of one at ``best``
    (at most ``best + window``).

    Parameters
    ----------
    best : float
        The best index found.
    window : float
        The window of the analysis.

    Returns
    -------
    float
    """
    target = np.log(SHARE) + float(standard_normal.logsf(best))
    far = float(np.sqrt(best * best + 2.0 * np.log(1.0 / SHARE)))
    for _ in range(RADIUS_NEWTON_STEPS):  # Newton on log Phi(-r) = target (no underflow)
        step = ((float(standard_normal.logsf(far)) - target)
                / np.exp(float(standard_normal.logpdf(far) - standard_normal.logsf(far))))
        far += step
        if abs(step) < RADIUS_TOL * far:
            break
    return min(max(far, best + MIN_SCREEN_MARGIN), best + window)


def n_directions(q: int) -> int:
    """Directions of a screen in ``q`` dimensions: the ``2 q`` half-axes and a power of two
    of quasi-random ones, about ``16 q`` (32 to 512) besides the half-axes.

    Parameters
    ----------
    q : int
        Dimension.

    Returns
    -------
    int
    """
    n = np.ceil(np.log2(DIRECTIONS_PER_DIMENSION * q))
    return 2 * q + 2 ** int(np.clip(n, MIN_LOG2_DIRECTIONS, MAX_LOG2_DIRECTIONS))


@dataclass(frozen=True)
class Screen:
    """The limit state's component along unit directions at one radius, and where each ray
    crosses ``g = 0`` by linear interpolation from the mean (inf where ``g`` does not fall).

    Attributes
    ----------
    radius : float
        The radius.
    directions : (n, q) array
        Unit directions.
    g : (n,) array
        The component's values at ``radius * directions``.
    reach : (n,) array
        The estimated crossings.
    """

    radius: float
    directions: np.ndarray
    g: np.ndarray
    reach: np.ndarray


def screen(ctx: SearchContext, j: int, radius: float) -> Screen:
    """Component ``j`` at ``radius`` along :func:`n_directions` directions (one counted batch).

    Parameters
    ----------
    ctx : SearchContext
        The search.
    j : int
        The component.
    radius : float
        The radius.

    Returns
    -------
    Screen
    """
    q = ctx.problem.n_random
    dirs = sphere_directions(q, n_directions(q))
    g = ctx.problem.g_u(radius * dirs)[:, j]
    g0 = float(ctx.g0[j])
    with np.errstate(divide="ignore", invalid="ignore"):
        reach = np.where(g < g0, radius * g0 / (g0 - g), np.inf)
    return Screen(radius, dirs, g, reach)


def critical_angle(q: int, n: int, neighbours: float) -> float:
    """The angle of the cap of the unit sphere in ``q`` dimensions that holds, on average,
    ``neighbours`` of ``n`` uniformly spread directions: multi-level single linkage's critical
    distance, on the sphere.

    Parameters
    ----------
    q : int
        Dimension.
    n : int
        Directions.
    neighbours : float
        Expected neighbours within the angle.

    Returns
    -------
    float
        Radians, at most pi / 2.
    """
    share = min(neighbours / n, 0.5)  # cap share 0.5 I_{sin^2}((q - 1) / 2, 1 / 2)
    sin2 = float(special.betaincinv(0.5 * (q - 1), 0.5, 2.0 * share))
    return float(np.arcsin(np.sqrt(min(sin2, 1.0))))


def cluster_centres(directions: np.ndarray, reach: np.ndarray, angle: float,
                    k: int) -> np.ndarray:
    """Multi-level single linkage on the sphere: the directions whose reach is finite and
    lower than that of every other direction within ``angle`` and of their ``k`` nearest
    (which bridge the wider gaps of a quasi-random set), ties to the earlier one, lowest
    reach first.

    Parameters
    ----------
    directions : (n, q) array
        Unit directions.
    reach : (n,) array
        The value each direction is ranked by.
    angle : float
        The critical angle (radians).
    k : int
        Nearest directions compared besides.

    Returns
    -------
    (c,) int array
    """
    n = len(directions)
    order = np.lexsort((np.arange(n), reach))
    rank = np.empty(n, dtype=int)
    rank[order] = np.arange(n)
    cos = directions @ directions.T
    np.fill_diagonal(cos, -np.inf)
    near = cos >= np.cos(angle)
    k = min(k, n - 1)
    if k > 0:
        near[np.arange(n)[:, None], np.argpartition(-cos, k - 1, axis=1)[:, :k]] = True
    lower = near & (rank[None, :] < rank[:, None])  # a neighbour ranked before i
    centre = np.isfinite(reach) & ~lower.any(axis=1)
    idx = np.flatnonzero(centre)
    return idx[np.argsort(rank[idx])]


def _explained(d: np.ndarray, reach: float, known: list[np.ndarray], radius: float) -> bool:
    """Whether the failure along direction ``d`` (first met at ``reach``) is a known design
    point's: ``d`` lies within half the angular footprint at ``radius`` of its failure region
    (``arccos(beta / radius)`` for a flat surface), or within the footprint with the ray
    failing no sooner than the point's tangent plane predicts."""
    for u in known:
        beta = float(np.linalg.norm(u))
        if beta == 0:
            continue
        c = float(d @ u) / beta
        foot = float(np.arccos(min(beta / radius, 1.0)))
        if c >= np.cos(max(FOOTPRINT_SHARE * foot, MIN_FOOTPRINT)):
            return True
        if c >= np.cos(foot) and reach >= PLANE_SHARE * beta / c:
            return True
    return False


def ray_crossing(ctx: SearchContext, j: int, up: np.ndarray, g_mean: float, g_up: float,
                 *, tol: float = RAY_TOL, max_evaluations: int = RAY_EVALUATIONS) -> float:
    """Where component ``j`` crosses zero on the segment ``t up``, ``0 <= t <= 1``, from the
    safe mean (``g_mean > 0``) to the failing ``up`` (``g_up <= 0``): the Illinois variant of
    regula falsi, values only, to ``tol`` in ``t`` (the linear interpolation of a strongly
    nonlinear function, such as an eigenvalue's real part, can be far off).

    Parameters
    ----------
    ctx : SearchContext
        The search (counts the evaluations).
    j : int
        The component.
    up : (q,) array
        The failing end.
    g_mean, g_up : float
        The component's values at the ends.
    tol : float
        Tolerance in ``t``.
    max_evaluations : int
        Budget.

    Returns
    -------
    float
        ``t`` of the crossing (on the failing side of the last bracket).
    """
    lo, hi, f_lo, f_hi = 0.0, 1.0, float(g_mean), float(g_up)
    side = 0
    for _ in range(max_evaluations):
        if hi - lo <= tol * hi:
            break
        t = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
        t = min(max(t, lo + RAY_SAFEGUARD * (hi - lo)), hi - RAY_SAFEGUARD * (hi - lo))
        f = float(ctx.problem.g_u((t * up)[None, :])[0, j])
        if f > 0:
            lo, f_lo = t, f
            f_hi = 0.5 * f_hi if side == 1 else f_hi  # Illinois: halve the stale end
            side = 1
        else:
            hi, f_hi = t, f
            f_lo = 0.5 * f_lo if side == -1 else f_lo
            side = -1
    return hi


def _search_from(ctx: SearchContext, j: int, start: np.ndarray, known: list[np.ndarray],
                 best: float) -> Search:
    """A search of component ``j`` from ``start``, stopped where it rejoins a known point or
    leaves the window."""
    g_s, J_s = ctx.gradient_at(start, j)
    return ctx.search_from(j, start, g_s, J_s, fallback=False, avoid=known,
                           limit=best + ctx.strategy.window)


def _ranked(ctx: SearchContext, j: int, sc: Screen, centres: np.ndarray
            ) -> list[tuple[int, float]]:
    """The cluster centres with their reach, nearest first: where the ray of a failing one
    crosses ``g = 0`` (:func:`ray_crossing`, the first ``2 MAX_STARTS``), the interpolated
    reach beyond the screen of the others."""
    failing = [int(i) for i in centres if sc.g[i] <= 0][: 2 * MAX_STARTS]
    g_mean = float(ctx.g0[j])
    out = [(i, sc.radius * ray_crossing(ctx, j, sc.radius * sc.directions[i], g_mean,
                                        float(sc.g[i]))) for i in failing]
    out.sort(key=lambda item: item[1])
    return out + [(int(i), float(sc.reach[i])) for i in centres if sc.g[i] > 0]


def _one_screen(ctx: SearchContext, j: int, known: list[np.ndarray], best: float,
                report: list[dict]) -> list[Search]:
    """One screen of component ``j`` and the searches from its new cluster centres."""
    window = ctx.strategy.window
    sc = screen(ctx, j, screen_radius(best, window))
    q = ctx.problem.n_random
    k = NEIGHBOURS_PER_DIMENSION * q
    centres = cluster_centres(sc.directions, sc.reach, critical_angle(q, len(sc.directions), k),
                              k)
    record = {"component": j, "radius": sc.radius, "directions": len(sc.directions),
              "failing": int(np.count_nonzero(sc.g <= 0)), "centres": len(centres),
              "searches": []}
    report.append(record)
    found: list[Search] = []
    misses = 0
    for i, reach in _ranked(ctx, j, sc, centres):
        if len(record["searches"]) >= MAX_STARTS or misses >= MAX_MISSES:
            break
        d = sc.directions[i]
        if reach > best + window or _explained(d, reach, known, sc.radius):
            continue
        s = _search_from(ctx, j, min(reach, sc.radius) * d, known, best)
        new = (s.converged and s.beta <= best + window
               and not any(same_point(s.u, u) for u in known))
        record["searches"].append({"reach": reach, "beta": s.beta,
                                   "converged": s.converged, "new": bool(new)})
        if new:
            found.append(s)
            known.append(s.u)
            best = min(best, s.beta)
            misses = 0
        else:
            misses += 1
    return found


def multiple_design_points(ctx: SearchContext) -> list[tuple[int, Search]]:
    """Further design points of each screened component (:func:`searched_components`).

    Parameters
    ----------
    ctx : SearchContext
        The search (the screens' record goes to ``ctx.log.multiple_points``).

    Returns
    -------
    list of (component, Search)
        The new design points found.
    """
    extra: list[tuple[int, Search]] = []
    report: list[dict] = []
    for j in searched_components(ctx):
        known = ctx.known(j)
        for _ in range(MAX_ROUNDS):
            best = min([ctx.best_beta()] + [s.beta for _, s in extra])
            found = _one_screen(ctx, j, known, best, report)
            extra += [(j, s) for s in found]
            if not found or min(s.beta for s in found) >= best - SAME_POINT * max(1.0, best):
                break  # nothing nearer: the screen at this radius stands
    ctx.log.multiple_points = report
    if extra:
        ctx.log.note("screen of directions (multi-level single linkage) found further design "
                     "points: beta = " + ", ".join(f"{s.beta:.4g} (component {j})"
                                                   for j, s in extra))
    return extra
