"""Result records compare by value (``==`` on records holding arrays), and a bad
``ROBUSTREL_THREADS`` is refused with its value and the fix instead of being ignored."""

from __future__ import annotations

import numpy as np
import pytest

import robustrel


def _problem() -> robustrel.ReliabilityProblem:
    space = robustrel.ParameterSpace({"r": robustrel.normal(5, 1), "s": robustrel.normal(0, 1)})
    return robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(
        lambda r, s: r - s, ["r", "s"]))


def test_results_compare_by_value():
    a = robustrel.analyze(_problem(), "form", seed=1)
    again = robustrel.ReliabilityResult.from_json(a.to_json())
    assert a == again and not (a != again)
    assert a.design_points[0] == again.design_points[0]
    other = robustrel.analyze(robustrel.ReliabilityProblem(
        robustrel.ParameterSpace({"r": robustrel.normal(4, 1), "s": robustrel.normal(0, 1)}),
        robustrel.FunctionLimitState(lambda r, s: r - s, ["r", "s"])), "form", seed=1)
    assert a != other
    assert a.design_points[0] != other.design_points[0]
    assert (a == "a result") is False


@pytest.mark.parametrize("value", ["abc", "0", "-2", "1.5"])
def test_a_bad_thread_count_is_refused(monkeypatch, value):
    monkeypatch.setenv("ROBUSTREL_THREADS", value)
    loop = robustrel.ClosedLoop(robustrel.ShearBuilding(1), robustrel.StaticGain(
        [-1.0969, -0.07169], sensors=("x", "v")))
    with pytest.raises(robustrel.ModelError, match=f"ROBUSTREL_THREADS='{value}'.*unset it"):
        robustrel.rms(loop, {"m": np.full(4, 16.69), "c": 9.02, "k": 7934.0, "k_c": 2124.0,
                             "alpha": 36.0}, ["x"])


def test_a_good_thread_count_gives_the_same_numbers(monkeypatch):
    loop = robustrel.ClosedLoop(robustrel.ShearBuilding(1), robustrel.StaticGain(
        [-1.0969, -0.07169], sensors=("x", "v")))
    p = {"m": np.linspace(15, 18, 64), "c": 9.02, "k": 7934.0, "k_c": 2124.0, "alpha": 36.0}
    monkeypatch.setenv("ROBUSTREL_THREADS", "1")
    one = robustrel.rms(loop, p, ["x"])
    monkeypatch.setenv("ROBUSTREL_THREADS", " 2 ")
    np.testing.assert_array_equal(robustrel.rms(loop, p, ["x"]), one)
