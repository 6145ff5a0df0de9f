"""The in-house FORM back-end (``"form"``); SORM builds on it in :mod:`sorm_backend`.

FORM searches a design point per limit-state component (for a stability limit state: per
closed-loop mode), started at the mean and ordered by the linearised reliability index there, so
that the search never follows the gradient of whichever mode happens to be least stable at the
mean (:mod:`~robustrel.plugins.form_sorm.design_point_search` runs the strategies).
Coincident points are merged and the rest combined as a series system.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np
from scipy import special

from robustrel.plugin import (
    AnalysisError,
    Backend,
    Capabilities,
    DesignPoint,
    ModelError,
    ReliabilityProblem,
    ReliabilityResult,
    series_system,
    standard_normal,
)

from .curvatures import curvatures, hessian
from .design_point_search import search_design_points
from .ihlrf import Search, SearchOptions, find_design_point
from .multiple_design_points import MODES
from .options import keyword, option_parameters, record, takes_options
from .restart_strategies import same_point
from .search_context import SearchContext, StrategyOptions
from .search_strategies import same_at_mean

__all__ = ["FORM_OPTIONS", "FORMBackend", "FORMOutcome", "FORMPoint"]

#: FORM's options, in their order, each stated once: every search's (:class:`SearchOptions`),
#: the strategies' (:class:`StrategyOptions`) and the check sample's (its default
#: :class:`~robustrel.plugin.Backend`'s).
FORM_OPTIONS = (*option_parameters(SearchOptions), *option_parameters(StrategyOptions),
                keyword("sample_check", int, Backend.sample_check))


@dataclass(frozen=True)
class FORMPoint:
    """A design point as FORM found it: the record, and the component's gradient and (where a
    saddle check took it) Hessian there, which SORM's curvatures start from."""

    design_point: DesignPoint
    gradient: np.ndarray
    hessian: np.ndarray | None = None


@dataclass(frozen=True)
class FORMOutcome:
    """What the FORM analysis found: its design points (nearest first), messages and
    diagnostics."""

    points: tuple[FORMPoint, ...]
    messages: list[str] = field(default_factory=list)
    diagnostics: dict[str, Any] = field(default_factory=dict)

    @property
    def design_points(self) -> list[DesignPoint]:
        """The records alone."""
        return [p.design_point for p in self.points]


