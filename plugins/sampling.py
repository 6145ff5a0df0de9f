"""In-house sampling back-ends: crude Monte Carlo (``"mcs"``) and importance sampling (``"is"``).

Both draw standard normal points in batches from the generator that :meth:`Backend.analyze`
seeds, evaluate the series-system limit state (``min_j g_j``) on whole batches, and stop at a
target coefficient of variation or at a budget, whichever comes first.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import special, stats

from robustrel.plugin import (
    Backend,
    Capabilities,
    ModelError,
    ReliabilityProblem,
    ReliabilityResult,
    beta_from_probability,
    check_sampling_budget,
    clopper_pearson,
    empirical_cdf,
    get_registry,
    hookimpl,
)

__all__ = ["ImportanceSampling", "MonteCarlo"]


class MonteCarlo(Backend):
    """Crude Monte Carlo with a Clopper-Pearson interval.

    Parameters
    ----------
    target_cov : float
        Stop when the coefficient of variation of the estimate falls below this.
    max_samples : int
        Budget of limit-state evaluations.
    batch_size : int
        Points evaluated per call.
    confidence : float
        Level of the Clopper-Pearson interval.
    """

    name = "mcs"
    method = "MCS"
    capabilities = Capabilities(cdf=True, correlated_inputs=True, series_systems=True)

    def __init__(self, *, target_cov: float = 0.05, max_samples: int = 1_000_000,
                 batch_size: int = 100_000, confidence: float = 0.95) -> None:
        self.target_cov = target_cov
        self.max_samples = max_samples
        self.batch_size = batch_size
        self.confidence = confidence

    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        check_sampling_budget(self.target_cov, self.max_samples, self.batch_size)
        n = k = 0
        values: list[np.ndarray] = []
        cov = np.inf
        while n < self.max_samples:
            m = int(min(self.batch_size, self.max_samples - n))
            g = problem.system_g_u(rng.standard_normal((m, problem.n_random)))
            values.append(g)
            n += m
            k += int(np.count_nonzero(g <= 0))
            p = k / n
            cov = np.sqrt((1 - p) / (n * p)) if k else np.inf
            if cov <= self.target_cov:
                break
        p = k / n
        ci = clopper_pearson(k, n, self.confidence)
        messages = []
        status = "converged"
        if cov > self.target_cov:
            status = "not_converged"
            messages.append(
                f"out of budget: {k} failures in {n} samples give a coefficient of variation of "
                f"{cov:.3g} > target {self.target_cov:g}; p <= {ci[1]:.3g} at "
                f"{self.confidence:.0%} confidence")
        return ReliabilityResult(
            method=self.method, backend=self.name, status=status, failure_probability=p,
            beta=beta_from_probability(p), ci=ci, messages=tuple(messages),
            diagnostics={"n_samples": n, "n_failures": k, "cov": float(cov)},
            cdf=empirical_cdf(np.concatenate(values)))


class ImportanceSampling(Backend):
    """Importance sampling centred at the design point(s) of a FORM analysis.

    The sampling density is a mixture of unit normals centred at every design point within
    ``window`` of the most probable one, weighted by their FORM probabilities, plus a
    *defensive* share of the standard normal itself (Hesterberg, 1995), which bounds every
    weight by ``1 / defensive`` so that a strongly curved or second failure region the design
    points do not cover cannot make the estimator's variance explode unseen.  The design-point
    search is run by the registered back-end ``design_point_method`` and its evaluations are
    added to this analysis' count.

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
    """

    name = "is"
    method = "IS"
    capabilities = Capabilities(rare_events=True, correlated_inputs=True, series_systems=True)

    def __init__(self, *, target_cov: float = 0.1, max_samples: int = 20_000,
                 batch_size: int = 500, design_point_method: str = "form", window: float = 3.0,
                 defensive: float = 0.1, confidence: float = 0.95) -> None:
        self.target_cov = target_cov
        self.max_samples = max_samples
        self.batch_size = batch_size
        self.design_point_method = design_point_method
        self.window = window
        self.defensive = defensive
        self.confidence = confidence

    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        check_sampling_budget(self.target_cov, self.max_samples, self.batch_size)
        finder = get_registry().create(self.design_point_method)
        finder.require("design_point")
        form = finder.analyze(problem)
        problem.counter.add(form.n_evaluations)  # the search is part of this analysis' cost
        points = [p for p in form.design_points
                  if p.beta <= form.design_points[0].beta + self.window]
        if not 0 <= self.defensive < 1:
            raise ModelError(f"defensive must be in [0, 1), got {self.defensive!r}")
        centres = np.array([p.u for p in points])
        logw = -0.5 * np.array([p.beta for p in points]) ** 2  # ~ FORM probabilities
        logw = logw - special.logsumexp(logw) + np.log1p(-self.defensive)
        if self.defensive > 0:  # the standard normal as one more component
            centres = np.vstack([centres, np.zeros(problem.n_random)])
            logw = np.append(logw, np.log(self.defensive))
        q = problem.n_random
        n = 0
        s1 = s2 = 0.0
        cov = np.inf
        while n < self.max_samples:
            m = int(min(self.batch_size, self.max_samples - n))
            which = rng.choice(len(centres), size=m, p=np.exp(logw))
            u = centres[which] + rng.standard_normal((m, q))
            g = problem.system_g_u(u)
            # log phi(u) - log h(u), h = sum_k w_k phi(u - c_k)
            log_h = special.logsumexp(
                logw[None, :] - 0.5 * ((u[:, None, :] - centres[None]) ** 2).sum(axis=2), axis=1)
            w = np.where(g <= 0, np.exp(-0.5 * (u * u).sum(axis=1) - log_h), 0.0)
            s1 += w.sum()
            s2 += (w * w).sum()
            n += m
            p = s1 / n
            if p > 0:
                var = max(s2 / n - p * p, 0.0) / n
                cov = np.sqrt(var) / p
                if cov <= self.target_cov:
                    break
        p = s1 / n
        sd = p * cov if np.isfinite(cov) else 0.0
        z = float(stats.norm.ppf(0.5 + self.confidence / 2))
        ci = (max(p - z * sd, 0.0), p + z * sd) if p > 0 else (0.0, 0.0)
        status, messages = "converged", list(form.messages)
        if cov > self.target_cov:
            status = "not_converged"
            messages.append(f"out of budget: coefficient of variation {cov:.3g} > target "
                            f"{self.target_cov:g} after {n} samples")
        return ReliabilityResult(
            method=self.method, backend=self.name, status=status, failure_probability=p,
            beta=beta_from_probability(p), ci=ci, design_points=form.design_points,
            importance=dict(form.importance), messages=tuple(messages),
            diagnostics={"n_samples": n, "cov": float(cov), "n_centres": len(centres),
                         "design_point_evaluations": form.n_evaluations,
                         "form_probability": form.failure_probability})


@hookimpl
def robustrel_register_backends(registry: Any) -> None:
    """Register the in-house sampling back-ends."""
    registry.add(MonteCarlo)
    registry.add(ImportanceSampling)
