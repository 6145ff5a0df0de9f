"""In-house sampling back-ends: crude Monte Carlo (``"mcs"``) and importance sampling (``"is"``).

Both draw standard normal points in batches from the generator that :meth:`Backend.analyze`
seeds, evaluate the series-system limit state (``min_j g_j``) on whole batches, and stop at a
target coefficient of variation or at a budget of samples or of time (``max_time_s``), whichever
comes first, with a progress bar of the samples drawn in a terminal
(``robustrel.plugin.progress``).  With a time budget the batches are sized to the clock: the
first holds one point, and each later one is sized from the measured cost per point to take at
most a quarter of the time left (and at most ten times the previous one), so that a slow,
unvectorised limit state overruns the budget by at most one such batch.  A run stopped by the
clock returns its estimate so far with status ``not_converged``.

The options are checked when a back-end is constructed (``option_bounds``: counts >= 1,
tolerances and time budgets > 0, confidence levels in (0, 1)).  Importance sampling works in
logarithms (log weights, log sums), so that it answers below the float range (``beta`` beyond
about 37.5) with ``log_probability``; its weighted mean, which can exceed 1, is clipped to
[0, 1] with its interval.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from scipy import special, stats

from robustrel.plugin import (
    COUNT,
    POSITIVE,
    PROBABILITY,
    Backend,
    Capabilities,
    Chunk,
    ModelError,
    ReliabilityProblem,
    ReliabilityResult,
    Tally,
    TimeBudget,
    beta_from_probability,
    cdf_summary,
    chunk_root,
    chunk_sizes,
    clopper_pearson,
    get_registry,
    hookimpl,
    merged_cdf,
    progress,
    run_chunks,
)

__all__ = ["ImportanceSampling", "MonteCarlo", "beta_from_log", "clipped_estimate",
           "log_importance_estimate", "log_importance_weights"]

#: Largest exponent of ``n s2 / s1^2`` taken (below ``exp``'s overflow at 709; the ratio is
#: at most ``n`` in exact arithmetic).
MAX_LOG_RATIO = 700.0
#: Below this probability (near the smallest normal float) the index is computed from
#: ``log p``.
TINY_PROBABILITY = 1e-300


class MonteCarlo(Backend):
    """Crude Monte Carlo with a Clopper-Pearson interval.

    Parameters
    ----------
    target_cov : float
        Stop when the coefficient of variation of the estimate falls below this.
    max_samples : int
        Budget of limit-state evaluations.
    batch_size : int
        Points evaluated per call (the largest batch when ``max_time_s`` is set).
    confidence : float
        Level of the Clopper-Pearson interval.
    max_time_s : float, optional
        Wall-clock budget in seconds; when it runs out the estimate so far is returned with
        status ``not_converged``.
    stop_early : bool
        Stop as soon as the budget cannot reach the target: when even at the upper end of the
        interval ``p`` would need more than ``max_samples`` points for ``target_cov``.  The
        answer (``not_converged``) then says what the samples bound, e.g. "0 failures in
        100000 samples: p <= 3.69e-05 at 95 % confidence", instead of spending the rest of
        the budget to say nothing more.
    """

    name = "mcs"
    method = "MCS"
    capabilities = Capabilities(cdf=True, correlated_inputs=True, series_systems=True)
    sample_check = 0  # the answer is a crude sample itself
    option_bounds: ClassVar[dict[str, tuple[float, float]]] = {
        "target_cov": POSITIVE, "max_samples": COUNT, "batch_size": COUNT,
        "confidence": PROBABILITY, "max_time_s": POSITIVE}

    def __init__(self, *, target_cov: float = 0.05, max_samples: int = 1_000_000,
                 batch_size: int = 100_000, confidence: float = 0.95,
                 max_time_s: float | None = None, stop_early: bool = True) -> None:
        self.target_cov = target_cov
        self.max_samples = max_samples
        self.batch_size = batch_size
        self.confidence = confidence
        self.max_time_s = max_time_s
        self.stop_early = stop_early

    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        self.validate_options()  # again: an option may have been changed since construction
        clock = TimeBudget(self.max_time_s, self.batch_size)
        least = min(int(self.batch_size), int(self.max_samples))  # trusted c.o.v. (see below)
        tally = _FailureCount(self.target_cov, least, self.confidence,
                              int(self.max_samples) if self.stop_early else None)
        with progress(self.max_samples, "mcs", unit="sample") as bar:
            run = run_chunks(_crude_chunk, problem, None,
                             sizes=chunk_sizes(self.max_samples, self.batch_size),
                             root=chunk_root(rng), tally=tally, label="mcs", bar=bar,
                             clock=clock if self.max_time_s is not None else None)
        n, k, cov = tally.n, tally.k, tally.cov
        p = k / n
        ci = clopper_pearson(k, n, self.confidence)
        messages = []
        status = "converged"
        if tally.hopeless:
            status = "not_converged"
            bound = (f"p <= {ci[1]:.3g}" if k == 0 else f"{ci[0]:.3g} <= p <= {ci[1]:.3g}")
            messages.append(
                f"stopped early: {k} failures in {n} samples: {bound} at "
                f"{self.confidence:.0%} confidence; a coefficient of variation of "
                f"{self.target_cov:g} would need at least {tally.needed:.2g} samples even at "
                f"p = {ci[1]:.3g}, beyond max_samples={self.max_samples} (a rare-event method, "
                "such as is or sorm, answers this)")
        elif cov > self.target_cov or n < least:
            status = "not_converged"
            head = clock.message(n) if clock.ran_out else "out of budget"
            messages.append(
                f"{head}: {k} failures in {n} samples give a coefficient of variation of "
                f"{cov:.3g} (target {self.target_cov:g}, on at least {least} samples); "
                f"{ci[0]:.3g} <= p <= {ci[1]:.3g} at {self.confidence:.0%} confidence")
        return ReliabilityResult(
            method=self.method, backend=self.name, status=status, failure_probability=p,
            beta=beta_from_probability(p), ci=ci, messages=tuple(messages),
            diagnostics={"n_samples": n, "n_failures": k, "cov": float(cov),
                         "n_chunks": run.used, "n_discarded_chunks": run.discarded,
                         **clock.diagnostics()},
            cdf=merged_cdf(tally.cdfs))


def _crude_chunk(problem: ReliabilityProblem, extra: None, chunk: Chunk) -> dict[str, Any]:
    """One chunk of crude Monte Carlo: its failures and its values' order statistics."""
    g = problem.system_g_u(chunk.generator().standard_normal((chunk.size, problem.n_random)))
    return {"k": int(np.count_nonzero(g <= 0)), "cdf": cdf_summary(g)}


