"""Series systems of linearised components: multinormal integral and Ditlevsen bounds.

Each component i is represented by its reliability index ``beta_i`` and unit design-point
direction ``alpha_i``; the linearised failure events are ``{alpha_i . U >= beta_i}`` with
correlations ``rho_ij = alpha_i . alpha_j``.  Their union is integrated with SciPy's multivariate
normal CDF (Genz' algorithm), written as a sum of disjoint events so that tiny probabilities keep
their relative accuracy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

__all__ = ["SeriesSystem", "series_system"]


@dataclass(frozen=True)
class SeriesSystem:
    """Probability of a union of linearised failure events, with bounds."""

    probability: float
    beta: float
    lower_bound: float
    upper_bound: float
    correlation: np.ndarray
    alpha: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {"probability": self.probability, "beta": self.beta,
                "ditlevsen_lower": self.lower_bound, "ditlevsen_upper": self.upper_bound,
                "correlation": self.correlation.tolist(), "alpha": self.alpha.tolist()}


def _orthant(upper: np.ndarray, cov: np.ndarray, scale: float) -> float:
    """P(Z <= upper) for Z ~ N(0, cov), computed to an absolute error far below ``scale``."""
    if len(upper) == 1:
        return float(stats.norm.cdf(upper[0] / np.sqrt(cov[0, 0])))
    abseps = max(scale * 1e-6, 1e-300)
    return float(stats.multivariate_normal.cdf(upper, mean=np.zeros(len(upper)), cov=cov,
                                               allow_singular=True, abseps=abseps, releps=1e-6,
                                               maxpts=200_000 * len(upper)))


def _bivariate_tail(b1: float, b2: float, rho: float) -> float:
    """P(Z1 >= b1, Z2 >= b2) for standard normals of correlation rho."""
    rho = float(np.clip(rho, -1 + 1e-12, 1 - 1e-12))
    return _orthant(np.array([-b1, -b2]), np.array([[1, rho], [rho, 1]]),
                    float(stats.norm.sf(max(b1, b2))))


def _union(b: np.ndarray, R: np.ndarray) -> float:
    """P(union of {Z_i >= b_i}) for b sorted ascending, as a sum of disjoint events."""
    p_i = stats.norm.sf(b)
    total = float(p_i[0])
    for i in range(1, len(b)):
        if p_i[i] == 0:  # beyond double precision (beta > 38): adds nothing representable
            continue
        idx = [i, *range(i)]
        sign = np.ones(i + 1)
        sign[0] = -1.0  # -Z_i <= -beta_i  <=>  Z_i >= beta_i
        cov = R[np.ix_(idx, idx)] * np.outer(sign, sign)
        upper = np.concatenate([[-b[i]], b[:i]])
        total += _orthant(upper, cov, p_i[i])
    return float(np.clip(total, p_i.max(), min(1.0, p_i.sum())))


def series_system(betas: Any, alphas: Any) -> SeriesSystem:
    """Probability that at least one linearised component fails.

    Parameters
    ----------
    betas : (m,) reliability indices (SORM-equivalent ones may be given for a SORM system)
    alphas : (m, q) unit design-point directions

    Returns
    -------
    SeriesSystem
        ``probability`` from the multinormal integral, with Ditlevsen's bounds as a check, and
        the system direction ``alpha``: the unit vector along which a shift of the standard
        normal variables raises the system index fastest, ``alpha_k ~ -d beta_sys / d mu_k``
        (a shift ``delta`` of ``U`` changes each ``beta_i`` by ``-alpha_i . delta``).  Its
        squares are the system's importance factors; for one component it is ``alpha_1``.
    """
    b = np.atleast_1d(np.asarray(betas, dtype=float))
    a = np.atleast_2d(np.asarray(alphas, dtype=float))
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    order = np.argsort(b)
    b, a = b[order], a[order]
    m = len(b)
    R = np.clip(a @ a.T, -1.0, 1.0)
    np.fill_diagonal(R, 1.0)
    p_i = stats.norm.sf(b)
    # disjoint decomposition: P(U A_i) = sum_i P(A_i, not A_j for j < i)
    total = _union(b, R)
    if m == 1:
        alpha_sys = a[0].copy()
    else:
        # d p_sys / d beta_i by central differences of the union (a small multiple of the
        # integration tolerance), then chain through d beta_i / d delta_k = -alpha_ik
        h = 1e-3
        dp = np.empty(m)
        for i in range(m):
            bp, bm = b.copy(), b.copy()
            bp[i] += h
            bm[i] -= h
            op, om = np.argsort(bp), np.argsort(bm)
            hi, lo = _union(bp[op], R[np.ix_(op, op)]), _union(bm[om], R[np.ix_(om, om)])
            dp[i] = (hi - lo) / (2 * h)
        grad = -(dp[:, None] * a).sum(axis=0)  # d p_sys / d delta; failure grows along it
        norm = np.linalg.norm(grad)
        alpha_sys = grad / norm if norm > 0 else a[0].copy()
    P2 = np.zeros((m, m))
    for i in range(m):
        for j in range(i):
            # (a tail below a zero marginal, beta > 38, is zero too)
            P2[i, j] = _bivariate_tail(b[i], b[j], R[i, j]) if p_i[i] > 0 else 0.0
    lower = p_i[0] + sum(max(0.0, p_i[i] - P2[i, :i].sum()) for i in range(1, m))
    upper = p_i.sum() - sum(P2[i, :i].max() for i in range(1, m))
    inv = np.argsort(order)
    return SeriesSystem(probability=total, beta=float(-stats.norm.ppf(total)),
                        lower_bound=float(lower), upper_bound=float(min(upper, 1.0)),
                        correlation=R[np.ix_(inv, inv)], alpha=alpha_sys)
