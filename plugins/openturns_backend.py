"""OpenTURNS back-ends: FORM, SORM, importance sampling, subset sampling and Monte Carlo.

The ParameterSpace becomes an OpenTURNS ``JointDistribution`` of the random parameters (normal,
lognormal, uniform and truncated normal marginals; a ``NormalCopula`` for the Gaussian-copula
correlation) and the limit state becomes one ``PythonFunction`` of the random parameters whose
value is the series-system value ``min_j g_j`` (failure: ``g <= 0``).  Every point OpenTURNS
evaluates, finite-difference gradients and Hessians included, goes through the problem object,
so the evaluation count is true.  Results hold only NumPy and Python values.

These are peers for comparison, used as an OpenTURNS user would: one design-point search of the
system limit state from the mean, so for a system whose least stable mode at the mean is not the
one that fails first (the Kalman-filter SDOF loop) FORM lands on a far design point; importance
sampling centred there, and subset sampling, whose levels follow the same mode, miss it too.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import openturns as ot

from robustrel.plugin import (
    Backend,
    Capabilities,
    DesignPoint,
    ModelError,
    ReliabilityProblem,
    ReliabilityResult,
    beta_from_probability,
    check_sampling_budget,
    empirical_cdf,
    hookimpl,
    standard_normal,
)

from .openturns_translation import SystemFunction, joint_distribution

__all__ = ["OpenTURNSFORM", "OpenTURNSIS", "OpenTURNSMCS", "OpenTURNSSORM", "OpenTURNSSubset",
           "joint_distribution"]

SOLVERS = {"AbdoRackwitz": ot.AbdoRackwitz, "SQP": ot.SQP, "Cobyla": ot.Cobyla}
FORMULAS = ("hohenbichler", "breitung", "tvedt")
TOLERANCES = ("absolute", "relative", "residual", "constraint")
#: Largest accepted |g(x*)| / |g(mean)| at a FORM design point.
RESIDUAL_TOLERANCE = 1e-3
LIMIT_STATE_CHECK = "Analytical-LimitStateToleranceFactor"


def _seed(rng: np.random.Generator) -> int:
    seed = int(rng.integers(0, 2 ** 31 - 1))
    ot.RandomGenerator.SetSeed(seed)
    return seed


# ---------------------------------------------------------------------- FORM and SORM
class OpenTURNSFORM(Backend):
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

    def __init__(self, *, solver: str = "AbdoRackwitz", max_iterations: int = 100,
                 starting_point: Mapping[str, float] | None = None,
                 tolerances: Mapping[str, float] | None = None,
                 gradient_step: float = 1e-5) -> None:
        self.solver = solver
        self.max_iterations = max_iterations
        self.starting_point = starting_point
        self.tolerances = tolerances
        self.gradient_step = gradient_step

    def _solver(self, problem: ReliabilityProblem,
                fn: SystemFunction) -> ot.OptimizationAlgorithm:
        if self.solver not in SOLVERS:
            raise ModelError(f"unknown OpenTURNS solver {self.solver!r}; use one of "
                             f"{list(SOLVERS)}")
        solver = SOLVERS[self.solver]()
        solver.setCheckStatus(False)  # a failed search is reported, not raised
        solver.setMaximumIterationNumber(int(self.max_iterations))
        for kind, value in (self.tolerances or {}).items():
            if kind not in TOLERANCES:
                raise ModelError(f"unknown tolerance {kind!r}; use some of {TOLERANCES}")
            getattr(solver, f"setMaximum{kind.capitalize()}Error")(float(value))
        start = dict(zip(problem.space.random_names, fn.base[fn.index], strict=True))
        unknown = set(self.starting_point or {}) - set(start)
        if unknown:
            raise ModelError(f"starting_point names {sorted(unknown)}, which are not random "
                             f"parameters {list(start)}")
        start.update({k: float(v) for k, v in (self.starting_point or {}).items()})
        solver.setStartingPoint(list(start.values()))
        return solver

    def _run(self, problem: ReliabilityProblem, fn: SystemFunction, sorm: bool = False,
             hessian_step: float = 1e-3) -> tuple[Any, DesignPoint, list[str], dict[str, Any]]:
        """Run OpenTURNS FORM (or SORM); return its result, the design point and the checks."""
        event = fn.event(self.gradient_step, hessian_step)
        algo = (ot.SORM if sorm else ot.FORM)(self._solver(problem, fn), event)
        # OpenTURNS raises, losing the point, when the search ends off the limit state; the
        # checks below report that as not_converged instead
        old = ot.ResourceMap.GetAsScalar(LIMIT_STATE_CHECK)
        ot.ResourceMap.SetAsScalar(LIMIT_STATE_CHECK, 1e300)
        try:
            fn.run(algo)
        finally:
            ot.ResourceMap.SetAsScalar(LIMIT_STATE_CHECK, old)
        res = algo.getResult()
        opt = res.getOptimizationResult()
        xr = np.array(res.getPhysicalSpaceDesignPoint())
        g_mean, g_star = fn(np.vstack([fn.base[fn.index], xr]))  # the checks: two points
        residual = abs(g_star) / max(abs(g_mean), 1e-300)
        messages = []
        solved = opt.getStatus() == ot.OptimizationResult.SUCCESS
        if not solved:
            messages.append(f"OpenTURNS {self.solver} did not converge: "
                            f"{opt.getStatusMessage() or 'status ' + str(opt.getStatus())}")
        elif opt.getIterationNumber() >= self.max_iterations:  # reported as a success
            solved = False
            messages.append(f"OpenTURNS {self.solver} stopped at its budget of "
                            f"{self.max_iterations} iterations")
        if residual > RESIDUAL_TOLERANCE:
            messages.append(f"design point is off the limit state: |g(x*)| / |g(mean)| = "
                            f"{residual:.2e} > {RESIDUAL_TOLERANCE:g}")
        beta = float(res.getHasoferReliabilityIndex())
        if res.getIsStandardPointOriginInFailureSpace():
            beta = -beta
        x = fn.full(xr)[0]
        u = problem.space.to_standard(x[None, :])[0]
        alpha = u / beta if beta != 0 else u
        names = problem.space.random_names
        ok, why = problem.is_physical(u[None, :])
        if not ok[0]:
            messages.append(f"design point lies outside the physical domain: {', '.join(why)}")
        labels = problem.component_labels
        dp = DesignPoint(
            u=u, x=x, alpha=alpha, beta=beta,
            importance=dict(zip(names, (alpha ** 2).tolist(), strict=True)),
            label=labels[0] if len(labels) == 1 else f"series system of {len(labels)}",
            probability=float(standard_normal.sf(beta)), residual=float(residual),
            converged=solved and residual <= RESIDUAL_TOLERANCE, physical=bool(ok[0]),
            details={
                "openturns_importance_factors": dict(zip(
                    names, map(float, res.getImportanceFactors()), strict=True)),
                "openturns_standard_point": list(map(float, res.getStandardSpaceDesignPoint())),
                "solver": self.solver, "iterations": int(opt.getIterationNumber()),
                "solver_calls": int(opt.getCallsNumber()),
                "solver_status": opt.getStatusMessage(),
            })
        diag = {"g_mean": float(g_mean), "g_design_point": float(g_star),
                "absolute_error": float(opt.getAbsoluteError()),
                "constraint_error": float(opt.getConstraintError())}
        return res, dp, messages, diag

    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        _, dp, messages, diag = self._run(problem, SystemFunction(problem))
        return ReliabilityResult(
            method=self.method, backend=self.name,
            status="converged" if dp.converged else "not_converged",
            failure_probability=float(standard_normal.sf(dp.beta)), beta=dp.beta,
            design_points=(dp,), importance=dict(dp.importance), messages=tuple(messages),
            diagnostics=diag)


class OpenTURNSSORM(OpenTURNSFORM):
    """OpenTURNS SORM: FORM's design point with the Breitung, Hohenbichler and Tvedt formulas.

    Parameters
    ----------
    formula : {"hohenbichler", "breitung", "tvedt"}
        The formula that gives the answer; all three are in ``approximations``.
    hessian_step : float
        Central-difference step of the Hessian, in standard deviations of each parameter.
    **form_options
        The options of :class:`OpenTURNSFORM`.
    """

    name = "openturns-sorm"
    method = "SORM"

    def __init__(self, *, formula: str = "hohenbichler", hessian_step: float = 1e-3,
                 solver: str = "AbdoRackwitz", max_iterations: int = 100,
                 starting_point: Mapping[str, float] | None = None,
                 tolerances: Mapping[str, float] | None = None,
                 gradient_step: float = 1e-5) -> None:
        super().__init__(solver=solver, max_iterations=max_iterations,
                         starting_point=starting_point, tolerances=tolerances,
                         gradient_step=gradient_step)
        self.formula = formula
        self.hessian_step = hessian_step

    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        if self.formula not in FORMULAS:
            raise ModelError(f"unknown SORM formula {self.formula!r}; use one of {FORMULAS}")
        res, dp, messages, diag = self._run(problem, SystemFunction(problem), sorm=True,
                                            hessian_step=self.hessian_step)
        approximations: dict[str, float | None] = {"form": dp.probability}
        for f in FORMULAS:
            try:
                approximations[f] = float(getattr(res, f"getEventProbability{f.capitalize()}")())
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
        kappa = [float(k) for k in res.getSortedCurvatures()]
        details = {**dp.details, "curvatures": kappa, "form_probability": dp.probability,
                   "sorm": {f: approximations[f] for f in FORMULAS}}
        dp = dataclasses.replace(dp, probability=p, details=details)
        return ReliabilityResult(
            method=self.method, backend=self.name, status=status, failure_probability=p,
            beta=beta_from_probability(p), design_points=(dp,), importance=dict(dp.importance),
            approximations=approximations, messages=tuple(messages),
            diagnostics={**diag, "curvatures": kappa})


# ---------------------------------------------------------------------- sampling
def _simulate(algo: Any, fn: SystemFunction, block_size: int, target_cov: float | None = None,
              max_samples: int | None = None) -> tuple[float, tuple[float, float], float, int,
                                                        list[str]]:
    """Run a simulation algorithm; return p, its 95 % interval, c.o.v., samples, failed checks."""
    algo.setBlockSize(int(block_size))
    if target_cov is not None and max_samples is not None:
        algo.setMaximumCoefficientOfVariation(float(target_cov))
        algo.setMaximumOuterSampling(max(1, math.ceil(max_samples / block_size)))
    fn.run(algo)
    res = algo.getResult()
    p = float(res.getProbabilityEstimate())
    cov = float(res.getCoefficientOfVariation()) if p > 0 else math.inf
    half = float(standard_normal.ppf(0.975)) * p * cov if p > 0 else 0.0
    n = int(res.getOuterSampling()) * int(res.getBlockSize())
    messages = []
    if target_cov is not None and not cov <= target_cov:
        messages.append(f"out of budget: coefficient of variation {cov:.3g} > target "
                        f"{target_cov:g} after {n} samples")
    return p, (max(0.0, p - half), min(1.0, p + half)), cov, n, messages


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
        Points evaluated per call (the stopping rule is checked after each block).
    """

    name = "openturns-mcs"
    method = "MCS"
    capabilities = Capabilities(cdf=True, series_systems=True)  # samples the exact union

    def __init__(self, *, target_cov: float = 0.05, max_samples: int = 200_000,
                 block_size: int = 1000) -> None:
        self.target_cov = target_cov
        self.max_samples = max_samples
        self.block_size = block_size

    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        check_sampling_budget(self.target_cov, self.max_samples, self.block_size)
        seed = _seed(rng)
        fn = SystemFunction(problem, record=True)
        algo = ot.ProbabilitySimulationAlgorithm(fn.event(), ot.MonteCarloExperiment())
        out = _simulate(algo, fn, self.block_size, self.target_cov, self.max_samples)
        cdf = empirical_cdf(np.concatenate(fn.values or [np.empty(0)]))
        return _sampled(self, *out, {"openturns_seed": seed}, cdf=cdf)