class FORMBackend(Backend):
    """First-order reliability method with a design point per series component.

    Parameters
    ----------
    max_iterations : int
        HL-RF iterations per search before the SLSQP fallback.
    tol_residual : float
        Largest accepted ``|g(u*)| / |g(0)|``.
    tol_alignment : float
        Largest accepted ``1 - |alpha . u*| / |u*|``.
    gradient_step : float
        Central-difference step in standard deviations.
    max_components : int or None
        Search at most this many components (those of smallest linearised index at the mean);
        None searches every distinct component.
    n_restarts : int
        Extra starting points (along the coordinate axes of steepest descent) tried for a
        component whose search from the mean does not converge.
    screening_iterations : int
        HL-RF iterations every candidate component gets in the screening (see the Notes of
        :class:`FORMBackend`); a component still unconverged then is pursued only if it may lie
        within ``window`` of the best point.
    window : float
        Design points farther than ``beta_min + window`` are not pursued (their contribution to
        the series system is below ``Phi(-beta_min - window) / Phi(-beta_min)``; a point that
        carries 1 % of the probability lies within 2.58 of ``beta_min``).
    n_directions : int or None
        Directions of the directional check run after the searches (the ``2 q`` coordinate
        half-axes first, then quasi-random ones), each probed at 0.95 times the best design
        point's index; None: the ``2 q`` half-axes up to 50 random variables, no check above;
        0 switches the check off.
    use_nested : bool
        Also search from where the road to the limit state's nested failure modes (for an RMS
        limit state: instability) crosses ``g = 0``; such design points are missed by a search
        from the mean.
    n_probes : int
        Restarts per solved component from coordinate-axis probes at its design-point radius,
        looking for further local design points of the same component (0: none).
    saddle_check : bool
        Take the Hessian at every converged design point within ``window`` of the best (q
        gradient evaluations with an exact gradient; SORM reuses it; FORM with more than 100
        variables finds only the most negative curvature, by Lanczos iteration on
        Hessian-vector products, some 20-30 evaluations) and, where a principal curvature has
        ``1 + beta kappa <= 0``, the point is a saddle of ``|u|`` on the surface, not a
        minimum: restart along that curvature's direction (both signs) to reach the design
        points on either side.
    hessian_step : float
        Difference step (standard deviations) of that Hessian.
    pilot : bool
        With several components and a limit state that offers untracked functions (a
        stability limit state: the eigenvalues without mode tracking), first run a pilot
        search: cheap steps onto their nearest tangent planes until a point fails
        (:func:`~robustrel.plugins.form_sorm.search_strategies.pilot_search`, at most
        ``screening_iterations`` steps).  Where one is found, the component failing there is
        searched first, from that point, and its radius bounds the best index from the start
        (so components whose searches wander beyond the window are abandoned before any has
        converged).  Skipped when the caller knows a bound already (the nested search).
    multiple_points : {"auto", "all", "off"}
        The screen of directions that finds further design points of one component (several
        failure regions of one black-box function;
        :mod:`~robustrel.plugins.form_sorm.multiple_design_points`):
        ``"auto"`` for a limit state of one component without nested failure modes or
        untracked functions, ``"all"`` for every component, ``"off"`` never.
    sample_check : int
        Most points of the sample that checks the answer (crude and around the design points,
        sized by its own stop rule), counted in ``n_evaluations``; 0 switches the check off (see
        :class:`~robustrel.plugin.Backend`).

    Notes
    -----
    Which components are pursued (``docs/decisions/0005-which-components-are-pursued.md``):
    every distinct component is screened, none left out for its linearised index at the mean
    (``-Re lambda / |grad Re lambda|`` for a stability limit state), which only ranks them.
    The screening searches advance one iteration at a time, always the one whose tangent plane
    is nearest the mean, so the nearest design point converges first and its index plus
    ``window`` bounds all the others from then on.  A search is given up for that bound only
    where the planes agree: an iterate beyond the bound with its plane beyond; a rejected first
    trial at the bound's radius whose plane overshoots too; or the planes of two successive
    iterates beyond it whose secant (plane index minus radius, against the radius) meets zero
    beyond it, or which recede.  Planes seen from well inside the bound therefore never rule a
    component out on their own; a design point carrying 1 % of the probability lies within
    2.58 of the best, inside the window of 3 with a margin.
    """

    name = "form"
    method = "FORM"
    #: Whether the analysis uses the whole Hessian at the design points anyway (SORM).
    needs_hessian = False
    capabilities = Capabilities(design_point=True, importance_factors=True, rare_events=True,
                                correlated_inputs=True, series_systems=True)
    option_bounds: ClassVar[dict[str, tuple[float, float]]] = {
                     "max_iterations": (1, np.inf), "tol_residual": (1e-300, 1.0),
                     "tol_alignment": (1e-300, 1.0), "gradient_step": (1e-12, 1.0),
                     "max_components": (1, np.inf), "n_restarts": (0, np.inf),
                     "screening_iterations": (1, np.inf), "window": (0.0, np.inf),
                     "n_directions": (0, np.inf), "n_probes": (0, np.inf),
                     "hessian_step": (1e-12, 1.0)}

    @takes_options(FORM_OPTIONS)
    def __init__(self, **options: Any) -> None:
        if options["multiple_points"] not in MODES:
            raise ModelError(f"multiple_points must be {', '.join(map(repr, MODES[:-1]))} or "
                             f"{MODES[-1]!r}, got {options['multiple_points']!r}")
        for name, value in options.items():
            setattr(self, name, value)

    def search_options(self) -> SearchOptions:
        """The tolerances and budgets of each search."""
        return record(SearchOptions, self)

    def strategy_options(self) -> StrategyOptions:
        """The options of the strategies around the searches."""
        return record(StrategyOptions, self, needs_hessian=self.needs_hessian)

    def form(self, problem: ReliabilityProblem) -> FORMOutcome:
        """Every design point that matters, as records with their gradients and Hessians.

        Parameters
        ----------
        problem : ReliabilityProblem
            The analysis' problem.

        Returns
        -------
        FORMOutcome
        """
        ctx = search_design_points(problem, self.search_options(), self.strategy_options())
        _search_failing_at_mean(ctx)
        points = self._design_points(ctx)
        diag = ctx.log.to_diagnostics()
        if len(points) > MAX_SERIES_POINTS:
            diag["design_points_dropped"] = len(points) - MAX_SERIES_POINTS
            ctx.log.note(
                f"{len(points)} design points were found; the series system keeps the "
                f"{MAX_SERIES_POINTS} nearest: a failure surface with a continuum of design "
                "points (a sphere about the mean) is beyond a design-point method, use a "
                "sampling back-end")
            points = points[:MAX_SERIES_POINTS]
        return FORMOutcome(tuple(points), ctx.log.messages, diag)

    def _design_points(self, ctx: SearchContext) -> list[FORMPoint]:
        """The records of the searches kept (unconverged ones only when their residual is
        small), coincident points merged, nearest first."""
        points: list[FORMPoint] = []
        for j, s in ctx.found:
            if not s.converged:
                ctx.log.note(
                    f"component {j} ({ctx.label(j)}): no converged design point (residual "
                    f"{s.residual:.2e}, alignment {s.alignment:.2e}); {'; '.join(s.messages)}")
                if s.residual > KEPT_RESIDUAL:
                    continue
            if any(same_point(p.design_point.u, s.u) for p in points):
                continue
            points.append(FORMPoint(self._record(ctx, j, s), s.grad.copy(), s.hessian))
        points.sort(key=lambda p: p.design_point.beta)
        return points

    @staticmethod
    def _record(ctx: SearchContext, j: int, s: Search) -> DesignPoint:
        """The design-point record of the search ``s`` of component ``j``."""
        problem, label = ctx.problem, ctx.label(j)
        beta = -s.beta if ctx.g0[j] < 0 else s.beta
        ng = np.linalg.norm(s.grad)
        alpha = -s.grad / ng if ng > 0 else s.u / max(beta, 1e-300)
        ok, why = problem.is_physical(s.u[None, :])
        if not ok[0]:
            ctx.log.note(f"design point of component {j} ({label}) lies outside the physical "
                         f"domain: {', '.join(why)}")
        names = problem.space.random_names
        return DesignPoint(
            u=s.u, x=problem.space.to_physical(s.u[None, :])[0], alpha=alpha, beta=beta,
            importance=dict(zip(names, (alpha ** 2).tolist(), strict=True)), component=j,
            label=label, probability=float(standard_normal.sf(beta)), residual=s.residual,
            alignment=s.alignment, converged=s.converged, physical=bool(ok[0]),
            details={"iterations": s.iterations, "search": s.method,
                     "gradient": s.grad.tolist(), **problem.describe(s.u, j)},
            names=problem.space.names)

    def status(self, points: list[DesignPoint]) -> str:
        """``converged`` when every design point within the window of the nearest converged,
        ``not_converged`` otherwise, ``failed`` without any.

        Parameters
        ----------
        points : list of DesignPoint
            Nearest first.

        Returns
        -------
        str
        """
        if not points:
            return "failed"
        relevant = [p for p in points if p.beta <= points[0].beta + self.window]
        return "converged" if all(p.converged for p in relevant) else "not_converged"

    def _result(self, method: str, points: list[DesignPoint], betas: list[float],
                messages: list[str], diag: dict[str, Any],
                approximations: dict[str, float | None] | None = None,
                status: str | None = None) -> ReliabilityResult:
        sysr = series_system(betas, [p.alpha for p in points])
        diag = dict(diag)
        if diag.get("design_points_dropped"):
            status = "not_converged"
        diag["series_system"] = sysr.to_dict()
        diag["n_design_points"] = len(points)
        names = list(points[0].importance)
        return ReliabilityResult(
            method=method, backend=self.name, status=status or self.status(points),
            failure_probability=sysr.probability, beta=sysr.beta,
            log_probability=sysr.log_probability, design_points=tuple(points),
            importance=dict(zip(names, (sysr.alpha ** 2).tolist(), strict=True)),
            approximations=approximations or {},
            messages=tuple(messages), diagnostics=diag)

    def _with_hessians(self, problem: ReliabilityProblem, outcome: FORMOutcome) -> FORMOutcome:
        """The outcome with a Hessian at every design point within the window of the nearest
        (the saddle check's where it took one, second differences elsewhere, as SORM's), so
        that the curvature estimate covers every component of a series system (up to
        :data:`CURVATURE_DIMENSIONS` random variables)."""
        if problem.n_random > CURVATURE_DIMENSIONS:
            return outcome
        best = outcome.points[0].design_point.beta
        points = tuple(
            fp if (fp.hessian is not None or not 0 < fp.design_point.beta <= best + self.window)
            else replace(fp, hessian=hessian(problem, fp.design_point.u, fp.design_point.component,
                                             fp.gradient, self.hessian_step))
            for fp in outcome.points)
        return replace(outcome, points=points)

    def _no_answer(self, method: str, outcome: FORMOutcome,
                   problem: ReliabilityProblem) -> None:
        res = ReliabilityResult(method=method, backend=self.name, status="failed",
                                failure_probability=float("nan"), beta=float("nan"),
                                messages=tuple(outcome.messages), diagnostics=outcome.diagnostics)
        g0 = outcome.diagnostics.get("g_mean") or []
        hint = ""
        if g0 and min(g0) <= 0:
            hint = (f"; the system already fails at the mean (g = {min(g0):.4g}) and no "
                    "limit-state surface was found around it, so the failure set may hold "
                    "most of the space: a design-point method cannot answer that, use a "
                    "crude Monte Carlo ('mcs')")
        raise AnalysisError("no design point was found: " + "; ".join(outcome.messages) + hint,
                            result=res)

    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        outcome = self.form(problem)
        if not outcome.points:
            self._no_answer(self.method, outcome, problem)
        points = outcome.design_points
        messages, diag = list(outcome.messages), dict(outcome.diagnostics)
        estimate = curvature_estimate(self._with_hessians(problem, outcome), self.window)
        diag["curvature_estimate"] = estimate
        for one in estimate.get("per_point", ()):
            if abs(one["change"]) > CURVATURE_CHANGE:
                messages.append(
                    f"component {one['component']} ({one['label']}): curvature would change "
                    f"its first-order probability by {one['change']:+.0%} at its design point "
                    f"(beta = {one['beta']:.4g}, Breitung's formula): use SORM (method='sorm')")
        change = estimate.get("change")
        if change is not None and abs(change) > CURVATURE_CHANGE:
            messages.append(
                f"curvature would change this first-order answer by {change:+.0%} (Breitung's "
                f"formula at {estimate['points']} design point(s)): use SORM (method='sorm')")
        elif estimate.get("undefined"):
            messages.append(f"{estimate['undefined']}: the first-order answer may be far off; "
                            "use SORM (method='sorm'), whose paraboloid integral stays defined")
        return self._result(self.method, points, [p.beta for p in points], messages, diag)


