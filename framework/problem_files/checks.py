"""Typed reading of a problem file's values, collecting every error with its key and line.

:class:`Checker` reads one value at a time (a table with its allowed and required keys, a
number in a range, a name from a list, a matrix of numbers and expressions) and, instead of
stopping at the first error, records an :class:`~robustrel.problem_files.text.Issue` naming the
key path and its line and returns None, so that the whole file is checked in one pass.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Collection, Iterable, Sequence
from typing import Any

from robustrel.errors import ModelError
from robustrel.problem_files.expressions import Expression, parse_expression
from robustrel.problem_files.matrices import affine_form
from robustrel.problem_files.text import Issue, KeyLines, Path, format_path
from robustrel.uncertainty.names import clashes, name_problem

__all__ = ["Checker", "Entry", "hint"]

#: A matrix entry: a number or a checked expression of parameter names.
Entry = float | Expression


def _kind(value: Any) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "an array", dict: "a table"}.get(type(value), type(value).__name__)


def _unreadable(word: str) -> str:
    """``"<what is wrong with it>; "`` for a name that does not read as what it is (a
    compatibility character, a control character), or ``""``."""
    problem = (name_problem(word, "the name", identifier=False) if isinstance(word, str)
               and word else None)
    return "" if problem is None else f"{problem}; "


def hint(word: str, known: Iterable[str]) -> str:
    """``"did you mean 'x'? "`` for the nearest of ``known`` to a misspelt ``word``, or ``""``.

    Parameters
    ----------
    word : str
        What the file says.
    known : iterable of str
        What it may say.
    """
    close = difflib.get_close_matches(word, list(known), n=1)
    return f"did you mean {close[0]!r}? " if close else ""


class Checker:
    """Reads values of a problem file and records what is wrong with them.

    Parameters
    ----------
    lines : KeyLines
        The lines of the file's keys.
    """

    def __init__(self, lines: KeyLines) -> None:
        self.lines = lines
        self.issues: list[Issue] = []

    def error(self, path: Path, message: str) -> None:
        """Record an error about the value at ``path``.

        Parameters
        ----------
        path : tuple of str or int
            Its key path.
        message : str
            What is wrong and how to fix it.
        """
        self.issues.append(Issue(format_path(path), message, self.lines.line_of(path)))

    def count(self) -> int:
        """Errors recorded so far."""
        return len(self.issues)

    def table(self, value: Any, path: Path, *, allowed: Collection[str],
              required: Collection[str] = (), what: str = "") -> dict[str, Any] | None:
        """``value`` as a table with only ``allowed`` keys and every ``required`` one.

        Parameters
        ----------
        value : object
            The value read.
        path : tuple of str or int
            Its key path.
        allowed, required : collections of str
            Its keys.
        what : str
            What it is, for messages.
        """
        if not isinstance(value, dict):
            self.error(path, f"must be a table{' (' + what + ')' if what else ''}, got "
                             f"{_kind(value)}")
            return None
        for key in value:
            if key not in allowed:
                where = f"the keys of {format_path(path)}" if path else "the top-level keys"
                self.error((*path, key), f"unknown key {key!r}; {_unreadable(key)}"
                                         f"{hint(key, allowed)}{where} are {', '.join(allowed)}")
        for key in required:
            if key not in value:
                self.error((*path, key), f"missing key {key!r} in {format_path(path)}")
        return value

    def number(self, value: Any, path: Path, *, low: float | None = None,
               high: float | None = None, low_open: bool = False, integer: bool = False,
               infinite: bool = False, what: str = "") -> float | None:
        """``value`` as a number (a whole one with ``integer``) within the bounds.

        Parameters
        ----------
        value : object
            The value read.
        path : tuple of str or int
            Its key path.
        low, high : float, optional
            Bounds (closed, but ``low_open`` makes the lower one open).
        low_open : bool
            Whether ``low`` itself is refused.
        integer : bool
            Whether a whole number is needed.
        infinite : bool
            Whether ``inf`` and ``-inf`` are allowed (bounds of a truncation).
        what : str
            What it is, for messages.
        """
        label = f" ({what})" if what else ""
        need = "a whole number" if integer else "a number"
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.error(path, f"must be {need}{label}, got {_kind(value)} {value!r:.60}")
            return None
        if integer and not isinstance(value, int):
            self.error(path, f"must be {need}{label}, got {value!r}; write it without a "
                             "decimal point")
            return None
        v = float(value)
        if math.isnan(v) or (math.isinf(v) and not infinite):
            self.error(path, f"must be a finite number{label}, got {value!r}")
            return None
        if low is not None and (v < low or (low_open and v == low)):
            self.error(path, f"must be {'>' if low_open else '>='} {low:g}{label}, got {value!r}")
            return None
        if high is not None and v > high:
            self.error(path, f"must be <= {high:g}{label}, got {value!r}")
            return None
        return v

    def string(self, value: Any, path: Path, *, choices: Sequence[str] | None = None,
               what: str = "") -> str | None:
        """``value`` as a string, one of ``choices`` when given.

        Parameters
        ----------
        value : object
            The value read.
        path : tuple of str or int
            Its key path.
        choices : sequence of str, optional
            The allowed values.
        what : str
            What it is, for messages.
        """
        if not isinstance(value, str):
            label = f" ({what})" if what else ""
            self.error(path, f"must be a string{label}, got {_kind(value)} {value!r:.60}")
            return None
        if choices is not None and value not in choices:
            self.error(path, f"unknown {what or 'value'} {value!r}; {hint(value, choices)}"
                             f"use one of {', '.join(choices)}")
            return None
        return value

    def name(self, value: Any, path: Path, known: Collection[str], *, what: str) -> str | None:
        """``value`` as one of the names ``known`` (parameters, responses, controllers).

        Parameters
        ----------
        value : object
            The value read.
        path : tuple of str or int
            Its key path.
        known : collection of str
            The names it may be.
        what : str
            What they are, for messages (``"parameter"``).
        """
        if not isinstance(value, str):
            self.error(path, f"must be the name of a {what} (a string), got {_kind(value)}")
            return None
        if value not in known:
            shown = ", ".join(sorted(known)) or "none"
            self.error(path, f"unknown {what} {value!r}; {_unreadable(value)}"
                             f"{hint(value, known)}the {what}s are {shown}")
            return None
        return value

    def label(self, value: str, path: Path, *, what: str, identifier: bool = False) -> bool:
        """Whether ``value``, a name the file gives (a key), reads as what it is (see
        :func:`robustrel.uncertainty.names.name_problem`); an error at ``path`` when not.

        Parameters
        ----------
        value : str
            The name.
        path : tuple of str or int
            Its key path.
        what : str
            What it names, for messages (``"controller name"``).
        identifier : bool
            Whether it must be a Python identifier.
        """
        problem = name_problem(value, what, identifier=identifier)
        if problem is not None:
            self.error(path, problem)
        return problem is None

    def distinct(self, names: Iterable[str], path: Path, *, what: str) -> bool:
        """Whether no two of ``names`` (the keys of the table at ``path``) fold to one; an error
        at the later of each pair that does.

        Parameters
        ----------
        names : iterable of str
            The names, in the file's order.
        path : tuple of str or int
            The table's key path.
        what : str
            What they name, for messages.
        """
        found = clashes(names, what)
        for _, later, message in found:
            self.error((*path, later), message)
        return not found

    def names(self, value: Any, path: Path, known: Collection[str], *, what: str,
              one: bool = True) -> tuple[str, ...] | None:
        """A non-empty array of distinct names from ``known`` (one name alone with ``one``).

        Parameters
        ----------
        value : object
            The value read.
        path : tuple of str or int
            Its key path.
        known : collection of str
            The names they may be.
        what : str
            What they are, for messages.
        one : bool
            Whether a single string stands for an array of one.
        """
        if one and isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not value:
            self.error(path, f"must be a non-empty array of {what} names, got {_kind(value)}")
            return None
        out = [self.name(v, (*path, i), known, what=what) for i, v in enumerate(value)]
        if None in out:
            return None
        if len(set(out)) != len(out):
            self.error(path, f"repeats a {what}: {out}")
            return None
        return tuple(str(v) for v in out)

    def expression(self, value: Any, path: Path, parameters: Collection[str]) -> Entry | None:
        """A matrix entry: a number, or an expression of parameter names (checked against the
        whitelist of :func:`~robustrel.problem_files.expressions.parse_expression`, never evaluated
        here).

        Parameters
        ----------
        value : object
            The value read.
        path : tuple of str or int
            Its key path.
        parameters : collection of str
            The parameter names it may read.
        """
        if isinstance(value, int | float) and not isinstance(value, bool):
            return self.number(value, path)
        if not isinstance(value, str):
            self.error(path, f"must be a number or an expression of parameter names (a "
                             f"string), got {_kind(value)}")
            return None
        try:
            expr = parse_expression(value, parameters)
        except ModelError as exc:
            self.error(path, str(exc))
            return None
        form = affine_form(expr)
        if form is not None and not all(math.isfinite(v) for v in (form[0], *form[1].values())):
            self.error(path, f"expression {value!r} is not a finite number (its constant part or "
                             "a coefficient is NaN or infinite): write a finite one")
            return None
        return expr

    def matrix(self, value: Any, path: Path, parameters: Collection[str], *,
               rows: int | None = None, columns: int | None = None,
               what: str = "a matrix") -> list[list[Entry]] | None:
        """An array of rows of equal length, each entry a number or an expression.

        Parameters
        ----------
        value : object
            The value read.
        path : tuple of str or int
            Its key path.
        parameters : collection of str
            The parameter names the entries may read (none for a matrix of numbers).
        rows, columns : int, optional
            The shape it must have.
        what : str
            What it is, for messages.
        """
        if not isinstance(value, list) or not value or not all(isinstance(r, list)
                                                                for r in value):
            got = "an empty array" if value == [] else _kind(value)
            self.error(path, f"must be {what}: an array of rows, each an array of entries "
                             f"(e.g. [[1.0, 0.0], [0.0, 1.0]]), got {got}")
            return None
        before = self.count()
        width = len(value[0])
        want = (f"({rows if rows is not None else 'any'}, "
                f"{columns if columns is not None else 'any'})")
        if all(not r for r in value):
            shape = f", of shape {want}" if rows is not None or columns is not None else ""
            self.error(path, f"is empty ({len(value)} row{'s' if len(value) != 1 else ''} of no "
                             f"entries): give {what}, at least one row and one column{shape}")
            return None
        for i, row in enumerate(value):
            if len(row) != width or not row:
                self.error((*path, i), f"row {i} has {len(row)} entries but row 0 has "
                                        f"{width}; every row of {what} has the same length")
        if (rows is not None and len(value) != rows) or (columns is not None
                                                          and width != columns):
            self.error(path, f"has shape ({len(value)}, {width}) but must be {want} ({what})")
        out = [[v if type(v) is float and math.isfinite(v)  # (the common case, at once)
                else self.expression(v, (*path, i, j), parameters) for j, v in enumerate(row)]
               for i, row in enumerate(value)]
        if self.count() > before:
            return None
        return out  # type: ignore[return-value]

    def vector(self, value: Any, path: Path, *, length: int | None = None,
               low: float | None = None, what: str = "an array of numbers") -> list[float] | None:
        """An array of numbers (no expressions).

        Parameters
        ----------
        value : object
            The value read.
        path : tuple of str or int
            Its key path.
        length : int, optional
            The length it must have.
        low : float, optional
            A lower bound of every entry.
        what : str
            What it is, for messages.
        """
        if not isinstance(value, list) or not value:
            got = "an empty array" if value == [] else _kind(value)
            self.error(path, f"must be {what}, got {got}")
            return None
        if length is not None and len(value) != length:
            self.error(path, f"has {len(value)} entries but must have {length} ({what})")
            return None
        out = [self.number(v, (*path, i), low=low) for i, v in enumerate(value)]
        return None if None in out else out  # type: ignore[return-value]
