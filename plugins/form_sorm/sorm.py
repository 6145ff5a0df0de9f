"""The in-house SORM back-end (``"sorm"``): FORM, then curvatures at every significant design
point, the exact probability of the fitted paraboloid (the default) and the Breitung,
Hohenbichler and Tvedt formulas.  Registered by :mod:`form_sorm`."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import special

from robustrel.plugin import (
    DesignPoint,
    ModelError,
    ReliabilityProblem,
    ReliabilityResult,
    series_probability,
    standard_normal,
)

from .curvatures import curvatures, hessian
from .form import FORM_OPTIONS, FORMBackend
from .options import keyword, takes_options, with_parameters
from .sorm_formulas import FORMULAS, sorm_log_probabilities

__all__ = ["SORMBackend"]


#: Largest ratio between the SORM formulas' values at one design point before the answer is
#: not trusted (they agree to a few per cent where a second-order expansion holds).
FORMULA_SPREAD = 1.5


class SORMBackend(FORMBackend):
    """FORM followed by curvature-corrected probabilities at every significant design point.

    Parameters
    ----------
    formula : {"paraboloid", "hohenbichler", "breitung", "tvedt"}
        The formula whose value is the answer; the others are reported in ``approximations``.

    Notes
    -----
    The options after ``formula`` are :class:`FORMBackend`'s.  Design points with
    ``beta <= beta_min + window`` get curvatures, farther ones keep their FORM probability;
    the Hessian of a point the saddle check did not differentiate is taken by second
    differences with ``hessian_step``.
    """

    name = "sorm"
    method = "SORM"
    needs_hessian = True

    @takes_options([keyword("formula", str, "paraboloid"), *FORM_OPTIONS])
    def __init__(self, *, formula: str, **form_options: Any) -> None:
        super().__init__(**form_options)
        self.formula = formula
        self._check_formula()  # at once: a comparison must not run anything before refusing it

    def _check_formula(self) -> None:
        if self.formula not in FORMULAS:
            raise ModelError(f"unknown SORM formula {self.formula!r}; use one of {FORMULAS}")

    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        self._check_formula()  # again: the option may have been changed since construction
        outcome = self.form(problem)
        if not outcome.points:
            self._no_answer(self.method, outcome, problem)
        messages = list(outcome.messages)
        points = outcome.design_points
        status = self.status(points)
        per_formula: dict[str, list[float | None]] = {f: [] for f in FORMULAS}
        new_points: list[DesignPoint] = []
        log_ps: list[float] = []
        for fp in outcome.points:
            p = fp.design_point
            if p.beta > points[0].beta + self.window:  # far: its FORM probability
                for f in FORMULAS:
                    per_formula[f].append(float(standard_normal.logsf(p.beta)))
                new_points.append(p)
                log_ps.append(float(standard_normal.logsf(p.beta)))
                continue
            kappa = curvatures(fp.gradient, fp.hessian if fp.hessian is not None else
                               hessian(problem, p.u, p.component, fp.gradient, self.hessian_step))
            if self._is_saddle(p, kappa, points, messages):
                continue
            logs, reasons = sorm_log_probabilities(p.beta, kappa)
            for f in FORMULAS:
                per_formula[f].append(logs[f])
            messages += [f"design point {p.label}: {why}" for why in reasons.values()]
            defined = [v for v in logs.values() if v is not None]
            if len(defined) > 1 and max(defined) - min(defined) > np.log(FORMULA_SPREAD):
                status = "not_converged"
                messages.append(
                    f"design point {p.label}: the second-order formulas disagree by more than "
                    f"a factor {FORMULA_SPREAD:g} ("
                    + ", ".join(f"{f} {np.exp(v):.3g}" for f, v in logs.items() if v is not None)
                    + "): the surface is too curved there for a second-order answer; use a "
                    "sampling back-end ('is' or 'mcs')")
            chosen = logs[self.formula]
            if chosen is None:
                status = "partial"
                messages.append(f"design point {p.label}: the {self.formula} formula is "
                                "undefined here; its FORM probability is used instead")
                chosen = float(standard_normal.logsf(p.beta))
            details = dict(p.details)
            details.update({"curvatures": kappa.tolist(), "form_probability": p.probability,
                            "log_probability": chosen,
                            "sorm": {f: None if v is None else float(np.exp(v))
                                     for f, v in logs.items()}})
            new_points.append(DesignPoint(**{**_fields(p), "probability": float(np.exp(chosen)),
                                             "details": details}))
            log_ps.append(chosen)
        approximations = _system_approximations(new_points, per_formula)
        order = np.argsort(-np.asarray(log_ps), kind="stable")  # most probable (SORM) first
        new_points = [new_points[i] for i in order]
        betas_eq = [float(-special.ndtri_exp(log_ps[i])) for i in order]
        return self._result(self.method, new_points, betas_eq, messages, outcome.diagnostics,
                            approximations=approximations, status=status)

    @staticmethod
    def _is_saddle(p: DesignPoint, kappa: np.ndarray, points: list[DesignPoint],
                   messages: list[str]) -> bool:
        """Whether ``p`` is not a minimum of ``|u|`` on its surface but a saddle between
        nearer points of the same component (it is then dropped, with a message)."""
        nearer = [o for o in points if o.component == p.component and o.beta < p.beta]
        bad = 1.0 + p.beta * kappa <= 0
        if not (p.beta > 0 and np.any(bad) and nearer):
            return False
        messages.append(
            f"point at beta = {p.beta:.4g} of component {p.component} dropped: a saddle of the "
            f"distance (1 + beta*kappa <= 0 for kappa = {kappa[bad].round(4).tolist()}), with "
            "design points of the same component nearer the mean")
        return True


SORMBackend.__doc__ = with_parameters(SORMBackend.__doc__ or "", FORMBackend.__doc__ or "")


def _system_approximations(points: list[DesignPoint],
                           per_formula: dict[str, list[float | None]]
                           ) -> dict[str, float | None]:
    """The series-system probability by FORM and by each SORM formula (None where a formula
    was undefined at some point), from each point's log-probability by that formula."""
    alphas = [p.alpha for p in points]
    out: dict[str, float | None] = {
        "form": series_probability([p.beta for p in points], alphas)}
    for f in FORMULAS:
        vals = per_formula[f]
        out[f] = (None if any(v is None for v in vals) else
                  series_probability([-special.ndtri_exp(v) for v in vals], alphas))
    return out


def _fields(p: DesignPoint) -> dict[str, Any]:
    return {k: getattr(p, k) for k in p.__dataclass_fields__}