class _FailureCount(Tally):
    """Failures in the chunks so far; done at the target c.o.v. on at least ``least`` points."""

    def __init__(self, target_cov: float, least: int, confidence: float,
                 budget: int | None) -> None:
        self.target_cov, self.least, self.confidence = target_cov, least, confidence
        self.budget = budget  # (None: never stop early)
        self.n = self.k = 0
        self.cov = math.inf
        self.needed = 0.0  # samples the target needs at the interval's upper end
        self.hopeless = False
        self.cdfs: list[dict[str, Any]] = []

    def add(self, value: dict[str, Any]) -> None:
        self.k += int(value["k"])
        self.n += int(value["cdf"]["n"])
        self.cdfs.append(value["cdf"])
        p = self.k / self.n
        self.cov = math.sqrt((1 - p) / (self.n * p)) if self.k else math.inf
        if (self.budget is not None and self.cov > self.target_cov
                and self.least <= self.n < self.budget):  # (on one whole batch at least)
            hi = clopper_pearson(self.k, self.n, self.confidence)[1]
            self.needed = (1 - hi) / (hi * self.target_cov ** 2) if 0 < hi < 1 else 0.0
            self.hopeless = self.needed > self.budget

    def done(self) -> bool:
        return (self.cov <= self.target_cov and self.n >= self.least) or self.hopeless

    def summary(self) -> str:
        lo, hi = clopper_pearson(self.k, self.n, self.confidence)
        return f"p {self.k / self.n:.3g} [{lo:.3g}, {hi:.3g}]"


