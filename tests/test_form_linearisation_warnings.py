"""FORM says when its linearisation is not enough, on every component of a series system."""

from __future__ import annotations

import numpy as np
import pytest

import robustrel

S2 = np.sqrt(2.0)


def _branches(x1, x2):
    """The four-branch series system (Waarts), k = 6: two curved branches, two planes."""
    return np.stack([3 + 0.1 * (x1 - x2) ** 2 - (x1 + x2) / S2,
                     3 + 0.1 * (x1 - x2) ** 2 + (x1 + x2) / S2,
                     (x1 - x2) + 6 / S2, (x2 - x1) + 6 / S2], axis=-1)


@pytest.fixture(scope="module")
def reference():
    u = np.random.default_rng(20261222).standard_normal((4_000_000, 2))
    p = float(np.mean(_branches(u[:, 0], u[:, 1]).min(axis=1) <= 0))
    return p, 4.0 * np.sqrt(p * (1 - p) / len(u))


def _space():
    return robustrel.ParameterSpace({"x1": robustrel.normal(0, 1), "x2": robustrel.normal(0, 1)})


@pytest.mark.parametrize("written", ["as a series", "as one min"])
def test_form_names_every_curved_branch_and_sorm_is_right(reference, written):
    if written == "as a series":
        ls = robustrel.FunctionLimitState(_branches, ["x1", "x2"],
                                          labels=["b1", "b2", "b3", "b4"])
    else:
        ls = robustrel.FunctionLimitState(lambda x1, x2: _branches(x1, x2).min(axis=-1),
                                          ["x1", "x2"])
    problem = robustrel.ReliabilityProblem(_space(), ls)
    form = robustrel.analyze(problem, "form")
    p, tol = reference
    assert form.failure_probability > p + tol  # the planes overstate the curved branches
    curvature_notes = [m for m in form.messages if "curvature would change" in m]
    assert any("this first-order answer" in m for m in curvature_notes)
    per_point = [m for m in curvature_notes if "its first-order probability" in m]
    assert per_point and all("use SORM" in m for m in per_point)
    if written == "as a series":  # each curved branch by name
        assert any("(b1)" in m for m in per_point) and any("(b2)" in m for m in per_point)
        assert not any("(b3)" in m or "(b4)" in m for m in per_point)
    sorm = robustrel.analyze(problem, "sorm")
    assert abs(sorm.failure_probability - p) <= tol + 0.02 * p
