"""Validation of a back-end's options against its ``__init__`` signature and declared bounds.

A back-end takes its options as keyword-only ``__init__`` arguments with type hints
(``max_iterations: int = 100``, ``max_time_s: float | None = None``) and may declare numeric
bounds in ``option_bounds``.  :class:`~robustrel.reliability.backend.Backend` checks every option
when the back-end is constructed, so that ``max_iterations='many'`` or ``window=-1`` fails at
once with a message naming the option, not deep inside NumPy.  Hints this module does not know
(callables, sequences, arrays) are left to the back-end.
"""

from __future__ import annotations

import inspect
import math
import numbers
import types
import typing
from collections.abc import Mapping
from typing import Any

import numpy as np

from robustrel.errors import ModelError, OptionError

__all__ = ["COUNT", "POSITIVE", "PROBABILITY", "validate_options"]

#: Closed range of a count option (samples, batch sizes, iterations).
COUNT = (1, math.inf)
#: Closed range of an option that must be > 0 (tolerances, targets, time budgets).
POSITIVE = (1e-300, math.inf)
#: Closed range of a probability or confidence level, which must lie in (0, 1).
PROBABILITY = (1e-12, 1.0 - 1e-12)

_SIMPLE = (bool, int, float, str)


def _allowed(hint: Any) -> tuple[set[type], bool] | None:
    """The simple types a hint allows and whether None is allowed; None for other hints."""
    if hint in _SIMPLE:
        return {hint}, False
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        simple = {a for a in args if a in _SIMPLE}
        if len(simple) + (type(None) in args) == len(args):
            return simple, type(None) in args
    return None


def _matches(value: Any, kinds: set[type]) -> bool:
    if isinstance(value, bool | np.bool_):
        return bool in kinds
    if isinstance(value, numbers.Integral):
        return bool(kinds & {int, float})
    if isinstance(value, numbers.Real):
        return float in kinds
    return str in kinds and isinstance(value, str)


def _words(kinds: set[type], none: bool) -> str:
    names = sorted(k.__name__ for k in kinds) + (["None"] if none else [])
    return " or ".join(names)


def _options_of(cls: type) -> dict[str, Any]:
    """The named ``__init__`` arguments of a back-end class and of the classes it inherits
    from (a subclass forwarding ``**options`` to its parent keeps the parent's), with their
    type hints (None where there is none or it cannot be resolved)."""
    named = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    out: dict[str, Any] = {}
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None or klass is object:
            continue
        init = getattr(init, "__wrapped__", init)
        try:
            hints = typing.get_type_hints(init)
        except Exception:  # an unresolvable hint: nothing to check by type
            hints = {}
        for name, param in inspect.signature(init).parameters.items():
            if name != "self" and param.kind in named and name not in out:
                out[name] = hints.get(name)
    return out


def validate_options(backend: Any, bounds: Mapping[str, tuple[float, float]]) -> None:
    """Raise a :class:`ModelError` naming the first option of the wrong type or out of range.

    Parameters
    ----------
    backend : Backend
        A constructed back-end (its options are the attributes named like its ``__init__``
        arguments).
    bounds : mapping option -> (low, high)
        Closed numeric ranges of options (``(1, inf)`` for a count).
    """
    label = getattr(backend, "name", "") or type(backend).__name__
    for name, hint in _options_of(type(backend)).items():
        if not hasattr(backend, name):
            continue
        value = getattr(backend, name)
        allowed = _allowed(hint)
        if allowed is not None:
            kinds, none = allowed
            if (value is None and not none) or (value is not None and not _matches(value, kinds)):
                raise ModelError(f"back-end {label!r}: option {name}={value!r} must be "
                                 f"{_words(kinds, none)}")
        if name in bounds and value is not None and not isinstance(value, bool):
            low, high = bounds[name]
            if not (isinstance(value, int | float) and not math.isnan(value)
                    and low <= value <= high):
                raise ModelError(f"back-end {label!r}: option {name}={value!r} must lie in "
                                 f"[{low:g}, {high:g}]")


def check_option_names(cls: type, given: Mapping[str, Any]) -> None:
    """Raise an :class:`~robustrel.errors.OptionError` (a ``TypeError`` and a ``ModelError``)
    naming an option the back-end ``cls`` does not have, with the options it has (its
    ``__init__`` would refuse it with a bare ``TypeError``).

    Parameters
    ----------
    cls : type
        The back-end class.
    given : mapping option -> value
        The keyword arguments of the construction.
    """
    params = inspect.signature(cls.__init__).parameters.values()
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return
    known = [p.name for p in params if p.name != "self" and p.kind in (
        inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)]
    unknown = [k for k in given if k not in known]
    if unknown:
        label = getattr(cls, "name", "") or cls.__name__
        raise OptionError(f"back-end {label!r} has no option {unknown[0]!r}; its options are "
                         f"{', '.join(known) or 'none'}")
