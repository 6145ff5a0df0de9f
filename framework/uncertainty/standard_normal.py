"""The standard normal distribution's functions, straight from :mod:`scipy.special`.

``scipy.stats.norm`` computes these same special functions, but its distribution machinery
(argument checks, broadcasting, masking) costs some 30 microseconds per scalar call, against
about 0.1 for the function itself; FORM, SORM and the series system call them a few hundred
times per analysis.  The values are those of ``scipy.stats.norm`` (the tests compare them), so
nothing is written here but the names.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import special

__all__ = ["cdf", "logpdf", "logsf", "pdf", "ppf", "sf"]

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)
_SQRT_2PI = math.sqrt(2.0 * math.pi)


def cdf(x: Any) -> Any:
    """``Phi(x)``."""
    return special.ndtr(x)


def sf(x: Any) -> Any:
    """``1 - Phi(x)``, accurate in the upper tail."""
    return special.ndtr(np.negative(x))


def pdf(x: Any) -> Any:
    """``phi(x)``."""
    x = np.asarray(x, dtype=float)
    return np.exp(-x**2 / 2.0) / _SQRT_2PI


def logpdf(x: Any) -> Any:
    """``log phi(x)``."""
    x = np.asarray(x, dtype=float)
    return -0.5 * x * x - _LOG_SQRT_2PI


def logsf(x: Any) -> Any:
    """``log(1 - Phi(x))``, finite far into the upper tail."""
    return special.log_ndtr(np.negative(x))


def ppf(p: Any) -> Any:
    """``Phi^{-1}(p)`` (``-inf`` at 0, ``+inf`` at 1)."""
    return special.ndtri(p)
