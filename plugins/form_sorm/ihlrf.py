"""Design-point search for one limit-state component: improved HL-RF with a constrained fallback.

The improved HL-RF algorithm (Zhang and Der Kiureghian, 1997) takes the HL-RF direction and a
step chosen by Armijo backtracking on the merit function ``m(u) = |u|^2 / 2 + c |g(u)|``; no
library offers it for a vectorised, counted limit state, so it is written here.  When it does
not converge, SciPy's SLSQP minimises ``|u|^2 / 2`` subject to ``g(u) = 0`` from the best point.
When a search stops early is decided by :mod:`~robustrel.plugins.form_sorm.stopping_rules`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from robustrel.plugin import ModelError, ReliabilityProblem

from .options import NOT_AN_OPTION
from .stopping_rules import (
    FarPlanes,
    checks,
    near_known_points,
    outside_physical_domain,
    plane_index,
    rejoins_known_point,
)

__all__ = ["Search", "SearchOptions", "find_design_point"]

#: Armijo's sufficient-decrease constant: the customary 1e-4 (Nocedal and Wright), so that
#: almost any decrease of the merit function is accepted and the HL-RF step is kept whole.
ARMIJO = 1e-4
#: Factor of each backtracking step of the line search (halving).
BACKTRACK = 0.5
#: Trials of a line search before it stalls: 0.5^29 of the HL-RF step (2e-9) is below any
#: tolerance of a search.
MAX_TRIALS = 30
#: The merit function's penalty is at least ``MERIT_FACTOR |u| / |grad g| + MERIT_MARGIN``
#: (Zhang and Der Kiureghian, 1997, as FERUM takes it): it must exceed ``|u| / |grad g|``
#: for the HL-RF direction to descend, and the margin keeps it there as the iterates move.
MERIT_FACTOR = 2.0
MERIT_MARGIN = 10.0
#: Iterations of the constrained fallback: it starts from HL-RF's best point, near the
#: answer, and SLSQP converges there in a few dozen or not at all.
FALLBACK_ITERATIONS = 40
#: SLSQP's tolerance on ``|u|^2 / 2``: far below the search's tolerances, so that these (checked
#: after it) decide.
FALLBACK_FTOL = 1e-12
#: The fallback's point is accepted within this many times the search's tolerances (SLSQP
#: stops on its own criterion, not on the residual and alignment).
FALLBACK_SLACK = 10


@dataclass(frozen=True)
class SearchOptions:
    """Tolerances and budgets of one search: the defaults of FORM's options, but for the last
    three, which the back-end leaves as they are.

    Attributes
    ----------
    max_iterations : int
        HL-RF iterations of a search.
    tol_residual : float
        Largest accepted ``|g(u*)| / |g(0)|``.
    tol_alignment : float
        Largest accepted ``1 - |alpha . u*| / |u*|``.
    gradient_step : float
        Central-difference step (standard deviations) where there is no exact gradient.
    fallback : str
        SciPy method of the constrained fallback.
    fallback_iterations : int
        Its iteration budget.
    stop_outside_physical : bool
        Whether a search stops when it leaves the physical domain.
    """

    max_iterations: int = 100
    tol_residual: float = 1e-6
    tol_alignment: float = 1e-4
    gradient_step: float = ReliabilityProblem.DIFFERENCE_STEP
    fallback: str = field(default="SLSQP", metadata=NOT_AN_OPTION)
    fallback_iterations: int = field(default=FALLBACK_ITERATIONS, metadata=NOT_AN_OPTION)
    stop_outside_physical: bool = field(default=True, metadata=NOT_AN_OPTION)

    def __post_init__(self) -> None:
        if self.max_iterations < 1 or self.tol_residual <= 0 or self.tol_alignment <= 0:
            raise ModelError("max_iterations must be >= 1 and the tolerances > 0")


@dataclass
class Search:
    """Outcome of one design-point search: the last (or best) point with its value and
    gradient, the checks there, and why it stopped."""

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
    def beta(self) -> float:
        """Distance of the point from the origin."""
        return float(np.linalg.norm(self.u))

    @property
    def predicted_beta(self) -> float:
        """Distance of the origin from the tangent plane of g at the current point."""
        return plane_index(self.u, self.g, self.grad)


class _Component:
    """One component of a problem as the search sees it: its value and gradient at a point.

    With an exact gradient a value costs as much as value and gradient together (one
    evaluation), so every line-search trial is differentiated and the accepted one's gradient
    is reused; with finite differences a trial costs one point and only the accepted one is
    differentiated."""

    def __init__(self, problem: ReliabilityProblem, component: int, step: float) -> None:
        self.problem, self.component, self.step = problem, component, step
        self.exact = problem.has_exact_gradient

    def gradient(self, u: np.ndarray) -> tuple[float, np.ndarray]:
        """Value and gradient at ``u``."""
        g, J = self.problem.gradient_u(u, step=self.step, components=[self.component])
        return float(g[0]), J[0]

    def trial(self, u: np.ndarray) -> tuple[float, np.ndarray | None]:
        """Value at ``u``, with the gradient where it comes free."""
        if self.exact:
            return self.gradient(u)
        return float(self.problem.g_u(u[None, :], components=[self.component])[0, 0]), None


@dataclass
class _Step:
    """What a line search ended with: the accepted trial, or why it stopped."""

    u: np.ndarray
    g: float
    grad: np.ndarray | None
    stop: str = ""
    stalled: bool = False


def _line_search(f: _Component, u: np.ndarray, g: float, grad: np.ndarray, d: np.ndarray,
                 c: float, far: FarPlanes, it: int) -> _Step:
    """Armijo backtracking on the merit function along the HL-RF direction ``d``."""
    merit = 0.5 * u @ u + c * abs(g)
    slope = u @ d + c * np.sign(g) * (grad @ d)
    t = far.first_trial(u, d)
    trial, gt, gradt = u, g, None
    for k_try in range(MAX_TRIALS):
        trial = u + t * d
        gt, gradt = f.trial(trial)
        if np.isfinite(gt):
            if 0.5 * trial @ trial + c * abs(gt) <= merit + ARMIJO * t * min(slope, 0.0):
                return _Step(trial, gt, gradt)
            reach_t = far.trial_beyond_too(trial, gt, gradt) if k_try == 0 else 0.0
            if reach_t:
                reach = float(np.linalg.norm(u + d))
                return _Step(trial, gt, gradt, stop=(
                    f"abandoned: the tangent planes at |u| = {np.linalg.norm(u):.3g} and at "
                    f"the first trial, |u| = {np.linalg.norm(trial):.3g}, put the design point "
                    f"at beta = {reach:.3g} and {reach_t:.3g} > {far.limit:.3g}"))
        t *= BACKTRACK
    return _Step(trial, gt, gradt, stop=f"line search stalled at iteration {it}", stalled=True)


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
    u0, g0, grad0 : (q,) array, float, (q,) array
        The start point with its value and gradient.
    g_scale : float
        ``|g(0)|`` (or another scale) for the relative residual.
    options : SearchOptions
        Tolerances and budgets.
    max_iterations : int, optional
        HL-RF budget of this call (``options.max_iterations`` by default).
    fallback : bool
        Whether to run the constrained optimiser when HL-RF does not converge.  Without it the
        returned search holds the last iterate, from which a later call can resume.
    abandon_beyond : float
        The limit of :class:`~robustrel.plugins.form_sorm.stopping_rules.FarPlanes`: the caller
        passes the best index found so far plus its window, so that no evaluations go to regions
        that cannot matter; a search stopped by it is marked ``abandoned``.
    avoid : list of (q,) arrays, optional
        Design points already known: a search that is converging on one of them stops
        (:func:`~robustrel.plugins.form_sorm.stopping_rules.rejoins_known_point`, marked
        ``abandoned``) instead of finding it again.

    Returns
    -------
    Search
    """
    budget = options.max_iterations if max_iterations is None else max_iterations
    f = _Component(problem, component, options.gradient_step)
    far = FarPlanes(abandon_beyond)
    u, g, grad = np.array(u0, dtype=float), float(g0), np.array(grad0, dtype=float)
    c, it = 0.0, 0  # (the merit penalty: raised as the iterates need, never lowered)
    best = (np.inf, u.copy(), g, grad.copy())
    messages: list[str] = []
    converged = stalled = outside = abandoned = False
    for it in range(1, budget + 1):
        ng2 = float(grad @ grad)
        if ng2 == 0 or not np.isfinite(ng2):
            messages.append(f"zero or non-finite gradient at iteration {it}")
            break
        residual, alignment = checks(u, g, grad, g_scale)
        if residual + alignment < best[0]:
            best = (residual + alignment, u.copy(), g, grad.copy())
        if residual < options.tol_residual and alignment < options.tol_alignment:
            converged = True
            break
        d = ((grad @ u - g) / ng2) * grad - u
        why = far.after_step_direction(u, float(np.linalg.norm(u + d)))
        if why is None:
            c = max(c, MERIT_FACTOR * np.linalg.norm(u) / np.sqrt(ng2) + MERIT_MARGIN)
            step = _line_search(f, u, g, grad, d, c, far, it)
            why, stalled = step.stop, step.stalled
        if why:
            messages.append(why)
            abandoned = not stalled
            break
        u, g, grad, why, outside = _accept(f, step, g, grad, avoid or (), options)
        if why:
            messages.append(why)
            abandoned = not outside
            break
    else:
        messages.append(f"HL-RF reached {budget} iterations")
    if converged or not fallback or outside or abandoned:
        residual, alignment = checks(u, g, grad, g_scale)
        return Search(u, g, grad, it, converged, residual, alignment, "iHL-RF", messages,
                      stalled, outside, abandoned)
    return _fallback(f, best, it, g_scale, options, messages)


