"""One sample, of stated power, that checks every answer (FORM, SORM, a surrogate, importance or
subset sampling) against the problem.

:meth:`Backend.analyze <robustrel.reliability.backend.Backend.analyze>` runs
:func:`sample_check` on every answer unless the back-end's ``sample_check`` is 0 (crude Monte
Carlo, whose answer is such a sample already).

**The estimator.**  One defensive mixture importance sampler: a share
:data:`DEFENSIVE_SHARE` of the points is standard normal (crude), the rest is drawn from unit
normals centred at every design point the answer reports within
:data:`~robustrel.reliability.result_checks.CHECK_WINDOW` of the nearest, each weighted by
``exp(-beta^2 / 2)``.  A failing point counts with the weight ``phi(u) / h(u)`` (``h`` the
mixture's density, computed in logarithms so that far tails keep their weights), which is at
most ``1 / DEFENSIVE_SHARE``: the estimator's variance stays bounded even when the design
points are useless, and its crude share sees the failure regions no design point covers.  An
answer without design points is checked by crude Monte Carlo.

**The interval.**  ``k failures in n: p in [lo, hi] at 99 %``.  Crude points: the exact binomial
(Clopper-Pearson) interval.  The mixture: the same exact interval for the *effective* number of
failures ``1 / c.o.v.^2`` (the Poisson form, so a count-like estimate gets the skew of a count
and a precise one the normal interval), with the sample c.o.v.; without failures, the upper end
that the crude share alone allows.

**The verdict.**  An answer is contradicted when it lies outside that interval by more than
:data:`RELATIVE_TOLERANCE` (a sampled answer: when its own interval does not overlap the
check's); a contradicted answer cannot be ``converged``, and the message names both numbers.

**The budget, in points.**  Batches of :data:`BATCH` points are drawn from the analysis' seed
until the estimate's c.o.v. is at most :data:`TARGET_COV` and at least
``FLOOR_FAILURES / (DEFENSIVE_SHARE * max(p, REACH))`` points are drawn, or the cap
(``Backend.sample_check``, :data:`CAP` by default) is reached:

- at least one batch, 500 evaluations; at most :data:`CAP`, 150,000;
- the c.o.v. target: with 100 effective failures the 99 % interval is ``[0.76, 1.29]`` times
  the estimate, so that an answer off by a factor of 2 lies beyond it and beyond the tolerance
  with probability about 0.98 (>= 0.9 with margin);
- the floor (at most 12,500 evaluations) lets the crude share see, on average, five failures of
  a region the design points miss that is as probable as the estimate, for estimates down to
  :data:`REACH` (a second branch carrying half of p >= 1e-3); it misses one with probability
  ``e^-5``, and a first failure there raises the c.o.v. so that the check goes on;
- the cap lets the crude share alone reach the c.o.v. target at p = 1e-3 (100 failures take
  125,000 points on average, 12,500 the standard deviation): the stated power holds for
  p >= 1e-3 even when the design points are useless.

A right answer with good design points costs 1,500 to 2,500 points at p ~ 1e-2 and the floor,
6,500 to 13,000, at p <= 1e-3.  The size never depends on the clock, so a seeded analysis gives
the same evaluations, messages and status on any machine, load or thread count; only under a
time budget the user asked for (``max_time_s``) does the check stop early at the budget's end,
and then it says how far it got.  ``docs/explanation/answer-checks.md`` states the measured power.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy import stats

from robustrel.reliability.estimators import clopper_pearson
from robustrel.reliability.problem import ReliabilityProblem
from robustrel.reliability.result_checks import CHECK_WINDOW, CheckReport
from robustrel.reliability.results import ReliabilityResult

__all__ = ["CAP", "CONFIDENCE", "DEFENSIVE_SHARE", "RELATIVE_TOLERANCE", "TARGET_COV",
           "sample_check"]

#: Share of the check's points drawn from the standard normal (the rest around the design
#: points); the weights are at most its inverse.
DEFENSIVE_SHARE = 0.8
#: Level of the check's interval.
CONFIDENCE = 0.99
#: An approximation (no interval of its own) within this relative difference of the check's
#: interval is never contradicted: FORM and SORM within their usual accuracy pass.
RELATIVE_TOLERANCE = 0.25
#: The check stops at this c.o.v.: a factor-2 error beyond the tolerance is then caught with
#: probability about 0.98 by the 99 % interval (1 / 0.10^2 = 100 effective failures).
TARGET_COV = 0.10
#: The floor's expected failures of the crude share in a region as probable as the estimate.
FLOOR_FAILURES = 5.0
#: Smallest estimate the floor covers (half of p = 1e-3: a missed branch of equal weight).
REACH = 5e-4
#: Points of one batch (the stop rule is read after each).
BATCH = 500
#: Default cap in points (``Backend.sample_check``).
CAP = 150_000
#: Under a time budget, the share of the analysis' own wall time the check may take (at least
#: one second, and never beyond the budget).
TIME_SHARE = 0.25
#: Points of the first batch under a time budget (the cost per point is not known yet).
_FIRST = 50


def _logsumexp(a: np.ndarray, axis: int | None = None) -> np.ndarray:
    """``log(sum(exp(a)))`` of finite logs (scipy's general version costs a millisecond a
    call, more than the batch it sums)."""
    top = a.max(axis=axis, keepdims=True)
    return np.squeeze(top + np.log(np.exp(a - top).sum(axis=axis, keepdims=True)), axis=axis)


@dataclass(frozen=True)
class _Sampler:
    """The check's density: unit normals at ``centres`` with log shares ``logw``; the last
    centre is the origin (the standard normal, the defensive share)."""

    centres: np.ndarray
    logw: np.ndarray

    @property
    def crude(self) -> bool:
        """Whether every point is standard normal."""
        return len(self.centres) == 1

    @property
    def defensive(self) -> float:
        """The standard normal's share."""
        return float(np.exp(self.logw[-1]))

    def draw(self, rng: np.random.Generator, m: int) -> tuple[np.ndarray, np.ndarray]:
        """``m`` points and which of them were drawn around a design point."""
        q = self.centres.shape[1]
        if self.crude:
            return rng.standard_normal((m, q)), np.zeros(m, dtype=bool)
        which = rng.choice(len(self.centres), size=m, p=np.exp(self.logw))
        return self.centres[which] + rng.standard_normal((m, q)), which < len(self.centres) - 1

    def log_weights(self, u: np.ndarray) -> np.ndarray:
        """``log phi(u) - log h(u)``, finite far below the float range (``|u| = 40``)."""
        if self.crude or not len(u):
            return np.zeros(len(u))
        log_h = _logsumexp(
            self.logw[None, :] - 0.5 * ((u[:, None, :] - self.centres[None]) ** 2).sum(axis=2),
            axis=1)
        return -0.5 * (u * u).sum(axis=1) - log_h


