"""A small sample that checks an answer (FORM, SORM, a surrogate, importance or subset
sampling) against the problem.

:meth:`Backend.analyze <robustrel.reliability.backend.Backend.analyze>` runs
:func:`sample_check` on every answer unless the back-end's ``sample_check`` is 0 (crude Monte
Carlo, whose answer is such a sample already).  Two samples are drawn, both counted:

- **crude**: ``n`` standard normal points.  It sees failure regions that no design point
  covers (a far local design point reported where the near one was missed): too many failures
  for the answer mean the answer missed part of the failure domain, too few mean it covers too
  much.
  A sampled answer is contradicted only beyond its interval as well: importance sampling
  centred on one design point misses a region it does not cover, and its coefficient of
  variation cannot show it.
- **around the design points** (answers without an interval): ``n / 2`` points from unit
  normals centred on the design points within 3 of the nearest, with a defensive tenth from
  the standard normal (importance sampling, computed in logarithms so that far tails keep
  their weights).  It checks the
  answer where it is made: curvature that the answer ignores, a point that is not a design
  point.

An answer is contradicted only when it is off by more than :data:`RELATIVE_TOLERANCE` (a
sampled answer: beyond its interval) with statistical confidence (a binomial tail, or four
standard errors, below 1e-3), so that approximations within their usual accuracy pass; a
contradicted answer cannot be ``converged``.  The sample's size is in points, drawn from the
analysis' seed, so that a seeded analysis gives the same evaluations, messages and status on
any machine, load or thread count; only under a time budget the user asked for
(``max_time_s``) does it stop early at the budget's end, and then it says how far it got.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from scipy import special, stats

from robustrel.reliability.problem import ReliabilityProblem
from robustrel.reliability.result_checks import CheckReport
from robustrel.reliability.results import ReliabilityResult

__all__ = ["RELATIVE_TOLERANCE", "sample_check"]

#: An answer within this relative difference of the truth is never contradicted.
RELATIVE_TOLERANCE = 0.25
#: Significance below which a sample contradicts an answer.
SIGNIFICANCE = 1e-3
#: Points per call of the limit state: at most, and in the first call.
_BATCH = 500
_FIRST = 50
#: Under a time budget, the share of the analysis' own wall time the check may take (at least
#: one second, and never beyond the budget).
TIME_SHARE = 0.25


def _batches(problem: ReliabilityProblem, draw: Any, n: int,
             deadline: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Points from ``draw(m)`` and their system values, batch by batch, until ``n``: batches of
    :data:`_BATCH` points; under a time budget (a ``deadline``) a first batch of :data:`_FIRST`
    points, then batches sized to the time left at the rate the first ones took."""
    if deadline is None:
        us = [draw(min(_BATCH, n - done)) for done in range(0, n, _BATCH)]
        return np.concatenate(us), np.concatenate([problem.system_g_u(u) for u in us])
    us, gs = [], []
    done, size = 0, _FIRST
    while done < n:
        t0 = time.perf_counter()
        u = draw(min(size, n - done))
        us.append(u)
        gs.append(problem.system_g_u(u))
        done += len(u)
        now = time.perf_counter()
        per_point = max(now - t0, 1e-9) / len(u)
        size = int(min(_BATCH, (deadline - now) / per_point))
        if size < 1:
            break
    return np.concatenate(us), np.concatenate(gs)


def _where(problem: ReliabilityProblem, u: np.ndarray, g: np.ndarray) -> str:
    """The most probable failing point of a sample, in words."""
    fail = np.flatnonzero(g <= 0)
    if not fail.size:
        return ""
    k = fail[np.argmin((u[fail] ** 2).sum(axis=1))]
    x = problem.space.to_physical(u[k][None, :])[0]
    names = problem.space.names
    top = np.argsort(-np.abs(problem.space.to_standard(x[None, :])[0]))
    rnames = problem.space.random_names
    shown = ", ".join(f"{rnames[i]} = {x[names.index(rnames[i])]:.4g}" for i in top[:3])
    return f"; its most probable failing point lies at |u| = {np.linalg.norm(u[k]):.3g} ({shown})"