def _accept(f: _Component, step: _Step, g_old: float, grad_old: np.ndarray,
            avoid: list[np.ndarray] | tuple[()], options: SearchOptions
            ) -> tuple[np.ndarray, float, np.ndarray, str | None, bool]:
    """The accepted trial as the next iterate, with its value and gradient (taken if they did
    not come free), and the reason to stop there: it rejoins a known point, or it left the
    physical domain (the last flag; then the value and gradient are the previous iterate's
    unless the trial's came free)."""
    u, g, grad = step.u, step.g, step.grad
    near = near_known_points(u, avoid)
    if near:
        if grad is None:
            g, grad = f.gradient(u)
        why = rejoins_known_point(u, g, grad, near)
        if why:
            return u, g, grad, why, False
    if options.stop_outside_physical:
        why = outside_physical_domain(f.problem, u)
        if why:
            if grad is None:
                return u, g_old, grad_old, why, True
            return u, g, grad, why, True
    if grad is None:
        g, grad = f.gradient(u)
    return u, g, grad, None, False


def _fallback(f: _Component, best: tuple[float, np.ndarray, float, np.ndarray], it: int,
              g_scale: float, options: SearchOptions, messages: list[str]) -> Search:
    """The constrained optimiser (SciPy) from the best point seen; that point again if the
    optimiser does no better."""
    _, ub, gb, gradb = best
    cache: dict[bytes, tuple[float, np.ndarray]] = {}

    def cg(u: np.ndarray) -> tuple[float, np.ndarray]:
        key = u.tobytes()
        if key not in cache:
            cache[key] = f.gradient(u)
        return cache[key]

    res = optimize.minimize(
        lambda u: 0.5 * u @ u, ub, jac=lambda u: u, method=options.fallback,
        constraints=[{"type": "eq", "fun": lambda u: cg(u)[0], "jac": lambda u: cg(u)[1]}],
        options={"maxiter": options.fallback_iterations, "ftol": FALLBACK_FTOL},
    )
    u = res.x
    g, grad = cg(u)
    residual, alignment = checks(u, g, grad, g_scale)
    ok = (residual < options.tol_residual * FALLBACK_SLACK
          and alignment < options.tol_alignment * FALLBACK_SLACK)
    messages.append(f"{options.fallback} fallback: {res.message}")
    if not ok and best[0] < residual + alignment:
        u, g, grad = ub, gb, gradb
        residual, alignment = checks(u, g, grad, g_scale)
    return Search(u, g, grad, it + int(res.nit), ok, residual, alignment,
                  f"iHL-RF+{options.fallback}", messages)
