"""The options of the FORM and SORM back-ends, each stated once.

An option's name, type and default are a field of the record its algorithm reads
(:class:`~robustrel.plugins.form_sorm.ihlrf.SearchOptions` for each search,
:class:`~robustrel.plugins.form_sorm.search_context.StrategyOptions` for the strategies around
them); a field the back-end sets itself is marked :data:`NOT_AN_OPTION`.  :func:`takes_options`
gives a back-end's ``__init__(self, **options)`` the keyword-only signature and type hints of
those fields, so that :mod:`robustrel.reliability.options` validates every option by its type
and ``option_bounds``, ``get_options`` and the results' ``options`` record list them all, an
unknown one is a ``TypeError``, and SORM takes FORM's options by extending FORM's list instead
of restating it.  :func:`with_parameters` gives SORM's docstring the entries of FORM's.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import typing
from collections.abc import Callable, Iterable
from types import MappingProxyType
from typing import Any, TypeVar

__all__ = ["NOT_AN_OPTION", "keyword", "option_parameters", "record", "takes_options",
           "with_parameters"]

#: Metadata of a field of an options record that the back-end sets itself (not an option).
NOT_AN_OPTION = MappingProxyType({"option": False})

_KEYWORD = inspect.Parameter.KEYWORD_ONLY
R = TypeVar("R")


def _is_option(f: dataclasses.Field) -> bool:
    return f.metadata.get("option", True)


def keyword(name: str, hint: Any, default: Any) -> inspect.Parameter:
    """A keyword-only option with its type hint and default.

    Parameters
    ----------
    name : str
        The option.
    hint : type
        Its type hint (``int``, ``str``, ``int | None``, ...).
    default : object
        Its default.
    """
    return inspect.Parameter(name, _KEYWORD, default=default, annotation=hint)


def option_parameters(options: type) -> list[inspect.Parameter]:
    """The options among the fields of the dataclass ``options``, as keyword-only parameters
    with their resolved type hints and defaults, in the order of the fields.

    Parameters
    ----------
    options : dataclass type
        A record of options (its fields marked :data:`NOT_AN_OPTION` are left out).
    """
    hints = typing.get_type_hints(options)
    return [keyword(f.name, hints[f.name], f.default)
            for f in dataclasses.fields(options) if _is_option(f)]


def record(options: type[R], source: Any, **fixed: Any) -> R:
    """The record ``options`` with its options read from the attributes of ``source`` (a
    back-end) and the fields it sets itself from ``fixed`` (their defaults where not given).

    Parameters
    ----------
    options : dataclass type
        The record.
    source : object
        Holds every option of the record as an attribute of the same name.
    **fixed
        Fields that are not options.
    """
    given = {f.name: getattr(source, f.name) for f in dataclasses.fields(options)
             if _is_option(f)}
    return options(**given, **fixed)


def takes_options(parameters: Iterable[inspect.Parameter]
                  ) -> Callable[[Callable[..., None]], Callable[..., None]]:
    """Decorate an ``__init__(self, **options)`` that takes the keyword-only ``parameters``.

    The decorated ``__init__`` has their signature and type hints (what :mod:`inspect`,
    :mod:`typing` and ``help`` see), binds a call to it (a ``TypeError`` for an unknown or a
    positional argument) and hands the wrapped one every option, the defaults filled in.

    Parameters
    ----------
    parameters : iterable of inspect.Parameter
        The options (:func:`option_parameters`, :func:`keyword`), in their order.
    """
    params = list(parameters)
    sig = inspect.Signature([inspect.Parameter("self", inspect.Parameter.POSITIONAL_OR_KEYWORD),
                             *params], return_annotation=None)

    def decorate(init: Callable[..., None]) -> Callable[..., None]:
        @functools.wraps(init)
        def run(self: Any, **options: Any) -> None:
            bound = sig.bind(self, **options)
            bound.apply_defaults()
            init(self, **{k: v for k, v in bound.arguments.items() if k != "self"})

        run.__signature__ = sig  # type: ignore[attr-defined]
        run.__annotations__ = {**{p.name: p.annotation for p in params}, "return": None}
        return run
    return decorate


def _parameters_section(lines: list[str]) -> tuple[int, int]:
    """Where the entries of a numpydoc Parameters section lie among ``lines``: from the line
    after its rule to the last non-blank line before the next section's title."""
    def rule(k: int) -> bool:
        return k < len(lines) and set(lines[k].strip()) == {"-"}

    start = next(k + 2 for k in range(len(lines)) if lines[k].strip() == "Parameters"
                 and rule(k + 1))
    end = next((k for k in range(start, len(lines)) if rule(k + 1)), len(lines))
    while end > start and not lines[end - 1].strip():
        end -= 1
    return start, end


def with_parameters(doc: str, base: str) -> str:
    """``doc`` with the entries of ``base``'s Parameters section appended to its own.

    Parameters
    ----------
    doc : str
        A numpydoc docstring with a Parameters section (of the same indentation as ``base``).
    base : str
        The docstring whose parameters extend it.
    """
    lines, base_lines = doc.splitlines(), base.splitlines()
    start, end = _parameters_section(base_lines)
    at = _parameters_section(lines)[1]
    return "\n".join([*lines[:at], *base_lines[start:end], *lines[at:]])