class ImportanceSampling(Backend):
    """Importance sampling centred at the design point(s) of a FORM analysis.

    The sampling density is a mixture of unit normals centred at every design point within
    ``window`` of the most probable one, weighted by their FORM probabilities, plus a
    *defensive* share of the standard normal itself (Hesterberg, 1995), which bounds every
    weight by ``1 / defensive`` so that a strongly curved or second failure region the design
    points do not cover cannot make the estimator's variance explode unseen.  The design-point
    search is run by the registered back-end ``design_point_method`` and its evaluations are
    added to this analysis' count.  The estimator is computed in logarithms, so that a
    probability below the float range keeps its ``log_probability`` and a finite ``beta``
    (the logs of the interval's ends are in ``diagnostics["log_ci"]``); an estimate above 1 is
    reported as 1, with a message, and the interval is clipped to [0, 1].

    Parameters
    ----------
    target_cov : float
        Stop when the estimated coefficient of variation falls below this.
    max_samples : int
        Budget of sampling evaluations (the design-point search comes on top).
    batch_size : int
        Points per batch.
    design_point_method : str
        Registered back-end that supplies the design points (``"form"``).
    window : float
        Design points with ``beta <= beta_min + window`` become mixture centres.
    defensive : float
        Share of the samples drawn from the standard normal itself (0 for plain IS).
    confidence : float
        Level of the (normal-approximation) interval.
    max_time_s : float, optional
        Wall-clock budget in seconds, the design-point search included; when it runs out the
        estimate so far is returned with status ``not_converged``.
    """

    name = "is"
    method = "IS"
    capabilities = Capabilities(rare_events=True, correlated_inputs=True, series_systems=True)
    option_bounds: ClassVar[dict[str, tuple[float, float]]] = {
        "target_cov": POSITIVE, "max_samples": COUNT, "batch_size": COUNT,
        "window": (0.0, math.inf), "defensive": (0.0, 1.0), "confidence": PROBABILITY,
        "max_time_s": POSITIVE}

    def __init__(self, *, target_cov: float = 0.1, max_samples: int = 20_000,
                 batch_size: int = 500, design_point_method: str = "form", window: float = 3.0,
                 defensive: float = 0.1, confidence: float = 0.95,
                 max_time_s: float | None = None) -> None:
        self.target_cov = target_cov
        self.max_samples = max_samples
        self.batch_size = batch_size
        self.design_point_method = design_point_method
        self.window = window
        self.defensive = defensive
        self.confidence = confidence
        self.max_time_s = max_time_s

    def validate_options(self) -> None:
        """Check the options (:meth:`Backend.validate_options`) and that ``defensive`` < 1."""
        super().validate_options()
        if self.defensive >= 1:
            raise ModelError(f"back-end {self.name!r}: option defensive={self.defensive!r} must "
                             "lie in [0, 1): a defensive share of 1 leaves no samples to the "
                             "design points")

    def _mixture(self, problem: ReliabilityProblem,
                 form: ReliabilityResult) -> tuple[np.ndarray, np.ndarray]:
        """Centres and log weights of the components of the sampling density.

        Parameters
        ----------
        problem : ReliabilityProblem
            The problem (its number of random parameters).
        form : ReliabilityResult
            The design-point search, most important design point first.
        """
        points = [p for p in form.design_points
                  if p.beta <= form.design_points[0].beta + self.window]
        if not points:
            raise ModelError(f"no design point lies within window={self.window!r} of the most "
                             f"probable one (beta = {form.design_points[0].beta!r})")
        centres = np.array([p.u for p in points])
        logw = -0.5 * np.array([p.beta for p in points]) ** 2  # ~ FORM probabilities
        logw = logw - special.logsumexp(logw) + np.log1p(-self.defensive)
        if self.defensive > 0:  # the standard normal as one more component
            centres = np.vstack([centres, np.zeros(problem.n_random)])
            logw = np.append(logw, np.log(self.defensive))
        return centres, logw

    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        self.validate_options()  # again: an option may have been changed since construction
        clock = TimeBudget(self.max_time_s, self.batch_size)
        finder = get_registry().create(self.design_point_method)
        finder.require("design_point")
        finder.sample_check = 0  # this analysis' answer is checked as a whole
        form = finder.analyze(problem)
        search_s = clock.elapsed  # on the budget's clock, as the budget charges it
        problem.counter.add(form.n_evaluations)  # the search is part of this analysis' cost
        centres, logw = self._mixture(problem, form)
        least = min(int(self.batch_size), int(self.max_samples))  # trusted c.o.v.
        tally = _WeightSums(self.target_cov, least)
        with progress(self.max_samples, "is", unit="sample") as bar:
            run = run_chunks(_importance_chunk, problem, (centres, logw),
                       sizes=chunk_sizes(self.max_samples, self.batch_size),
                       root=chunk_root(rng), tally=tally, label="is", bar=bar,
                       clock=clock if self.max_time_s is not None else None)
        n, log_p, cov = tally.n, tally.log_p, tally.cov
        status, messages = "converged", list(form.messages)
        p, log_p, ci, log_ci = clipped_estimate(log_p, cov, self.confidence, messages)
        if cov > self.target_cov or n < least:
            status = "not_converged"
            messages.append(
                f"{clock.message(n)} (the design-point search took {search_s:.3g} s of "
                f"it): coefficient of variation {cov:.3g} (target {self.target_cov:g}, on at "
                f"least {least} samples)" if clock.ran_out else
                f"out of budget: coefficient of variation {cov:.3g} > target "
                f"{self.target_cov:g} after {n} samples")
        return ReliabilityResult(
            method=self.method, backend=self.name, status=status, failure_probability=p,
            beta=beta_from_log(p, log_p), log_probability=log_p, ci=ci,
            design_points=form.design_points, importance=dict(form.importance),
            messages=tuple(messages),
            diagnostics={"n_samples": n, "cov": float(cov), "n_centres": len(centres),
                         "n_chunks": run.used, "n_discarded_chunks": run.discarded,
                         "log_ci": log_ci, "design_point_evaluations": form.n_evaluations,
                         "design_point_s": search_s,
                         "form_probability": form.failure_probability,
                         "form_log_probability": form.log_probability, **clock.diagnostics()})


