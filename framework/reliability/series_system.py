"""Series systems of linearised components: multinormal integral and Ditlevsen bounds.

Each component i is represented by its reliability index ``beta_i`` and unit design-point
direction ``alpha_i``; the linearised failure events are ``{alpha_i . U >= beta_i}`` with
correlations ``rho_ij = alpha_i . alpha_j``.  Their union is written as a sum of disjoint events
so that tiny probabilities keep their relative accuracy; the orthant of each is Owen's exact
formula for two variables (SciPy's Owen's T function) and SciPy's multivariate normal CDF (Genz'
algorithm) for more.  The system direction is the analytic gradient of the union.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import integrate, special, stats

from robustrel.errors import AnalysisError
from robustrel.uncertainty import standard_normal as standard_normal

__all__ = ["SeriesSystem", "series_probability", "series_system"]


@dataclass(frozen=True)
class SeriesSystem:
    """Probability of a union of linearised failure events, with bounds.

    Attributes
    ----------
    probability : float
        Of the union.
    beta : float
        Its reliability index (finite where the probability underflows: see
        ``log_probability``).
    lower_bound, upper_bound : float
        Ditlevsen's bounds.
    correlation : ndarray
        ``alpha_i . alpha_j``, in the order given.
    alpha : ndarray
        The system direction (its squares are the importance factors).
    log_probability : float
        ``log(probability)``; below the float range (every index beyond about 37.5) it is the
        log of the sum of the distinct components' probabilities (their union is at most that
        sum and at least the largest term, so ``beta`` is right to within ``log(m) / beta``).
    """

    probability: float
    beta: float
    lower_bound: float
    upper_bound: float
    correlation: np.ndarray
    alpha: np.ndarray
    log_probability: float = -math.inf

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {"probability": self.probability, "beta": self.beta,
                "log_probability": self.log_probability,
                "ditlevsen_lower": self.lower_bound, "ditlevsen_upper": self.upper_bound,
                "correlation": self.correlation.tolist(), "alpha": self.alpha.tolist()}


def _bivariate_cdf(h: float, k: float, rho: float) -> float:
    """P(Z1 <= h, Z2 <= k) for standard normals of correlation ``rho``, by Owen's (1956) formula
    ``Phi(h)/2 + Phi(k)/2 - T(h, a_h) - T(k, a_k) - delta`` with SciPy's Owen's T function.

    Exact to rounding: with the half that Owen's ``delta`` cancels taken into the tail of the
    positive argument, no term exceeds the largest of ``Phi`` and ``1 - Phi`` at ``h`` and
    ``k`` that is below 1/2, so the absolute error is a few ulps of it, and a union or a
    Ditlevsen bound that contains that probability keeps its relative accuracy.  SciPy's
    multivariate normal CDF (randomised quasi-Monte Carlo in every dimension) costs some 100
    times more for two variables and is not reproducible.
    """
    h, k, rho = float(h), float(k), float(rho)
    if math.isnan(h) or math.isnan(k) or math.isnan(rho):
        return float("nan")
    rho = min(1.0, max(-1.0, rho))
    # an argument within 1e-300 of zero is zero (its products with the slope would underflow)
    h, k = (0.0 if abs(h) < 1e-300 else h), (0.0 if abs(k) < 1e-300 else k)
    if h == -math.inf or k == -math.inf:
        return 0.0
    if h == math.inf or k == math.inf:  # the other one's marginal
        return float(special.ndtr(min(h, k)))
    if rho == 1.0:  # Z2 = Z1
        return float(special.ndtr(min(h, k)))
    if rho == -1.0:  # Z2 = -Z1: -k <= Z1 <= h
        return float(max(0.0, special.ndtr(h) - special.ndtr(-k)))
    if h == 0.0 and k == 0.0:
        return 0.25 + math.asin(rho) / (2.0 * math.pi)
    s = math.sqrt((1.0 - rho) * (1.0 + rho))

    def slope(x: float, y: float) -> float:  # (y - rho x) / (x s), +-inf at x = 0
        num = y - rho * x
        if x == 0.0:
            return math.copysign(math.inf, num)
        return num / (x * s)

    t_h, t_k = special.owens_t(h, slope(h, k)), special.owens_t(k, slope(k, h))
    # Owen's delta by the signs (a product of tiny arguments would underflow to zero)
    if h != 0.0 and k != 0.0 and (h < 0) != (k < 0):
        # delta = 1/2 goes with the positive one: Phi(x)/2 - 1/2 = -Phi(-x)/2, so no term is
        # of order 1 when the value is small
        pos, neg = (h, k) if h > 0 else (k, h)
        value = 0.5 * special.ndtr(neg) - 0.5 * special.ndtr(-pos) - t_h - t_k
    else:  # (with one of them 0 and the other negative, the quarters cancel exactly)
        delta = 0.5 if (h == 0.0 or k == 0.0) and h + k < 0 else 0.0
        value = 0.5 * (special.ndtr(h) + special.ndtr(k)) - t_h - t_k - delta
    return float(min(max(value, 0.0), special.ndtr(min(h, k))))


def _orthant(upper: np.ndarray, cov: np.ndarray, scale: float) -> float:
    """P(Z <= upper) for Z ~ N(0, cov), computed to an absolute error far below ``scale``
    (for two variables: a few ulps of the larger of ``Phi(upper_i)`` and ``1 - Phi(upper_i)``,
    see :func:`_bivariate_cdf`).  A variable of zero variance is a constant."""
    var = np.diag(cov)
    flat = var <= 1e-14 * max(1.0, float(var.max()))
    if flat.any() and len(upper) > 2:
        # a variable of (numerically) zero variance is the constant 0, uncorrelated with the
        # rest: a factor 1, 1/2 or 0 by the sign of its bound (SciPy's CDF gives NaN there)
        factor = float(np.prod(np.where(upper[flat] > 0, 1.0,
                                        np.where(upper[flat] < 0, 0.0, 0.5))))
        if factor == 0.0 or flat.all():
            return factor
        keep = ~flat
        return factor * _orthant(upper[keep], cov[np.ix_(keep, keep)], scale / factor)
    sd = np.sqrt(np.maximum(var, 1e-300))
    if len(upper) == 1:
        return float(special.ndtr(upper[0] / sd[0]))
    if len(upper) == 2:
        return _bivariate_cdf(float(upper[0] / sd[0]), float(upper[1] / sd[1]),
                              float(cov[0, 1] / (sd[0] * sd[1])))
    low = _low_rank_orthant(upper, cov, scale)
    if low is not None:
        return low
    abseps = max(scale * 1e-6, 1e-300)
    # Genz's algorithm is randomised quasi-Monte Carlo: a fixed stream makes one answer of the
    # same system (SciPy's default stream changes from call to call, by ~1e-9 here)
    return float(stats.multivariate_normal.cdf(upper, mean=np.zeros(len(upper)), cov=cov,
                                               allow_singular=True, abseps=abseps, releps=1e-6,
                                               maxpts=200_000 * len(upper),
                                               rng=np.random.default_rng(0x5E71E5)))


def _low_rank_orthant(upper: np.ndarray, cov: np.ndarray, scale: float) -> float | None:
    """P(Z <= upper) for a covariance of rank 1 or 2 in more dimensions, or None otherwise.

    More components than random variables (a series system of many design points in a plane)
    make the orthants singular, where SciPy's randomised integration needs its whole budget
    and still misses its tolerance.  Writing ``Z = L w`` with ``w`` standard normal of the
    covariance's rank, the orthant is an interval of ``w`` (rank 1, exact) or a polygon
    (rank 2: for each ``w1`` an interval of ``w2``, integrated over ``w1`` by
    :func:`scipy.integrate.quad`)."""
    lam, vec = np.linalg.eigh(cov)
    keep = lam > 1e-10 * max(float(lam.max()), 1e-300)
    r = int(keep.sum())
    if r > 2 or r == len(upper):
        return None
    L = vec[:, keep] * np.sqrt(lam[keep])  # (d, r)
    tiny = 1e-12 * float(np.abs(L).max())

    def interval(a: np.ndarray, c: np.ndarray) -> tuple[float, float]:
        """The w with a w <= c for every row: (lo, hi), empty when lo >= hi."""
        if np.any((np.abs(a) <= tiny) & (c < 0)):
            return 0.0, 0.0
        pos, neg = a > tiny, a < -tiny
        hi = float(np.min(c[pos] / a[pos])) if pos.any() else math.inf
        lo = float(np.max(c[neg] / a[neg])) if neg.any() else -math.inf
        return lo, hi

    if r == 1:
        lo, hi = interval(L[:, 0], upper)
        return float(max(0.0, special.ndtr(hi) - special.ndtr(lo))) if lo < hi else 0.0
    flat = np.abs(L[:, 1]) <= tiny  # constraints on w1 alone
    lo1, hi1 = interval(L[flat, 0], upper[flat]) if flat.any() else (-math.inf, math.inf)
    if lo1 >= hi1:
        return 0.0
    rows = ~flat

    def inner(w1: float) -> float:
        lo, hi = interval(L[rows, 1], upper[rows] - L[rows, 0] * w1)
        if lo >= hi:
            return 0.0
        return float(np.exp(-0.5 * w1 * w1) / math.sqrt(2 * math.pi)
                     * (special.ndtr(hi) - special.ndtr(lo)))

    # the polygon's vertices: where the integrand has kinks, and the ends of its support
    # (quad alone may step over a narrow polygon)
    A, c = L[rows], upper[rows]
    corners = []
    for i in range(len(A)):
        for j in range(i):
            M = np.array([A[i], A[j]])
            if abs(np.linalg.det(M)) > 1e-12:
                w = np.linalg.solve(M, [c[i], c[j]])
                if np.all(A @ w <= c + 1e-9 * (1.0 + np.abs(c))) and lo1 <= w[0] <= hi1:
                    corners.append(float(w[0]))
    if corners:  # (convex: empty just beyond its extreme vertex, empty beyond it)
        if inner(min(corners) - 1e-6) == 0.0:
            lo1 = max(lo1, min(corners))
        if inner(max(corners) + 1e-6) == 0.0:
            hi1 = min(hi1, max(corners))
    lo1, hi1 = max(lo1, -40.0), min(hi1, 40.0)
    if lo1 >= hi1:
        return 0.0
    inside = sorted(w for w in corners if lo1 < w < hi1)
    val, _ = integrate.quad(inner, lo1, hi1, points=inside[:100] or None, limit=400,
                            epsabs=max(scale * 1e-9, 1e-300), epsrel=1e-9)
    return float(min(max(val, 0.0), 1.0))


def _bivariate_tail(b1: float, b2: float, rho: float) -> float:
    """P(Z1 >= b1, Z2 >= b2) for standard normals of correlation rho."""
    return _bivariate_cdf(-b1, -b2, min(1.0, max(-1.0, float(rho))))


def _union(b: np.ndarray, R: np.ndarray) -> float:
    """P(union of {Z_i >= b_i}) for b sorted ascending, as a sum of disjoint events."""
    p_i = standard_normal.sf(b)
    total = float(p_i[0])
    for i in range(1, len(b)):
        if p_i[i] == 0:  # beyond double precision (beta > 38): adds nothing representable
            continue
        if np.any(R[i, :i] > 1.0 - 1e-12):  # the same direction as a nearer one: inside it
            continue
        idx = [i, *range(i)]
        sign = np.ones(i + 1)
        sign[0] = -1.0  # -Z_i <= -beta_i  <=>  Z_i >= beta_i
        cov = R[idx][:, idx] * np.outer(sign, sign)
        upper = np.concatenate([[-b[i]], b[:i]])
        total += _orthant(upper, cov, p_i[i])
    return float(np.clip(total, p_i.max(), min(1.0, p_i.sum())))


def _log_union(b: np.ndarray, R: np.ndarray, total: float) -> float:
    """``log`` of the union probability ``total``; where it underflows, of the sum of the
    probabilities of the components that are not repeats of a nearer one (``rho > 1 - 1e-9``)."""
    if total > 0:
        return math.log(total)
    keep = [i for i in range(len(b)) if not any(R[i, j] > 1 - 1e-9 for j in range(i))]
    return float(special.logsumexp(standard_normal.logsf(b[keep])))


def _sorted_components(betas: Any, alphas: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                          np.ndarray]:
    """Indices sorted ascending, their unit directions, correlations and the sort order."""
    b = np.atleast_1d(np.asarray(betas, dtype=float))
    a = np.atleast_2d(np.asarray(alphas, dtype=float))
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    order = np.argsort(b)
    b, a = b[order], a[order]
    R = np.clip(a @ a.T, -1.0, 1.0)
    np.fill_diagonal(R, 1.0)
    return b, a, R, order


def series_probability(betas: Any, alphas: Any) -> float:
    """The probability of :func:`series_system` alone (no direction, no bounds): what a
    report of several approximations of one system needs.

    Parameters
    ----------
    betas : (m,) array_like
        Reliability indices.
    alphas : (m, q) array_like
        Unit design-point directions.
    """
    b, _, R, _ = _sorted_components(betas, alphas)
    return _union(b, R)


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
    b, a, R, order = _sorted_components(betas, alphas)
    m = len(b)
    p_i = standard_normal.sf(b)
    # disjoint decomposition: P(U A_i) = sum_i P(A_i, not A_j for j < i)
    total = _union(b, R)
    if m == 1:
        alpha_sys = a[0].copy()
    else:
        # d p_sys / d beta_i = -phi(beta_i) P(no other component fails | Z_i = beta_i), an
        # orthant of the conditional normal; then chain through d beta_i / d delta_k = -alpha_ik
        dp = np.zeros(m)
        for i in range(m):
            if standard_normal.pdf(b[i]) == 0:  # beyond double precision: no slope
                continue
            rest = [j for j in range(m) if j != i]
            r = R[rest, i]
            cond = R[rest][:, rest] - np.outer(r, r)
            dp[i] = -standard_normal.pdf(b[i]) * _orthant(b[rest] - r * b[i], cond,
                                                     float(standard_normal.pdf(b[i])))
        grad = -(dp[:, None] * a).sum(axis=0)  # d p_sys / d delta; failure grows along it
        norm = np.linalg.norm(grad)
        if not np.isfinite(norm):
            raise AnalysisError(f"the series system's direction is not finite (betas {b}, "
                                f"d p / d beta {dp}); report this with the design points")
        alpha_sys = grad / norm if norm > 0 else a[0].copy()
    P2 = np.zeros((m, m))
    for i in range(m):
        for j in range(i):
            # (a tail below a zero marginal, beta > 38, is zero too)
            P2[i, j] = _bivariate_tail(b[i], b[j], R[i, j]) if p_i[i] > 0 else 0.0
    lower = p_i[0] + sum(max(0.0, p_i[i] - P2[i, :i].sum()) for i in range(1, m))
    upper = p_i.sum() - sum(P2[i, :i].max() for i in range(1, m))
    inv = np.argsort(order)
    log_total = _log_union(b, R, total)
    beta = float(b[0]) if m == 1 else float(-special.ndtri_exp(log_total))
    return SeriesSystem(probability=total, log_probability=log_total, beta=beta,
                        lower_bound=float(lower), upper_bound=float(min(upper, 1.0)),
                        correlation=R[np.ix_(inv, inv)], alpha=alpha_sys)
