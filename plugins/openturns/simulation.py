"""Driving OpenTURNS' simulation algorithms: its one random generator, time budgets, a two-stage
importance sampling and subset sampling that stops when it stalls.

**One analysis in OpenTURNS at a time.**  OpenTURNS draws every random number from one
process-wide generator (``ot.RandomGenerator``), which analyses running side by side in threads
would share: each would draw from a stream the other moves, and neither would be reproducible.
Its FORM reads a process-wide ``ResourceMap`` setting that the adapter changes for the search.
And its Python wrapper installs a SIGINT handler of its own around its calls and puts the
previous one back after them: two threads inside OpenTURNS at once can leave OpenTURNS'
handler in place, after which Ctrl-C aborts the whole process ("terminate called after throwing
an instance of 'OT::InterruptionException'") instead of raising ``KeyboardInterrupt``.  Every
adapter's analysis therefore runs :func:`serialized`, holding :data:`OPENTURNS_STATE`, a
process-wide lock, from start to end, and samples inside :func:`openturns_random`, which seeds
the generator from the analysis' own NumPy generator: the draws of one analysis are those it
makes alone, whatever runs beside it.  Analyses that use OpenTURNS in threads wait for one
another (each limit state still evaluates on robustrel's thread pool, and the core's checks of
an answer run after the lock is released); code outside these adapters that calls OpenTURNS in
another thread at the same time is not held by the lock.

**Time budgets.**  With a budget (``max_time_s``) each block is sized from the measured cost per
point to take at most a share of the time left, since OpenTURNS looks at its clock
(``setMaximumTimeDuration``) only between blocks.

**Importance sampling in two stages.**  A run that stops as soon as its estimated coefficient of
variation falls below the target is biased: the estimate of the c.o.v. is smaller where the
estimate of ``p`` is larger, so the runs that stop early are those that happen to be high (on a
linear limit state centred at its design point, runs stopped after 300 of some 400 points are
17 % high on average, some 35 %), and their 95 % intervals miss the truth more often than 5 %.
:func:`importance_sample` draws a pilot sample first, which only sizes the second: the number of
points that gives the target c.o.v. with a margin (:data:`PLAN_MARGIN`); the answer is the
second sample's, whose size was fixed before it was drawn, with OpenTURNS' own variance estimate
of it.  A pilot cut short by the budget, or a second stage cut by it, is pooled instead (its
size then depends on the budget, not on the sample), and is not ``converged``.

**Subset sampling** is stopped when its level thresholds stall, where OpenTURNS would add levels
for ever.
"""

from __future__ import annotations

import contextlib
import functools
import math
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import openturns as ot

from robustrel.plugin import TimeBudget, clopper_pearson

from .translation import SystemFunction, _estimate, interval, quiet_warnings

__all__ = ["OPENTURNS_STATE", "PILOT_FAILURES", "PLAN_MARGIN", "STALLED_LEVELS", "Stage",
           "fitted_block", "importance_sample", "openturns_random", "run_subset", "serialized",
           "simulate"]

#: The lock of OpenTURNS' process-wide state (its random generator, its ``ResourceMap``, its
#: SIGINT handler), held by an adapter's analysis from start to end.
OPENTURNS_STATE = threading.RLock()
#: Failures the pilot of importance sampling must see before it sizes the second stage.
PILOT_FAILURES = 10
#: The second stage of importance sampling is sized for a c.o.v. of ``target / PLAN_MARGIN``,
#: so that the pilot's estimate of the spread and the second sample's own estimate of its
#: c.o.v., which both scatter (by some 7 % and 5 % for 200 and 500 points on a linear limit
#: state), still meet the target: together they exceed the margin less than once in 1000.
PLAN_MARGIN = 1.3


def serialized(analyze: Callable[..., Any]) -> Callable[..., Any]:
    """A back-end's ``_analyze`` that holds :data:`OPENTURNS_STATE` from start to end.

    Parameters
    ----------
    analyze : callable
        ``_analyze(self, problem, rng)``.
    """
    @functools.wraps(analyze)
    def run(self: Any, problem: Any, rng: np.random.Generator) -> Any:
        with OPENTURNS_STATE:
            return analyze(self, problem, rng)
    return run


