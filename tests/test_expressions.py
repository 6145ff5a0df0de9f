"""The whitelist parser of arithmetic expressions in problem files: right values, refusals."""

from __future__ import annotations

import numpy as np
import pytest

from robustrel import ModelError
from robustrel.problem_files.expressions import parse_expression

NAMES = ("k1", "k2", "m", "alpha")
BATCH = {"k1": np.array([1.0, 2.0]), "k2": np.array([3.0, 4.0]), "m": np.array([2.0, 8.0]),
         "alpha": np.array([0.0, 60.0])}


@pytest.mark.parametrize("text, expected", [
    ("k1 + 0.5 * k2", [2.5, 4.0]),
    ("-(k1 - k2) / m", [1.0, 0.25]),
    ("k1 ** 2 + 1e-3", [1.001, 4.001]),
    ("sqrt(m) * cos(alpha * 3.141592653589793 / 180)", [np.sqrt(2.0), np.sqrt(8.0) * 0.5]),
    ("4", [4.0, 4.0]),
    (2.5, [2.5, 2.5]),
])
def test_values(text, expected):
    e = parse_expression(text, NAMES)
    np.testing.assert_allclose(np.broadcast_to(e(BATCH), (2,)), expected, rtol=1e-12)


def test_parameters_read_in_order():
    assert parse_expression("k2 * m + k2 - k1", NAMES).parameters == ("k2", "m", "k1")


@pytest.mark.parametrize("text, match", [
    ("__import__('os').system('echo hi')", "the call __import__"),
    ("open('/etc/passwd')", "the call open"),
    ("eval('1 + 1')", "the call eval"),
    ("k1.__class__", "Attribute"),
    ("().__class__.__bases__[0]", "Subscript"),
    ("().__class__", "Attribute"),
    ("__builtins__", "unknown name '__builtins__'"),
    ("_k", "unknown name '_k'"),
    ("k3 + 1", "unknown name 'k3'"),
    ("sqrt(k1, k2)", "the call sqrt"),
    ("sqrt(x=k1)", "the call sqrt"),
    ("'text'", "constant 'text'"),
    ("True", "constant True"),
    ("k1 if m else k2", "IfExp"),
    ("[k1, k2][0]", "Subscript"),
    ("lambda: 1", "Lambda"),
    ("k1 < k2", "Compare"),
    ("k1 +", "not valid arithmetic"),
    ("(" * 3000 + "1" + ")" * 3000, "nested too deeply|not valid"),
    ("1" + " + 1" * 5000, "at most 10,000 characters"),
    (None, "must be a string"),
])
def test_refusals(text, match):
    with pytest.raises(ModelError, match=match):
        parse_expression(text, NAMES)


def test_overflow_is_inf_not_an_exception():
    with np.errstate(over="ignore"):
        assert np.isinf(parse_expression("10 ** 400", NAMES)(BATCH))
