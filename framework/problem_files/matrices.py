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
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from robustrel.problem_files.expressions import FUNCTIONS, Expression
from robustrel.structures.affine import Affine

__all__ = ["ExpressionMatrix", "affine_form", "build_matrix", "entry_parts"]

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


class ExpressionMatrix:
    """``constant + sum_i p[name_i] A_i + sum_k f_k(p) M_k`` over a batch: (N, rows, columns).

    Parameters
    ----------
    constant : (rows, columns) array
        The part no parameter scales.
    linear : mapping name -> (rows, columns) array
        The affine terms.
    nonlinear : sequence of (Expression, (rows, columns) array)
        The other terms.
    """

    def __init__(self, constant: np.ndarray, linear: Mapping[str, np.ndarray],
                 nonlinear: Sequence[tuple[Expression, np.ndarray]]) -> None:
        self.constant = np.asarray(constant, dtype=float)
        self.shape: tuple[int, int] = (int(self.constant.shape[0]), int(self.constant.shape[1]))
        self.linear = dict(linear)
        self.nonlinear = tuple(nonlinear)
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
        with np.errstate(all="ignore"):  # a non-finite entry shows in the results, not here
            for expr, M in self.nonlinear:
                out += np.broadcast_to(expr(p), (N,))[:, None, None] * M
        return out


def entry_parts(entries: Sequence[Sequence[float | Expression]]
                ) -> list[tuple[float | Expression, np.ndarray]]:
    """Each entry of a matrix with its pattern: a unit matrix at its row and column.

    Parameters
    ----------
    entries : rows of numbers and expressions
        The matrix as written.
    """
    rows, cols = len(entries), len(entries[0])
    out = []
    for i, row in enumerate(entries):
        for j, v in enumerate(row):
            E = np.zeros((rows, cols))
            E[i, j] = 1.0
            out.append((v, E))
    return out


def build_matrix(parts: Sequence[tuple[float | Expression, np.ndarray]],
                 shape: tuple[int, int]) -> Affine | ExpressionMatrix:
    """``sum_k v_k M_k`` of numbers and expressions ``v_k`` and patterns ``M_k``, as an
    :class:`~robustrel.Affine` matrix when every ``v_k`` is affine in the parameters.

    Parameters
    ----------
    parts : sequence of (number or Expression, (rows, columns) array)
        The terms.
    shape : (int, int)
        The matrix's shape.
    """
    constant = np.zeros(shape)
    linear: dict[str, np.ndarray] = {}
    nonlinear: list[tuple[Expression, np.ndarray]] = []
    for value, M in parts:
        form = (float(value), {}) if not isinstance(value, Expression) else affine_form(value)
        if form is None:
            nonlinear.append((value, M))  # type: ignore[arg-type]
            continue
        if form[0] != 0:
            constant = constant + form[0] * M
        for name, coef in form[1].items():
            if coef != 0 or name not in linear:
                linear[name] = linear.get(name, np.zeros(shape)) + coef * M
    if nonlinear or "constant" in linear:  # (Affine takes its terms as keyword arguments)
        return ExpressionMatrix(constant, linear, nonlinear)
    return Affine(constant=constant, **linear)