def _crude(problem: ReliabilityProblem, result: ReliabilityResult, n: int,
           rng: np.random.Generator, deadline: float | None, report: CheckReport) -> None:
    q = problem.n_random
    u, g = _batches(problem, lambda m: rng.standard_normal((m, q)), n, deadline)
    n, k = len(g), int(np.count_nonzero(g <= 0))
    p = result.failure_probability
    hi_p, lo_p = min(1.0, p * (1 + RELATIVE_TOLERANCE)), p / (1 + RELATIVE_TOLERANCE)
    if result.ci is not None:  # a sampled answer claims its interval: it is the tolerance
        hi_p, lo_p = min(1.0, max(result.ci[1], p)), min(result.ci[0], p)
    too_many = k > 0 and stats.binom.sf(k - 1, n, hi_p) < SIGNIFICANCE
    too_few = stats.binom.cdf(k, n, lo_p) < SIGNIFICANCE
    report.figures["crude"] = {"n": n, "failures": k, "p": k / n}
    if too_many or too_few:
        report.fail(
            f"a check sample of {n} crude points saw {k} failures (p ~ {k / n:.3g}) where the "
            f"answer p = {p:.3g} would give {n * p:.3g}: the answer "
            f"{'misses part of' if too_many else 'overstates'} the failure domain"
            f"{_where(problem, u, g)}")


def _around_points(problem: ReliabilityProblem, result: ReliabilityResult, n: int,
                   rng: np.random.Generator, deadline: float | None, report: CheckReport) -> None:
    pts = [d for d in result.design_points if np.isfinite(d.beta)]
    nearest = min(abs(d.beta) for d in pts)
    pts = [d for d in pts if abs(d.beta) <= nearest + 3.0]
    centres = np.vstack([np.array([d.u for d in pts]), np.zeros((1, problem.n_random))])
    logw = -0.5 * np.array([d.beta for d in pts]) ** 2
    logw = np.append(logw - special.logsumexp(logw) + math.log(0.9), math.log(0.1))

    def draw(m: int) -> np.ndarray:
        which = rng.choice(len(centres), size=m, p=np.exp(logw))
        return centres[which] + rng.standard_normal((m, problem.n_random))

    u, g = _batches(problem, draw, n, deadline)
    log_h = special.logsumexp(
        logw[None, :] - 0.5 * ((u[:, None, :] - centres[None]) ** 2).sum(axis=2), axis=1)
    lw = (-0.5 * (u * u).sum(axis=1) - log_h)[g <= 0]
    n = len(g)
    answer = result.log_probability
    if not lw.size:
        report.figures["around_design_points"] = {"n": n, "failures": 0}
        report.fail(f"none of {n} check points around the design points failed: they are not "
                    "on the boundary of the failure domain")
        return
    log_p = float(special.logsumexp(lw) - math.log(n))
    cov = math.sqrt(max(math.exp(special.logsumexp(2 * lw) - 2 * special.logsumexp(lw))
                        - 1.0 / n, 0.0))
    report.figures["around_design_points"] = {"n": n, "failures": int(lw.size),
                                              "log_p": log_p, "p": math.exp(log_p), "cov": cov}
    gap = abs(answer - log_p)
    if gap > math.log1p(RELATIVE_TOLERANCE) + 4.0 * cov:
        report.fail(
            f"a check sample of {n} points around the design points estimates p ~ "
            f"{math.exp(log_p):.3g} (c.o.v. {cov:.2g}) where the answer is "
            f"{result.failure_probability:.3g} (log p {log_p:.4g} against {answer:.4g}): "
            "curvature or a wrong design point; try SORM or a sampling back-end")


def sample_check(problem: ReliabilityProblem, result: ReliabilityResult, n: int,
                 rng: np.random.Generator, time_limit_s: float | None = None) -> CheckReport:
    """Check an analytic answer with ``n`` crude points and ``n / 2`` around its design points.

    Parameters
    ----------
    problem : ReliabilityProblem
        The analysis' problem (counts the evaluations).
    result : ReliabilityResult
        The answer checked.
    n : int
        Crude sample size.
    rng : numpy.random.Generator
        The generator of the check.
    time_limit_s : float, optional
        Under a time budget only: the check stops drawing after this time (each sample gets
        at least one batch).  None (no budget): all ``n`` points are drawn.

    Returns
    -------
    CheckReport
        Its figures go under ``diagnostics["checks"]["sample"]``.
    """
    report = CheckReport()
    n0 = problem.n_evaluations
    t0 = None if time_limit_s is None else time.perf_counter()  # the clock of a budget only
    _crude(problem, result, n, rng, None if t0 is None else t0 + time_limit_s / 2, report)
    if result.ci is None and any(np.isfinite(d.beta) for d in result.design_points):
        _around_points(problem, result, max(n // 2, 1), rng,
                       None if t0 is None else t0 + time_limit_s, report)
    report.figures["evaluations"] = problem.n_evaluations - n0
    if report.figures["crude"]["n"] < n:
        report.messages.append(f"the check sample was cut to {report.figures['crude']['n']} "
                               f"crude points by its time limit of {time_limit_s:.3g} s")
    return report