def _sampler(problem: ReliabilityProblem, result: ReliabilityResult) -> _Sampler:
    """The mixture at the answer's design points within the window of the nearest (crude
    Monte Carlo without any)."""
    q = problem.n_random
    pts = [d for d in result.design_points
           if np.isfinite(d.beta) and d.u.shape == (q,) and np.isfinite(d.u).all()]
    origin = np.zeros((1, q))
    if not pts:
        return _Sampler(origin, np.zeros(1))
    nearest = min(abs(d.beta) for d in pts)
    pts = [d for d in pts if abs(d.beta) <= nearest + CHECK_WINDOW]
    logw = -0.5 * np.array([d.beta for d in pts]) ** 2
    logw = logw - _logsumexp(logw) + math.log1p(-DEFENSIVE_SHARE)
    return _Sampler(np.vstack([np.array([d.u for d in pts]), origin]),
                    np.append(logw, math.log(DEFENSIVE_SHARE)))


@dataclass
class _Tally:
    """The sums of the estimator so far."""

    n: int = 0
    failures: int = 0
    around: int = 0
    failures_around: int = 0
    log_s1: float = -math.inf
    log_s2: float = -math.inf
    nearest: np.ndarray | None = None
    cut: bool = False

    def add(self, u: np.ndarray, g: np.ndarray, around: np.ndarray, sampler: _Sampler) -> None:
        """Count one batch."""
        fail = g <= 0
        self.n += len(u)
        self.failures += int(fail.sum())
        self.around += int(around.sum())
        self.failures_around += int((fail & around).sum())
        if not fail.any():
            return
        uf = u[fail]
        lw = sampler.log_weights(uf)
        self.log_s1 = float(np.logaddexp(self.log_s1, _logsumexp(lw)))
        self.log_s2 = float(np.logaddexp(self.log_s2, _logsumexp(2.0 * lw)))
        best = uf[np.argmin((uf * uf).sum(axis=1))]
        if self.nearest is None or best @ best < self.nearest @ self.nearest:
            self.nearest = best

    def estimate(self) -> tuple[float, float]:
        """``log p`` (unclipped) and the c.o.v. of the weighted mean."""
        if self.log_s1 == -math.inf:
            return -math.inf, math.inf
        ratio = math.exp(min(self.log_s2 - 2.0 * self.log_s1, 0.0))  # s2 / s1^2, in (0, 1]
        return self.log_s1 - math.log(self.n), math.sqrt(max(ratio - 1.0 / self.n, 0.0))


