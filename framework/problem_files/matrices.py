"""Matrices of a problem file whose entries are numbers and expressions of parameter names.

A matrix is built as ``constant + sum_k f_k(p) M_k``: each entry (or each story value of a shear
building) contributes its pattern ``M_k`` scaled by a number, a parameter, or an expression.
Entries that are affine in the parameters (``k1 + 0.5 * k2``, ``-k2``, ``2 * (m - 1)``) are
collected into an :class:`~robustrel.Affine` matrix, the form the derivatives of the assembly
read fastest; a matrix with any other entry (``k1 * k2``, ``sqrt(k)``) becomes an
:class:`ExpressionMatrix`, which evaluates its expressions over the whole batch with NumPy.
Nothing is ever passed to ``eval``.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from robustrel.errors import ModelError
from robustrel.problem_files.expressions import FUNCTIONS, Expression
from robustrel.structures.affine import Affine

__all__ = ["EntryParts", "ExpressionMatrix", "Pattern", "affine_form", "build_matrix",
           "entry_parts", "undefined"]

#: ``(constant, {parameter: coefficient})`` of an affine expression.
AffineForm = tuple[float, dict[str, float]]


def _scale(form: AffineForm, s: float) -> AffineForm:
    return form[0] * s, {k: v * s for k, v in form[1].items()}


def _add(a: AffineForm, b: AffineForm, sign: float = 1.0) -> AffineForm:
    coefs = dict(a[1])
    for k, v in b[1].items():
        coefs[k] = coefs.get(k, 0.0) + sign * v
    return a[0] + sign * b[0], coefs


def _form(node: ast.AST) -> AffineForm | None:
    """The affine form of a checked expression's node, or None where it is not affine."""
    if isinstance(node, ast.Constant):
        return float(node.value), {}
    if isinstance(node, ast.Name):
        return 0.0, {node.id: 1.0}
    if isinstance(node, ast.UnaryOp):
        inner = _form(node.operand)
        return None if inner is None else _scale(inner, -1.0 if isinstance(node.op, ast.USub)
                                                 else 1.0)
    if isinstance(node, ast.Call):  # a function of a constant only
        inner = _form(node.args[0])
        if inner is None or inner[1]:
            return None
        with np.errstate(all="ignore"):
            return float(FUNCTIONS[node.func.id](inner[0])), {}  # type: ignore[union-attr]
    if not isinstance(node, ast.BinOp):
        return None
    left, right = _form(node.left), _form(node.right)
    if left is None or right is None:
        return None
    if isinstance(node.op, ast.Add | ast.Sub):
        return _add(left, right, 1.0 if isinstance(node.op, ast.Add) else -1.0)
    if isinstance(node.op, ast.Mult):
        if not left[1]:
            return _scale(right, left[0])
        return _scale(left, right[0]) if not right[1] else None
    if isinstance(node.op, ast.Div):
        return _scale(left, 1.0 / right[0]) if not right[1] and right[0] != 0 else None
    if isinstance(node.op, ast.Pow) and not left[1] and not right[1]:
        with np.errstate(all="ignore"):
            return float(np.float64(left[0]) ** right[0]), {}
    return None


def affine_form(expression: Expression) -> AffineForm | None:
    """``(constant, {parameter: coefficient})`` of an expression affine in its parameters,
    None for any other (``k1 * k2``, ``sqrt(k)``, ``1 / m``).

    Parameters
    ----------
    expression : Expression
        A checked expression (its text is parsed again, never evaluated).
    """
    tree = ast.parse(expression.text.strip(), mode="eval")
    return _form(tree.body)


#: Where a term of a matrix lands: a whole pattern (rows, columns), or one entry (i, j).
Pattern = np.ndarray | tuple[int, int]


def _add_at(target: np.ndarray, pattern: Pattern, scale: Any) -> None:
    """``target += scale * pattern`` (target (rows, columns), or (N, rows, columns) with scale
    (N,))."""
    if isinstance(pattern, tuple):
        target[(..., *pattern)] += scale
    elif target.ndim == 3:
        target += np.asarray(scale)[:, None, None] * pattern
    else:
        target += scale * pattern


def _where(where: str, pattern: Pattern) -> str:
    if isinstance(pattern, tuple) and where:
        return f"{where}[{pattern[0]}][{pattern[1]}]"
    return where or "a matrix entry"


def undefined(expression: Expression, values: np.ndarray, p: Mapping[str, Any],
              where: str) -> ModelError:
    """The error for an expression that is NaN or infinite at some samples of a batch, naming
    where it stands and the first such sample's parameter values.

    Parameters
    ----------
    expression : Expression
        The expression.
    values : (N,) array
        Its values over the batch.
    p : mapping name -> (N,) array
        The batch.
    where : str
        The key it stands at (``structure.stiffness[0]``).
    """
    bad = np.flatnonzero(~np.isfinite(values))
    s = int(bad[0])
    at = ", ".join(f"{n} = {float(np.broadcast_to(p[n], values.shape)[s]):.6g}"
                   for n in expression.parameters) or "every sample"
    kind = "undefined (NaN)" if np.isnan(values[s]) else "infinite"
    return ModelError(f"expression {expression.text!r} of {where} is {kind} at {at} ({bad.size} "
                      f"of {values.size} samples): restrict the parameter's domain (a "
                      "parameter's domain = [lower, upper]) or rewrite the expression")


