"""The in-house SORM back-end (``"sorm"``): FORM, then curvatures at every significant design
point, the exact probability of the fitted paraboloid (the default) and the Breitung,
Hohenbichler and Tvedt formulas.  Registered by :mod:`form_sorm`."""

from __future__ import annotations

from typing import Any

import numpy as np

from robustrel.plugin import (
    DesignPoint,
    ModelError,
    ReliabilityProblem,
    ReliabilityResult,
    series_probability,
    standard_normal,
)

from .form_backend import FORMBackend
from .sorm_formulas import FORMULAS, curvatures, sorm_probabilities

__all__ = ["SORMBackend"]


class SORMBackend(FORMBackend):
    """FORM followed by curvature-corrected probabilities at every significant design point.

    Parameters
    ----------
    formula : {"paraboloid", "hohenbichler", "breitung", "tvedt"}
        The formula whose value is the answer; the others are reported in ``approximations``.
    hessian_step : float
        Second-difference step (standard deviations) of the Hessian in u-space.
    **form_options
        The options of :class:`FORMBackend`; design points with ``beta <= beta_min + window``
        get curvatures, farther ones keep their FORM probability.
    """

    name = "sorm"
    method = "SORM"
    needs_hessian = True

    def __init__(self, *, formula: str = "paraboloid", hessian_step: float = 1e-3,
                 max_iterations: int = 100, tol_residual: float = 1e-6,
                 tol_alignment: float = 1e-4, gradient_step: float = 1e-5,
                 max_components: int | None = None, n_restarts: int = 2,
                 screening_iterations: int = 10, window: float = 3.0,
                 n_directions: int | None = None, use_nested: bool = True,
                 n_probes: int = 2, saddle_check: bool = True, pilot: bool = True) -> None:
        super().__init__(max_iterations=max_iterations, tol_residual=tol_residual,
                         tol_alignment=tol_alignment, gradient_step=gradient_step,
                         max_components=max_components, n_restarts=n_restarts,
                         screening_iterations=screening_iterations, window=window,
                         n_directions=n_directions, use_nested=use_nested, n_probes=n_probes,
                         saddle_check=saddle_check, hessian_step=hessian_step, pilot=pilot)
        self.formula = formula

    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        if self.formula not in FORMULAS:
            raise ModelError(f"unknown SORM formula {self.formula!r}; use one of {FORMULAS}")
        points, messages, diag, _ = self._form(problem)
        if not points:
            self._no_answer(self.method, messages, diag)
        b0 = points[0].beta
        per_formula: dict[str, list[float | None]] = {f: [] for f in FORMULAS}
        new_points = []
        status = self._status(points)
        for p in points:
            if p.beta > b0 + self.window:
                for f in FORMULAS:
                    per_formula[f].append(p.probability)
                new_points.append(p)
                continue
            grad = np.asarray(p.details["gradient"])
            H = (np.asarray(p.details["hessian"]) if "hessian" in p.details
                 else self._hessian(problem, p.u, p.component, grad))
            kappa = curvatures(grad, H)
            nearer = [o for o in points if o.component == p.component and o.beta < p.beta]
            if p.beta > 0 and np.any(1.0 + p.beta * kappa <= 0) and nearer:
                # not a minimum of |u| on the surface but a saddle between the nearer points
                messages.append(
                    f"point at beta = {p.beta:.4g} of component {p.component} dropped: a saddle "
                    f"of the distance (1 + beta*kappa <= 0 for kappa = "
                    f"{kappa[1.0 + p.beta * kappa <= 0].round(4).tolist()}), with design points "
                    f"of the same component nearer the mean")
                continue
            values, reasons = sorm_probabilities(p.beta, kappa)
            for f in FORMULAS:
                per_formula[f].append(values[f])
            messages += [f"design point {p.label}: {why}" for why in reasons.values()]
            chosen = values[self.formula]
            if chosen is None:
                status = "partial"
                messages.append(f"design point {p.label}: the {self.formula} formula is "
                                "undefined here; its FORM probability is used instead")
                chosen = p.probability
            details = dict(p.details)
            details.update({"curvatures": kappa.tolist(), "form_probability": p.probability,
                            "sorm": {f: values[f] for f in FORMULAS}})
            new_points.append(DesignPoint(**{**_fields(p), "probability": chosen,
                                             "details": details}))
        approximations: dict[str, float | None] = {"form": None}
        alphas = [p.alpha for p in new_points]
        approximations["form"] = series_probability([p.beta for p in new_points], alphas)
        for f in FORMULAS:
            vals = per_formula[f]
            if any(v is None for v in vals):
                approximations[f] = None
            else:
                approximations[f] = series_probability([-standard_normal.ppf(v) for v in vals],
                                                       alphas)
        new_points.sort(key=lambda p: -p.probability)  # most probable (by SORM) first
        betas_eq = [-standard_normal.ppf(p.probability) for p in new_points]
        return self._result(self.method, new_points, betas_eq, messages, diag,
                            approximations=approximations, status=status)


def _fields(p: DesignPoint) -> dict[str, Any]:
    return {k: getattr(p, k) for k in p.__dataclass_fields__}
