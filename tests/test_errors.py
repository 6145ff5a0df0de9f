"""Errors: robustrel's class and the builtin one, with a one-line message naming the input."""

from __future__ import annotations

import numpy as np
import pytest

import robustrel
from robustrel import (
    BackendNotFoundError,
    ClosedLoop,
    Delay,
    FunctionLimitState,
    ModelError,
    ParameterSpace,
    ReliabilityProblem,
    RMSControl,
    RMSResponse,
    RobustrelError,
    ShearBuilding,
    Stability,
    StaticGain,
    analyze,
    deterministic,
    lognormal,
    marginal,
    normal,
)
from robustrel.paper import spencer1994 as sp


def _lqr_gain() -> list[float]:
    g = sp.reference()["sdof"]["table2_controllers"]["lqr"]
    return [g["k_x"], g["k_v"]]


def _positive_feedback_loop() -> ClosedLoop:
    # the LQR gains of Table 2 with the sign flipped: unstable at the mean parameters
    return ClosedLoop(ShearBuilding(1), StaticGain(_lqr_gain(), ("x", "v"), feedback="positive"),
                      Delay("tau"))


def _rs_problem() -> ReliabilityProblem:
    space = ParameterSpace({"r": normal(10.0, 1.5), "s": normal(5.0, 1.0)})
    return ReliabilityProblem(space, FunctionLimitState(lambda r, s: r - s, ["r", "s"]))


CASES = {
    "negative std": (lambda: normal(1.0, -0.1, name="m"), ModelError, ValueError, ["'m'", "-0.1"]),
    "negative std lognormal": (lambda: lognormal(1.0, -0.1, name="k2"), ModelError, ValueError,
                               ["'k2'"]),
    "unknown distribution": (lambda: marginal("weibulll", 1, name="k"), ModelError, ValueError,
                             ["'weibulll'", "'k'"]),
    "unknown method": (lambda: analyze(_rs_problem(), method="frm"), BackendNotFoundError,
                       LookupError, ["'frm'", "form", "sorm"]),
    "rms unstable at mean": (
        lambda: ReliabilityProblem(sp.sdof_space(), RMSResponse(_positive_feedback_loop(), "x",
                                                                0.018)),
        ModelError, ValueError, ["unstable", "'x'"]),
    "rms control unstable at mean": (
        lambda: ReliabilityProblem(sp.sdof_space(), RMSControl(_positive_feedback_loop(), 0.055)),
        ModelError, ValueError, ["unstable", "'u'"]),
    "pade order 0": (lambda: Delay("tau", order=0), ModelError, ValueError, ["order", "0"]),
    "pade order -2": (lambda: Delay("tau", order=-2), ModelError, ValueError, ["order", "-2"]),
    "missing parameter": (
        lambda: ReliabilityProblem(ParameterSpace({"r": normal(1.0, 0.1)}),
                                   FunctionLimitState(lambda r, s: r - s, ["r", "s"])),
        ModelError, ValueError, ["'s'"]),
    "unknown response": (lambda: RMSResponse(sp.sdof_loop("lqr"), "x7", 0.01), ModelError,
                         ValueError, ["'x7'"]),
    "non-positive threshold": (lambda: RMSResponse(sp.sdof_loop("lqr"), "x", -1.0), ModelError,
                               ValueError, ["-1.0"]),
    "duplicate parameter": (
        lambda: ParameterSpace([robustrel.Parameter("m", normal(1.0, 0.1)),
                                robustrel.Parameter("m", normal(2.0, 0.1))]),
        ModelError, ValueError, ["'m'"]),
    "correlation shape": (
        lambda: ParameterSpace({"a": normal(0.0, 1.0), "b": normal(0.0, 1.0)}, np.eye(3)),
        ModelError, ValueError, ["(3, 3)", "'a'", "'b'"]),
    "unknown parameter lookup": (lambda: sp.sdof_space()["mass"], ModelError, ValueError,
                                 ["'mass'"]),
    "gain/sensor mismatch": (lambda: StaticGain([1.0, 2.0, 3.0], ("x", "v")), ModelError,
                             ValueError, ["3", "('x', 'v')"]),
    "feedback sign": (lambda: StaticGain([1.0], ("x",), feedback="plus"), ModelError,
                      ValueError, ["'plus'"]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_error_class_and_message(case):
    make, cls, builtin, fragments = CASES[case]
    with pytest.raises(cls) as exc:
        make()
    err = exc.value
    assert isinstance(err, RobustrelError)
    assert isinstance(err, builtin)
    msg = str(err)
    assert "\n" not in msg and msg.strip() == msg and msg
    for frag in fragments:
        assert frag in msg, (frag, msg)


def test_error_hierarchy():
    assert issubclass(ModelError, RobustrelError) and issubclass(ModelError, ValueError)
    assert issubclass(BackendNotFoundError, RobustrelError)
    assert issubclass(BackendNotFoundError, LookupError)
    assert issubclass(robustrel.CapabilityError, ValueError)
    assert issubclass(robustrel.AnalysisError, RuntimeError)
    assert issubclass(robustrel.AnalysisError, RobustrelError)


def test_unstable_loop_is_fine_for_stability_analysis():
    # the same loop raises for RMS limit states, but its instability is a valid Stability question
    prob = ReliabilityProblem(sp.sdof_space(), Stability(_positive_feedback_loop()))
    assert prob.g_x(sp.sdof_space().means).min() < 0


def test_zero_spread_is_deterministic_not_an_error():
    assert normal(2.0, 0.0) == deterministic(2.0)
    with pytest.raises(ModelError, match="finite"):
        deterministic(float("nan"))
