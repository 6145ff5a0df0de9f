"""OpenTURNS FORM (``"openturns-form"``), and the searches SORM and importance sampling start from.

One OpenTURNS FORM search (AbdoRackwitz, SQP or Cobyla) per component of a series system, each
started at the mean, as an OpenTURNS user would pose a union of events.  The answer of several
components is the probability of the union of their linearised events
(``robustrel.plugin.series_system``, with SORM-equivalent indices for SORM).  A component whose
search fails is named, and the answer without it is not ``converged``, unless it is a nested
failure mode of the others (an RMS limit state's instability components, searched for the
region on the road to instability that a search of the RMS target from the mean may miss):
its failure set lies inside theirs, so the answer holds without it, and a note says so.  A
point that lies more than :data:`WINDOW` beyond the nearest converged one (a search that ran
out of the physical domain far away) carries too little of the answer to hold up its status.

What the adapters owe is honesty about what OpenTURNS found:

- a design point off the limit state, or outside the physical domain (where robustrel's rule
  sets g = 0, a flat region a search can stop on), or where the solver ran out of iterations, is
  not ``converged``;
- a design point on a *kink* of the limit state (one-sided slopes that differ, however small
  the step: the corner where two branches of a ``min`` meet, which a search of the ``min`` from
  a symmetric start runs to) is not a design point of either branch and is not ``converged``;
  branches given as components of a series system are searched one by one;
- SORM (:mod:`.sorm`) is ``converged`` only where OpenTURNS' three formulas agree.

A failure region that no search from the mean reaches (the second branch of one ``min``
function, a component the search of the scalar minimum never sees) is left to the core's check
sample of every answer.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
import openturns as ot

from robustrel.plugin import (
    AnalysisError,
    Backend,
    Capabilities,
    DesignPoint,
    ModelError,
    ReliabilityProblem,
    ReliabilityResult,
    beta_from_probability,
    series_system,
    standard_normal,
)

from .simulation import OPENTURNS_STATE, serialized
from .translation import (
    OT_COUNT,
    SOLVERS,
    CheckedOptions,
    SystemFunction,
    stopped_at,
)

__all__ = ["FORM_BOUNDS", "KINK_JUMP", "WINDOW", "OpenTURNSFORM", "Search", "kink",
           "note_clipping", "relevant", "search_diagnostics", "search_messages", "union"]

#: How the message of :func:`note_clipping` begins.
CLIPPING = "OpenTURNS was given g = -C"
#: Closed ranges (``option_bounds``) of the FORM search's options (steps in standard
#: deviations).
FORM_BOUNDS = {"max_iterations": OT_COUNT, "gradient_step": (1e-12, 1.0)}
#: Largest accepted |g(x*)| / |g(mean)| at a FORM design point.
RESIDUAL_TOLERANCE = 1e-3
LIMIT_STATE_CHECK = "Analytical-LimitStateToleranceFactor"
#: One-sided difference steps (standard deviations) of the kink test at a design point.
KINK_STEPS = (1e-3, 1e-4)
#: A kink: one-sided slopes that differ by this share of the gradient or more, at both steps.
KINK_JUMP = 1e-2
#: Why a nested component whose search failed does not hold up the status.
NESTED = (" (a nested failure mode: its failure set lies inside the other components', which "
          "the answer holds)")
#: Points farther than this (in beta) beyond the nearest converged one do not hold up the status
#: (the window of the core's checks of design points, and of importance sampling's centres).
WINDOW = 3.0


@dataclasses.dataclass
class Search:
    """One component's OpenTURNS FORM search.

    Attributes
    ----------
    result : ot.FORMResult
        OpenTURNS' result.
    point : DesignPoint
        Its design point, in robustrel's terms.
    messages : list of str
        The checks it failed.
    prefix : str
        What its messages begin with (its component, where several were searched).
    far : bool
        Whether its point lies too far beyond the nearest to matter (:func:`relevant`).
    diagnostics : dict
        Its figures (the values at the mean and at the point, the solver's errors).
    function : SystemFunction
        The component's function that OpenTURNS searched.
    """

    result: Any
    point: DesignPoint
    messages: list[str]
    diagnostics: dict[str, Any]
    function: SystemFunction
    prefix: str = ""
    far: bool = False


def kink(problem: ReliabilityProblem, u: np.ndarray, component: int) -> float | None:
    """How much the one-sided slopes of a component differ at ``u``, relative to its gradient,
    where they differ at both steps of :data:`KINK_STEPS` (a kink); ``None`` where they do not.

    For a smooth function the jump shrinks with the step (it is the step times the second
    derivative); at a kink it does not.  Costs ``1 + 4 n_random`` evaluations.

    Parameters
    ----------
    problem : ReliabilityProblem
        The problem (counts the evaluations).
    u : ndarray
        A standard normal point.
    component : int
        The component.
    """
    q = len(u)
    steps = np.concatenate([[h * np.eye(q), -h * np.eye(q)] for h in KINK_STEPS])
    g = problem.g_u(np.vstack([u, (u + steps).reshape(-1, q)]), components=[component])[:, 0]
    g0, rest = g[0], g[1:].reshape(len(KINK_STEPS), 2, q)
    jumps = []
    for (plus, minus), h in zip(rest, KINK_STEPS, strict=True):
        forward, backward = (plus - g0) / h, (g0 - minus) / h
        slope = float(np.linalg.norm(forward + backward)) / 2
        jumps.append(float(np.linalg.norm(forward - backward)) / max(slope, 1e-300))
    return jumps[-1] if min(jumps) > KINK_JUMP and jumps[-1] > 0.5 * jumps[0] else None


class OpenTURNSFORM(CheckedOptions, Backend):
    """OpenTURNS FORM, one search per series component, each started at the mean.

    Parameters
    ----------
    solver : {"AbdoRackwitz", "SQP", "Cobyla"}
        OpenTURNS nearest-point algorithm.
    max_iterations : int
        Iteration budget of the solver (Cobyla is bounded by OpenTURNS' budget of calls).
    starting_point : mapping name -> float, optional
        Physical starting values of some random parameters (the others start at their mean).
    tolerances : mapping, optional
        Solver tolerances by kind, ``{"absolute": 1e-6, "constraint": 1e-8}`` (kinds:
        absolute, relative, residual, constraint); those not given keep the OpenTURNS defaults.
    gradient_step : float
        Central-difference step of the gradient, in standard deviations of each parameter
        (OpenTURNS' default absolute step of 1e-5 is meaningless for a stiffness of 8e3).
    sample_check : int
        Crude points (counted) of the check sample every answer gets (see
        :class:`~robustrel.plugin.Backend`), with half as many around the design points; 0
        switches the check off.
    """

    name = "openturns-form"
    method = "FORM"
    capabilities = Capabilities(design_point=True, importance_factors=True, rare_events=True,
                                series_systems=True)
    option_bounds: ClassVar[dict[str, tuple[float, float]]] = FORM_BOUNDS
    #: Step of the event's Hessian (an option of SORM; FORM never asks for the Hessian).
    hessian_step: float = 1e-3

    def __init__(self, *, solver: str = "AbdoRackwitz", max_iterations: int = 100,
                 starting_point: Mapping[str, float] | None = None,
                 tolerances: Mapping[str, float] | None = None,
                 gradient_step: float = ReliabilityProblem.DIFFERENCE_STEP,
                 sample_check: int = Backend.sample_check) -> None:
        self.solver = solver
        self.max_iterations = max_iterations
        self.starting_point = starting_point
        self.tolerances = tolerances
        self.gradient_step = gradient_step
        self.sample_check = sample_check

    def _solver(self, problem: ReliabilityProblem,
                fn: SystemFunction) -> ot.OptimizationAlgorithm:
        solver = SOLVERS[self.solver]()
        solver.setCheckStatus(False)  # a failed search is reported, not raised
        solver.setMaximumIterationNumber(int(self.max_iterations))
        for kind, value in (self.tolerances or {}).items():
            getattr(solver, f"setMaximum{kind.capitalize()}Error")(float(value))
        start = dict(zip(problem.space.random_names, fn.base[fn.index], strict=True))
        unknown = set(self.starting_point or {}) - set(start)
        if unknown:
            raise ModelError(f"starting_point names {sorted(unknown)}, which are not random "
                             f"parameters {list(start)}")
        start.update({k: float(v) for k, v in (self.starting_point or {}).items()})
        solver.setStartingPoint(list(start.values()))
        if self.starting_point:
            fn.start = np.array(list(start.values()))  # for the messages of a failed search
        return solver

    def _search(self, problem: ReliabilityProblem, fn: SystemFunction) -> Any:
        """Run OpenTURNS FORM on ``fn``'s event; return OpenTURNS' result."""
        fn.finite = True  # a value that is not finite would poison the search's linear algebra
        event = fn.event(self.gradient_step, self.hessian_step)
        algo = ot.FORM(self._solver(problem, fn), event)
        # OpenTURNS raises, losing the point, when the search ends off the limit state; the
        # checks report that as not_converged instead.  The setting is process-wide: analyses
        # in other threads wait (OPENTURNS_STATE)
        with OPENTURNS_STATE:
            old = ot.ResourceMap.GetAsScalar(LIMIT_STATE_CHECK)
            ot.ResourceMap.SetAsScalar(LIMIT_STATE_CHECK, 1e300)
            try:
                fn.run(algo, f"OpenTURNS FORM with the {self.solver} solver")
            finally:
                ot.ResourceMap.SetAsScalar(LIMIT_STATE_CHECK, old)
        return algo.getResult()

    def _run(self, problem: ReliabilityProblem, fn: SystemFunction) -> Search:
        """Run OpenTURNS FORM on one component (or the system value); check its point."""
        res = self._search(problem, fn)
        opt = res.getOptimizationResult()
        xr = np.array(res.getPhysicalSpaceDesignPoint())
        g_mean, g_star = fn(np.vstack([fn.base[fn.index], xr]))  # the checks: two points
        residual = abs(g_star) / max(abs(g_mean), 1e-300)
        messages = []
        # an exhausted budget is read from the result's iteration count, not from its status,
        # which differs across OpenTURNS versions (a success in older ones, a failure with
        # OpenTURNS' own wording in newer ones)
        exhausted = opt.getIterationNumber() >= self.max_iterations
        solved = opt.getStatus() == ot.OptimizationResult.SUCCESS and not exhausted
        if exhausted:
            messages.append(f"OpenTURNS {self.solver} ran out of its budget of "
                            f"{self.max_iterations} iterations (max_iterations): the search "
                            "may be unfinished")
        elif not solved:
            messages.append(f"OpenTURNS {self.solver} did not converge: "
                            f"{opt.getStatusMessage() or 'status ' + str(opt.getStatus())}")
        if residual > RESIDUAL_TOLERANCE:
            messages.append(f"design point is off the limit state: |g(x*)| / |g(mean)| = "
                            f"{residual:.2e} > {RESIDUAL_TOLERANCE:g}")
        beta = float(res.getHasoferReliabilityIndex())
        if res.getIsStandardPointOriginInFailureSpace():
            beta = -beta
        x = fn.full(xr)[0]
        u = problem.space.to_standard(x[None, :])[0]
        ok, why = problem.is_physical(u[None, :])
        if not ok[0]:
            messages.append(
                f"design point lies outside the physical domain: {', '.join(why)}; it is not a "
                "design point of the model: robustrel counts a point outside the domain as a "
                "failure with g = 0, and the search stopped on that flat region (robustrel's "
                "'form', or a truncated or lognormal marginal, avoids it)")
        jump = kink(problem, u, fn.component or 0) if ok[0] else None
        if jump is not None:
            messages.append(
                f"the limit state has a kink at the design point (its one-sided slopes differ "
                f"by {jump:.3g} of its gradient): it is no design point of either branch that "
                "meets there (the corner of a min of functions, say), and FORM's linearisation "
                "does not hold; give the branches as components of a series system, which is "
                "searched one component at a time")
        with fn.guard(f"reading the result of OpenTURNS FORM with the {self.solver} solver"):
            dp = self._design_point(problem, res, opt, u, x, beta, residual, fn.component or 0,
                                    solved and jump is None, bool(ok[0]))
        return Search(res, dp, messages, {
            "g_mean": float(g_mean), "g_design_point": float(g_star),
            "absolute_error": float(opt.getAbsoluteError()),
            "constraint_error": float(opt.getConstraintError()), "kink": jump}, fn)

    def _design_point(self, problem: ReliabilityProblem, res: Any, opt: Any, u: np.ndarray,
                      x: np.ndarray, beta: float, residual: float, component: int,
                      solved: bool, physical: bool) -> DesignPoint:
        """The design point of an OpenTURNS FORM result, in robustrel's terms."""
        alpha = u / beta if beta != 0 else u
        names = problem.space.random_names
        return DesignPoint(
            u=u, x=x, alpha=alpha, beta=beta,
            importance=dict(zip(names, (alpha ** 2).tolist(), strict=True)),
            component=component, label=problem.component_labels[component],
            probability=float(standard_normal.sf(beta)), residual=float(residual),
            converged=solved and residual <= RESIDUAL_TOLERANCE and physical, physical=physical,
            details={
                "openturns_importance_factors": dict(zip(
                    names, map(float, res.getImportanceFactors()), strict=True)),
                "openturns_standard_point": list(map(float, res.getStandardSpaceDesignPoint())),
                "solver": self.solver, "iterations": int(opt.getIterationNumber()),
                "solver_calls": int(opt.getCallsNumber()),
                "solver_status": opt.getStatusMessage(),
            }, names=problem.space.names)

    def searches(self, problem: ReliabilityProblem, backend: str | None = None
                 ) -> tuple[list[Search], list[str], list[str]]:
        """One search per component, most probable point first; the messages of the
        components whose search failed; and the notes of those whose failure does not hold up
        the status: a nested failure mode whose search failed or did not converge (its failure
        set lies inside the others', which the answer holds; its point is left out), or a
        search that stopped outside the physical domain far beyond the nearest design point.

        Parameters
        ----------
        problem : ReliabilityProblem
            The (counted) problem.
        backend : str, optional
            The back-end named in messages (this one's name by default).

        Raises
        ------
        AnalysisError
            When every search failed (the first one's error).
        """
        m = problem.n_components
        found: list[Search] = []
        errors: list[tuple[int, AnalysisError]] = []
        functions: list[SystemFunction] = []  # every search's, those left out included
        for j in range(m):
            fn = SystemFunction(problem, backend or self.name, component=None if m == 1 else j)
            functions.append(fn)
            try:
                found.append(note_clipping(self._run(problem, fn)))
            except AnalysisError as exc:
                clip = fn.clipping_message()
                if clip:  # (the cause, OpenTURNS' message with its point, is kept)
                    exc.args = (f"{exc.args[0]}; {clip}", *exc.args[1:])
                if m == 1:
                    raise
                errors.append((j, exc))
        if not found:
            raise errors[0][1]
        found.sort(key=lambda s: s.point.beta)
        failed: list[str] = []
        notes: list[str] = []
        if m > 1:
            for s in found:
                s.prefix = f"component {s.point.component} ({s.point.label}): "
            kept = [s for s in found if s.point.converged
                    or s.point.component not in problem.nested_components]
            for s in [s for s in found if s not in kept] if kept else []:
                notes += [f"{s.prefix}{t}" for t in s.messages] + [
                    f"{s.prefix}its search did not converge (beta = {s.point.beta:.4g}), and "
                    f"the answer leaves it out{NESTED}"]
            found = kept or found
        for j, exc in errors:
            text = (f"component {j} ({problem.component_labels[j]}): its search failed, and "
                    f"the answer leaves it out: {exc}")
            why = _lost(problem, found, j, exc)
            (notes if why else failed).append(text + why)
        # points given a stand-in value in the searches the answer leaves out
        found[0].diagnostics["clipped_points_left_out"] = (
            sum(fn.clipped for fn in functions) - sum(s.function.clipped for s in found))
        return found, failed, notes

    @serialized
    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        self.validate_options()  # again: an option may have been changed since construction
        found, failed, notes = self.searches(problem)
        points = [s.point for s in found]
        p, importance, system = union(problem, points, [dp.probability for dp in points])
        converged = not failed and all(s.point.converged for s in relevant(found))
        return ReliabilityResult(
            method=self.method, backend=self.name,
            status="converged" if converged else "not_converged",
            failure_probability=p, beta=beta_from_probability(p), design_points=tuple(points),
            importance=importance, messages=tuple([*failed, *search_messages(found), *notes]),
            diagnostics=search_diagnostics(found, system))


def note_clipping(search: Search) -> Search:
    """Put in a search's figures how many points OpenTURNS was given a finite stand-in for an
    infinite limit state (:meth:`SystemFunction.finite_values`), and a message when there were
    any (replacing an earlier one: SORM's curvatures come later).  The message does not change
    the status: the failure set is the same.

    Parameters
    ----------
    search : Search
        The search (updated in place and returned).
    """
    fn = search.function
    search.diagnostics["clipped_points"] = fn.clipped
    text = fn.clipping_message()
    if text:
        search.messages[:] = [t for t in search.messages
                              if not t.startswith(CLIPPING)] + [text]
    return search


def relevant(found: Sequence[Search]) -> list[Search]:
    """The searches whose points lie within :data:`WINDOW` of the nearest converged one; the
    others (a search that ran out of the physical domain far beyond it, say) get a note.

    Parameters
    ----------
    found : sequence of Search
        The searches, most probable point first.
    """
    good = [s.point.beta for s in found if s.point.converged]
    reach = (min(good) if good else math.inf) + WINDOW
    for s in found:
        if s.point.beta > reach and not s.point.converged and not s.far:
            s.far = True
            s.messages.append(
                f"its point lies at beta = {s.point.beta:.4g}, more than {WINDOW:g} beyond the "
                f"nearest design point (beta = {min(good):.4g}): a failure region there would "
                f"carry less than {standard_normal.sf(reach) / standard_normal.sf(min(good)):.2g} "
                "of the answer, and the status does not wait for it")
    return [s for s in found if not s.far]


def _lost(problem: ReliabilityProblem, found: Sequence[Search], component: int,
          error: AnalysisError) -> str:
    """Why a component whose search failed does not hold up the status (``""`` when it does):
    it is a nested failure mode of the others, or its search stopped outside the physical
    domain beyond :data:`WINDOW` of the nearest converged design point."""
    if component in problem.nested_components:
        return NESTED
    good = [s.point.beta for s in found if s.point.converged]
    u = stopped_at(str(error.__cause__ or error))
    if not good or u is None or len(u) != problem.n_random:
        return ""
    far = float(np.linalg.norm(u)) > min(good) + WINDOW
    if far and not problem.is_physical(u[None, :])[0][0]:
        return (f" (it stopped outside the physical domain at |u| = {np.linalg.norm(u):.3g}, "
                f"more than {WINDOW:g} beyond the nearest design point, beta = {min(good):.4g})")
    return ""


def union(problem: ReliabilityProblem, points: Sequence[DesignPoint],
          probabilities: Sequence[float]) -> tuple[float, dict[str, float], dict[str, Any]]:
    """The probability of a series system of design points with the given (FORM or SORM)
    probabilities, its importance factors and its figures.

    Parameters
    ----------
    problem : ReliabilityProblem
        The problem (the names of its random parameters).
    points : sequence of DesignPoint
        One per component.
    probabilities : sequence of float
        Each component's probability.  A point of probability 0 (a search that stopped far
        out, ``beta`` of 40 or more) adds nothing to the union, and its direction (infinite
        where the search left a parameter's support) is left out of the system's.
    """
    if len(points) == 1:
        return float(probabilities[0]), dict(points[0].importance), {}
    some = [i for i, p in enumerate(probabilities) if p > 0]
    if not some:
        return 0.0, dict(points[0].importance), {}
    betas = [beta_from_probability(probabilities[i]) for i in some]
    system = series_system(betas, [points[i].alpha for i in some])
    importance = dict(zip(problem.space.random_names, (system.alpha ** 2).tolist(), strict=True))
    return float(system.probability), importance, system.to_dict()


def search_messages(found: Sequence[Search]) -> list[str]:
    """The searches' messages, each naming its component where several were searched.

    Parameters
    ----------
    found : sequence of Search
        The searches.
    """
    return [s.prefix + t for s in found for t in s.messages]


def search_diagnostics(found: Sequence[Search], system: Mapping[str, Any]) -> dict[str, Any]:
    """The figures of the first search, with every component's and the union's when several.

    Parameters
    ----------
    found : sequence of Search
        The searches, most probable point first.
    system : mapping
        The figures of their union (:func:`union`).
    """
    diag = dict(found[0].diagnostics)
    diag["clipped_points"] = (sum(s.diagnostics.get("clipped_points", 0) for s in found)
                              + diag.get("clipped_points_left_out", 0))
    if len(found) > 1:
        diag["components"] = [{"component": s.point.component, **s.diagnostics} for s in found]
        diag["series_system"] = dict(system)
    return diag