def _importance_chunk(problem: ReliabilityProblem, extra: tuple[np.ndarray, np.ndarray],
                      chunk: Chunk) -> dict[str, float]:
    """One chunk of importance sampling: the logs of its failures' weight sums."""
    centres, logw = extra
    gen = chunk.generator()
    which = gen.choice(len(centres), size=chunk.size, p=np.exp(logw))
    u = centres[which] + gen.standard_normal((chunk.size, problem.n_random))
    g = problem.system_g_u(u)
    lw = log_importance_weights(u[g <= 0], centres, logw)  # the failures' weights
    if not lw.size:
        return {"n": chunk.size, "log_s1": -math.inf, "log_s2": -math.inf}
    return {"n": chunk.size, "log_s1": float(special.logsumexp(lw)),
            "log_s2": float(special.logsumexp(2.0 * lw))}


class _WeightSums(Tally):
    """Sums of the failures' weights and of their squares, in logs, over the chunks so far."""

    def __init__(self, target_cov: float, least: int) -> None:
        self.target_cov, self.least = target_cov, least
        self.n = 0
        self.log_s1 = self.log_s2 = -math.inf
        self.log_p, self.cov = -math.inf, math.inf

    def add(self, value: dict[str, float]) -> None:
        self.n += int(value["n"])
        self.log_s1 = float(np.logaddexp(self.log_s1, value["log_s1"]))
        self.log_s2 = float(np.logaddexp(self.log_s2, value["log_s2"]))
        self.log_p, self.cov = log_importance_estimate(self.log_s1, self.log_s2, self.n)

    def done(self) -> bool:
        return self.cov <= self.target_cov and self.n >= self.least

    def summary(self) -> str:
        return f"p {math.exp(self.log_p):.3g}, c.o.v. {self.cov:.2g}"