#: Most design points combined in a series system (its multinormal integral grows steeply
#: with their number; more than this many describe a surface FORM cannot represent).
MAX_SERIES_POINTS = 12

#: Most random variables for which FORM takes a Hessian at every design point to estimate
#: the effect of curvature (q gradients a point with an exact gradient, ~2 q^2 values without):
#: beyond it that costs more than the searches themselves, and only the points whose saddle
#: check took a Hessian are estimated.
CURVATURE_DIMENSIONS = 50

#: Relative change of the answer by curvature above which FORM recommends SORM.
CURVATURE_CHANGE = 0.10

#: Largest relative residual ``|g(u)| / |g(0)|`` of an unconverged search whose point is still
#: reported (as not converged): within 0.1 % of ``g(0)`` of the surface its index is a usable
#: answer; farther off it would only mislead.
KEPT_RESIDUAL = 1e-3


def curvature_estimate(outcome: FORMOutcome, window: float) -> dict[str, Any]:
    """How much curvature would change FORM's answer: Breitung's factor at every design point
    within ``window`` of the nearest that has a Hessian (the saddle check's, free here), the
    system recombined with their SORM-equivalent indices.

    Parameters
    ----------
    outcome : FORMOutcome
        The design points with their gradients and Hessians.
    window : float
        Points farther than the nearest plus this keep their FORM probability.

    Returns
    -------
    dict
        ``change`` (relative, None when no point has a Hessian), ``points`` (how many had one),
        ``undefined`` (why Breitung's formula does not apply, if it does not), ``per_point``
        (each point's own relative change: component, label, beta, change).
    """
    pts = outcome.points
    best = pts[0].design_point.beta
    betas, used, per_point = [], 0, []
    for p in pts:
        dp = p.design_point
        if p.hessian is None or dp.beta <= 0 or dp.beta > best + window:
            betas.append(dp.beta)
            continue
        k = curvatures(p.gradient, p.hessian)
        f = 1.0 + dp.beta * k
        if np.any(f <= 0):
            return {"change": None, "points": used,
                    "undefined": f"a principal curvature has 1 + beta kappa <= 0 at the design "
                                 f"point of component {dp.component} (beta = {dp.beta:.4g})"}
        log_p = float(standard_normal.logsf(dp.beta) - 0.5 * float(np.sum(np.log(f))))
        if not log_p < 0:  # (1 + beta kappa near 0: Breitung's factor blows up)
            return {"change": None, "points": used,
                    "undefined": f"Breitung's formula exceeds 1 at the design point of "
                                 f"component {dp.component} (beta = {dp.beta:.4g}, smallest "
                                 f"1 + beta kappa = {float(f.min()):.3g})"}
        betas.append(float(-special.ndtri_exp(log_p)))
        per_point.append({"component": dp.component, "label": dp.label, "beta": dp.beta,
                          "change": float(np.expm1(log_p - standard_normal.logsf(dp.beta)))})
        used += 1
    if not used:
        return {"change": None, "points": 0}
    alphas = [p.design_point.alpha for p in pts]
    form = series_system([p.design_point.beta for p in pts], alphas)
    sorm = series_system(betas, alphas)
    change = float(np.expm1(sorm.log_probability - form.log_probability))
    return {"change": change, "points": used, "breitung_probability": sorm.probability,
            "per_point": per_point}


def _search_failing_at_mean(ctx: SearchContext) -> None:
    """A search, with no bound on its reach, of every component that fails at the mean and
    that the strategies left out (they abandon searches heading beyond the window of the best
    point, which for such a component means a probability nearer 1, not a smaller one)."""
    done = {j for j, _ in ctx.found}
    q = ctx.problem.n_random
    for j in np.flatnonzero(ctx.g0 <= 0):
        j = int(j)
        same = any(same_at_mean(ctx.g0, ctx.J0, i, j) for i in done)
        if j in done or same or not np.any(ctx.J0[j]):
            continue
        s = find_design_point(ctx.problem, j, np.zeros(q), float(ctx.g0[j]), ctx.J0[j],
                              ctx.scale(j), ctx.search)
        ctx.log.note(f"component {j} ({ctx.label(j)}) fails at the mean: searched without a "
                     f"bound on its reach (beta = -{s.beta:.4g}, "
                     f"{'converged' if s.converged else 'not converged'})")
        ctx.found.append((j, s))
        done.add(j)
