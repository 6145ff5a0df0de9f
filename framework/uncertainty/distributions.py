"""Marginal distributions of random parameters, and their transforms to and from a standard
normal variable.

The factories (:func:`normal`, :func:`lognormal`, :func:`uniform`, :func:`truncated_normal`,
:func:`deterministic`, :func:`marginal`) return frozen ``scipy.stats`` distributions (or a fixed
value), each carrying the ``unit`` it is given as its attribute ``unit`` (a problem file's
parameter ``unit``: a :class:`~robustrel.Parameter` takes it from there, for reports); the
transforms evaluate tails through survival functions, so that ``u = 10`` maps to a finite ``x``.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from robustrel.errors import ModelError
from robustrel.uncertainty.names import check_name, printable_problem

__all__ = ["deterministic", "lognormal", "marginal", "normal", "truncated_normal", "uniform"]


def _real(name: str, what: str, value: Any, *, finite: bool = False) -> float:
    """``value`` as a float if it is a real number (a NumPy scalar or 0-d array included); a
    :class:`ModelError` naming the parameter ``name``, the argument ``what`` and the value
    otherwise (text, complex, None, a bool; with ``finite``, NaN and infinities too)."""
    where = "" if name == "deterministic" else f" of {name!r}"
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)
    if not ok and isinstance(value, np.ndarray) and value.ndim == 0:
        ok = value.dtype.kind in "iuf"
    if not ok:
        raise ModelError(f"{what}{where} is {value!r} ({type(value).__name__}); it must be "
                         "a real number (write 1.0, not '1' or 1j)")
    out = float(value)
    if finite and not math.isfinite(out):
        raise ModelError(f"{what}{where} is {value!r}; it must be a finite number")
    return out


def _unit(name: str, unit: Any) -> str:
    """``unit`` if it is a string that prints; a :class:`ModelError` naming the parameter
    otherwise (or naming what is wrong with the label ``name`` itself)."""
    check_name(name, "the distribution's name", identifier=False)
    if not isinstance(unit, str):
        raise ModelError(f"unit of {name!r} must be a string (e.g. 'kN' or 'lbf/in'), got "
                         f"{unit!r} ({type(unit).__name__})")
    problem = printable_problem(unit, f"the unit of {name!r}")
    if problem:
        raise ModelError(problem)
    return unit


def _with_unit(dist: Any, unit: str, name: str) -> Any:
    """``dist`` with its attribute ``unit`` set."""
    dist.unit = _unit(name, unit)
    return dist


def _check_spread(name: str, std: float) -> None:
    std = _real(name, "standard deviation", std)
    if not np.isfinite(std) or std < 0:
        raise ModelError(
            f"standard deviation of {name!r} is {std!r}; it must be a finite number >= 0 "
            "(use 0 or deterministic(value) for a fixed parameter)"
        )


def normal(mean: float, std: float, *, name: str = "normal", unit: str = "") -> Any:
    """Gaussian marginal (frozen ``scipy.stats.norm``); a deterministic value if ``std == 0``.

    Parameters
    ----------
    mean : float
        The mean.
    std : float
        The standard deviation (>= 0; 0 gives a deterministic value).
    name : str
        Label of the parameter, for error messages.
    unit : str
        The parameter's unit, for reports (a problem file's ``unit``).
    """
    mean = _real(name, "mean", mean)  # a NaN or infinite mean: the Parameter names it
    _check_spread(name, std)
    if std == 0:
        return deterministic(mean, name=name, unit=unit)
    return _with_unit(stats.norm(loc=mean, scale=std), unit, name)


def lognormal(mean: float, std: float, *, name: str = "lognormal", unit: str = "") -> Any:
    """Lognormal marginal given by its mean and standard deviation (not those of the log).

    Parameters
    ----------
    mean : float
        The mean of the variable (> 0), not of its logarithm.
    std : float
        Its standard deviation (>= 0).
    name : str
        Label of the parameter, for error messages.
    unit : str
        The parameter's unit, for reports (a problem file's ``unit``).
    """
    mean = _real(name, "mean", mean)
    _check_spread(name, std)
    if not mean > 0:
        raise ModelError(f"mean of lognormal {name!r} is {mean!r}; it must be > 0")
    if std == 0:
        return deterministic(mean, name=name, unit=unit)
    s2 = np.log1p((std / mean) ** 2)
    return _with_unit(stats.lognorm(s=np.sqrt(s2), scale=mean / np.sqrt(1.0 + (std / mean) ** 2)),
                      unit, name)


def uniform(low: float, high: float, *, name: str = "uniform", unit: str = "") -> Any:
    """Uniform marginal on ``[low, high]``.

    Parameters
    ----------
    low, high : float
        The bounds (finite, low <= high).
    name : str
        Label of the parameter, for error messages.
    unit : str
        The parameter's unit, for reports (a problem file's ``unit``).
    """
    lo, hi = _real(name, "low", low), _real(name, "high", high)
    if not (np.isfinite(lo) and np.isfinite(hi)) or hi < lo:
        raise ModelError(f"uniform {name!r} needs finite low <= high, got [{low!r}, {high!r}]")
    if hi == lo:
        return deterministic(lo, name=name, unit=unit)
    return _with_unit(stats.uniform(loc=lo, scale=hi - lo), unit, name)


def truncated_normal(
    mean: float, std: float, low: float = -np.inf, high: float = np.inf, *,
    name: str = "truncnorm", unit: str = "",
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
    unit : str
        The parameter's unit, for reports (a problem file's ``unit``).
    """
    mean = _real(name, "mean", mean, finite=True)
    lo, hi = _real(name, "low", low), _real(name, "high", high)
    _check_spread(name, std)
    if std == 0:
        return deterministic(mean, name=name, unit=unit)
    if not lo < hi:
        raise ModelError(f"truncated normal {name!r} needs low < high, got [{low!r}, {high!r}]")
    return _with_unit(stats.truncnorm((lo - mean) / std, (hi - mean) / std, loc=mean, scale=std),
                      unit, name)


