"""The in-house FORM back-end (``"form"``); SORM builds on it in :mod:`sorm_backend`.

FORM searches a design point per limit-state component (for a stability limit state: per
closed-loop mode), started at the mean and ordered by the linearised reliability index there, so
that the search never follows the gradient of whichever mode happens to be least stable at the
mean.  Coincident points are merged and the rest combined as a series system.  SORM adds the
principal curvatures at each significant design point, the exact paraboloid integral and the
Breitung, Hohenbichler and Tvedt formulas.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats
from scipy.sparse.linalg import ArpackError, ArpackNoConvergence, LinearOperator, eigsh

from robustrel.plugin import (
    AnalysisError,
    Backend,
    Capabilities,
    DesignPoint,
    ModelError,
    ReliabilityProblem,
    ReliabilityResult,
    series_system,
    standard_normal,
)

from .design_point_search import Search, SearchOptions, find_design_point, pilot_search
from .sorm_formulas import principal_curvatures

__all__ = ["FORMBackend"]


def _same_point(u: np.ndarray, v: np.ndarray) -> bool:
    """Two searches that ended within 1 % of the index of each other found the same point."""
    return bool(np.linalg.norm(u - v) <= 1e-2 * max(1.0, float(np.linalg.norm(u))))


def _distinct(g0: np.ndarray, J0: np.ndarray) -> list[int]:
    """Indices of components that differ from every earlier one at the mean."""
    keep: list[int] = []
    for j in range(len(g0)):
        same = any(abs(g0[j] - g0[i]) <= 1e-10 * max(1.0, abs(g0[i]))
                   and np.allclose(J0[j], J0[i], rtol=1e-6, atol=1e-12) for i in keep)
        if not same:
            keep.append(j)
    return keep


def _crossing(problem: ReliabilityProblem, up: np.ndarray, j: int, g_mean: float,
              step: float, tol: float = 2.4e-4) -> tuple[float, float, np.ndarray | None]:
    """Where component ``j`` crosses zero on the segment ``t up`` from the mean (safe) to the
    failing ``up``, to ``tol`` in ``t``, with the value and gradient there (gradient None if
    not taken).

    Near the road to instability an RMS surface bends sharply, so a search must start close to
    it.  With an exact gradient each evaluation gives value and slope, and Newton steps from
    the latest point with a slope (bisection whenever a step leaves the bracket, or the point
    is flat, as an unstable sample of an RMS limit state is) converge in a few evaluations;
    without one this is bisection, ending on the safe side.
    """
    lo, hi = 0.0, 1.0  # g(lo up) > 0 >= g(hi up)
    best = (0.0, g_mean, None)
    newton_from: tuple[float, float, float] | None = None  # (t, g, slope)
    exact = problem.has_exact_gradient
    while hi - lo > tol:
        t = 0.5 * (lo + hi)
        if newton_from is not None:
            t0, g_0, s0 = newton_from
            cand = t0 - g_0 / s0
            if lo < cand < hi:
                t = cand
        if exact:
            gv, J = problem.gradient_u(t * up, step=step, components=[j])
            g_t, J_t = float(gv[0]), J[0]
            slope = float(J_t @ up)
        else:
            g_t, J_t, slope = float(problem.g_u((t * up)[None, :])[0, j]), None, 0.0
        if g_t > 0:
            lo = t
        else:
            hi = t
        if g_t > 0 or (exact and slope != 0):
            best = (t, g_t, J_t)
        newton_from = (t, g_t, slope) if slope < 0 else None
        if newton_from is not None and abs(g_t / slope) <= tol:
            break  # the next Newton step would be shorter than the tolerance
    return best


def _report_restarts(key: str, origin: str, report: list[dict[str, Any]],
                     extra: list[tuple[int, Search]], diag: dict[str, Any],
                     messages: list[str]) -> list[tuple[int, Search]]:
    """Record restarts in ``diag[key]``, say which found design points, return those."""
    diag[key] = report
    if extra:
        messages.append(f"restarts from {origin} found further design points: beta = "
                        + ", ".join(f"{np.linalg.norm(s.u):.4g} (component {j})"
                                    for j, s in extra))
    return extra


@dataclass(frozen=True)
class _AxisBatch:
    """The limit state at ``radius`` along the ``2 q`` coordinate half-axes, evaluated once for
    both the probe restarts and the directional check (with Jacobians when exact gradients
    cost no more than values, so that a search started at one of the points needs nothing
    more)."""

    radius: float
    points: np.ndarray  # (2q, q)
    g: np.ndarray  # (2q, m)
    jacobian: np.ndarray | None  # (2q, m, q)

    @classmethod
    def evaluate(cls, problem: ReliabilityProblem, radius: float) -> _AxisBatch:
        q = problem.n_random
        pts = radius * np.vstack([np.eye(q), -np.eye(q)])
        if problem.has_exact_gradient and q <= _AXES_MAX:
            g, J = problem.gradients_u(pts)
            return cls(radius, pts, g, J)
        return cls(radius, pts, problem.g_u(pts), None)

    def start(self, problem: ReliabilityProblem, i: int, j: int,
              step: float) -> tuple[np.ndarray, float, np.ndarray]:
        """Point ``i`` with component ``j``'s value and gradient there."""
        if self.jacobian is not None:
            return self.points[i], float(self.g[i, j]), self.jacobian[i, j]
        gs, Js = problem.gradient_u(self.points[i], step=step, components=[j])
        return self.points[i], float(gs[0]), Js[0]