class ExpressionMatrix:
    """``constant + sum_i p[name_i] A_i + sum_k f_k(p) M_k`` over a batch: (N, rows, columns).

    An expression that is NaN or infinite at a sample it is evaluated at raises a
    :class:`ModelError` naming it and the sample: a matrix is never built of undefined entries.

    Parameters
    ----------
    constant : (rows, columns) array
        The part no parameter scales.
    linear : mapping name -> (rows, columns) array
        The affine terms.
    nonlinear : sequence of (Expression, pattern)
        The other terms, each on a (rows, columns) pattern or at one entry (i, j).
    where : str
        The key of the matrix, for messages (``"structure.stiffness"``).
    """

    def __init__(self, constant: np.ndarray, linear: Mapping[str, np.ndarray],
                 nonlinear: Sequence[tuple[Expression, Pattern]], where: str = "") -> None:
        self.constant = np.asarray(constant, dtype=float)
        self.shape: tuple[int, int] = (int(self.constant.shape[0]), int(self.constant.shape[1]))
        self.linear = dict(linear)
        self.nonlinear = tuple(nonlinear)
        self.where = where
        names = list(self.linear)
        for expr, _ in self.nonlinear:
            names += expr.parameters
        self.parameter_names = tuple(dict.fromkeys(names))

    def __repr__(self) -> str:
        shown = ", ".join(e.text for e, _ in self.nonlinear)
        return f"ExpressionMatrix(shape={self.shape}, nonlinear=[{shown}])"

    def __call__(self, p: Mapping[str, Any]) -> np.ndarray:
        """The batched matrices (N, rows, columns).

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        """
        N = max((np.size(v) for v in p.values()), default=1)
        out = np.broadcast_to(self.constant, (N, *self.shape)).copy()
        for name, M in self.linear.items():
            out += np.broadcast_to(np.asarray(p[name], dtype=float), (N,))[:, None, None] * M
        with np.errstate(all="ignore"):
            for expr, M in self.nonlinear:
                values = np.broadcast_to(expr(p), (N,))
                if not np.isfinite(values).all():
                    raise undefined(expr, values, p, _where(self.where, M))
                _add_at(out, M, values)
        return out


class EntryParts:
    """The entries of a matrix as written, each standing at its position (i, j): iterated as
    ``(entry, (i, j))`` terms, its numbers read at once (:meth:`numbers`).

    Parameters
    ----------
    entries : rows of numbers and expressions
        The matrix as written (rows of one length).
    """

    def __init__(self, entries: Sequence[Sequence[float | Expression]]) -> None:
        self.entries = entries
        self.shape = (len(entries), len(entries[0]) if entries else 0)

    def __iter__(self) -> Iterator[tuple[float | Expression, Pattern]]:
        for i, row in enumerate(self.entries):
            for j, v in enumerate(row):
                yield v, (i, j)

    def __len__(self) -> int:
        return self.shape[0] * self.shape[1]

    def numbers(self) -> np.ndarray:
        """The matrix of the entries that are numbers (0 where an entry is an expression)."""
        return np.array([[0.0 if isinstance(v, Expression) else v for v in row]
                         for row in self.entries], dtype=float).reshape(self.shape)

    def expressions(self) -> list[tuple[tuple[int, int], Expression]]:
        """The entries that are expressions, with their positions."""
        return [((i, j), v) for i, row in enumerate(self.entries) for j, v in enumerate(row)
                if isinstance(v, Expression)]


def entry_parts(entries: Sequence[Sequence[float | Expression]]) -> EntryParts:
    """Each entry of a matrix with the position (i, j) it stands at.

    Parameters
    ----------
    entries : rows of numbers and expressions
        The matrix as written.
    """
    return EntryParts(entries)


def build_matrix(parts: Iterable[tuple[float | Expression, Pattern]] | EntryParts,
                 shape: tuple[int, int], where: str = "") -> Affine | ExpressionMatrix:
    """``sum_k v_k M_k`` of numbers and expressions ``v_k`` and patterns ``M_k`` (a matrix, or
    one entry (i, j)), as an :class:`~robustrel.Affine` matrix when every ``v_k`` is affine in
    the parameters; linear in the number of terms.

    Parameters
    ----------
    parts : iterable of (number or Expression, pattern), or EntryParts
        The terms.
    shape : (int, int)
        The matrix's shape.
    where : str
        The matrix's key, for messages.
    """
    constant = np.zeros(shape)
    linear: dict[str, np.ndarray] = {}
    nonlinear: list[tuple[Expression, Pattern]] = []
    terms: Iterable[tuple[float | Expression, Pattern]] = parts
    if isinstance(parts, EntryParts):  # the entries that are numbers, at once
        constant = constant + parts.numbers()
        terms = [(v, at) for at, v in parts.expressions()]
    for value, M in terms:
        form = (float(value), {}) if not isinstance(value, Expression) else affine_form(value)
        if form is None:
            nonlinear.append((value, M))  # type: ignore[arg-type]
            continue
        if form[0] != 0:
            _add_at(constant, M, form[0])
        for name, coef in form[1].items():
            if name not in linear:
                linear[name] = np.zeros(shape)
            if coef != 0:
                _add_at(linear[name], M, coef)
    if nonlinear or "constant" in linear:  # (Affine takes its terms as keyword arguments)
        return ExpressionMatrix(constant, linear, nonlinear, where)
    return Affine(constant=constant, **linear)
