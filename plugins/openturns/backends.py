"""OpenTURNS sampling back-ends: importance sampling, subset sampling and Monte Carlo
(``"openturns-is"``, ``"openturns-subset"``, ``"openturns-mcs"``); FORM and SORM are in
:mod:`.analytical` and :mod:`.sorm` (and importable from here, as before).

The ParameterSpace becomes an OpenTURNS ``JointDistribution`` of the random parameters and the
limit state one counted ``PythonFunction`` whose value is the series-system value ``min_j g_j``
(:mod:`.translation`).  Each analysis holds OpenTURNS' process-wide state from start to end
(:func:`.simulation.serialized`) and seeds its one generator from the analysis' own
(:func:`.simulation.openturns_random`), so that analyses side by side in threads give what each
gives alone.

Importance sampling is centred at OpenTURNS FORM's design points (one search per series
component; a mixture of unit normals when there are several) and drawn in two stages, a pilot
that sizes a second sample whose size is then fixed (:func:`.simulation.importance_sample`):
stopping one sample at its own estimated c.o.v. makes the runs that stop early the high ones.
A centre that is not a converged, physical design point makes the answer not ``converged``
(its samples may miss the failure domain, and their c.o.v. cannot show it); every answer but
crude Monte Carlo's also gets the core's check sample.  Results hold only NumPy and Python
values.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
import openturns as ot

from robustrel.plugin import (
    POSITIVE,
    PROBABILITY,
    Backend,
    Capabilities,
    ReliabilityProblem,
    ReliabilityResult,
    TimeBudget,
    beta_from_probability,
    empirical_cdf,
)

from .analytical import (
    FORM_BOUNDS,
    WINDOW,
    OpenTURNSFORM,
    Search,
    relevant,
    search_messages,
    union,
)
from .simulation import (
    fitted_block,
    importance_sample,
    openturns_random,
    run_subset,
    serialized,
    simulate,
)
from .sorm import OpenTURNSSORM
from .translation import OT_COUNT, CheckedOptions, SystemFunction, joint_distribution

__all__ = ["OpenTURNSFORM", "OpenTURNSIS", "OpenTURNSMCS", "OpenTURNSSORM", "OpenTURNSSubset",
           "joint_distribution"]

#: Closed ranges (``option_bounds``) of the sampling back-ends' options.
SAMPLING_BOUNDS = {"target_cov": POSITIVE, "max_samples": OT_COUNT, "block_size": OT_COUNT,
                   "max_time_s": POSITIVE}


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

    @serialized
    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        self.validate_options()  # again: an option may have been changed since construction
        clock = TimeBudget(self.max_time_s, self.block_size)
        fn = SystemFunction(problem, self.name, record=True)
        algo = ot.ProbabilitySimulationAlgorithm(fn.event(), ot.MonteCarloExperiment())
        block, probe = fitted_block(fn, clock, self.block_size)
        with openturns_random(rng) as seed:
            out = simulate(algo, fn, "OpenTURNS Monte Carlo (ProbabilitySimulationAlgorithm)",
                           block, clock, self.target_cov, self.max_samples)
        cdf = empirical_cdf(np.concatenate(fn.values or [np.empty(0)]))
        diag = {"openturns_seed": seed, "block_size": block, "timing_evaluations": probe,
                **clock.diagnostics()}
        return _sampled(self, *out, diag, cdf=cdf)


class OpenTURNSIS(CheckedOptions, Backend):
    """Importance sampling around the OpenTURNS FORM design points, in standard space, in two
    stages.

    Unit normal densities centred at FORM's standard-space design points (one search per
    series component; a mixture weighted by their FORM probabilities when several lie within
    3 of the nearest) sample the ``StandardEvent`` of the series system.  A pilot of
    ``pilot_samples`` points (more, doubling, until it has seen 10 failures) measures the
    spread of the weights; a second sample, of the size that gives ``target_cov`` with a margin
    of 1.3, gives the answer, with the 95 % interval of OpenTURNS' variance estimate of it
    (:func:`.simulation.importance_sample`).  The FORM searches are part of the cost (and of
    the time budget).

    Parameters
    ----------
    target_cov : float
        Target coefficient of variation of the answer (that of robustrel's ``is``).
    max_samples : int
        Budget of sampling points, both stages (the FORM searches come on top).
    block_size : int
        Points evaluated per call; with ``max_time_s`` the largest block, smaller ones being
        sized to the clock.
    pilot_samples : int
        Points of the pilot sample.
    max_time_s : float, optional
        Wall-clock budget in seconds, the FORM searches included; when it runs out the estimate
        so far is returned with status ``not_converged``.
    solver, max_iterations, gradient_step
        Options of the FORM searches (see :class:`OpenTURNSFORM`).
    sample_check : int
        Crude points (counted) of the check sample every answer gets (see
        :class:`~robustrel.plugin.Backend`); when their failures are improbable under the
        interval (a failure region the centres do not cover) the status is not
        ``converged``.  0 switches the check off.
    """

    name = "openturns-is"
    method = "IS"
    capabilities = Capabilities(rare_events=True, series_systems=True)
    option_bounds: ClassVar[dict[str, tuple[float, float]]] = {
        **SAMPLING_BOUNDS, **FORM_BOUNDS, "pilot_samples": OT_COUNT}

    def __init__(self, *, target_cov: float = 0.1, max_samples: int = 10_000,
                 block_size: int = 100, pilot_samples: int = 200, solver: str = "AbdoRackwitz",
                 max_iterations: int = 100,
                 gradient_step: float = ReliabilityProblem.DIFFERENCE_STEP,
                 max_time_s: float | None = None,
                 sample_check: int = Backend.sample_check) -> None:
        self.target_cov = target_cov
        self.max_samples = max_samples
        self.block_size = block_size
        self.pilot_samples = pilot_samples
        self.solver = solver
        self.max_iterations = max_iterations
        self.gradient_step = gradient_step
        self.max_time_s = max_time_s
        self.sample_check = sample_check

    @serialized
    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        self.validate_options()  # again: an option may have been changed since construction
        clock = TimeBudget(self.max_time_s, self.block_size)
        form = OpenTURNSFORM(solver=self.solver, max_iterations=self.max_iterations,
                             gradient_step=self.gradient_step)
        found, lost, nested = form.searches(problem, self.name)
        n_form, form_s = problem.n_evaluations, clock.elapsed
        fn = SystemFunction(problem, self.name, record=True)
        fn.seconds = sum(s.function.seconds for s in found)  # the cost per point so far
        fn.points = sum(s.function.points for s in found)
        near = relevant(found)  # (the others get a note)
        centres = [s for s in near if s.point.beta <= near[0].point.beta + WINDOW]
        with fn.guard("OpenTURNS importance sampling (building the instrumental density)"):
            instrumental = _instrumental(centres)
            event = ot.StandardEvent(fn.event(self.gradient_step))
        block, _ = fitted_block(fn, clock, self.block_size)
        with openturns_random(rng) as seed:
            p, ci, cov, n, failed, figures = importance_sample(
                lambda: ot.ProbabilitySimulationAlgorithm(
                    event, ot.ImportanceSamplingExperiment(instrumental)),
                fn, "OpenTURNS importance sampling (ProbabilitySimulationAlgorithm)", block,
                clock, self.target_cov, self.max_samples, self.pilot_samples)
        if clock.ran_out:
            failed = [f"{m} (the FORM search took {form_s:.3g} s of it)" for m in failed]
        notes = [*lost, *(f"FORM (the sampling centre): {m}"
                          for m in [*search_messages(found), *nested])]
        if lost or not all(s.point.converged for s in centres):
            # a wrong centre misses the failure domain, and the c.o.v. with it
            failed += [*notes, "the sampling centre is not a converged, physical design "
                       "point: the samples may miss the failure domain, and their coefficient "
                       "of variation cannot show it"]
            notes = []
        points = tuple(s.point for s in found)
        _, importance, _ = union(problem, points, [dp.probability for dp in points])
        diag = {"openturns_seed": seed, "form_beta": found[0].point.beta,
                "form_evaluations": n_form, "form_s": form_s, "block_size": block,
                "n_centres": len(centres), **figures, **clock.diagnostics()}
        return _sampled(self, p, ci, cov, n, failed, diag, design_points=points,
                        notes=tuple(notes), importance=importance)


def _instrumental(centres: list[Search]) -> ot.Distribution:
    """Unit normals at the standard-space design points of ``centres``, weighted by their FORM
    probabilities (a mixture when there are several)."""
    units = [ot.Normal(s.result.getStandardSpaceDesignPoint(),
                       ot.Point(len(s.point.u), 1.0), ot.CorrelationMatrix(len(s.point.u)))
             for s in centres]
    if len(units) == 1:
        return units[0]
    log_w = np.array([-0.5 * s.point.beta ** 2 for s in centres])
    return ot.Mixture(units, np.exp(log_w - log_w.max()).tolist())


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
    sample_check : int
        Crude points (counted) of the check sample every answer gets (see
        :class:`~robustrel.plugin.Backend`), set against the interval; 0 switches it off.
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
                 max_time_s: float | None = None, target_cov: float = 0.2,
                 sample_check: int = Backend.sample_check) -> None:
        self.conditional_probability = conditional_probability
        self.block_size = block_size
        self.max_outer_sampling = max_outer_sampling
        self.proposal_range = proposal_range
        self.max_time_s = max_time_s
        self.target_cov = target_cov
        self.sample_check = sample_check

    @serialized
    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        self.validate_options()  # again: an option may have been changed since construction
        clock = TimeBudget(self.max_time_s, self.block_size)
        fn = SystemFunction(problem, self.name, record=True)
        with fn.guard("OpenTURNS subset sampling (setting it up)"):
            algo = ot.SubsetSampling(fn.event(), float(self.proposal_range),
                                     float(self.conditional_probability))
        block, probe = fitted_block(fn, clock, self.block_size)
        algo.setBlockSize(block)  # the same points per level, in blocks that fit the clock
        algo.setMaximumOuterSampling(math.ceil(self.block_size * self.max_outer_sampling / block))
        with openturns_random(rng) as seed:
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
