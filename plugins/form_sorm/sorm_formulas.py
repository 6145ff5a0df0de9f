"""Second-order corrections: principal curvatures at a design point and the classic formulas.

Breitung (1984), Hohenbichler and Rackwitz (1988), Tvedt's three-term formula (1990) and the
exact probability content of the curvature-fitted paraboloid (Tvedt 1990, the integral his
three-term formula approximates; PROBAN's SORM), each returned with the reason when it is
undefined for the curvatures at hand (SciPy has none of them, so they are written here; the
paraboloid's one-dimensional integral is done by :func:`scipy.integrate.quad`).
"""

from __future__ import annotations

import cmath
import math

import numpy as np
from scipy import integrate

from robustrel.plugin import standard_normal

__all__ = ["FORMULAS", "sorm_log_probabilities", "sorm_probabilities"]

FORMULAS = ("breitung", "hohenbichler", "tvedt", "paraboloid")

#: The paraboloid's line ``Re s = c`` stays this share inside the pole of the most negative
#: curvature at ``-1 / kappa`` (the integrand is singular there).
POLE_MARGIN = 1e-9
#: Lowest ``c`` of the saddle's bracket (the integrand has a pole at ``s = 0`` too).
SADDLE_LOW = 1e-8
#: Newton steps and relative tolerance of the saddle (it only keeps the integrand of the
#: size of the result, so a few steps are plenty).
SADDLE_STEPS = 50
SADDLE_TOL = 1e-10
#: Subintervals and relative tolerance of the paraboloid's integral (smooth and decaying like
#: ``exp(-y^2 / 2)``: a few hundred calls reach ten digits) ...
QUAD_LIMIT = 400
QUAD_RTOL = 1e-10
#: ... and the largest error estimate, relative to the value, of an accepted one (far below
#: the spread of the asymptotic formulas).
QUAD_ACCEPT = 1e-6


def _breitung(beta: float, k: np.ndarray) -> tuple[float | None, str]:
    f = 1.0 + beta * k
    if np.any(f <= 0):
        return None, (f"Breitung undefined: 1 + beta*kappa <= 0 for kappa = "
                      f"{k[f <= 0].round(4).tolist()} (beta = {beta:.4g})")
    return float(standard_normal.logsf(beta) - 0.5 * np.sum(np.log(f))), ""


def _hohenbichler(beta: float, k: np.ndarray) -> tuple[float | None, str]:
    psi = np.exp(standard_normal.logpdf(beta) - standard_normal.logsf(beta))
    f = 1.0 + psi * k
    if np.any(f <= 0):
        return None, (f"Hohenbichler undefined: 1 + psi(beta)*kappa <= 0 for kappa = "
                      f"{k[f <= 0].round(4).tolist()} (beta = {beta:.4g})")
    return float(standard_normal.logsf(beta) - 0.5 * np.sum(np.log(f))), ""


def _tvedt(beta: float, k: np.ndarray) -> tuple[float | None, str]:
    f0, f1 = 1.0 + beta * k, 1.0 + (beta + 1.0) * k
    if np.any(f0 <= 0) or np.any(f1 <= 0):
        return None, (f"Tvedt undefined: 1 + beta*kappa <= 0 for kappa = "
                      f"{k[(f0 <= 0) | (f1 <= 0)].round(4).tolist()} (beta = {beta:.4g})")
    # the three terms divided by Phi(-beta), so that they keep their size far in the tail
    ratio = float(np.exp(standard_normal.logpdf(beta) - standard_normal.logsf(beta)))
    p0 = np.prod(f0 ** -0.5)
    a1 = p0
    a2 = (beta - ratio) * (p0 - np.prod(f1 ** -0.5))
    a3 = (beta + 1.0) * (beta - ratio) * (
        p0 - np.real(np.prod((1.0 + (beta + 1j) * k.astype(complex)) ** -0.5)))
    factor = float(a1 + a2 + a3)
    log_p = float(standard_normal.logsf(beta)) + math.log(factor) if factor > 0 else math.inf
    if not log_p < 0:
        return None, (f"Tvedt gave {factor * float(standard_normal.sf(beta)):.3g}, outside "
                      f"(0, 1), for kappa = {k.round(4).tolist()}")
    return log_p, ""