@contextlib.contextmanager
def openturns_random(rng: np.random.Generator) -> Iterator[int]:
    """Hold :data:`OPENTURNS_STATE` and seed OpenTURNS' generator from ``rng``; yield the seed.

    Parameters
    ----------
    rng : numpy.random.Generator
        The analysis' generator (one number is drawn from it).
    """
    seed = int(rng.integers(0, 2 ** 31 - 1))
    with OPENTURNS_STATE:
        ot.RandomGenerator.SetSeed(seed)
        yield seed


def fitted_block(fn: SystemFunction, clock: TimeBudget, block_size: int) -> tuple[int, int]:
    """The block size that fits the clock, and the evaluations spent measuring the cost.

    Without a time budget it is ``block_size``.  With one, the cost per point is that of the
    calls so far (a FORM search) or of one timed evaluation at the mean, and a block is sized to
    take at most a share of the time left: OpenTURNS checks the clock between blocks only.

    Parameters
    ----------
    fn : SystemFunction
        The limit state OpenTURNS samples.
    clock : TimeBudget
        The analysis' clock.
    block_size : int
        The largest block.
    """
    if clock.max_time_s is None:
        return int(block_size), 0
    cost, probe = fn.cost_per_point(), 0
    if cost is None:  # one evaluation at the mean, outside the recorded values
        t0 = time.perf_counter()
        fn.problem.system_g_x(fn.full(fn.base[fn.index]))
        cost, probe = time.perf_counter() - t0, 1
    return clock.block_for(cost, int(block_size)), probe


def simulate(algo: Any, fn: SystemFunction, what: str, block: int, clock: TimeBudget,
              target_cov: float, max_samples: int) -> tuple[float, tuple[float, float], float,
                                                            int, list[str]]:
    """Run a ``ProbabilitySimulationAlgorithm``; return p, its 95 % interval, c.o.v., samples
    and failed checks.

    Parameters
    ----------
    algo : ot.ProbabilitySimulationAlgorithm
        The algorithm.
    fn : SystemFunction
        The limit state it samples.
    what : str
        The algorithm, for messages.
    block : int
        Points per block.
    clock : TimeBudget
        The analysis' clock (OpenTURNS stops after the block in which it runs out).
    target_cov : float
        Target coefficient of variation.
    max_samples : int
        Budget of samples.
    """
    fn.finite = False  # sampling counts g = -inf as a failure like any other value
    algo.setBlockSize(int(block))
    algo.setMaximumCoefficientOfVariation(float(target_cov))
    algo.setMaximumOuterSampling(max(1, math.ceil(max_samples / block)))
    if clock.max_time_s is not None:  # checked by OpenTURNS after each block
        algo.setMaximumTimeDuration(max(clock.remaining, 1e-6))
    t0 = time.perf_counter()
    fn.run(algo, what)
    notes: list[str] = []
    p, ci, cov = _estimate(algo.getResult(), notes)
    n = int(algo.getResult().getOuterSampling()) * int(algo.getResult().getBlockSize())
    clock.record(n, time.perf_counter() - t0)
    messages = []
    if not cov <= target_cov:
        messages.append(
            f"{clock.message(n)}: coefficient of variation {cov:.3g} > target {target_cov:g}"
            if clock.out() and n < max_samples else
            f"out of budget: coefficient of variation {cov:.3g} > target {target_cov:g} after "
            f"{n} samples")
    return p, ci, cov, n, messages + notes