def _enough(tally: _Tally, sampler: _Sampler) -> bool:
    """The stop rule: the c.o.v. target reached on at least the floor's points."""
    log_p, cov = tally.estimate()
    if cov > TARGET_COV:
        return False
    p = math.exp(min(log_p, 0.0))
    return tally.n >= FLOOR_FAILURES / (sampler.defensive * max(p, REACH))


def _log(x: float) -> float:
    return math.log(x) if x > 0 else -math.inf


def _interval(tally: _Tally, sampler: _Sampler) -> tuple[float, float, float]:
    """``log p`` and the logs of the ends of the check's interval."""
    alpha = 1.0 - CONFIDENCE
    log_p, cov = tally.estimate()
    if sampler.crude:
        lo, hi = clopper_pearson(tally.failures, tally.n, CONFIDENCE)
        return _log(tally.failures / tally.n), _log(lo), _log(hi)
    if tally.failures == 0:  # the crude share alone bounds p
        return -math.inf, -math.inf, min(math.log(-math.expm1(math.log(alpha / 2) / tally.n)
                                                  / sampler.defensive), 0.0)
    if cov == 0:
        return min(log_p, 0.0), min(log_p, 0.0), min(log_p, 0.0)
    k = 1.0 / cov**2  # effective failures
    lo = log_p + math.log(stats.gamma.ppf(alpha / 2, k) / k)
    hi = log_p + math.log(stats.gamma.ppf(1 - alpha / 2, k + 1) / k)
    return min(log_p, 0.0), min(lo, 0.0), min(hi, 0.0)


def _draw(problem: ReliabilityProblem, sampler: _Sampler, cap: int, rng: np.random.Generator,
          deadline: float | None) -> _Tally:
    """Batches until the stop rule or the cap; under a time budget (a ``deadline``) a first
    batch of :data:`_FIRST` points, then batches sized to the time left at the rate the
    previous one took, until it is out."""
    tally = _Tally()
    size = BATCH if deadline is None else _FIRST
    while tally.n < cap:
        t0 = 0.0 if deadline is None else time.perf_counter()
        u, around = sampler.draw(rng, min(size, cap - tally.n))
        tally.add(u, problem.system_g_u(u), around, sampler)
        if _enough(tally, sampler):
            break
        if deadline is not None:
            now = time.perf_counter()
            size = int(min(BATCH, (deadline - now) * len(u) / max(now - t0, 1e-9)))
            if size < 1:
                tally.cut = tally.n < cap
                break
    return tally


def _number(log_p: float) -> str:
    """A probability from its log, also below the float range."""
    if log_p == -math.inf:
        return "0"
    return f"{math.exp(log_p):.3g}" if log_p > -700 else f"exp({log_p:.5g})"


def _where(problem: ReliabilityProblem, u: np.ndarray | None) -> str:
    """The most probable failing point of the sample, in words."""
    if u is None:
        return ""
    x = problem.space.to_physical(u[None, :])[0]
    names, rnames = problem.space.names, problem.space.random_names
    top = np.argsort(-np.abs(u))
    shown = ", ".join(f"{rnames[i]} = {x[names.index(rnames[i])]:.4g}" for i in top[:3])
    return f"; its most probable failing point lies at |u| = {np.linalg.norm(u):.3g} ({shown})"