#: Above this many random variables FORM's saddle check finds the most negative curvature by
#: Lanczos iteration instead of taking the whole Hessian (SORM takes it anyway).
_FULL_HESSIAN_MAX = 100
#: Above this many random variables the 2 q half-axes of the directional check and of the probes
#: cost more than the searches they guard: the check runs only when asked for, and the probes
#: evaluate values only.
_AXES_MAX = 50


class FORMBackend(Backend):
    """First-order reliability method with a design point per series component.

    Parameters
    ----------
    max_iterations : int
        HL-RF iterations per search before the SLSQP fallback.
    tol_residual : float
        Largest accepted ``|g(u*)| / |g(0)|``.
    tol_alignment : float
        Largest accepted ``1 - |alpha . u*| / |u*|``.
    gradient_step : float
        Central-difference step in standard deviations.
    max_components : int or None
        Search at most this many components (those of smallest linearised index at the mean);
        None searches every distinct component.
    n_restarts : int
        Extra starting points (along the coordinate axes of steepest descent) tried for a
        component whose search from the mean does not converge.
    screening_iterations : int
        HL-RF iterations every candidate component gets before the others are known; a component
        still unconverged then is pursued only if it may lie within ``window`` of the best point.
    window : float
        Design points farther than ``beta_min + window`` are not pursued (their contribution to
        the series system is below ``Phi(-beta_min - window) / Phi(-beta_min)``).
    n_directions : int or None
        Directions of the directional check run after the searches (the ``2 q`` coordinate
        half-axes first, then quasi-random ones), each probed at 0.95 times the best design
        point's index; None: the ``2 q`` half-axes up to 50 random variables, no check above;
        0 switches the check off.
    use_nested : bool
        Also search from where the road to the limit state's nested failure modes (for an RMS
        limit state: instability) crosses ``g = 0``; such design points are missed by a search
        from the mean.
    n_probes : int
        Restarts per solved component from coordinate-axis probes at its design-point radius,
        looking for further local design points of the same component (0: none).
    saddle_check : bool
        Take the Hessian at every converged design point within ``window`` of the best (q
        gradient evaluations with an exact gradient; SORM reuses it; FORM with more than 100
        variables finds only the most negative curvature, by Lanczos iteration on
        Hessian-vector products, some 20-30 evaluations) and, where a principal curvature has
        ``1 + beta kappa <= 0``, the point is a saddle of ``|u|`` on the surface, not a
        minimum: restart along that curvature's direction (both signs) to reach the design
        points on either side.
    hessian_step : float
        Difference step (standard deviations) of that Hessian.
    pilot : bool
        With several components and a limit state that offers untracked functions (a
        stability limit state: the eigenvalues without mode tracking), first run a pilot
        search: cheap steps onto their nearest tangent planes until a point fails
        (:func:`~robustrel.plugins.design_point_search.pilot_search`, at most
        ``screening_iterations`` steps).  Where one is found, the component failing there is
        searched first, from that point, and its radius bounds the best index from the start
        (so components whose searches wander beyond the window are abandoned before any has
        converged).  Skipped when the caller knows a bound already (the nested search).
    """

    name = "form"
    method = "FORM"
    #: Whether the analysis uses the whole Hessian at the design points anyway (SORM).
    needs_hessian = False
    capabilities = Capabilities(design_point=True, importance_factors=True, rare_events=True,
                                correlated_inputs=True, series_systems=True)

    def __init__(self, *, max_iterations: int = 100, tol_residual: float = 1e-6,
                 tol_alignment: float = 1e-4, gradient_step: float = 1e-5,
                 max_components: int | None = None, n_restarts: int = 2,
                 screening_iterations: int = 10, window: float = 3.0,
                 n_directions: int | None = None, use_nested: bool = True,
                 n_probes: int = 2, saddle_check: bool = True,
                 hessian_step: float = 1e-3, pilot: bool = True) -> None:
        self.max_iterations = max_iterations
        self.pilot = pilot
        self.saddle_check = saddle_check
        self.hessian_step = hessian_step
        self.n_probes = n_probes
        self.n_directions = n_directions
        self.use_nested = use_nested
        self.screening_iterations = screening_iterations
        self.window = window
        self.tol_residual = tol_residual
        self.tol_alignment = tol_alignment
        self.gradient_step = gradient_step
        self.max_components = max_components
        self.n_restarts = n_restarts

    # ------------------------------------------------------------------ FORM
    def _search_options(self) -> SearchOptions:
        if self.max_iterations < 1 or self.tol_residual <= 0 or self.tol_alignment <= 0:
            raise ModelError("max_iterations must be >= 1 and the tolerances > 0")
        return SearchOptions(max_iterations=self.max_iterations, tol_residual=self.tol_residual,
                             tol_alignment=self.tol_alignment, gradient_step=self.gradient_step)

    def _searches(self, problem: ReliabilityProblem, *, best: float = np.inf
                  ) -> tuple[list[tuple[int, Search]], list[str], dict[str, Any]]:
        opts = self._search_options()
        q = problem.n_random
        g0, J0 = problem.gradient_u(np.zeros(q), step=opts.gradient_step)
        comps = _distinct(g0, J0)
        norms = np.linalg.norm(J0, axis=1)
        messages: list[str] = []
        lin = {}
        # where a search starts: the mean, or for a component flat there (a kink of min(), a
        # symmetric limit state) the lowest of its values one standard deviation out along the
        # coordinate half-axes
        start: dict[int, tuple[np.ndarray, float, np.ndarray]] = {}
        flat = [j for j in comps if norms[j] == 0 or not np.isfinite(norms[j])]
        if flat:
            axes = np.vstack([np.eye(q), -np.eye(q)])
            G1 = problem.g_u(axes)
        for j in comps:
            if j in flat:
                i = int(np.argmin(G1[:, j]))
                gs, Js = problem.gradient_u(axes[i], step=opts.gradient_step, components=[j])
                ng = float(np.linalg.norm(Js[0]))
                if ng == 0 or not np.isfinite(ng):
                    messages.append(f"component {j} ({problem.component_labels[j]}): zero "
                                    "gradient at the mean and one standard deviation out, "
                                    "not searched")
                    continue
                start[j] = (axes[i].copy(), float(gs[0]), Js[0])
                lin[j] = abs(float(gs[0]) - float(Js[0] @ axes[i])) / ng
                messages.append(f"component {j} ({problem.component_labels[j]}): zero gradient "
                                f"at the mean; searched from u = {axes[i].tolist()}")
                continue
            start[j] = (np.zeros(q), float(g0[j]), J0[j])
            lin[j] = g0[j] / norms[j]
        order = sorted(lin, key=lambda j: abs(lin[j]))
        if self.max_components is not None:
            order = order[: self.max_components]
        labels = problem.component_labels
        diag: dict[str, Any] = {}
        if (self.pilot and len(order) > 1 and not np.isfinite(best)
                and problem.has_exact_gradient and problem.has_untracked_gradient
                and g0.min() > 0):
            best, order = self._piloted(problem, g0, J0, opts, order, start, best, diag)

        def beyond() -> float:
            """Where a search stops before evaluating: past the window of the best point (or
            of the pilot's bound).  Until the pilot search started the nearest component
            near its point, twice the best index was allowed too, so that a search could wander
            out and come back (the SDOF Kalman loop's 6.8 Hz mode); with the pilot that slack
            only cost evaluations (the three-story state-feedback loop: 2,424 -> 1,266, and a
            kink point at 8.17 no longer kept unconverged)."""
            return best + self.window

        def far(j: int, reach: float) -> bool:
            if reach > best + self.window:
                messages.append(f"component {j} ({labels[j]}): abandoned, its design point lies "
                                f"beyond beta = {reach:.3g} > {best:.3g} + {self.window:g}")
                return True
            return False

        # phase 1: a short HL-RF run on every candidate component, nearest (linearised) first.
        # None is skipped for its linearised index: the tangent plane at the mean can put a
        # design point far beyond where it is (a mode of the five-story LQG loop of the tests:
        # 8.97 at the mean, a design point at 1.36; the three-story gamma-200 acceleration
        # loop's mode 2: 14.7 and 2.75), so only the search itself, stopped by
        # ``abandon_beyond``, rules a component out
        first: dict[int, Search] = {}
        for j in order:
            u_s, g_s, J_s = start[j]
            s = find_design_point(problem, j, u_s, g_s, J_s, max(abs(g0[j]), 1e-300),
                                  opts, max_iterations=self.screening_iterations, fallback=False,
                                  abandon_beyond=beyond())
            first[j] = s
            if s.converged:
                best = min(best, float(np.linalg.norm(s.u)))
        out: list[tuple[int, Search]] = []
        # phase 2: the unconverged ones, nearest (tangent-plane estimate) first
        for j in sorted(first, key=lambda j: first[j].predicted_beta):
            s = first[j]
            if s.converged:
                out.append((j, s))
                continue
            if s.outside or s.abandoned:
                messages.append(f"component {j} ({labels[j]}): not pursued: {s.messages[-1]}")
                continue
            if far(j, s.predicted_beta):
                continue
            # phase 2: resume with the full budget, the fallback and restarts
            scale = max(abs(g0[j]), 1e-300)
            s = find_design_point(problem, j, s.u, s.g, s.grad, scale, opts,
                                  abandon_beyond=beyond())
            starts = np.argsort(-np.abs(J0[j]))[: self.n_restarts]
            for axis in starts if not s.converged else []:
                u0 = np.zeros(q)
                u0[axis] = -np.sign(J0[j, axis]) * max(abs(lin[j]), 1.0)
                gs, Js = problem.gradient_u(u0, step=opts.gradient_step, components=[j])
                s2 = find_design_point(problem, j, u0, gs[0], Js[0], scale, opts,
                                       max_iterations=self.screening_iterations, fallback=False)
                if s2.converged:
                    s = s2
                    break
            out.append((j, s))
            if s.converged:
                best = min(best, float(np.linalg.norm(s.u)))
        diag.update({"linearised_beta": {problem.component_labels[j]: float(b)
                                         for j, b in lin.items()},
                     "g_mean": g0.tolist()})
        if self.saddle_check:
            out += self._saddle_restarts(problem, out, g0, opts, messages, diag)
        q_big = problem.n_random > _AXES_MAX
        directional = (self.n_directions is None and not q_big) or bool(self.n_directions)
        if self.n_directions is None and q_big:
            diag["directional_check"] = {"skipped": f"{problem.n_random} random variables > "
                                         f"{_AXES_MAX}; give n_directions to run it"}
        betas = [float(np.linalg.norm(s.u)) for _, s in out if s.converged]
        axes = (_AxisBatch.evaluate(problem, 0.95 * min(betas))
                if betas and (self.n_probes or directional) and not q_big else None)
        if self.n_probes:
            out += self._probe_restarts(problem, out, g0, opts, messages, diag, axes)
        if self.use_nested:
            out += self._nested_probes(problem, out, g0, opts, messages, diag)
        if directional:
            out += self._directional_check(problem, out, g0, opts, messages, diag, axes)
        return out, messages, diag

    def _piloted(self, problem: ReliabilityProblem, g0: np.ndarray, J0: np.ndarray,
                 opts: SearchOptions, order: list[int],
                 start: dict[int, tuple[np.ndarray, float, np.ndarray]], best: float,
                 diag: dict[str, Any]) -> tuple[float, list[int]]:
        """The pilot search (see ``pilot``): the bound its point gives on the best index, and
        the component order with the component failing there first (its start, in
        ``start``, moved to the point)."""
        n0 = problem.n_evaluations
        scale = max(float(np.min(np.abs(g0))), 1e-300)
        pilot = pilot_search(problem, g0, J0, scale, opts,
                             max_iterations=self.screening_iterations)
        record: dict[str, Any] = {"beta": float(np.linalg.norm(pilot.u)),
                                  "failing": pilot.failing, "converged": pilot.converged,
                                  "steps": pilot.iterations, "messages": list(pilot.messages)}
        if pilot.failing or pilot.converged:
            gs, Js = problem.gradient_u(pilot.u, step=opts.gradient_step)
            j = int(np.argmin(gs))
            record["component"] = j
            if not (np.isfinite(gs[j]) and np.all(np.isfinite(Js[j]))):
                record["evaluations"] = problem.n_evaluations - n0
                record["messages"].append("no finite value or gradient at the pilot's point")
                diag["pilot"] = record
                return best, order
            if j not in order:  # max_components left it out: its point bounds nothing here
                record["messages"].append(f"component {j} fails there but is not searched")
            else:
                start[j] = (pilot.u.copy(), float(gs[j]), Js[j])
                order = [j] + [k for k in order if k != j]
                if float(gs[j]) <= opts.tol_residual * max(abs(float(g0[j])), 1e-300):
                    best = min(best, float(np.linalg.norm(pilot.u)))  # the system fails there
        record["evaluations"] = problem.n_evaluations - n0
        diag["pilot"] = record
        return best, order

    def _hessian(self, problem: ReliabilityProblem, u: np.ndarray, component: int,
                 grad: np.ndarray) -> np.ndarray:
        """Second differences of g in u-space, one batched call: with an exact gradient,
        forward differences of it from the point's own gradient ``grad`` (q points; the O(h)
        error, ~1e-3 of a curvature, is far below what SORM resolves), otherwise central
        second differences of g (``1 + 2q + 2q(q-1)`` points)."""
        q, h = len(u), self.hessian_step
        E = np.eye(q) * h
        if problem.has_exact_gradient:
            _, J = problem.gradients_u(u + E)
            H = (J[:, component, :] - grad[None, :]).T / h
            return 0.5 * (H + H.T)
        pairs = [(i, j) for i in range(q) for j in range(i + 1, q)]
        pts = [u, *(u + E), *(u - E)]
        for i, j in pairs:
            pts += [u + E[i] + E[j], u + E[i] - E[j], u - E[i] + E[j], u - E[i] - E[j]]
        G = problem.g_u(np.array(pts))[:, component]
        g0, gp, gm = G[0], G[1:q + 1], G[q + 1:2 * q + 1]
        H = np.diag((gp - 2 * g0 + gm) / h ** 2)
        cross = G[2 * q + 1:].reshape(-1, 4)
        for (i, j), (a, b, c, d) in zip(pairs, cross, strict=True):
            H[i, j] = H[j, i] = (a - b - c + d) / (4 * h * h)
        return H

    def _smallest_curvature(self, problem: ReliabilityProblem, u: np.ndarray, component: int,
                            grad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The most negative principal curvature and its direction, by Lanczos iteration
        (:func:`scipy.sparse.linalg.eigsh`) on the tangent-projected Hessian, each product a
        difference of exact gradients (one evaluation): in many dimensions far fewer than the
        ``q`` a full Hessian needs."""
        q, h = len(u), self.hessian_step
        norm = float(np.linalg.norm(grad))
        alpha = grad / norm

        def project(v: np.ndarray) -> np.ndarray:
            return v - alpha * (alpha @ v)

        def matvec(v: np.ndarray) -> np.ndarray:
            v = project(np.asarray(v, dtype=float).ravel())
            size = float(np.linalg.norm(v))
            if size == 0:
                return np.zeros(q)
            _, J = problem.gradients_u((u + h * v / size)[None, :])
            return project((J[0, component] - grad) * (size / h)) / norm

        op = LinearOperator((q, q), matvec=matvec, dtype=float)
        v0 = project(np.random.default_rng(0).standard_normal(q))  # never the normal itself
        try:
            val, vec = eigsh(op, k=1, which="SA", tol=1e-2, maxiter=10 * q, v0=v0)
        except (ArpackError, ArpackNoConvergence):  # take the whole Hessian instead
            return principal_curvatures(grad, self._hessian(problem, u, component, grad))
        d = project(vec[:, 0])
        return val, (d / np.linalg.norm(d))[None, :]

    def _saddle_restarts(self, problem: ReliabilityProblem, found: list[tuple[int, Search]],
                         g0: np.ndarray, opts: SearchOptions, messages: list[str],
                         diag: dict[str, Any]) -> list[tuple[int, Search]]:
        """Searches from either side of every converged point that is a saddle of ``|u|`` on
        its surface (see ``saddle_check``); each point's Hessian is kept on its search."""
        converged = [(j, s) for j, s in found if s.converged]
        if not converged:
            return []
        best = min(float(np.linalg.norm(s.u)) for _, s in converged)
        extra: list[tuple[int, Search]] = []
        report = []
        for j, s in converged:
            beta = float(np.linalg.norm(s.u))
            if beta > best + self.window or beta == 0 or not np.all(np.isfinite(s.grad)):
                continue
            if g0[j] <= 0:
                # the mean fails: the point belongs to the safe set, and several safe-set
                # points do not combine as a union of failure half-spaces (the series system);
                # such a component keeps its one point (docs/design-notes.md, known gaps)
                continue
            if s.hessian is None and (self.needs_hessian or problem.n_random <= _FULL_HESSIAN_MAX
                                      or not problem.has_exact_gradient):
                s.hessian = self._hessian(problem, s.u, j, s.grad)
            if s.hessian is not None:
                kappa, dirs = principal_curvatures(s.grad, s.hessian)
            else:
                kappa, dirs = self._smallest_curvature(problem, s.u, j, s.grad)
            for k, d in zip(kappa, dirs, strict=True):
                if 1.0 + beta * k > 0:
                    continue
                for sign in (1.0, -1.0):
                    start = s.u + sign * beta * d
                    gs, Js = problem.gradient_u(start, step=opts.gradient_step, components=[j])
                    s2 = find_design_point(problem, j, start, gs[0], Js[0],
                                           max(abs(g0[j]), 1e-300), opts)
                    new = s2.converged and not any(_same_point(s2.u, o.u)
                                                   for _, o in found + extra)
                    report.append({"component": j, "saddle_beta": beta, "kappa": float(k),
                                   "beta": float(np.linalg.norm(s2.u)),
                                   "converged": s2.converged, "new": bool(new)})
                    if new:
                        extra.append((j, s2))
        return _report_restarts("saddle_restarts", "saddle points of |u|", report, extra, diag,
                                messages)

    def _probe_restarts(self, problem: ReliabilityProblem, found: list[tuple[int, Search]],
                        g0: np.ndarray, opts: SearchOptions, messages: list[str],
                        diag: dict[str, Any], axes_batch: _AxisBatch | None = None
                        ) -> list[tuple[int, Search]]:
        """Further design points of the components already solved (several local minima of
        ``|u|`` on one surface: one mode destabilised in two different ways).

        For each component with a design point within ``window`` of the best, the component is
        evaluated, in one batch, at 0.95 times its design-point radius (for the best component:
        the batch the directional check uses too) along every coordinate half-axis
        that does not point towards a design point already known (angle above 30 degrees), and
        searches start from the ``n_probes`` lowest values.  A search that comes near a known
        design point stops there (it would find it again); a converged point within ``window``
        that is new is kept.
        """
        converged = [(j, s) for j, s in found if s.converged]
        if not converged or self.n_probes < 1:
            return []
        best = min(float(np.linalg.norm(s.u)) for _, s in converged)
        extra: list[tuple[int, Search]] = []
        report = []
        for j in dict.fromkeys(j for j, s in converged
                               if np.linalg.norm(s.u) <= best + self.window):
            known = [s.u for jj, s in converged if jj == j]
            radius = min(float(np.linalg.norm(c)) for c in known)
            batch = (axes_batch if axes_batch is not None
                     and abs(axes_batch.radius - 0.95 * radius) <= 1e-9 * radius
                     else _AxisBatch.evaluate(problem, 0.95 * radius))
            dirs = np.array([c / np.linalg.norm(c) for c in known])
            unit = batch.points / batch.radius
            fresh = np.flatnonzero((unit @ dirs.T).max(axis=1) < np.cos(np.deg2rad(30.0)))
            # the lowest values near the design-point radius along the other half-axes
            chosen = fresh[np.argsort(batch.g[fresh, j])][: self.n_probes]
            scale = max(abs(g0[j]), 1e-300)
            for i in chosen:
                start, g_start, J_start = batch.start(problem, int(i), j, opts.gradient_step)
                s = find_design_point(problem, j, start, g_start, J_start, scale, opts,
                                      max_iterations=self.max_iterations, fallback=False,
                                      avoid=known, abandon_beyond=best + self.window)
                b = float(np.linalg.norm(s.u))
                new = s.converged and b <= best + self.window and not any(
                    _same_point(s.u, c) for c in known)
                report.append({"component": j, "start": start.tolist(), "beta": b,
                               "converged": s.converged, "new": bool(new)})
                if new:
                    known.append(s.u)
                    extra.append((j, s))
        return _report_restarts("probe_restarts", "axis probes", report, extra, diag, messages)

    def _nested_probes(self, problem: ReliabilityProblem, found: list[tuple[int, Search]],
                       g0: np.ndarray, opts: SearchOptions, messages: list[str],
                       diag: dict[str, Any]) -> list[tuple[int, Search]]:
        """Searches started where the segment from the mean to a failing point of the nested
        limit state crosses ``g = 0`` (see :meth:`LimitState.nested_failure_modes`).

        Any point that fails the nested limit state fails this one, so the road needs no
        component identity: the pilot's untracked steps
        (:func:`~robustrel.plugins.design_point_search.pilot_search`) find one cheaply, and
        where they find none (or the nested limit state has no untracked functions) the
        nested design points within the window serve, found by component searches without
        their safety nets."""
        inner = problem.nested()
        if inner is None or g0.min() <= 0:
            return []
        best = min((float(np.linalg.norm(s.u)) for _, s in found if s.converged), default=np.inf)
        probes: list[np.ndarray] = []
        if inner.has_untracked_gradient and inner.has_exact_gradient:  # the pilot's point
            g_i, J_i = inner.untracked_gradient_u(np.zeros(problem.n_random))
            if g_i.min() > 0:
                pilot = pilot_search(inner, g_i, J_i, max(float(np.min(np.abs(g_i))), 1e-300),
                                     opts, max_iterations=self.screening_iterations)
                diag["nested_pilot"] = {"beta": float(np.linalg.norm(pilot.u)),
                                        "failing": pilot.failing, "converged": pilot.converged,
                                        "steps": pilot.iterations}
                if pilot.failing:
                    probes.append(pilot.u)
                elif pilot.converged:  # on a surface: just beyond it, where it fails
                    probes.append(pilot.u * (1.0 + 1e-3))
        if not probes:  # nested design points: only those within this one's window matter
            inner_searches, _, _ = type(self)(**{**self.get_options(), "use_nested": False,
                                                 "n_directions": 0, "n_probes": 0,
                                                 "saddle_check": False}
                                              )._searches(inner, best=best)
            probes = [s.u for _, s in inner_searches if s.converged and not s.outside]
        known = [s.u / np.linalg.norm(s.u) for _, s in found
                 if s.converged and np.linalg.norm(s.u) > 0]
        extra: list[tuple[int, Search]] = []
        report = []
        for up in probes:
            direction = up / np.linalg.norm(up)
            if any(direction @ k > np.cos(np.deg2rad(30.0)) for k in known):
                # the road to this nested point runs through a design point already known
                report.append({"probe_beta": float(np.linalg.norm(up)), "skipped":
                               "within 30 degrees of a design point found"})
                continue
            gp = problem.g_u(up[None, :])[0]
            j = int(gp.argmin())
            if gp[j] > 0:
                continue
            t, g_start, J_start = _crossing(problem, up, j, float(g0[j]), opts.gradient_step)
            start = t * up
            if np.linalg.norm(start) > best + self.window:
                continue
            if J_start is None:
                gs, Js = problem.gradient_u(start, step=opts.gradient_step, components=[j])
                g_start, J_start = float(gs[0]), Js[0]
            s = find_design_point(problem, j, start, g_start, J_start, max(abs(g0[j]), 1e-300),
                                  opts, abandon_beyond=best + self.window,
                                  avoid=[o.u for jj, o in found if jj == j and o.converged])
            if s.abandoned:
                report.append({"probe_beta": float(np.linalg.norm(up)), "skipped":
                               s.messages[-1]})
                continue
            report.append({"probe_beta": float(np.linalg.norm(up)), "start": start.tolist(),
                           "beta": float(np.linalg.norm(s.u)), "converged": s.converged})
            extra.append((j, s))
        diag["nested_probes"] = report
        report = [r for r in report if "beta" in r]
        if report:
            messages.append(
                f"searched from {len(report)} crossing(s) towards the nested failure modes "
                f"({inner.limit_state.name}): beta = "
                + ", ".join(f"{r['beta']:.4g}" for r in report))
        return extra

    def _directional_check(self, problem: ReliabilityProblem, found: list[tuple[int, Search]],
                           g0: np.ndarray, opts: SearchOptions, messages: list[str],
                           diag: dict[str, Any], axes_batch: _AxisBatch | None = None
                           ) -> list[tuple[int, Search]]:
        """Look for failure closer to the mean than the best design point found.

        The limit state is evaluated, in one batch, at 0.95 times the best reliability index
        along the coordinate axes (both signs) and along quasi-random directions.  A failing
        point there proves that a nearer design point exists; a search is
        started from it for the component that fails.
        """
        q = problem.n_random
        betas = [float(np.linalg.norm(s.u)) for _, s in found if s.converged]
        if not betas or g0.min() <= 0:
            return []
        best = min(betas)
        n_dirs = 2 * q if self.n_directions is None else self.n_directions
        n_extra = max(0, n_dirs - 2 * q)
        dirs = [np.eye(q), -np.eye(q)]
        if n_extra:
            m = max(1, int(np.ceil(np.log2(n_extra))))
            z = stats.qmc.Sobol(q, scramble=True, seed=0).random_base2(m)[:n_extra]
            d = standard_normal.ppf(np.clip(z, 1e-12, 1 - 1e-12))
            dirs.append(d / np.linalg.norm(d, axis=1, keepdims=True))
        D = np.vstack(dirs)[: n_dirs]
        radius = 0.95 * best
        pts = radius * D
        reuse = (axes_batch is not None and abs(axes_batch.radius - radius) <= 1e-9 * radius
                 and n_dirs >= 2 * q)
        G = np.full((len(pts), problem.n_components), np.inf)
        if reuse:  # the half-axes were evaluated for the probes already
            G[: 2 * q] = axes_batch.g
            rest = np.arange(2 * q, len(pts))
        else:
            rest = np.arange(len(pts))
        # the series value needs no component bookkeeping (for a stability limit state: no
        # mode tracking); components are identified only where something fails
        if rest.size:
            G[rest, 0] = problem.system_g_u(pts[rest])
            bad = rest[G[rest, 0] <= 0]
            if bad.size:
                G[bad] = problem.g_u(pts[bad])
        fail = np.flatnonzero(G.min(axis=1) <= 0)
        diag["directional_check"] = {"points": len(pts), "radius": [radius],
                                     "failing": int(fail.size)}
        extra: list[tuple[int, Search]] = []
        tried: set[int] = set()
        for i in fail:
            j = int(G[i].argmin())
            if j in tried:
                continue
            tried.add(j)
            if reuse and i < 2 * q:
                start, g_s, J_s = axes_batch.start(problem, int(i), j, opts.gradient_step)
            else:
                gs, Js = problem.gradient_u(pts[i], step=opts.gradient_step, components=[j])
                start, g_s, J_s = pts[i], float(gs[0]), Js[0]
            s = find_design_point(problem, j, start, g_s, J_s, max(abs(g0[j]), 1e-300), opts,
                                  abandon_beyond=best + self.window,
                                  avoid=[o.u for jj, o in found if jj == j and o.converged])
            if s.abandoned:
                messages.append(f"directional check: the limit state fails at |u| = "
                                f"{np.linalg.norm(pts[i]):.3g} for component {j}; the search "
                                f"from there {s.messages[-1]}")
                continue
            messages.append(
                f"directional check: the limit state fails at |u| = {np.linalg.norm(pts[i]):.3g} "
                f"< beta = {best:.4g} for component {j} ({problem.component_labels[j]}); searched "
                f"from there: beta = {np.linalg.norm(s.u):.4g}, converged = {s.converged}")
            extra.append((j, s))
        return extra

    def _design_points(self, problem: ReliabilityProblem, searches: list[tuple[int, Search]],
                       g_mean: np.ndarray) -> tuple[list[DesignPoint], list[str]]:
        names = problem.space.random_names
        points: list[DesignPoint] = []
        messages: list[str] = []
        for j, s in searches:
            label = problem.component_labels[j]
            if not s.converged:
                messages.append(
                    f"component {j} ({label}): no converged design point (residual "
                    f"{s.residual:.2e}, alignment {s.alignment:.2e}); {'; '.join(s.messages)}")
                if s.residual > 1e-3:
                    continue
            beta = float(np.linalg.norm(s.u))
            if g_mean[j] < 0:
                beta = -beta
            ng = np.linalg.norm(s.grad)
            alpha = -s.grad / ng if ng > 0 else s.u / max(beta, 1e-300)
            dup = next((p for p in points if _same_point(p.u, s.u)), None)
            if dup is not None:
                continue
            ok, why = problem.is_physical(s.u[None, :])
            if not ok[0]:
                messages.append(f"design point of component {j} ({label}) lies outside the "
                                f"physical domain: {', '.join(why)}")
            points.append(DesignPoint(
                u=s.u, x=problem.space.to_physical(s.u[None, :])[0], alpha=alpha, beta=beta,
                importance=dict(zip(names, (alpha ** 2).tolist(), strict=True)), component=j,
                label=label, probability=float(standard_normal.sf(beta)), residual=s.residual,
                alignment=s.alignment, converged=s.converged, physical=bool(ok[0]),
                details={"iterations": s.iterations, "search": s.method,
                         "gradient": s.grad.tolist(),
                         **({"hessian": s.hessian.tolist()} if s.hessian is not None else {}),
                         **problem.describe(s.u, j)},
            ))
        points.sort(key=lambda p: p.beta)
        return points, messages

    def _form(self, problem: ReliabilityProblem) -> tuple[list[DesignPoint], list[str],
                                                          dict[str, Any], np.ndarray]:
        searches, messages, diag = self._searches(problem)
        g_mean = np.array(diag["g_mean"])
        points, more = self._design_points(problem, searches, g_mean)
        messages += more
        return points, messages, diag, g_mean

    @staticmethod
    def _status(points: list[DesignPoint], window: float = 3.0) -> str:
        if not points:
            return "failed"
        b0 = points[0].beta
        relevant = [p for p in points if p.beta <= b0 + window]
        return "converged" if all(p.converged for p in relevant) else "not_converged"

    def _result(self, method: str, points: list[DesignPoint], betas: list[float],
                messages: list[str], diag: dict[str, Any],
                approximations: dict[str, float | None] | None = None,
                status: str | None = None) -> ReliabilityResult:
        sysr = series_system(betas, [p.alpha for p in points])
        diag = dict(diag)
        diag["series_system"] = sysr.to_dict()
        diag["n_design_points"] = len(points)
        names = list(points[0].importance)
        return ReliabilityResult(
            method=method, backend=self.name, status=status or self._status(points),
            failure_probability=sysr.probability, beta=sysr.beta, design_points=tuple(points),
            importance=dict(zip(names, (sysr.alpha ** 2).tolist(), strict=True)),
            approximations=approximations or {},
            messages=tuple(messages), diagnostics=diag)

    def _no_answer(self, method: str, messages: list[str], diag: dict[str, Any]) -> None:
        res = ReliabilityResult(method=method, backend=self.name, status="failed",
                                failure_probability=float("nan"), beta=float("nan"),
                                messages=tuple(messages), diagnostics=diag)
        raise AnalysisError("no design point was found: " + "; ".join(messages), result=res)

    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        points, messages, diag, _ = self._form(problem)
        if not points:
            self._no_answer(self.method, messages, diag)
        return self._result(self.method, points, [p.beta for p in points], messages, diag)