@dataclass(frozen=True)
class Stage:
    """One or more pooled runs of a simulation algorithm.

    Attributes
    ----------
    n : int
        Points drawn.
    p : float
        Estimate of the probability.
    variance : float
        OpenTURNS' estimate of the variance of ``p``.
    failures : int
        Points that failed.
    """

    n: int
    p: float
    variance: float
    failures: int

    @property
    def cov(self) -> float:
        """The coefficient of variation of ``p`` (``inf`` when no point failed)."""
        return math.sqrt(max(self.variance, 0.0)) / self.p if self.p > 0 else math.inf

    def pooled(self, other: Stage) -> Stage:
        """This stage and ``other`` as one sample.

        Parameters
        ----------
        other : Stage
            The other.
        """
        n = self.n + other.n
        return Stage(n, (self.n * self.p + other.n * other.p) / n,
                     (self.n ** 2 * self.variance + other.n ** 2 * other.variance) / n ** 2,
                     self.failures + other.failures)


def _stage(algo: Any, fn: SystemFunction, what: str, block: int, points: int,
           clock: TimeBudget) -> Stage:
    """Run ``algo`` for ``points`` (whole blocks) or until the clock runs out."""
    fn.finite = False
    algo.setBlockSize(int(block))
    algo.setMaximumCoefficientOfVariation(0.0)  # a fixed size: never stopped by its c.o.v.
    algo.setMaximumOuterSampling(max(1, math.ceil(points / block)))
    if clock.max_time_s is not None:
        algo.setMaximumTimeDuration(max(clock.remaining, 1e-6))
    fn.values = []
    t0 = time.perf_counter()
    fn.run(algo, what)
    res = algo.getResult()
    n = int(res.getOuterSampling()) * int(res.getBlockSize())
    clock.record(n, time.perf_counter() - t0)
    g = np.concatenate(fn.values or [np.empty(0)])
    return Stage(n, float(res.getProbabilityEstimate()), float(res.getVarianceEstimate()),
                 int(np.count_nonzero(g <= 0)))


def importance_sample(make: Callable[[], Any], fn: SystemFunction, what: str, block: int,
                      clock: TimeBudget, target_cov: float, max_samples: int,
                      pilot_samples: int) -> tuple[float, tuple[float, float], float, int,
                                                   list[str], dict[str, Any]]:
    """Importance sampling in two stages (see the module's docstring); return p, its 95 %
    interval, c.o.v., the points drawn, failed checks and diagnostics.

    Parameters
    ----------
    make : callable
        ``make()`` is a new ``ProbabilitySimulationAlgorithm`` (one per stage; they draw from
        OpenTURNS' generator one after the other).
    fn : SystemFunction
        The limit state it samples (recording its values).
    what : str
        The algorithm, for messages.
    block : int
        Points per block.
    clock : TimeBudget
        The analysis' clock.
    target_cov : float
        Target coefficient of variation.
    max_samples : int
        Budget of points, both stages.
    pilot_samples : int
        Points of the pilot (more, doubling, until it sees :data:`PILOT_FAILURES` failures).
    """
    pilot = _stage(make(), fn, what, block, min(pilot_samples, max_samples), clock)
    while (pilot.failures < PILOT_FAILURES and pilot.n < max_samples and not clock.out()):
        more = _stage(make(), fn, what, block, min(pilot.n, max_samples - pilot.n), clock)
        pilot = pilot.pooled(more)
    planned = 0
    if pilot.failures >= PILOT_FAILURES and pilot.n < max_samples and not clock.out():
        spread = pilot.cov * math.sqrt(pilot.n)  # the c.o.v. of one point's weighted indicator
        planned = block * max(1, math.ceil((PLAN_MARGIN * spread / target_cov) ** 2 / block))
    answer, n, cut = pilot, pilot.n, True
    if planned:
        main = _stage(make(), fn, what, block, min(planned, max_samples - pilot.n), clock)
        n += main.n
        cut = main.n < planned
        answer = pilot.pooled(main) if cut else main
    messages: list[str] = []
    p, ci, cov = interval(answer.p, answer.cov, messages)
    if not cov <= target_cov:
        messages.insert(0, (
            f"{clock.message(n)}: coefficient of variation {cov:.3g} > target {target_cov:g}"
            if clock.out() and n < max_samples else
            f"out of budget: coefficient of variation {cov:.3g} > target {target_cov:g} after "
            f"{n} samples" if cut else
            f"the coefficient of variation of the second sample, {cov:.3g}, exceeds the target "
            f"{target_cov:g} it was sized for from the pilot of {pilot.n} points "
            f"({pilot.failures} failures): the pilot underestimated the spread of the weights, "
            "as it does where the centres cover a failure region poorly (raise pilot_samples)"))
    return p, ci, cov, n, messages, {
        "pilot_samples": pilot.n, "pilot_failures": pilot.failures, "planned_samples": planned,
        "estimate_samples": answer.n, "estimate_failures": answer.failures}