class OpenTURNSIS(Backend):
    """Importance sampling around the OpenTURNS FORM design point, in standard space.

    A unit normal density centred at FORM's standard-space design point samples the
    ``StandardEvent``; the FORM search is part of the cost.

    Parameters
    ----------
    target_cov, max_samples, block_size
        As for :class:`OpenTURNSMCS` (``max_samples`` counts sampling points only).
    solver, max_iterations, gradient_step
        Options of the FORM search (see :class:`OpenTURNSFORM`).
    """

    name = "openturns-is"
    method = "IS"
    capabilities = Capabilities(rare_events=True)

    def __init__(self, *, target_cov: float = 0.1, max_samples: int = 10_000,
                 block_size: int = 100, solver: str = "AbdoRackwitz", max_iterations: int = 100,
                 gradient_step: float = 1e-5) -> None:
        self.target_cov = target_cov
        self.max_samples = max_samples
        self.block_size = block_size
        self.solver = solver
        self.max_iterations = max_iterations
        self.gradient_step = gradient_step

    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        check_sampling_budget(self.target_cov, self.max_samples, self.block_size)
        form = OpenTURNSFORM(solver=self.solver, max_iterations=self.max_iterations,
                             gradient_step=self.gradient_step)
        fn = SystemFunction(problem)
        res, dp, messages, _ = form._run(problem, fn)
        n_form = problem.n_evaluations
        seed = _seed(rng)
        centre = res.getStandardSpaceDesignPoint()
        q = problem.n_random
        instrumental = ot.Normal(centre, ot.Point(q, 1.0), ot.CorrelationMatrix(q))
        event = ot.StandardEvent(res.getLimitStateVariable())
        algo = ot.ProbabilitySimulationAlgorithm(event,
                                                 ot.ImportanceSamplingExperiment(instrumental))
        p, ci, cov, n, failed = _simulate(algo, fn, self.block_size, self.target_cov,
                                          self.max_samples)
        diag = {"openturns_seed": seed, "form_beta": dp.beta, "form_evaluations": n_form}
        return _sampled(self, p, ci, cov, n, failed, diag, design_points=(dp,),
                        notes=tuple(f"FORM (the sampling centre): {m}" for m in messages),
                        importance=dict(dp.importance))


