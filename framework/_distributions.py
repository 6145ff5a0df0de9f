"""Marginal distributions of random parameters, and their transforms to and from a standard
normal variable.

The factories (:func:`normal`, :func:`lognormal`, :func:`uniform`, :func:`truncated_normal`,
:func:`deterministic`, :func:`marginal`) return frozen ``scipy.stats`` distributions (or a fixed
value); the transforms evaluate tails through survival functions, so that ``u = 10`` maps to a
finite ``x``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from .errors import ModelError

__all__ = ["deterministic", "lognormal", "marginal", "normal", "truncated_normal", "uniform"]


def _check_spread(name: str, std: float) -> None:
    if not np.isfinite(std) or std < 0:
        raise ModelError(
            f"standard deviation of {name!r} is {std!r}; it must be a finite number >= 0 "
            "(use 0 or deterministic(value) for a fixed parameter)"
        )


def normal(mean: float, std: float, *, name: str = "normal") -> Any:
    """Gaussian marginal (frozen ``scipy.stats.norm``); a deterministic value if ``std == 0``.

    Parameters
    ----------
    mean : float
        The mean.
    std : float
        The standard deviation (>= 0; 0 gives a deterministic value).
    name : str
        Label of the parameter, for error messages.
    """
    _check_spread(name, std)
    if std == 0:
        return deterministic(mean)
    return stats.norm(loc=mean, scale=std)


def lognormal(mean: float, std: float, *, name: str = "lognormal") -> Any:
    """Lognormal marginal given by its mean and standard deviation (not those of the log).

    Parameters
    ----------
    mean : float
        The mean of the variable (> 0), not of its logarithm.
    std : float
        Its standard deviation (>= 0).
    name : str
        Label of the parameter, for error messages.
    """
    _check_spread(name, std)
    if mean <= 0:
        raise ModelError(f"mean of lognormal {name!r} is {mean!r}; it must be > 0")
    if std == 0:
        return deterministic(mean)
    s2 = np.log1p((std / mean) ** 2)
    return stats.lognorm(s=np.sqrt(s2), scale=mean / np.sqrt(1.0 + (std / mean) ** 2))


def uniform(low: float, high: float, *, name: str = "uniform") -> Any:
    """Uniform marginal on ``[low, high]``.

    Parameters
    ----------
    low, high : float
        The bounds (finite, low <= high).
    name : str
        Label of the parameter, for error messages.
    """
    if not (np.isfinite(low) and np.isfinite(high)) or high < low:
        raise ModelError(f"uniform {name!r} needs finite low <= high, got [{low!r}, {high!r}]")
    if high == low:
        return deterministic(low)
    return stats.uniform(loc=low, scale=high - low)


def truncated_normal(
    mean: float, std: float, low: float = -np.inf, high: float = np.inf, *, name: str = "truncnorm"
) -> Any:
    """Normal distribution of parameters ``mean, std`` truncated to ``[low, high]``.

    Parameters
    ----------
    mean, std : float
        Parameters of the normal distribution before truncation.
    low, high : float
        The truncation bounds.
    name : str
        Label of the parameter, for error messages.
    """
    _check_spread(name, std)
    if std == 0:
        return deterministic(mean)
    if not low < high:
        raise ModelError(f"truncated normal {name!r} needs low < high, got [{low!r}, {high!r}]")
    return stats.truncnorm((low - mean) / std, (high - mean) / std, loc=mean, scale=std)


@dataclass(frozen=True)
class _Deterministic:
    value: float

    def mean(self) -> float:
        return self.value

    def std(self) -> float:
        return 0.0


def deterministic(value: float) -> _Deterministic:
    """A parameter fixed at ``value`` (it has no standard normal coordinate).

    Parameters
    ----------
    value : float
        The value (finite).
    """
    if not np.isfinite(value):
        raise ModelError(f"deterministic value must be finite, got {value!r}")
    return _Deterministic(float(value))


_FACTORIES = {
    "normal": normal,
    "gaussian": normal,
    "lognormal": lognormal,
    "uniform": uniform,
    "truncated_normal": truncated_normal,
    "truncnorm": truncated_normal,
    "deterministic": deterministic,
}


def marginal(kind: str, *args: float, name: str | None = None) -> Any:
    """Build a marginal by name: ``marginal("lognormal", 1.0, 0.1)``.

    Any other name is looked up in ``scipy.stats`` and called with ``args`` as its shape, loc and
    scale parameters (``marginal("gumbel_r", 10, 2)``).

    Parameters
    ----------
    kind : str
        A factory name (normal, lognormal, uniform, truncated_normal, deterministic) or the
        name of a scipy.stats continuous distribution.
    *args : float
        Its parameters.
    name : str, optional
        Label of the parameter, for error messages.
    """
    label = name or kind
    key = kind.lower()
    if key in _FACTORIES:
        if key == "deterministic":
            return deterministic(*args)
        return _FACTORIES[key](*args, name=label)
    dist = getattr(stats, key, None)
    if not isinstance(dist, stats.rv_continuous):
        known = ", ".join(sorted(_FACTORIES))
        raise ModelError(
            f"unknown distribution {kind!r} for parameter {label!r}; use one of {known} "
            "or the name of a scipy.stats continuous distribution"
        )
    return dist(*args)


def _truncnorm_parts(dist: Any) -> tuple[float, float, float, float]:
    """(a, b, loc, scale) of a frozen scipy truncnorm."""
    args = list(dist.args) + [None] * 4
    kw = dist.kwds
    a = kw.get("a", args[0])
    b = kw.get("b", args[1])
    loc = kw.get("loc", args[2] if args[2] is not None else 0.0)
    scale = kw.get("scale", args[3] if args[3] is not None else 1.0)
    return float(a), float(b), float(loc), float(scale)


def _norm_parts(dist: Any) -> tuple[float, float]:
    """(loc, scale) of a frozen scipy norm, read from its arguments (``dist.mean()`` and
    ``dist.std()`` cost tens of microseconds a call, on the hot path of every search)."""
    args = list(dist.args) + [None] * 2
    kw = dist.kwds
    loc = kw.get("loc", args[0] if args[0] is not None else 0.0)
    scale = kw.get("scale", args[1] if args[1] is not None else 1.0)
    return float(loc), float(scale)


def _z_to_x(dist: Any, z: np.ndarray) -> np.ndarray:
    """Marginal inverse transform with tail accuracy on both sides."""
    name = getattr(dist.dist, "name", "")
    if name == "norm":
        loc, scale = _norm_parts(dist)
        return loc + scale * z
    if name == "truncnorm":  # scipy's truncnorm.isf saturates: mirror the upper tail onto ppf
        a, b, loc, scale = _truncnorm_parts(dist)
        upper = z > 0
        s = np.empty_like(z)
        s[upper] = -stats.truncnorm.ppf(stats.norm.sf(z[upper]), -b, -a)
        s[~upper] = stats.truncnorm.ppf(stats.norm.cdf(z[~upper]), a, b)
        return loc + scale * s
    upper = z > 0
    out = np.empty_like(z)
    out[upper] = dist.isf(stats.norm.sf(z[upper]))
    out[~upper] = dist.ppf(stats.norm.cdf(z[~upper]))
    return out


def _x_to_z(dist: Any, x: np.ndarray) -> np.ndarray:
    name = getattr(dist.dist, "name", "")
    if name == "norm":
        loc, scale = _norm_parts(dist)
        return (x - loc) / scale
    if name == "truncnorm":
        a, b, loc, scale = _truncnorm_parts(dist)
        s = (x - loc) / scale
        upper = x > dist.median()
        out = np.empty_like(x)
        out[upper] = stats.norm.isf(stats.truncnorm.cdf(-s[upper], -b, -a))
        out[~upper] = stats.norm.ppf(stats.truncnorm.cdf(s[~upper], a, b))
        return out
    upper = x > dist.median()
    out = np.empty_like(x)
    out[upper] = stats.norm.isf(dist.sf(x[upper]))
    out[~upper] = stats.norm.ppf(dist.cdf(x[~upper]))
    return out