#: Levels whose thresholds do not fall after which subset sampling is stopped as stalled.
STALLED_LEVELS = 3


def run_subset(algo: Any, fn: SystemFunction, what: str,
               clock: TimeBudget) -> tuple[float, tuple[float, float], float, int, list[str]]:
    """Run ``SubsetSampling``, stopped when its levels stall or the clock runs out; return p,
    its interval, c.o.v., samples and failed checks.

    OpenTURNS adds levels for ever when the thresholds stop falling, and raises (losing its
    result) when it is stopped; the levels done are read back from the algorithm.

    Parameters
    ----------
    algo : ot.SubsetSampling
        The algorithm, its blocks set.
    fn : SystemFunction
        The limit state it samples (recording its values).
    what : str
        The algorithm, for messages.
    clock : TimeBudget
        The analysis' clock.
    """
    fn.finite = False
    stalled: list[float] = []
    timed_out: list[bool] = []

    def stop() -> bool:
        t = list(algo.getThresholdPerStep())
        if len(t) >= STALLED_LEVELS and t[-1] >= t[-STALLED_LEVELS]:
            stalled.append(t[-1])
        return bool(stalled)

    def interrupted(exc: BaseException) -> bool:
        timed_out.append(clock.max_time_s is not None and "TimeoutException" in str(exc))
        return bool(stalled) or timed_out[-1]

    algo.setStopCallback(stop)
    if clock.max_time_s is not None:
        algo.setMaximumTimeDuration(max(clock.remaining, 1e-6))
    t0 = time.perf_counter()
    with fn.guard(what, tolerated=interrupted), quiet_warnings():
        algo.run()
    n = fn.points
    clock.record(n, time.perf_counter() - t0)
    if not stalled and not any(timed_out):
        notes: list[str] = []
        p, ci, cov = _estimate(algo.getResult(), notes)
        return p, ci, cov, n, notes
    levels = list(map(float, algo.getProbabilityEstimatePerStep()))
    thresholds = list(map(float, algo.getThresholdPerStep()))
    if stalled:
        return 0.0, (0.0, levels[-1]), math.inf, n, [
            f"subset sampling stalled: the level threshold stayed at g = {stalled[0]:.6g} for "
            f"{STALLED_LEVELS} levels ({n} samples) without nearing failure (g <= 0): the limit "
            "state is constant or flat on the way; no failure was reached, and p is not "
            f"estimated beyond P(g <= {stalled[0]:.6g}) ~ {levels[-1]:.3g}"]
    clock.ran_out = True
    if levels:
        return levels[-1], (0.0, levels[-1]), math.inf, n, [
            f"{clock.message(n)} after {len(levels)} level(s) of subset sampling: the estimate "
            f"so far is P(g <= {thresholds[-1]:.4g}) = {levels[-1]:.3g}, an upper bound of p"]
    g = np.concatenate(fn.values or [np.empty(0)])  # the first level: crude Monte Carlo
    k = int(np.count_nonzero(g <= 0))
    ci = clopper_pearson(k, max(len(g), 1))
    return k / max(len(g), 1), ci, math.inf, n, [
        f"{clock.message(n)} in the first level of subset sampling: the estimate so far is "
        f"crude Monte Carlo, {k} failures in {len(g)} samples"]
