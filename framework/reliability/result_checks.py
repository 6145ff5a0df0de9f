"""Checks every back-end's answer gets, whoever wrote the back-end.

:meth:`Backend.analyze <robustrel.reliability.backend.Backend.analyze>` runs
:func:`check_answer` on every result before it reaches the user.  Each check that fails adds a
plain-language message, records its figures under ``diagnostics["checks"]``, and takes the
status down from ``converged`` to ``not_converged``:

- **the mean**: a component that fails at the mean values is named (for a stability limit
  state: its mode, frequency and ``Re lambda``); an answer below 0.5 while the system fails at
  the mean is flagged;
- **design points**: every reported point within the back-end's reach (``beta <= beta_min +
  3``) is evaluated again: its distance from the limit-state surface ``|g| / |grad g|`` and the
  angle between ``u*`` and the gradient there (the first-order optimality of a design point),
  and whether it is physical;
- **several components, one value**: a back-end without ``series_systems`` that was given
  several components is said to have answered their scalar minimum;
- **the physical domain**: how much probability the marginals put outside the parameters'
  domains, and whether that is negligible beside the answer.

The extra evaluations are counted in the result's ``n_evaluations``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robustrel.reliability.design_point import DesignPoint
from robustrel.reliability.problem import ReliabilityProblem
from robustrel.reliability.results import ReliabilityResult

__all__ = ["CheckReport", "check_answer"]

#: Largest accepted distance of a design point from the surface, ``|g| / |grad g|``, relative
#: to ``max(1, beta)``.
SURFACE_TOLERANCE = 1e-3
#: Largest accepted ``1 - |grad g . u*| / (|grad g| |u*|)`` at a design point (about 2.6 deg).
ALIGNMENT_TOLERANCE = 1e-3
#: Design points farther than this beyond the nearest are not re-checked (they carry less than
#: ``Phi(-beta_min - 3) / Phi(-beta_min)`` of the answer).
CHECK_WINDOW = 3.0
#: Probability outside the physical domain, relative to the answer, above which it matters.
DOMAIN_SHARE = 0.01


@dataclass
class CheckReport:
    """What the checks found: messages, figures, and whether the answer may stay converged.

    Attributes
    ----------
    messages : list of str
        One per finding.
    figures : dict
        JSON-ready numbers of each check, by check.
    passed : bool
        False when a check failed.
    """

    messages: list[str] = field(default_factory=list)
    figures: dict[str, Any] = field(default_factory=dict)
    passed: bool = True

    def fail(self, message: str) -> None:
        """Record a failed check.

        Parameters
        ----------
        message : str
            What failed, in words.
        """
        self.messages.append(message)
        self.passed = False


def _mode_words(info: dict[str, Any]) -> str:
    """``mode: Re lambda = ..., 1.2 Hz`` from a limit state's description of a component."""
    if "eigenvalue" not in info:
        return ""
    re, im = info["eigenvalue"]
    return (f": the loop is unstable there, eigenvalue {re:.4g} ± {im:.4g}j "
            f"(Re lambda = {re:.4g} >= 0, {info.get('frequency_hz', 0.0):.3g} Hz)")


def check_mean(problem: ReliabilityProblem, result: ReliabilityResult,
               report: CheckReport) -> None:
    """Name the components that fail at the mean; flag an answer below 0.5 if the system does.

    Parameters
    ----------
    problem : ReliabilityProblem
        The analysis' problem (counts the evaluation).
    result : ReliabilityResult
        The answer.
    report : CheckReport
        Where the findings go.
    """
    u0 = np.zeros(problem.n_random)
    g0 = problem.g_u(u0[None, :])[0]
    failing = [j for j in range(len(g0)) if g0[j] <= 0]
    report.figures["g_at_mean"] = g0.tolist()
    if not failing:
        return
    labels = problem.component_labels
    for j in failing:
        info = problem.describe(u0, j)
        report.messages.append(
            f"component {j} ({labels[j]}) already fails at the mean values (g = {g0[j]:.4g})"
            f"{_mode_words(info)}")
    report.figures["failing_at_mean"] = [labels[j] for j in failing]
    if result.failure_probability < 0.5:
        report.fail(f"the system fails at the mean, yet the answer is p = "
                    f"{result.failure_probability:.4g} < 0.5: check that the back-end searched "
                    "the components failing at the mean")


