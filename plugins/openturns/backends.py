"""OpenTURNS back-ends: FORM, SORM, importance sampling, subset sampling and Monte Carlo.

The ParameterSpace becomes an OpenTURNS ``JointDistribution`` of the random parameters (normal,
lognormal, uniform and truncated normal marginals; a ``NormalCopula`` for the Gaussian-copula
correlation) and the limit state becomes one ``PythonFunction`` of the random parameters whose
value is the series-system value ``min_j g_j`` (failure: ``g <= 0``).  Every point OpenTURNS
evaluates, finite-difference gradients and Hessians included, goes through the problem object,
so the evaluation count is true.  Results hold only NumPy and Python values.

These are peers for comparison, used as an OpenTURNS user would: one design-point search of the
system limit state from the mean, so for a system whose least stable mode at the mean is not the
one that fails first (the Kalman-filter SDOF loop) FORM runs toward a far design point, here out
of the physical domain; importance sampling centred there, and subset sampling, whose levels
follow the same mode, miss it too.  What the adapters owe is honesty about it: a design point
outside the physical domain (where robustrel's rule sets g = 0, a flat region a search can stop
on) is not ``converged``; importance sampling around such a centre, or contradicted by a small
crude check, is not ``converged``; an OpenTURNS exception becomes an :class:`AnalysisError`
naming the algorithm and the likely cause (``openturns_translation``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import openturns as ot

from robustrel.plugin import (
    POSITIVE,
    PROBABILITY,
    Backend,
    Capabilities,
    DesignPoint,
    ModelError,
    ReliabilityProblem,
    ReliabilityResult,
    TimeBudget,
    beta_from_probability,
    empirical_cdf,
    standard_normal,
)

from .translation import (
    FORMULAS,
    OT_COUNT,
    SOLVERS,
    CheckedOptions,
    SystemFunction,
    fitted_block,
    joint_distribution,
    run_subset,
    simulate,
)

__all__ = ["OpenTURNSFORM", "OpenTURNSIS", "OpenTURNSMCS", "OpenTURNSSORM", "OpenTURNSSubset",
           "joint_distribution"]

#: Closed ranges (``option_bounds``) of the FORM search's options (steps in standard
#: deviations) and of the sampling back-ends'.
FORM_BOUNDS = {"max_iterations": OT_COUNT, "gradient_step": (1e-12, 1.0)}
SAMPLING_BOUNDS = {"target_cov": POSITIVE, "max_samples": OT_COUNT, "block_size": OT_COUNT,
                   "max_time_s": POSITIVE}
#: Largest accepted |g(x*)| / |g(mean)| at a FORM design point.
RESIDUAL_TOLERANCE = 1e-3
LIMIT_STATE_CHECK = "Analytical-LimitStateToleranceFactor"


def _seed(rng: np.random.Generator) -> int:
    seed = int(rng.integers(0, 2 ** 31 - 1))
    ot.RandomGenerator.SetSeed(seed)
    return seed


# ---------------------------------------------------------------------- FORM and SORM
class OpenTURNSFORM(CheckedOptions, Backend):
    """OpenTURNS FORM on the series-system limit state, one search started at the mean.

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
    """

    name = "openturns-form"
    method = "FORM"
    capabilities = Capabilities(design_point=True, importance_factors=True, rare_events=True)
    option_bounds: ClassVar[dict[str, tuple[float, float]]] = FORM_BOUNDS
    #: Step of the event's Hessian (an option of SORM; FORM never asks for the Hessian).
    hessian_step: float = 1e-3

    def __init__(self, *, solver: str = "AbdoRackwitz", max_iterations: int = 100,
                 starting_point: Mapping[str, float] | None = None,
                 tolerances: Mapping[str, float] | None = None,
                 gradient_step: float = ReliabilityProblem.DIFFERENCE_STEP) -> None:
        self.solver = solver
        self.max_iterations = max_iterations
        self.starting_point = starting_point
        self.tolerances = tolerances
        self.gradient_step = gradient_step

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

    def _run(self, problem: ReliabilityProblem,
             fn: SystemFunction) -> tuple[Any, DesignPoint, list[str], dict[str, Any]]:
        """Run OpenTURNS FORM; return its result, the design point and the failed checks."""
        fn.finite = True  # a value that is not finite would poison the search's linear algebra
        event = fn.event(self.gradient_step, self.hessian_step)
        algo = ot.FORM(self._solver(problem, fn), event)
        # OpenTURNS raises, losing the point, when the search ends off the limit state; the
        # checks below report that as not_converged instead
        old = ot.ResourceMap.GetAsScalar(LIMIT_STATE_CHECK)
        ot.ResourceMap.SetAsScalar(LIMIT_STATE_CHECK, 1e300)
        try:
            fn.run(algo, f"OpenTURNS FORM with the {self.solver} solver")
        finally:
            ot.ResourceMap.SetAsScalar(LIMIT_STATE_CHECK, old)
        res = algo.getResult()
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
        with fn.guard(f"reading the result of OpenTURNS FORM with the {self.solver} solver"):
            dp = self._design_point(problem, res, opt, u, x, beta, residual, solved, bool(ok[0]))
        return res, dp, messages, {
            "g_mean": float(g_mean), "g_design_point": float(g_star),
            "absolute_error": float(opt.getAbsoluteError()),
            "constraint_error": float(opt.getConstraintError())}

    def _design_point(self, problem: ReliabilityProblem, res: Any, opt: Any, u: np.ndarray,
                      x: np.ndarray, beta: float, residual: float, solved: bool,
                      physical: bool) -> DesignPoint:
        """The design point of an OpenTURNS FORM result, in robustrel's terms."""
        alpha = u / beta if beta != 0 else u
        names = problem.space.random_names
        labels = problem.component_labels
        return DesignPoint(
            u=u, x=x, alpha=alpha, beta=beta,
            importance=dict(zip(names, (alpha ** 2).tolist(), strict=True)),
            label=labels[0] if len(labels) == 1 else f"series system of {len(labels)}",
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

    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        self.validate_options()  # again: an option may have been changed since construction
        _, dp, messages, diag = self._run(problem, SystemFunction(problem, self.name))
        return ReliabilityResult(
            method=self.method, backend=self.name,
            status="converged" if dp.converged else "not_converged",
            failure_probability=float(standard_normal.sf(dp.beta)), beta=dp.beta,
            design_points=(dp,), importance=dict(dp.importance), messages=tuple(messages),
            diagnostics=diag)


class OpenTURNSSORM(OpenTURNSFORM):
    """OpenTURNS SORM: FORM's design point with the Breitung, Hohenbichler and Tvedt formulas.

    The curvatures (``ot.SORMResult``, what ``ot.SORM`` computes after its search) are asked
    for only at a physical design point with a finite, non-zero gradient: at any other a NaN
    Hessian reaches LAPACK inside OpenTURNS, which ends the whole process.

    Parameters
    ----------
    formula : {"hohenbichler", "breitung", "tvedt"}
        The formula that gives the answer; all three are in ``approximations``.
    hessian_step : float
        Central-difference step of the Hessian, in standard deviations of each parameter.
    solver, max_iterations, starting_point, tolerances, gradient_step
        The options of :class:`OpenTURNSFORM`.
    """

    name = "openturns-sorm"
    method = "SORM"
    option_bounds: ClassVar[dict[str, tuple[float, float]]] = {**FORM_BOUNDS,
                                                               "hessian_step": (1e-12, 1.0)}

    def __init__(self, *, formula: str = "hohenbichler",
                 hessian_step: float = OpenTURNSFORM.hessian_step,
                 solver: str = "AbdoRackwitz", max_iterations: int = 100,
                 starting_point: Mapping[str, float] | None = None,
                 tolerances: Mapping[str, float] | None = None,
                 gradient_step: float = ReliabilityProblem.DIFFERENCE_STEP) -> None:
        super().__init__(solver=solver, max_iterations=max_iterations,
                         starting_point=starting_point, tolerances=tolerances,
                         gradient_step=gradient_step)
        self.formula = formula
        self.hessian_step = hessian_step

    def _curvatures(self, fn: SystemFunction, res: Any, dp: DesignPoint,
                    messages: list[str]) -> Any:
        """OpenTURNS' SORM result at FORM's design point, or None (with a message) where the
        curvatures cannot be computed safely."""
        if not dp.physical:
            messages.append("no curvatures at a design point outside the physical domain")
            return None
        event = res.getLimitStateVariable()
        with fn.guard(f"OpenTURNS SORM (the gradient at the {self.solver} design point)"):
            grad = np.array(event.getFunction().gradient(res.getPhysicalSpaceDesignPoint()))
        if not np.linalg.norm(grad) > 0:
            messages.append("no curvatures: the gradient of the limit state is zero at the "
                            "design point (the limit state is flat there)")
            return None
        with fn.guard("OpenTURNS SORM (the curvatures at the design point)"):
            return ot.SORMResult(res.getStandardSpaceDesignPoint(), event,
                                 res.getIsStandardPointOriginInFailureSpace())

    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        self.validate_options()
        fn = SystemFunction(problem, self.name)
        res, dp, messages, diag = self._run(problem, fn)
        sres = self._curvatures(fn, res, dp, messages)
        approximations: dict[str, float | None] = {"form": dp.probability}
        for f in FORMULAS:
            name = f"getEventProbability{f.capitalize()}"
            try:
                approximations[f] = None if sres is None else float(getattr(sres, name)())
            except RuntimeError as exc:  # OpenTURNS' NotDefinedException
                approximations[f] = None
                messages.append(f"OpenTURNS cannot evaluate the {f} formula: {exc}")
        status = "converged" if dp.converged else "not_converged"
        p = approximations[self.formula]
        if p is None:
            status = "partial" if dp.converged else status
            messages.append(f"the {self.formula} formula is undefined here; the FORM probability "
                            "is used instead")
            p = dp.probability
        kappa = [] if sres is None else [float(k) for k in sres.getSortedCurvatures()]
        details = {**dp.details, "curvatures": kappa, "form_probability": dp.probability,
                   "sorm": {f: approximations[f] for f in FORMULAS}}
        dp = dataclasses.replace(dp, probability=p, details=details)
        return ReliabilityResult(
            method=self.method, backend=self.name, status=status, failure_probability=p,
            beta=beta_from_probability(p), design_points=(dp,), importance=dict(dp.importance),
            approximations=approximations, messages=tuple(messages),
            diagnostics={**diag, "curvatures": kappa})


# ---------------------------------------------------------------------- sampling
def _sampled(backend: Backend, p: float, ci: tuple[float, float], cov: float, n: int,
             messages: list[str], diag: dict[str, Any], *, notes: tuple[str, ...] = (),
             **extra: Any) -> ReliabilityResult:
    """The result of a sampling run; ``messages`` are failed checks, ``notes`` are not."""
    diag = {**diag, "coefficient_of_variation": cov, "n_samples": n}
    return ReliabilityResult(
        method=backend.method, backend=backend.name,
        status="not_converged" if messages else "converged", failure_probability=p,
        beta=beta_from_probability(p), ci=ci, messages=(*messages, *notes), diagnostics=diag,
        **extra)


class OpenTURNSMCS(Backend):
    """OpenTURNS crude Monte Carlo (``ProbabilitySimulationAlgorithm``), with the empirical CDF.

    Parameters
    ----------
    target_cov : float
        Stop when the coefficient of variation of the estimate falls below this.
    max_samples : int
        Budget of limit-state evaluations.
    block_size : int
        Points evaluated per call (the stopping rule is checked after each block); with
        ``max_time_s`` the largest block, smaller ones being sized to the clock.
    max_time_s : float, optional
        Wall-clock budget in seconds (OpenTURNS' ``setMaximumTimeDuration``); when it runs out
        the estimate so far is returned with status ``not_converged``.
    """

    name = "openturns-mcs"
    method = "MCS"
    capabilities = Capabilities(cdf=True, series_systems=True)  # samples the exact union
    sample_check = 0  # the answer is a crude sample itself
    option_bounds: ClassVar[dict[str, tuple[float, float]]] = SAMPLING_BOUNDS

    def __init__(self, *, target_cov: float = 0.05, max_samples: int = 200_000,
                 block_size: int = 1000, max_time_s: float | None = None) -> None:
        self.target_cov = target_cov
        self.max_samples = max_samples
        self.block_size = block_size
        self.max_time_s = max_time_s

    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        self.validate_options()  # again: an option may have been changed since construction
        clock = TimeBudget(self.max_time_s, self.block_size)
        seed = _seed(rng)
        fn = SystemFunction(problem, self.name, record=True)
        algo = ot.ProbabilitySimulationAlgorithm(fn.event(), ot.MonteCarloExperiment())
        block, probe = fitted_block(fn, clock, self.block_size)
        out = simulate(algo, fn, "OpenTURNS Monte Carlo (ProbabilitySimulationAlgorithm)",
                        block, clock, self.target_cov, self.max_samples)
        cdf = empirical_cdf(np.concatenate(fn.values or [np.empty(0)]))
        diag = {"openturns_seed": seed, "block_size": block, "timing_evaluations": probe,
                **clock.diagnostics()}
        return _sampled(self, *out, diag, cdf=cdf)


class OpenTURNSIS(CheckedOptions, Backend):
    """Importance sampling around the OpenTURNS FORM design point, in standard space.

    A unit normal density centred at FORM's standard-space design point samples the
    ``StandardEvent``; the FORM search is part of the cost (and of the time budget).

    Parameters
    ----------
    target_cov, max_samples, block_size, max_time_s
        As for :class:`OpenTURNSMCS` (``max_samples`` counts sampling points only).
    solver, max_iterations, gradient_step
        Options of the FORM search (see :class:`OpenTURNSFORM`).
    sample_check : int
        Crude points (counted) of the check sample every answer gets (see
        :class:`~robustrel.plugin.Backend`); when their failures are improbable under the
        interval (a failure region the centre does not cover) the status is not
        ``converged``.  0 switches the check off.
    """

    name = "openturns-is"
    method = "IS"
    capabilities = Capabilities(rare_events=True)
    option_bounds: ClassVar[dict[str, tuple[float, float]]] = {**SAMPLING_BOUNDS, **FORM_BOUNDS}

    def __init__(self, *, target_cov: float = 0.1, max_samples: int = 10_000,
                 block_size: int = 100, solver: str = "AbdoRackwitz", max_iterations: int = 100,
                 gradient_step: float = ReliabilityProblem.DIFFERENCE_STEP,
                 max_time_s: float | None = None,
                 sample_check: int = Backend.sample_check) -> None:
        self.target_cov = target_cov
        self.max_samples = max_samples
        self.block_size = block_size
        self.solver = solver
        self.max_iterations = max_iterations
        self.gradient_step = gradient_step
        self.max_time_s = max_time_s
        self.sample_check = sample_check

    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        self.validate_options()  # again: an option may have been changed since construction
        clock = TimeBudget(self.max_time_s, self.block_size)
        form = OpenTURNSFORM(solver=self.solver, max_iterations=self.max_iterations,
                             gradient_step=self.gradient_step)
        fn = SystemFunction(problem, self.name)
        res, dp, messages, _ = form._run(problem, fn)
        n_form, form_s = problem.n_evaluations, clock.elapsed
        seed = _seed(rng)
        centre = res.getStandardSpaceDesignPoint()
        q = problem.n_random
        with fn.guard("OpenTURNS importance sampling (building the instrumental density)"):
            instrumental = ot.Normal(centre, ot.Point(q, 1.0), ot.CorrelationMatrix(q))
            event = ot.StandardEvent(res.getLimitStateVariable())
            algo = ot.ProbabilitySimulationAlgorithm(
                event, ot.ImportanceSamplingExperiment(instrumental))
        block, _ = fitted_block(fn, clock, self.block_size)
        p, ci, cov, n, failed = simulate(
            algo, fn, "OpenTURNS importance sampling (ProbabilitySimulationAlgorithm)", block,
            clock, self.target_cov, self.max_samples)
        if clock.ran_out:
            failed = [f"{m} (the FORM search took {form_s:.3g} s of it)" for m in failed]
        centre_notes = [f"FORM (the sampling centre): {m}" for m in messages]
        if not dp.converged:  # a wrong centre misses the failure domain, and the c.o.v. with it
            failed += [*centre_notes, "the sampling centre is not a converged, physical design "
                       "point: the samples may miss the failure domain, and their coefficient "
                       "of variation cannot show it"]
            centre_notes = []
        diag = {"openturns_seed": seed, "form_beta": dp.beta, "form_evaluations": n_form,
                "form_s": form_s, "block_size": block, **clock.diagnostics()}
        return _sampled(self, p, ci, cov, n, failed, diag, design_points=(dp,),
                        notes=tuple(centre_notes), importance=dict(dp.importance))


class OpenTURNSSubset(Backend):
    """OpenTURNS subset sampling (``SubsetSampling``, Au and Beck 2001).

    A run whose level thresholds stop falling (a limit state that is constant, or flat, on the
    way to failure: OpenTURNS would add levels for ever) is stopped and reported.

    Parameters
    ----------
    conditional_probability : float
        Target probability of each level given the previous one.
    block_size, max_outer_sampling : int
        Each level draws ``block_size * max_outer_sampling`` points; with ``max_time_s`` the
        same number in smaller blocks when the clock asks for them.
    proposal_range : float
        Width of the Metropolis-Hastings proposal (OpenTURNS' default 2).
    max_time_s : float, optional
        Wall-clock budget in seconds (OpenTURNS' ``setMaximumTimeDuration``); when it runs out
        the estimate of the levels done so far is returned with status ``not_converged``.
    target_cov : float
        Largest coefficient of variation (OpenTURNS' estimate, which leaves out part of the
        chains' correlation) of a ``converged`` answer.  Subset sampling does not stop on it:
        the points per level fix the c.o.v., about 0.15 a level for 1000 points.
    """

    name = "openturns-subset"
    method = "Subset"
    capabilities = Capabilities(rare_events=True, series_systems=True)
    option_bounds: ClassVar[dict[str, tuple[float, float]]] = {
        "conditional_probability": PROBABILITY, "block_size": OT_COUNT,
        "max_outer_sampling": OT_COUNT, "proposal_range": POSITIVE, "max_time_s": POSITIVE,
        "target_cov": POSITIVE}

    def __init__(self, *, conditional_probability: float = 0.1, block_size: int = 100,
                 max_outer_sampling: int = 10, proposal_range: float = 2.0,
                 max_time_s: float | None = None, target_cov: float = 0.2) -> None:
        self.conditional_probability = conditional_probability
        self.block_size = block_size
        self.max_outer_sampling = max_outer_sampling
        self.proposal_range = proposal_range
        self.max_time_s = max_time_s
        self.target_cov = target_cov

    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        self.validate_options()  # again: an option may have been changed since construction
        clock = TimeBudget(self.max_time_s, self.block_size)
        seed = _seed(rng)
        fn = SystemFunction(problem, self.name, record=True)
        with fn.guard("OpenTURNS subset sampling (setting it up)"):
            algo = ot.SubsetSampling(fn.event(), float(self.proposal_range),
                                     float(self.conditional_probability))
        block, probe = fitted_block(fn, clock, self.block_size)
        algo.setBlockSize(block)  # the same points per level, in blocks that fit the clock
        algo.setMaximumOuterSampling(math.ceil(self.block_size * self.max_outer_sampling / block))
        p, ci, cov, n, messages = run_subset(algo, fn, "OpenTURNS subset sampling", clock)
        if p <= 0 and not messages:
            messages.append("no failure was reached")
        elif not messages and not cov <= self.target_cov:
            per_level = int(self.block_size) * int(self.max_outer_sampling)
            messages.append(
                f"coefficient of variation {cov:.3g} > target {self.target_cov:g} after "
                f"{int(algo.getStepsNumber())} levels of {per_level} points: raise the points "
                "per level (block_size * max_outer_sampling)")
        diag = {"openturns_seed": seed, "levels": int(algo.getStepsNumber()),
                "threshold_per_level": list(map(float, algo.getThresholdPerStep())),
                "cov_per_level": list(map(float, algo.getCoefficientOfVariationPerStep())),
                "block_size": block, "timing_evaluations": probe, **clock.diagnostics()}
        return _sampled(self, p, ci, cov, n, messages, diag)
