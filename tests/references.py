"""Reference answers computed without robustrel's reliability machinery, for the tests of the
paper's examples: design points by SciPy's SLSQP, principal curvatures by central differences,
the second-order formulas written out from their definitions, and importance sampling around
given centres.  Only a problem's limit-state values (``g_u``) and its domain are used."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence

import numpy as np
from scipy import optimize, stats

import robustrel


def component(problem: robustrel.ReliabilityProblem,
              j: int | None = None) -> Callable[[np.ndarray], float]:
    """``g(u)`` of component ``j`` of ``problem`` (the series system's ``min_j g_j`` if None)
    at one standard normal point."""
    def g(u: np.ndarray) -> float:
        u = np.asarray(u, dtype=float)[None, :]
        return float(problem.system_g_u(u)[0] if j is None else problem.g_u(u)[0, j])
    return g


def slsqp_point(g: Callable[[np.ndarray], float], u0: np.ndarray) -> np.ndarray:
    """The point of ``g(u) = 0`` nearest the origin that SciPy's SLSQP reaches from ``u0``."""
    res = optimize.minimize(lambda u: u @ u, np.asarray(u0, dtype=float), jac=lambda u: 2 * u,
                            method="SLSQP", constraints=[{"type": "eq", "fun": g}],
                            options={"ftol": 1e-10, "maxiter": 300})
    return res.x


def nearest_point(problem: robustrel.ReliabilityProblem, starts: Sequence[np.ndarray],
                  j: int | None = None, keep: int = 2) -> np.ndarray:
    """The nearest of the SLSQP points reached from the ``keep`` starts closest to the surface
    (smallest ``|g|``) that lie on the surface of component ``j`` (``|g| <= 1e-8 |g(0)|``)
    inside the physical domain."""
    g = component(problem, j)
    scale = abs(g(np.zeros(problem.n_random)))
    found = []
    for u0 in sorted(starts, key=lambda u: abs(g(u)))[:keep]:
        u = slsqp_point(g, u0)
        if abs(g(u)) <= 1e-8 * scale and problem.is_physical(u[None, :])[0][0]:
            found.append(u)
    assert found, "no start reached the surface inside the physical domain"
    return min(found, key=np.linalg.norm)


def signed_starts(beta: float, importance: Sequence[float], dominant: int = 4
                  ) -> list[np.ndarray]:
    """Starting points at ``beta`` along the paper's importance factors (squared direction
    cosines, which lose the signs): every sign of the ``dominant`` largest non-zero ones."""
    a = np.sqrt(np.asarray(importance, dtype=float) / np.sum(importance))
    big = [i for i in np.argsort(a)[::-1][:dominant] if a[i] > 0]
    starts = []
    for signs in itertools.product([1.0, -1.0], repeat=len(big)):
        s = np.ones_like(a)
        s[big] = signs
        starts.append(beta * a * s)
    return starts


def curvatures(g: Callable[[np.ndarray], float], u: np.ndarray, h: float = 1e-3) -> np.ndarray:
    """Principal curvatures of ``g(u) = 0`` at ``u`` (negative where the surface bends towards
    the origin, so that failure ``u_n >= beta + sum kappa_i t_i^2 / 2`` in the tangent
    coordinates ``t``), from a gradient and a Hessian by central differences of step ``h``."""
    n = len(u)
    e = np.eye(n) * h
    grad = np.array([(g(u + e[i]) - g(u - e[i])) / (2 * h) for i in range(n)])
    H = np.empty((n, n))
    g0 = g(u)
    for i in range(n):
        H[i, i] = (g(u + e[i]) - 2 * g0 + g(u - e[i])) / h**2
        for k in range(i):
            H[i, k] = H[k, i] = (g(u + e[i] + e[k]) - g(u + e[i] - e[k])
                                 - g(u - e[i] + e[k]) + g(u - e[i] - e[k])) / (4 * h**2)
    alpha = -grad / np.linalg.norm(grad)
    tangent = np.linalg.svd(np.eye(n) - np.outer(alpha, alpha))[0][:, :n - 1]
    return np.sort(np.linalg.eigvalsh(tangent.T @ H @ tangent / np.linalg.norm(grad)))


def breitung(beta: float, kappa: np.ndarray) -> float:
    """Breitung (1984): ``Phi(-beta) prod (1 + beta kappa_i)^(-1/2)``."""
    return float(stats.norm.sf(beta) * np.prod(1 + beta * np.asarray(kappa)) ** -0.5)


def hohenbichler(beta: float, kappa: np.ndarray) -> float:
    """Hohenbichler and Rackwitz (1988): ``Phi(-beta) prod (1 + psi kappa_i)^(-1/2)`` with
    ``psi = phi(beta) / Phi(-beta)``."""
    psi = stats.norm.pdf(beta) / stats.norm.sf(beta)
    return float(stats.norm.sf(beta) * np.prod(1 + psi * np.asarray(kappa)) ** -0.5)


def paraboloid(beta: float, kappa: np.ndarray, n: int = 80) -> float:
    """The probability content of the paraboloid ``u_n >= beta + sum kappa_i u_i^2 / 2``,
    ``E[Phi(-(beta + sum kappa_i Z_i^2 / 2))]``, by an ``n``-point Gauss-Hermite rule in each
    of the (few) directions."""
    z, w = np.polynomial.hermite_e.hermegauss(n)
    w = w / np.sqrt(2 * np.pi)
    grids = np.meshgrid(*([z] * len(kappa)), indexing="ij")
    weights = np.prod(np.meshgrid(*([w] * len(kappa)), indexing="ij"), axis=0)
    quadratic = sum(k * t**2 for k, t in zip(kappa, grids, strict=True))
    return float(np.sum(weights * stats.norm.sf(beta + 0.5 * quadratic)))


def importance_sampling(problem: robustrel.ReliabilityProblem, centres: Sequence[np.ndarray],
                        n: int, seed: int, defensive: float = 0.1) -> tuple[float, float]:
    """``P[min_j g_j(U) <= 0]`` and its standard error by importance sampling from an equal
    mixture of unit normals at ``centres`` with a ``defensive`` share of the standard normal."""
    rng = np.random.default_rng(seed)
    c = np.vstack([np.asarray(centres, dtype=float), np.zeros(problem.n_random)])
    w = np.r_[np.full(len(centres), (1 - defensive) / len(centres)), defensive]
    u = c[rng.choice(len(c), size=n, p=w)] + rng.standard_normal((n, problem.n_random))
    log_h = np.log(np.sum(w * np.exp(-0.5 * ((u[:, None, :] - c[None]) ** 2).sum(axis=2)),
                          axis=1))
    weights = np.exp(-0.5 * (u * u).sum(axis=1) - log_h) * (problem.system_g_u(u) <= 0)
    return float(weights.mean()), float(weights.std(ddof=1) / np.sqrt(n))
