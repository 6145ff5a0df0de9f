"""Second derivatives at a design point: the Hessian of a component in u-space by differences,
the principal curvatures of its surface, and the most negative curvature alone by Lanczos
iteration (for many random variables)."""

from __future__ import annotations

import numpy as np
from scipy.sparse.linalg import ArpackError, ArpackNoConvergence, LinearOperator, eigsh

from robustrel.plugin import ReliabilityProblem

__all__ = ["curvatures", "hessian", "principal_curvatures", "smallest_curvature"]

#: Relative tolerance of the Lanczos iteration: the most negative curvature is needed only to
#: tell the sign of ``1 + beta kappa`` and the direction of a restart, not to many digits.
LANCZOS_TOL = 1e-2
#: Lanczos iterations per dimension before ARPACK gives up (and the whole Hessian is taken).
LANCZOS_ITERATIONS_PER_DIMENSION = 10


def principal_curvatures(grad: np.ndarray, hessian: np.ndarray) -> tuple[np.ndarray,
                                                                          np.ndarray]:
    """Principal curvatures (q-1,) of ``g = 0`` at a design point (as :func:`curvatures`) and
    their directions, unit vectors in u-space (q-1, q) tangent to the surface.

    Parameters
    ----------
    grad : (q,) array
        Gradient of g in u-space at the design point.
    hessian : (q, q) array
        Hessian of g in u-space there.

    Returns
    -------
    kappa : (q-1,) array
    directions : (q-1, q) array
    """
    q = len(grad)
    alpha = -grad / np.linalg.norm(grad)
    Q, _ = np.linalg.qr(np.column_stack([alpha, np.eye(q)]))
    T = Q[:, 1:q]  # orthonormal tangent basis
    Ht = T.T @ (0.5 * (hessian + hessian.T)) @ T / np.linalg.norm(grad)
    kappa, W = np.linalg.eigh(Ht)
    return kappa, (T @ W).T


def curvatures(grad: np.ndarray, hessian: np.ndarray) -> np.ndarray:
    """Principal curvatures of ``g = 0`` at a design point, positive when the surface bends away
    from the origin (the failure domain is then smaller than FORM's half-space).

    Parameters
    ----------
    grad : (q,) array
        Gradient of g in u-space at the design point.
    hessian : (q, q) array
        Hessian of g in u-space there.

    Returns
    -------
    (q-1,) array
    """
    return principal_curvatures(grad, hessian)[0]


def hessian(problem: ReliabilityProblem, u: np.ndarray, component: int, grad: np.ndarray,
            step: float) -> np.ndarray:
    """Second differences of a component in u-space, one batched call: with an exact
    gradient, forward differences of it from the point's own gradient ``grad`` (q points; the
    O(h) error, ~1e-3 of a curvature, is far below what SORM resolves), otherwise central
    second differences of g (``1 + 2q + 2q(q-1)`` points).

    Parameters
    ----------
    problem : ReliabilityProblem
        Counts the evaluations.
    u : (q,) array
        The point.
    component : int
        The component.
    grad : (q,) array
        Its gradient at ``u``.
    step : float
        Difference step in standard deviations.

    Returns
    -------
    (q, q) array
    """
    q, h = len(u), step
    E = np.eye(q) * h
    if problem.has_exact_gradient:
        _, J = problem.gradient_u(u + E, components=[component])
        H = (J[:, 0, :] - grad[None, :]).T / h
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


def smallest_curvature(problem: ReliabilityProblem, u: np.ndarray, component: int,
                       grad: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """The most negative principal curvature and its direction, by Lanczos iteration
    (:func:`scipy.sparse.linalg.eigsh`) on the tangent-projected Hessian, each product a
    difference of gradients (one evaluation with an exact gradient, ``2 q + 1`` by central
    differences): in many dimensions far fewer than a full Hessian needs.  Where ARPACK
    fails, the whole Hessian is taken.

    Parameters
    ----------
    problem : ReliabilityProblem
        Counts the evaluations.
    u : (q,) array
        The point.
    component : int
        The component.
    grad : (q,) array
        Its gradient at ``u``.
    step : float
        Difference step in standard deviations.

    Returns
    -------
    kappa : (1,) array
    directions : (1, q) array
    """
    q, h = len(u), step
    norm = float(np.linalg.norm(grad))
    alpha = grad / norm

    def project(v: np.ndarray) -> np.ndarray:
        return v - alpha * (alpha @ v)

    def matvec(v: np.ndarray) -> np.ndarray:
        v = project(np.asarray(v, dtype=float).ravel())
        size = float(np.linalg.norm(v))
        if size == 0:
            return np.zeros(q)
        # (by central differences 2 q + 1 points a product, still far below a Hessian's)
        g_at = problem.gradient_u(u + h * v / size, components=[component])[1][0]
        return project((g_at - grad) * (size / h)) / norm

    op = LinearOperator((q, q), matvec=matvec, dtype=float)
    v0 = project(np.random.default_rng(0).standard_normal(q))  # never the normal itself
    try:
        val, vec = eigsh(op, k=1, which="SA", tol=LANCZOS_TOL,
                         maxiter=LANCZOS_ITERATIONS_PER_DIMENSION * q, v0=v0)
    except (ArpackError, ArpackNoConvergence):
        return principal_curvatures(grad, hessian(problem, u, component, grad, step))
    d = project(vec[:, 0])
    return val, (d / np.linalg.norm(d))[None, :]
