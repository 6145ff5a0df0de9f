"""OpenTURNS SORM (``"openturns-sorm"``): each FORM design point (:mod:`.analytical`, one search
per series component) with OpenTURNS' Breitung, Hohenbichler and Tvedt formulas, the components
combined as a series system with SORM-equivalent indices.

SORM is ``converged`` only where the three formulas are all defined and agree to within a factor
:data:`FORMULA_SPREAD`: they are asymptotic in ``beta`` and part ways as ``beta * kappa`` grows
(on the 10-dimensional paraboloid ``g = 3 - u_10 + 0.1 sum u_i^2`` Hohenbichler's is 17 % high,
Breitung's 37 % high, Tvedt's 7 % low).  Over paraboloids of 2 to 50 dimensions (``beta`` 1.5 to
5, curvatures both ways), every formula is within 23 % of the exact probability where the three
agree to within 1.2; where one is undefined (``1 + psi kappa <= 0``, or Tvedt's sum outside
(0, 1)) the others are outside their range too.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import openturns as ot

from robustrel.plugin import (
    Backend,
    DesignPoint,
    ReliabilityProblem,
    ReliabilityResult,
    beta_from_probability,
    series_probability,
)

from .analytical import (
    FORM_BOUNDS,
    OpenTURNSFORM,
    Search,
    note_clipping,
    relevant,
    search_diagnostics,
    search_messages,
    union,
)
from .simulation import serialized
from .translation import FORMULAS

__all__ = ["FORMULA_SPREAD", "OpenTURNSSORM"]

#: Largest ratio of the largest to the smallest second-order formula of a converged SORM answer.
FORMULA_SPREAD = 1.2


class OpenTURNSSORM(OpenTURNSFORM):
    """OpenTURNS SORM: each FORM design point with the Breitung, Hohenbichler and Tvedt
    formulas, ``converged`` only where all three agree to within :data:`FORMULA_SPREAD`.

    The curvatures (``ot.SORMResult``, what ``ot.SORM`` computes after its search) are asked
    for only at a physical design point with a finite, non-zero gradient: at any other a NaN
    Hessian reaches LAPACK inside OpenTURNS, which ends the whole process.

    Parameters
    ----------
    formula : {"hohenbichler", "breitung", "tvedt"}
        The formula that gives the answer; all three are in ``approximations``.
    hessian_step : float
        Central-difference step of the Hessian, in standard deviations of each parameter.
    solver, max_iterations, starting_point, tolerances, gradient_step, sample_check
        The options of :class:`OpenTURNSFORM`.
    """

    name = "openturns-sorm"
    method = "SORM"
    option_bounds: ClassVar[dict[str, tuple[float, float]]] = {**FORM_BOUNDS,
                                                               "hessian_step": (1e-12, 1.0)}

    def __init__(self, *, formula: str = "hohenbichler",
                 hessian_step: float = OpenTURNSFORM.hessian_step,
                 solver: str = "AbdoRackwitz", max_iterations: int = 100,
                 starting_point: Mapping[str, float] | None = None,
                 tolerances: Mapping[str, float] | None = None,
                 gradient_step: float = ReliabilityProblem.DIFFERENCE_STEP,
                 sample_check: int = Backend.sample_check) -> None:
        super().__init__(solver=solver, max_iterations=max_iterations,
                         starting_point=starting_point, tolerances=tolerances,
                         gradient_step=gradient_step, sample_check=sample_check)
        self.formula = formula
        self.hessian_step = hessian_step

    def _curvatures(self, search: Search) -> Any:
        """OpenTURNS' SORM result at a FORM design point, or None (with a message) where the
        curvatures cannot be computed safely."""
        res, dp = search.result, search.point
        if not dp.physical:
            search.messages.append("no curvatures at a design point outside the physical "
                                   "domain")
            return None
        event, fn = res.getLimitStateVariable(), search.function
        with fn.guard(f"OpenTURNS SORM (the gradient at the {self.solver} design point)"):
            grad = np.array(event.getFunction().gradient(res.getPhysicalSpaceDesignPoint()))
        if not np.linalg.norm(grad) > 0:
            search.messages.append("no curvatures: the gradient of the limit state is zero at "
                                   "the design point (the limit state is flat there)")
            return None
        with fn.guard("OpenTURNS SORM (the curvatures at the design point)"):
            return ot.SORMResult(res.getStandardSpaceDesignPoint(), event,
                                 res.getIsStandardPointOriginInFailureSpace())

    def _second_order(self, search: Search) -> tuple[DesignPoint, dict[str, float | None], bool]:
        """One design point with its formulas; whether they may be trusted there.  A point too
        far to matter (:func:`relevant`) keeps its FORM probability for every formula."""
        dp = search.point
        if search.far:
            return (dataclasses.replace(dp, details={**dp.details, "curvatures": [],
                                                     "form_probability": dp.probability}),
                    dict.fromkeys(("form", *FORMULAS), dp.probability), True)
        sres = self._curvatures(search)
        note_clipping(search)  # (the gradient and Hessian may have met infinite values too)
        values: dict[str, float | None] = {"form": dp.probability}
        for f in FORMULAS:
            try:
                values[f] = (None if sres is None else
                             float(getattr(sres, f"getEventProbability{f.capitalize()}")()))
            except RuntimeError as exc:  # OpenTURNS' NotDefinedException
                values[f] = None
                search.messages.append(f"OpenTURNS cannot evaluate the {f} formula: {exc}")
        kappa = [] if sres is None else [float(k) for k in sres.getSortedCurvatures()]
        defined = [v for f, v in values.items() if f != "form" and v is not None]
        trusted = sres is not None and len(defined) == len(FORMULAS) and min(defined) > 0
        if trusted and max(defined) > FORMULA_SPREAD * min(defined):
            trusted = False
            search.messages.append(
                "the second-order formulas disagree by a factor "
                f"{max(defined) / min(defined):.3g} > {FORMULA_SPREAD:g} (" + ", ".join(
                    f"{f} {values[f]:.3g}" for f in FORMULAS) + f") at beta = {dp.beta:.4g} "
                f"with curvatures up to {max(map(abs, kappa), default=0.0):.3g}: beyond the "
                "range of these asymptotic formulas the answer may be off by as much; use "
                "robustrel's 'sorm' (the exact probability of the fitted paraboloid) or a "
                "sampling back-end")
        elif sres is not None and not trusted and values[self.formula] is not None:
            search.messages.append(
                f"the {self.formula} formula cannot be checked against the others, which are "
                "undefined at these curvatures: it is outside its range too")
        p = values[self.formula]
        if p is None:
            search.messages.append(f"the {self.formula} formula is undefined here; the FORM "
                                   "probability is used instead")
            p = dp.probability
        details = {**dp.details, "curvatures": kappa, "form_probability": dp.probability,
                   "sorm": {f: values[f] for f in FORMULAS}}
        return dataclasses.replace(dp, probability=p, details=details), values, trusted

    @serialized
    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        self.validate_options()
        found, failed, notes = self.searches(problem)
        near = relevant(found)  # (marks the far ones)
        rows = [self._second_order(s) for s in found]
        points = [dp for dp, _, _ in rows]
        p, importance, system = union(problem, points, [dp.probability for dp in points])
        approximations: dict[str, float | None] = {}
        for f in ("form", *FORMULAS):
            each = [values[f] for _, values, _ in rows]
            # (a point of probability 0 adds nothing, and its direction may be infinite)
            some = [(v, dp.alpha) for v, dp in zip(each, points, strict=True) if v]
            approximations[f] = (None if any(v is None for v in each) else each[0]
                                 if len(each) == 1 else 0.0 if not some else series_probability(
                                     [beta_from_probability(v) for v, _ in some],
                                     [a for _, a in some]))
        kept = [row for s, row in zip(found, rows, strict=True) if s in near]
        searched = not failed and all(dp.converged for dp, _, _ in kept)
        status = ("converged" if searched and all(trusted for _, _, trusted in kept) else
                  "partial" if searched and approximations[self.formula] is None  # FORM's p
                  else "not_converged")
        kappa = [dp.details["curvatures"] for dp in points]
        return ReliabilityResult(
            method=self.method, backend=self.name, status=status, failure_probability=p,
            beta=beta_from_probability(p), design_points=tuple(points), importance=importance,
            approximations=approximations,
            messages=tuple([*failed, *search_messages(found), *notes]),
            diagnostics={**search_diagnostics(found, system),
                         "curvatures": kappa[0] if len(kappa) == 1 else kappa})