def _point_check(problem: ReliabilityProblem, dp: DesignPoint) -> dict[str, Any]:
    """Distance from the surface, alignment and physicality of one design point."""
    g, J = problem.gradient_u(dp.u, components=[dp.component])
    g, grad = float(g[0]), J[0]
    ng, nu = float(np.linalg.norm(grad)), float(np.linalg.norm(dp.u))
    distance = abs(g) / ng if ng > 0 else (0.0 if g == 0 else math.inf)
    align = 1.0 - abs(float(grad @ dp.u)) / (ng * nu) if ng > 0 and nu > 1e-8 else 0.0
    physical = bool(problem.is_physical(dp.u[None, :])[0][0])
    return {"component": dp.component, "beta": dp.beta, "g": g, "distance": distance,
            "alignment": align, "physical": physical}


def check_design_points(problem: ReliabilityProblem, result: ReliabilityResult,
                        report: CheckReport) -> None:
    """Re-evaluate every design point that matters: on the surface, along its gradient,
    physical.

    Parameters
    ----------
    problem : ReliabilityProblem
        The analysis' problem (counts the evaluations).
    result : ReliabilityResult
        The answer.
    report : CheckReport
        Where the findings go.
    """
    points = [p for p in result.design_points if math.isfinite(p.beta)]
    if not points:
        return
    nearest = min(abs(p.beta) for p in points)
    rows = []
    for dp in points:
        if abs(dp.beta) > nearest + CHECK_WINDOW or not 0 <= dp.component < problem.n_components:
            continue
        row = _point_check(problem, dp)
        rows.append(row)
        where = f"design point of component {dp.component} ({dp.label or '?'}) at beta = " \
                f"{dp.beta:.4g}"
        if row["distance"] > SURFACE_TOLERANCE * max(1.0, abs(dp.beta)):
            report.fail(f"{where} is not on the limit-state surface: g = {row['g']:.3g}, "
                        f"{row['distance']:.3g} standard deviations away")
        if row["alignment"] > ALIGNMENT_TOLERANCE:
            report.fail(f"{where} is not a design point: u* and the gradient there differ by "
                        f"{math.degrees(math.acos(1.0 - row['alignment'])):.3g} degrees (a kink "
                        "or an unconverged search)")
        if not row["physical"] or not dp.physical:
            report.fail(f"{where} lies outside the physical domain: x = "
                        f"{_short(problem, dp.x)}")
    report.figures["design_points"] = rows


def _short(problem: ReliabilityProblem, x: np.ndarray) -> str:
    """The parameters of a point that lie outside their domain, or the first few."""
    names = problem.space.names
    doms = problem.limit_state.domains
    bad = [f"{n} = {v:.4g}" for n, v in zip(names, x, strict=True)
           if n in doms and not bool(doms[n].contains(v))]
    return ", ".join(bad) if bad else ", ".join(f"{n} = {v:.4g}" for n, v in
                                                zip(names[:4], x[:4], strict=False))


def check_domain(problem: ReliabilityProblem, result: ReliabilityResult,
                 report: CheckReport) -> None:
    """Report the probability outside the physical domain; fail when it is not negligible.

    Parameters
    ----------
    problem : ReliabilityProblem
        The problem.
    result : ReliabilityResult
        The answer.
    report : CheckReport
        Where the findings go.
    """
    outside = problem.probability_outside_domain()
    if not outside:
        return
    total = min(1.0, sum(outside.values()))
    p = max(result.failure_probability, math.exp(result.log_probability)
            if math.isfinite(result.log_probability) else 0.0)
    share = total / p if p > 0 else math.inf
    report.figures["outside_domain"] = {"probability": total, "share_of_answer": share,
                                        "parameters": outside}
    if share > DOMAIN_SHARE:
        worst = max(outside, key=outside.get)
        report.fail(
            f"the marginals put probability {total:.3g} outside the physical domain "
            f"({', '.join(f'{n}: {v:.3g}' for n, v in outside.items())}), "
            f"{min(share, 1e9):.3g} times the answer p = {result.failure_probability:.3g}; "
            "samples there are counted as failures, so the answer depends on that rule: give "
            f"{worst} a truncated normal or lognormal marginal")


def check_answer(problem: ReliabilityProblem, result: ReliabilityResult, *,
                 series_systems: bool) -> CheckReport:
    """Run every check on one result.

    Parameters
    ----------
    problem : ReliabilityProblem
        The analysis' problem (the checks' evaluations are counted on it).
    result : ReliabilityResult
        The back-end's answer.
    series_systems : bool
        Whether the back-end answers series systems as such.

    Returns
    -------
    CheckReport
    """
    report = CheckReport()
    if result.status == "failed":
        return report
    check_mean(problem, result, report)
    check_design_points(problem, result, report)
    if not series_systems and problem.n_components > 1:
        report.messages.append(
            f"answered the series system's scalar value min_j g_j over its "
            f"{problem.n_components} components; design points of the other components are "
            "not reported")
    check_domain(problem, result, report)
    return report