class OpenTURNSSubset(Backend):
    """OpenTURNS subset sampling (``SubsetSampling``, Au and Beck 2001).

    Parameters
    ----------
    conditional_probability : float
        Target probability of each level given the previous one.
    block_size, max_outer_sampling : int
        Each level draws ``block_size * max_outer_sampling`` points.
    proposal_range : float
        Width of the Metropolis-Hastings proposal (OpenTURNS' default 2).
    """

    name = "openturns-subset"
    method = "Subset"
    capabilities = Capabilities(rare_events=True, series_systems=True)

    def __init__(self, *, conditional_probability: float = 0.1, block_size: int = 100,
                 max_outer_sampling: int = 10, proposal_range: float = 2.0) -> None:
        self.conditional_probability = conditional_probability
        self.block_size = block_size
        self.max_outer_sampling = max_outer_sampling
        self.proposal_range = proposal_range

    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        if not 0 < self.conditional_probability < 1:
            raise ModelError("conditional_probability must be in (0, 1), got "
                             f"{self.conditional_probability!r}")
        check_sampling_budget(1.0, self.max_outer_sampling, self.block_size)
        seed = _seed(rng)
        fn = SystemFunction(problem)
        algo = ot.SubsetSampling(fn.event(), float(self.proposal_range),
                                 float(self.conditional_probability))
        algo.setMaximumOuterSampling(int(self.max_outer_sampling))
        p, ci, cov, n, messages = _simulate(algo, fn, self.block_size)
        if p <= 0:
            messages.append("no failure was reached")
        levels = int(algo.getStepsNumber())
        diag = {"openturns_seed": seed, "levels": levels,
                "threshold_per_level": list(map(float, algo.getThresholdPerStep())),
                "cov_per_level": list(map(float, algo.getCoefficientOfVariationPerStep()))}
        return _sampled(self, p, ci, cov, n, messages, diag)


@hookimpl
def robustrel_register_backends(registry: Any) -> None:
    """Register the OpenTURNS back-ends."""
    for cls in (OpenTURNSFORM, OpenTURNSSORM, OpenTURNSIS, OpenTURNSSubset, OpenTURNSMCS):
        registry.add(cls)
