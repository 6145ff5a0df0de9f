"""Design-point search for one limit-state component: improved HL-RF with a constrained fallback.

The improved HL-RF algorithm (Zhang and Der Kiureghian, 1997) takes the HL-RF direction and a
step chosen by Armijo backtracking on the merit function ``m(u) = |u|^2 / 2 + c |g(u)|``; no
library offers it for a vectorised, counted limit state, so it is written here.  When it does
not converge, SciPy's SLSQP minimises ``|u|^2 / 2`` subject to ``g(u) = 0`` from the best point.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from robustrel.plugin import ModelError, ReliabilityProblem

__all__ = ["PilotPoint", "Search", "SearchOptions", "find_design_point", "pilot_search"]


@dataclass(frozen=True)
class SearchOptions:
    """Tolerances and budgets of one search."""

    max_iterations: int = 100
    tol_residual: float = 1e-6  # |g(u*)| / |g(0)|
    tol_alignment: float = 1e-4  # 1 - |alpha . u*| / |u*|
    gradient_step: float = 1e-5
    fallback: str = "SLSQP"
    fallback_iterations: int = 40
    stop_outside_physical: bool = True


@dataclass
class Search:
    """Outcome of one design-point search."""

    u: np.ndarray
    g: float
    grad: np.ndarray
    iterations: int
    converged: bool
    residual: float
    alignment: float
    method: str
    messages: list[str] = field(default_factory=list)
    stalled: bool = False
    outside: bool = False
    abandoned: bool = False
    #: Hessian of g in u-space at ``u`` once a saddle check has taken it (reused by SORM).
    hessian: np.ndarray | None = None

    @property
    def predicted_beta(self) -> float:
        """Distance of the origin from the tangent plane of g at the current point."""
        ng = float(np.linalg.norm(self.grad))
        return abs(self.g - self.grad @ self.u) / ng if ng > 0 else float("inf")


def _checks(u: np.ndarray, g: float, grad: np.ndarray, g_scale: float) -> tuple[float, float]:
    residual = abs(g) / g_scale
    nu, ng = np.linalg.norm(u), np.linalg.norm(grad)
    if nu == 0 or ng == 0:
        return residual, 1.0 if nu > 0 else 0.0
    alignment = 1.0 - abs(u @ grad) / (nu * ng)
    return residual, alignment


def _step_to_radius(u: np.ndarray, d: np.ndarray, radius: float) -> float:
    """Largest ``t`` with ``|u + t d| <= radius`` (0 if ``u`` is outside already)."""
    a, b, c = float(d @ d), 2.0 * float(u @ d), float(u @ u) - radius * radius
    if a == 0 or c > 0:
        return 1.0 if a == 0 else 0.0
    return float((-b + np.sqrt(max(b * b - 4.0 * a * c, 0.0))) / (2.0 * a))


def find_design_point(problem: ReliabilityProblem, component: int, u0: np.ndarray,
                      g0: float, grad0: np.ndarray, g_scale: float,
                      options: SearchOptions, *, max_iterations: int | None = None,
                      fallback: bool = True, abandon_beyond: float = np.inf,
                      avoid: list[np.ndarray] | None = None) -> Search:
    """Search the design point of one component starting at ``u0`` (value and gradient known).

    Parameters
    ----------
    problem : ReliabilityProblem
        Counts every evaluation.
    component : int
        Column of the limit state searched.
    u0, g0, grad0 : start point with its value and gradient.
    g_scale : float
        ``|g(0)|`` (or another scale) for the relative residual.
    options : SearchOptions
    max_iterations : int, optional
        HL-RF budget of this call (``options.max_iterations`` by default).
    fallback : bool
        Whether to run the constrained optimiser when HL-RF does not converge.  Without it the
        returned search holds the last iterate, from which a later call can resume.
    abandon_beyond : float
        Stop, before evaluating anything there, when the HL-RF step points beyond this
        reliability index at two iterates in a row, or at one iterate already beyond it (the
        tangent planes put the design point there); the search is then marked
        ``abandoned``.  After one such step the line search starts at the limit's radius;
        with an exact gradient that first trial is differentiated anyway, and when the
        merit test rejects it while its own tangent plane also points beyond the limit, that
        is the second plane in a row and the search stops there instead of backtracking.
        The caller passes the best index found so far plus its window, so that no
        evaluations go to regions that cannot matter.
    avoid : list of (q,) arrays, optional
        Design points already known: a search whose iterate comes within 15 % of one's index
        of it, while the tangent plane there puts the design point no nearer the mean than 97 %
        of that index, is converging there and stops (marked ``abandoned``) instead of finding
        it again.
    """
    budget = options.max_iterations if max_iterations is None else max_iterations
    step = options.gradient_step

    def grad_at(u: np.ndarray) -> tuple[float, np.ndarray]:
        g, J = problem.gradient_u(u, step=step, components=[component])
        return float(g[0]), J[0]

    # With an exact gradient a value costs as much as value and gradient together (one
    # evaluation), so every line-search trial is differentiated and the accepted one's gradient
    # is reused; with finite differences a trial costs one point and only the accepted one is
    # differentiated.
    exact = problem.has_exact_gradient
    trial_grad: np.ndarray | None = None

    def value(u: np.ndarray) -> float:
        nonlocal trial_grad
        if exact:
            gv, trial_grad = grad_at(u)
            return gv
        return float(problem.g_u(u[None, :])[0, component])

    u, g, grad = np.array(u0, dtype=float), float(g0), np.array(grad0, dtype=float)
    c = 1.0
    best = (np.inf, u.copy(), g, grad.copy())
    converged = False
    it = 0
    messages: list[str] = []
    stalled = outside = abandoned = False
    over = 0
    for it in range(1, budget + 1):
        ng2 = float(grad @ grad)
        if ng2 == 0 or not np.isfinite(ng2):
            messages.append(f"zero or non-finite gradient at iteration {it}")
            break
        residual, alignment = _checks(u, g, grad, g_scale)
        score = residual + alignment
        if score < best[0]:
            best = (score, u.copy(), g, grad.copy())
        if residual < options.tol_residual and alignment < options.tol_alignment:
            converged = True
            break
        d = ((grad @ u - g) / ng2) * grad - u
        reach = float(np.linalg.norm(u + d))
        over = over + 1 if reach > abandon_beyond else 0
        # one overshooting tangent plane can be a wiggle (the step is then cut at the limit,
        # below); two in a row, or one at an iterate already beyond the limit, are not
        if over >= 2 or (over and float(np.linalg.norm(u)) > abandon_beyond):
            messages.append(f"abandoned: the tangent planes at two iterates up to |u| = "
                            f"{np.linalg.norm(u):.3g} put the design point at beta = "
                            f"{reach:.3g} > {abandon_beyond:.3g}")
            abandoned = True
            break
        c = max(c, 2.0 * np.linalg.norm(u) / np.sqrt(ng2) + 10.0)
        merit = 0.5 * u @ u + c * abs(g)
        slope = u @ d + c * np.sign(g) * (grad @ d)
        t = 1.0
        if over:  # the first trial no farther out than the limit
            t = min(1.0, max(_step_to_radius(u, d, abandon_beyond), 1e-3))
        accepted = False
        beyond_again = False
        for k_try in range(30):
            trial = u + t * d
            gt = value(trial)
            if np.isfinite(gt):
                mt = 0.5 * trial @ trial + c * abs(gt)
                if mt <= merit + 1e-4 * t * min(slope, 0.0):
                    accepted = True
                    break
                if over and k_try == 0 and exact and trial_grad is not None and gt > 0:
                    # the rejected first trial, at the limit's radius, is differentiated
                    # already: its tangent plane is the second in a row when it too puts the
                    # design point beyond the limit (backtracking would only take the search
                    # back towards the iterate whose plane did so first)
                    ngt2 = float(trial_grad @ trial_grad)
                    if ngt2 > 0 and np.isfinite(ngt2):
                        reach_t = float(np.linalg.norm(((trial_grad @ trial - gt) / ngt2)
                                                       * trial_grad))
                        if reach_t > abandon_beyond:
                            beyond_again = True
                            break
            t *= 0.5
        if beyond_again:
            messages.append(f"abandoned: the tangent planes at |u| = {np.linalg.norm(u):.3g} "
                            f"and at the first trial, |u| = {np.linalg.norm(trial):.3g}, put "
                            f"the design point at beta = {reach:.3g} and {reach_t:.3g} > "
                            f"{abandon_beyond:.3g}")
            abandoned = True
            break
        if not accepted:
            messages.append(f"line search stalled at iteration {it}")
            stalled = True
            break
        u = trial
        have = False  # value and gradient at u already taken
        near = [k for k in avoid or ()
                if np.linalg.norm(u - k) <= 0.15 * max(1.0, float(np.linalg.norm(k)))]
        if near:
            g, grad = (gt, trial_grad) if exact and trial_grad is not None else grad_at(u)
            gn = float(np.linalg.norm(grad))
            heading = abs(g - grad @ u) / gn if gn > 0 else np.inf  # tangent plane's index
            k_beta = float(np.linalg.norm(near[0]))
            if heading >= 0.97 * k_beta:  # near a known point and not heading anywhere nearer
                messages.append(f"abandoned: rejoins the design point at beta = {k_beta:.4g}")
                abandoned = True
                break
            have = True  # keep going
        if options.stop_outside_physical:
            ok, why = problem.is_physical(u[None, :])
            if not ok[0]:
                messages.append(f"search left the physical domain at |u| = "
                                f"{np.linalg.norm(u):.3g} ({', '.join(why)})")
                outside = True
                if not have and exact and trial_grad is not None:  # u's own (free) gradient
                    g, grad = gt, trial_grad
                break
        if have:
            pass
        elif exact and trial_grad is not None:
            g, grad = gt, trial_grad
        else:
            g, grad = grad_at(u)
    else:
        messages.append(f"HL-RF reached {budget} iterations")

    if converged or not fallback or outside or abandoned:
        residual, alignment = _checks(u, g, grad, g_scale)
        return Search(u, g, grad, it, converged, residual, alignment, "iHL-RF", messages,
                      stalled, outside, abandoned)

    # constrained optimiser from the best point seen
    _, ub, gb, gradb = best
    cache: dict[bytes, tuple[float, np.ndarray]] = {}

    def cg(u: np.ndarray) -> tuple[float, np.ndarray]:
        key = u.tobytes()
        if key not in cache:
            cache[key] = grad_at(u)
        return cache[key]

    res = optimize.minimize(
        lambda u: 0.5 * u @ u, ub, jac=lambda u: u, method=options.fallback,
        constraints=[{"type": "eq", "fun": lambda u: cg(u)[0], "jac": lambda u: cg(u)[1]}],
        options={"maxiter": options.fallback_iterations, "ftol": 1e-12},
    )
    u = res.x
    g, grad = cg(u)
    residual, alignment = _checks(u, g, grad, g_scale)
    ok = residual < options.tol_residual * 10 and alignment < options.tol_alignment * 10
    messages.append(f"{options.fallback} fallback: {res.message}")
    if not ok and best[0] < residual + alignment:
        u, g, grad = ub, gb, gradb
        residual, alignment = _checks(u, g, grad, g_scale)
    return Search(u, g, grad, it + int(res.nit), ok, residual, alignment,
                  f"iHL-RF+{options.fallback}", messages)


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
                 g_scale: float, options: SearchOptions, *, max_iterations: int = 10
                 ) -> PilotPoint:
    """HL-RF steps onto the nearest tangent plane of the limit state's untracked functions
    (:meth:`~robustrel._limit_states.LimitState.untracked_gradient`), until a point fails or
    the steps converge on one of them.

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
        Offers :meth:`~robustrel._problem.ReliabilityProblem.untracked_gradient_u`; counts
        every point evaluated.
    g0, J0 : (m,) and (m, q) arrays
        Values and u-space Jacobian of the components at the mean (their planes start it).
    g_scale : float
        Scale of the relative residual of the convergence test (``|g(0)|``).
    options : SearchOptions
        Convergence tolerances, and whether to stop at the physical domain's edge.
    max_iterations : int
        Most points evaluated (steps taken).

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
        residual, alignment = _checks(u, float(g[k]), J[k], g_scale)
        if it and residual < options.tol_residual and alignment < options.tol_alignment:
            return PilotPoint(u, False, True, it)
        if it == max_iterations:
            break
        u = -index[k] * J[k] / norms[k]
        if options.stop_outside_physical and not problem.is_physical(u[None, :])[0][0]:
            return PilotPoint(u, False, False, it + 1, ("left the physical domain",))
    return PilotPoint(u, False, False, max_iterations, (f"reached {max_iterations} steps",))