def _answer_range(result: ReliabilityResult) -> tuple[float, float, str | None]:
    """The logs of the range an answer claims (its interval, or the tolerance around an
    approximation), and its interval in words (None for an approximation)."""
    p, log_a = result.failure_probability, result.log_probability
    if result.ci is not None and max(result.ci[1], p) > 0:
        lo, hi = _log(min(result.ci[0], p)), _log(max(result.ci[1], p))
        return lo, hi, f"[{_number(lo)}, {_number(hi)}]"
    tol = math.log1p(RELATIVE_TOLERANCE)
    return log_a - tol, log_a + tol, None


def _verdict(problem: ReliabilityProblem, result: ReliabilityResult, tally: _Tally,
             report: CheckReport) -> None:
    """Fail the report when the answer's range misses the check's interval."""
    fig = report.figures
    lo, hi = fig["log_ci"]
    a_lo, a_hi, interval = _answer_range(result)
    low, high = a_hi < lo, a_lo > hi
    if not (low or high):
        return
    answer = f"the answer p = {_number(result.log_probability)}"
    answer += (f" and its interval {interval}" if interval else
               f", even {RELATIVE_TOLERANCE * 100:g} % {'higher' if low else 'lower'},")
    hint = ""
    if high and tally.around and not tally.failures_around:
        hint = (f"; none of the {tally.around} points drawn around its design points failed: "
                "they are not on the boundary of the failure domain")
    elif tally.around:
        hint = ("; curvature the answer ignores, a wrong design point or a region none covers: "
                "try SORM or a sampling back-end")
    report.fail(
        f"a check sample saw {tally.failures} failures in {tally.n} points: p in "
        f"[{_number(lo)}, {_number(hi)}] at {CONFIDENCE * 100:g} % (estimate "
        f"{_number(fig['log_p'])}, c.o.v. {fig['cov']:.2g}), where {answer} lies "
        f"{'below' if low else 'above'} it: the answer "
        f"{'misses part of' if low else 'overstates'} the failure domain"
        f"{_where(problem, tally.nearest)}{hint}")


def sample_check(problem: ReliabilityProblem, result: ReliabilityResult, cap: int,
                 rng: np.random.Generator, time_limit_s: float | None = None) -> CheckReport:
    """Check an answer with one defensive mixture sample, sized in points up to ``cap``.

    Parameters
    ----------
    problem : ReliabilityProblem
        The analysis' problem (counts the evaluations).
    result : ReliabilityResult
        The answer checked.
    cap : int
        Most points drawn.
    rng : numpy.random.Generator
        The generator of the check.
    time_limit_s : float, optional
        Under a time budget only: the check stops drawing after this time (at least one batch
        is drawn).  None (no budget): the size is the stop rule's, in points.

    Returns
    -------
    CheckReport
        Its figures (``n``, ``failures``, ``p``, ``ci``, ``cov``, ...) go under
        ``diagnostics["checks"]["sample"]``.
    """
    report = CheckReport()
    n0 = problem.n_evaluations
    sampler = _sampler(problem, result)
    deadline = None if time_limit_s is None else time.perf_counter() + time_limit_s
    tally = _draw(problem, sampler, cap, rng, deadline)
    log_p, log_lo, log_hi = _interval(tally, sampler)
    cov = tally.estimate()[1]
    report.figures = {
        "n": tally.n, "failures": tally.failures,
        "p": tally.failures / tally.n if sampler.crude else math.exp(log_p),
        "ci": [math.exp(log_lo), math.exp(log_hi)], "cov": cov, "confidence": CONFIDENCE,
        "log_p": log_p, "log_ci": [log_lo, log_hi], "design_points": len(sampler.centres) - 1,
        "around": {"n": tally.around, "failures": tally.failures_around},
        "target_cov": TARGET_COV, "target_reached": _enough(tally, sampler)}
    _verdict(problem, result, tally, report)
    report.figures["evaluations"] = problem.n_evaluations - n0
    if tally.cut:
        report.messages.append(f"the check sample was cut to {tally.n} points by its time "
                               f"limit of {time_limit_s:.3g} s")
    elif not report.figures["target_reached"]:
        report.messages.append(
            f"the check sample stopped at its cap of {cap} points with {tally.failures} "
            f"failures (c.o.v. {cov:.2g}, target {TARGET_COV:g}): p in "
            f"[{_number(log_lo)}, {_number(log_hi)}] at {CONFIDENCE * 100:g} %; its stated power "
            "needs the target")
    return report