def _paraboloid(beta: float, k: np.ndarray) -> tuple[float | None, str]:
    """``P[u_n >= beta + sum(kappa_i u_i^2) / 2]`` for independent standard normal u.

    ``Z = u_n - sum(kappa_i u_i^2) / 2`` has the moment generating function
    ``M(s) = exp(s^2 / 2) prod(1 + kappa_i s)^(-1/2)``, so by Laplace inversion along
    ``Re s = c > 0``, ``P[Z >= beta] = (1/pi) int_0^inf Re[M(s) exp(-s beta) / s] dy`` with
    ``s = c + i y``.  Taking ``c`` at the saddle point of ``M(s) exp(-s beta)`` (near ``beta``,
    kept inside ``1 + kappa_i c > 0``) makes the integrand carry the size of ``p`` itself, so
    there is no cancellation however small ``p`` is.  Refused, as the asymptotic formulas are,
    where ``1 + beta kappa_i <= 0``.
    """
    f = 1.0 + beta * k
    if np.any(f <= 0):
        # not a minimum of |u| on the surface: the paraboloid's integral exists, but the point
        # is a saddle (or a kink of the limit state), around which no second-order expansion
        # describes the failure domain
        return None, (f"paraboloid refused: 1 + beta*kappa <= 0 for kappa = "
                      f"{k[f <= 0].round(4).tolist()} (beta = {beta:.4g}), so the point is not "
                      "a minimum of the distance on the surface")
    k = k[np.abs(k) > 0]
    neg = k[k < 0]
    c_max = float(np.min(-1.0 / neg)) if neg.size else np.inf
    kl = k.tolist()

    def log_h(c: float) -> float:
        return 0.5 * c * c - c * beta - 0.5 * sum(math.log1p(ki * c) for ki in kl) - math.log(c)

    # the saddle of log M(s) - s beta - log s on the real axis (convex, +inf at both ends of
    # (0, c_max)): its derivative c - beta - sum(kappa / (1 + kappa c)) / 2 - 1 / c vanishes
    # below max(beta, 0) + sum(kappa_+) / 2 + 2
    hi = min(c_max * (1 - POLE_MARGIN), max(beta, 0.0) + 0.5 * float(np.sum(k[k > 0])) + 2.0)
    lo = min(SADDLE_LOW, 0.5 * hi)
    c = _saddle(beta, kl, lo, hi)
    scale = log_h(c)

    def integrand(y: float) -> float:  # scalar complex arithmetic: NumPy's per-call cost
        z = complex(c, y)  # would dominate at a few hundred calls of a few curvatures
        logs = sum(cmath.log(1.0 + ki * z) for ki in kl)
        logv = 0.5 * z * z - z * beta - 0.5 * logs - cmath.log(z)
        return cmath.exp(logv - scale).real

    val, err = integrate.quad(integrand, 0.0, np.inf, limit=QUAD_LIMIT, epsabs=0.0,
                              epsrel=QUAD_RTOL)
    log_p = math.log(val) + scale - math.log(math.pi) if val > 0 else math.nan
    if not (np.isfinite(log_p) and log_p < 0) or abs(err) > QUAD_ACCEPT * max(abs(val), 1e-300):
        return None, (f"paraboloid integral did not converge (value {math.exp(log_p):.3g}, "
                      f"error estimate {err:.2g}) for kappa = {k.round(4).tolist()} "
                      f"(beta = {beta:.4g})")
    return log_p, ""


def _saddle(beta: float, kl: list[float], lo: float, hi: float) -> float:
    """The minimum in ``(lo, hi)`` of the convex ``log h(c)`` of :func:`_paraboloid`: Newton
    steps on its derivative ``c - beta - sum(kappa / (1 + kappa c)) / 2 - 1 / c``, bisection
    when one leaves the bracket.  The integral does not depend on ``c`` (any line
    ``Re s = c`` in the strip gives it); the saddle only keeps the integrand of the size of
    the result, so a few steps are plenty."""
    c = min(max(beta, 0.5 * (lo + hi)) if beta <= lo else beta, hi)
    c = c if lo < c < hi else 0.5 * (lo + hi)
    for _ in range(SADDLE_STEPS):
        f = c - beta - 0.5 * sum(ki / (1.0 + ki * c) for ki in kl) - 1.0 / c
        if f > 0:
            hi = c
        else:
            lo = c
        df = 1.0 + 0.5 * sum((ki / (1.0 + ki * c)) ** 2 for ki in kl) + 1.0 / (c * c)
        new = c - f / df
        new = new if lo < new < hi else 0.5 * (lo + hi)
        if abs(new - c) <= SADDLE_TOL * max(c, 1.0):
            return new
        c = new
    return c


_IMPL = {"breitung": _breitung, "hohenbichler": _hohenbichler, "tvedt": _tvedt,
         "paraboloid": _paraboloid}


def sorm_log_probabilities(beta: float, kappa: np.ndarray
                           ) -> tuple[dict[str, float | None], dict[str, str]]:
    """Logarithm of the failure probability by each formula (finite far below the float
    range), and the reason for each refused one.

    For ``beta < 0`` (the mean point fails) the formulas are applied to the safe domain, whose
    index is ``-beta`` and whose curvatures change sign, and ``p = 1 - p_safe``.

    Parameters
    ----------
    beta : float
        Index of the design point.
    kappa : (q-1,) array
        Principal curvatures there.
    """
    k = np.asarray(kappa, dtype=float)
    flip = beta < 0
    b, kk = (-beta, -k) if flip else (beta, k)
    values: dict[str, float | None] = {}
    reasons: dict[str, str] = {}
    for name in FORMULAS:
        log_p, why = _IMPL[name](b, kk)
        if log_p is not None and flip:
            log_p = math.log1p(-math.exp(log_p)) if log_p < 0 else -math.inf
        values[name] = log_p
        if why:
            reasons[name] = why
    return values, reasons


def sorm_probabilities(beta: float, kappa: np.ndarray) -> tuple[dict[str, float | None],
                                                                 dict[str, str]]:
    """Failure probability by each formula, and the reason for each refused one (see
    :func:`sorm_log_probabilities`).

    Parameters
    ----------
    beta : float
        Index of the design point.
    kappa : (q-1,) array
        Principal curvatures there.
    """
    logs, reasons = sorm_log_probabilities(beta, kappa)
    return {f: None if v is None else math.exp(v) for f, v in logs.items()}, reasons
