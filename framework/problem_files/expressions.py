"""Arithmetic expressions of parameter names, for matrix entries written in a problem file.

``parse_expression("k1 + 0.5 * k2", names)`` reads the text with :func:`ast.parse` and keeps it
only if every node is on a short whitelist: numbers, the allowed parameter names, ``+ - * / **``,
unary signs, parentheses and a few functions of one argument (``sqrt``, ``exp``, ``log``,
``sin``, ``cos``, ``tan``, ``abs``).  Anything else (another call, an attribute, a subscript, a
name beginning with an underscore, a string) is refused with a :class:`ModelError` that names
it and its column; so is a name written with characters Python would read as others (``𝑘``,
MATHEMATICAL ITALIC SMALL K, is ``k`` to the parser).  The tree is then evaluated by walking it
with NumPy on a batch; nothing is ever passed to ``eval`` or ``exec``.
"""

from __future__ import annotations

import ast
import io
import operator
import tokenize
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np

from robustrel.errors import ModelError
from robustrel.uncertainty.names import name_problem

__all__ = ["Expression", "parse_expression"]

_BINARY: dict[type, Callable[[Any, Any], Any]] = {
    ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
    ast.Div: operator.truediv, ast.Pow: operator.pow}
_UNARY: dict[type, Callable[[Any], Any]] = {ast.UAdd: operator.pos, ast.USub: operator.neg}
#: The functions an expression may call, each of one argument.
FUNCTIONS: dict[str, Callable[[Any], Any]] = {
    "sqrt": np.sqrt, "exp": np.exp, "log": np.log, "sin": np.sin, "cos": np.cos,
    "tan": np.tan, "abs": np.abs}


class Expression:
    """A checked arithmetic expression, evaluated on a batch of parameter values.

    Parameters
    ----------
    text : str
        The expression as written.
    tree : ast.Expression
        Its checked syntax tree.
    parameters : tuple of str
        The parameter names it reads, in order of appearance.
    """

    def __init__(self, text: str, tree: ast.Expression, parameters: tuple[str, ...]) -> None:
        self.text, self._tree, self.parameters = text, tree, parameters

    def __repr__(self) -> str:
        return f"Expression({self.text!r})"

    def __call__(self, p: Mapping[str, Any]) -> np.ndarray:
        """The value at every point of a batch ((N,) array, or a 0-d one without parameters).

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        """
        return np.asarray(self._value(self._tree.body, p), dtype=float)

    def _value(self, node: ast.AST, p: Mapping[str, Any]) -> Any:
        if isinstance(node, ast.Constant):
            return np.float64(node.value)  # (NumPy arithmetic: an overflow is inf, not an error)
        if isinstance(node, ast.Name):
            return np.asarray(p[node.id], dtype=float)
        if isinstance(node, ast.BinOp):
            return _BINARY[type(node.op)](self._value(node.left, p), self._value(node.right, p))
        if isinstance(node, ast.UnaryOp):
            return _UNARY[type(node.op)](self._value(node.operand, p))
        assert isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
        return FUNCTIONS[node.func.id](self._value(node.args[0], p))


def _refuse(text: str, node: ast.AST, what: str) -> ModelError:
    col = getattr(node, "col_offset", None)
    where = f" at column {col + 1}" if col is not None else ""
    return ModelError(f"expression {text!r}: {what}{where} is not allowed; write numbers, "
                      "parameter names, + - * / **, parentheses and "
                      f"{', '.join(FUNCTIONS)} of one argument")


def _check(text: str, node: ast.AST, names: frozenset[str], seen: list[str]) -> None:
    """Raise unless ``node`` and everything below it are on the whitelist."""
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, int | float):
            raise _refuse(text, node, f"the constant {node.value!r}")
    elif isinstance(node, ast.Name):
        if node.id.startswith("_") or node.id not in names:
            known = f"; the parameters are {sorted(names)}" if not node.id.startswith("_") else ""
            raise ModelError(f"expression {text!r}: unknown name {node.id!r} at column "
                             f"{node.col_offset + 1}{known}")
        seen.append(node.id)
    elif isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        _check(text, node.left, names, seen)
        _check(text, node.right, names, seen)
    elif isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
        _check(text, node.operand, names, seen)
    elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
          and node.func.id in FUNCTIONS and len(node.args) == 1 and not node.keywords):
        _check(text, node.args[0], names, seen)
    elif isinstance(node, ast.Call):
        raise _refuse(text, node, f"the call {ast.unparse(node.func)}(...)")
    else:
        raise _refuse(text, node, f"{type(node).__name__} {ast.unparse(node)!r}")


def _check_raw_names(text: str) -> None:
    """Raise for a name written with characters Python reads as others (``𝑘`` is ``k`` to
    :func:`ast.parse`, which folds identifiers by NFKC): each name is checked as written."""
    try:
        tokens = [t for t in tokenize.generate_tokens(io.StringIO(text.strip()).readline)
                  if t.type == tokenize.NAME]
    except (tokenize.TokenError, SyntaxError):
        return  # ast.parse says what is wrong
    for tok in tokens:
        problem = name_problem(tok.string, "name")
        if problem is not None:
            raise ModelError(f"expression {text!r}: {problem} (column {tok.start[1] + 1})")


def parse_expression(text: Any, names: Iterable[str]) -> Expression:
    """Check an expression of parameter names and return it ready to evaluate.

    Parameters
    ----------
    text : str or number
        The expression (a number is a constant expression).
    names : iterable of str
        The parameter names it may read.

    Returns
    -------
    Expression

    Raises
    ------
    ModelError
        For a syntax error, a name that is not a parameter, or anything off the whitelist.
    """
    if isinstance(text, int | float) and not isinstance(text, bool):
        text = repr(float(text))
    if not isinstance(text, str) or len(text) > 10_000:
        raise ModelError(f"an expression must be a string of at most 10,000 characters or a "
                         f"number, got {text!r:.80}")
    _check_raw_names(text)
    try:
        tree = ast.parse(text.strip(), mode="eval")
        seen: list[str] = []
        _check(text, tree.body, frozenset(names), seen)
    except SyntaxError as exc:
        raise ModelError(f"expression {text!r} is not valid arithmetic: {exc.msg} at column "
                         f"{exc.offset}") from None
    except (RecursionError, MemoryError):
        raise ModelError(f"expression {text[:40]!r}... is nested too deeply") from None
    return Expression(text, tree, tuple(dict.fromkeys(seen)))