@dataclass(frozen=True)
class _Deterministic:
    value: float
    unit: str = ""

    def mean(self) -> float:
        return self.value

    def std(self) -> float:
        return 0.0


def deterministic(value: float, *, name: str = "deterministic", unit: str = "") -> _Deterministic:
    """A parameter fixed at ``value`` (it has no standard normal coordinate).

    Parameters
    ----------
    value : float
        The value (finite).
    name : str
        Label of the parameter, for error messages.
    unit : str
        The parameter's unit, for reports (a problem file's ``unit``).
    """
    value = _real(name, "the deterministic value", value)
    if not np.isfinite(value):
        where = "" if name == "deterministic" else f" of {name!r}"
        raise ModelError(f"deterministic value{where} must be finite, got {value!r}")
    return _Deterministic(float(value), _unit(name, unit))


_FACTORIES = {
    "normal": normal,
    "gaussian": normal,
    "lognormal": lognormal,
    "uniform": uniform,
    "truncated_normal": truncated_normal,
    "truncnorm": truncated_normal,
    "deterministic": deterministic,
}


def marginal(kind: str, *args: float, name: str | None = None, unit: str = "") -> Any:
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
    unit : str
        The parameter's unit, for reports (a problem file's ``unit``).
    """
    known = ", ".join(sorted(_FACTORIES))
    if not isinstance(kind, str):
        raise ModelError(f"the kind of distribution must be a name such as 'normal', got "
                         f"{kind!r} ({type(kind).__name__}); use one of {known} or the name of "
                         "a scipy.stats continuous distribution")
    label = name or kind
    key = kind.lower()
    factory = _FACTORIES.get(key)
    dist = getattr(stats, key, None) if factory is None else None
    if factory is None and not isinstance(dist, stats.rv_continuous):
        raise ModelError(
            f"unknown distribution {kind!r} for parameter {label!r}; use one of {known} "
            "or the name of a scipy.stats continuous distribution"
        )
    if factory is None:  # scipy's shapes, loc and scale: finite real numbers
        args = tuple(_real(label, f"argument {i + 1} of {kind}", a, finite=True)
                     for i, a in enumerate(args))
    _unit(label, unit)
    try:
        return (factory(*args, name=label, unit=unit) if factory is not None
                else _with_unit(dist(*args), unit, label))
    except TypeError as exc:  # a wrong number of arguments
        raise ModelError(f"marginal({kind!r}, ...) of parameter {label!r} got the arguments "
                         f"{args!r}: {exc}") from None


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