def log_importance_weights(u: np.ndarray, centres: np.ndarray, logw: np.ndarray) -> np.ndarray:
    """``log phi(u) - log h(u)`` for the mixture ``h = sum_k w_k phi(u - c_k)`` of unit normals.

    Finite far below the float range of the weights themselves (``|u| = 40``).

    Parameters
    ----------
    u : ndarray, shape (N, q)
        Standard normal points.
    centres : ndarray, shape (K, q)
        Centres of the mixture's components.
    logw : ndarray, shape (K,)
        Log weights of the components (their exponentials sum to 1).
    """
    if not len(u):
        return np.empty(0)
    log_h = special.logsumexp(
        logw[None, :] - 0.5 * ((u[:, None, :] - centres[None]) ** 2).sum(axis=2), axis=1)
    return -0.5 * (u * u).sum(axis=1) - log_h


def log_importance_estimate(log_s1: float, log_s2: float, n: int) -> tuple[float, float]:
    """``log p`` and the coefficient of variation of the importance-sampling mean.

    ``p = s1 / n`` and ``c.o.v.^2 = (n s2 / s1^2 - 1) / n``, computed from the logs of the sums
    ``s1`` of the weights and ``s2`` of their squares (``n s2 / s1^2`` lies in [1, n]).

    Parameters
    ----------
    log_s1, log_s2 : float
        Logs of the sums of the failures' weights and of their squares (``-inf`` for none).
    n : int
        Samples drawn.
    """
    if log_s1 == -math.inf:
        return -math.inf, math.inf
    ratio = math.exp(min(log_s2 + math.log(n) - 2.0 * log_s1, MAX_LOG_RATIO))
    return log_s1 - math.log(n), math.sqrt(max(ratio - 1.0, 0.0) / n)


def clipped_estimate(log_p: float, cov: float, confidence: float, messages: list[str]
                     ) -> tuple[float, float, tuple[float, float], tuple[float, float]]:
    """The estimate and its normal-approximation interval, clipped to [0, 1].

    A weighted mean can exceed 1 (a problem that fails almost everywhere); it is reported as 1,
    with a message.  Returns ``p``, ``log p``, the interval and the logs of its ends.

    Parameters
    ----------
    log_p : float
        Log of the (unclipped) estimate.
    cov : float
        Its coefficient of variation.
    confidence : float
        Level of the interval.
    messages : list of str
        The messages of the answer (a clipped estimate adds one).
    """
    if not math.isfinite(cov):  # no failure: p = 0 exactly
        return 0.0, -math.inf, (0.0, 0.0), (-math.inf, -math.inf)
    half = float(stats.norm.ppf(0.5 + confidence / 2)) * cov
    log_ci = (min(log_p + math.log(1.0 - half), 0.0) if half < 1 else -math.inf,
              min(log_p + math.log1p(half), 0.0))
    if log_p > 0:
        messages.append(
            f"the weighted estimate {math.exp(log_p):.4g} exceeds 1 (the weights of a problem "
            "that fails almost everywhere, at the mean, say, need not average to at most 1); "
            "p is reported as 1 and its interval clipped to [0, 1]")
        log_p = 0.0
    return math.exp(log_p), log_p, (math.exp(log_ci[0]), math.exp(log_ci[1])), log_ci


def beta_from_log(p: float, log_p: float) -> float:
    """``-Phi^{-1}(p)``, through ``log p`` where ``p`` is below the float range.

    Parameters
    ----------
    p : float
        The probability.
    log_p : float
        Its logarithm.
    """
    if p >= TINY_PROBABILITY or not math.isfinite(log_p):
        return beta_from_probability(p)
    return float(-special.ndtri_exp(log_p))


@hookimpl
def robustrel_register_backends(registry: Any) -> None:
    """Register the in-house sampling back-ends."""
    registry.add(MonteCarlo)
    registry.add(ImportanceSampling)
