"""When a design-point search stops: convergence, and the rules that give a search up early.

- **Converged**: the relative residual ``|g(u)| / |g(0)|`` and the alignment
  ``1 - |u . grad g| / (|u| |grad g|)`` are both below their tolerances.
- **Beyond the window** (:class:`FarPlanes`): the tangent planes at two iterates in a row, or
  at one iterate already beyond the limit, put the design point beyond the reliability index
  ``limit`` (the best index found so far plus the window), where it cannot matter.
- **Rejoins a known point** (:func:`rejoins_known_point`): the iterate has come within 15 % of
  a design point found before, and its tangent plane heads no nearer the mean.
- **Outside the physical domain** (:func:`outside_physical_domain`): a negative mass or delay.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from robustrel.plugin import ReliabilityProblem

__all__ = ["FarPlanes", "checks", "near_known_points", "outside_physical_domain", "plane_index",
           "rejoins_known_point", "step_to_radius"]

#: An iterate is near a known design point within this share of the point's index (at least
#: of 1): inside the basin from which a search would only find that point again.
NEAR_KNOWN = 0.15
#: A search near a known point is rejoining it when its tangent plane puts the design point no
#: nearer the mean than this share of that point's index (3 % for the surface's curvature
#: between them; a plane much nearer heads for a different point).
REJOIN_SHARE = 0.97
#: Shortest first trial of a line search cut at the limit's radius (a share of the HL-RF
#: step): an iterate right at the limit still moves.
MIN_FIRST_TRIAL = 1e-3


def checks(u: np.ndarray, g: float, grad: np.ndarray, g_scale: float) -> tuple[float, float]:
    """The relative residual and the alignment of a point.

    Parameters
    ----------
    u : (q,) array
        The point in standard normal space.
    g : float
        The component's value there.
    grad : (q,) array
        Its gradient there.
    g_scale : float
        Scale of the residual (``|g(0)|``).

    Returns
    -------
    residual, alignment : float
    """
    residual = abs(g) / g_scale
    nu, ng = np.linalg.norm(u), np.linalg.norm(grad)
    if nu == 0 or ng == 0:
        return residual, 1.0 if nu > 0 else 0.0
    alignment = 1.0 - abs(u @ grad) / (nu * ng)
    return residual, alignment


def plane_index(u: np.ndarray, g: float, grad: np.ndarray) -> float:
    """Distance of the origin from the tangent plane of g at ``u`` (inf for a flat one).

    Parameters
    ----------
    u : (q,) array
        The point.
    g : float
        The value there.
    grad : (q,) array
        The gradient there.

    Returns
    -------
    float
    """
    ng = float(np.linalg.norm(grad))
    return abs(g - grad @ u) / ng if ng > 0 else float("inf")


def step_to_radius(u: np.ndarray, d: np.ndarray, radius: float) -> float:
    """Largest ``t`` with ``|u + t d| <= radius`` (0 if ``u`` is outside already).

    Parameters
    ----------
    u, d : (q,) arrays
        The point and the step.
    radius : float
        The radius not to pass.

    Returns
    -------
    float
    """
    a, b, c = float(d @ d), 2.0 * float(u @ d), float(u @ u) - radius * radius
    if a == 0 or c > 0:
        return 1.0 if a == 0 else 0.0
    return float((-b + np.sqrt(max(b * b - 4.0 * a * c, 0.0))) / (2.0 * a))


class FarPlanes:
    """The rule that gives a search up when its tangent planes put the design point beyond
    ``limit``: one overshooting plane can be a wiggle (the next step is then cut at the limit),
    two in a row, or one at an iterate already beyond the limit, are not.

    Parameters
    ----------
    limit : float
        The reliability index beyond which a design point does not matter.
    """

    def __init__(self, limit: float) -> None:
        self.limit = limit
        #: Overshooting planes in a row.
        self.over = 0

    def after_step_direction(self, u: np.ndarray, reach: float) -> str | None:
        """Record the plane of the iterate ``u`` (whose HL-RF step reaches ``|u + d| =
        reach``); the reason to stop, or None.

        Parameters
        ----------
        u : (q,) array
            The iterate.
        reach : float
            Where its tangent plane puts the design point.

        Returns
        -------
        str or None
        """
        self.over = self.over + 1 if reach > self.limit else 0
        if self.over >= 2 or (self.over and float(np.linalg.norm(u)) > self.limit):
            return (f"abandoned: the tangent planes at two iterates up to |u| = "
                    f"{np.linalg.norm(u):.3g} put the design point at beta = {reach:.3g} > "
                    f"{self.limit:.3g}")
        return None

    def first_trial(self, u: np.ndarray, d: np.ndarray) -> float:
        """The first step length of the line search: 1, or after one overshooting plane the
        step to the limit's radius (at least 1e-3)."""
        if not self.over:
            return 1.0
        return min(1.0, max(step_to_radius(u, d, self.limit), MIN_FIRST_TRIAL))

    def trial_beyond_too(self, trial: np.ndarray, g: float, grad: np.ndarray | None) -> float:
        """With an exact gradient, the first trial of a line search after an overshooting plane
        is differentiated already; when the merit test rejects it and its own plane also puts
        the design point beyond the limit, that is the second plane in a row (backtracking
        would only take the search back towards the iterate whose plane did so first).  The
        index its plane gives, or 0 when the rule does not apply."""
        if not self.over or grad is None or g <= 0:
            return 0.0
        ng2 = float(grad @ grad)
        if not (ng2 > 0 and np.isfinite(ng2)):
            return 0.0
        reach = float(np.linalg.norm(((grad @ trial - g) / ng2) * grad))
        return reach if reach > self.limit else 0.0


def rejoins_known_point(u: np.ndarray, g: float, grad: np.ndarray,
                        near: Sequence[np.ndarray]) -> str | None:
    """Whether a search whose iterate ``u`` is near the known design points ``near`` is
    converging on one of them: its tangent plane puts the design point no nearer the mean than
    97 % of that point's index.

    Parameters
    ----------
    u : (q,) array
        The iterate.
    g : float
        The value there.
    grad : (q,) array
        The gradient there.
    near : sequence of (q,) arrays
        Known design points within 15 % of their index of ``u``.

    Returns
    -------
    str or None
        The reason to stop.
    """
    k_beta = float(np.linalg.norm(near[0]))
    if plane_index(u, g, grad) >= REJOIN_SHARE * k_beta:
        return f"abandoned: rejoins the design point at beta = {k_beta:.4g}"
    return None


def near_known_points(u: np.ndarray, avoid: Sequence[np.ndarray]) -> list[np.ndarray]:
    """The known design points within 15 % of their index (at least 0.15) of ``u``.

    Parameters
    ----------
    u : (q,) array
        The iterate.
    avoid : sequence of (q,) arrays
        Known design points.

    Returns
    -------
    list of (q,) arrays
    """
    return [k for k in avoid
            if np.linalg.norm(u - k) <= NEAR_KNOWN * max(1.0, float(np.linalg.norm(k)))]


def outside_physical_domain(problem: ReliabilityProblem, u: np.ndarray) -> str | None:
    """Why ``u`` lies outside the model's physical domain, or None.

    Parameters
    ----------
    problem : ReliabilityProblem
        The problem (not counted).
    u : (q,) array
        The point.

    Returns
    -------
    str or None
    """
    ok, why = problem.is_physical(u[None, :])
    if ok[0]:
        return None
    return f"search left the physical domain at |u| = {np.linalg.norm(u):.3g} ({', '.join(why)})"
