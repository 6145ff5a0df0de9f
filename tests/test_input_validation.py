"""Input validation of constructors, records, calls, the registry and the CLI.

Every wrong input is a named robustrel error whose one-line message names the argument and its
value, never a raw NumPy/Python exception or a silent change.  The cases complement the
catalogue of tests/test_hostile.py with the conversions next to the ones it attacks.
"""

from __future__ import annotations

import contextlib
import io
import math
import multiprocessing
import time
from typing import Any

import numpy as np
import pytest
from scipy import stats

import robustrel as rr
from robustrel import (
    CapabilityError,
    ClosedLoop,
    Delay,
    FunctionLimitState,
    LTIController,
    ModelError,
    ParameterSpace,
    ReliabilityProblem,
    ReliabilityResult,
    RMSControl,
    RMSResponse,
    RobustrelError,
    ShearBuilding,
    StaticGain,
    deterministic,
    lognormal,
    normal,
    truncated_normal,
    uniform,
)
from robustrel.cli import main
from robustrel.errors import ResultError
from robustrel.paper import spencer1994 as sp
from robustrel.plugin import Backend, Capabilities, get_registry, hookimpl, register_plugin
from robustrel.reliability.isolation import run_isolated

LOOP = sp.sdof_loop("lqr")
LQR = sp.sdof_controller("lqr")
BETA_01 = 1.2815515655446004  # -Phi^-1(0.1)


def one_line_error(cls: type, call: Any, *fragments: str) -> str:
    """``call()`` raises ``cls`` with a one-line message holding every fragment."""
    with pytest.raises(cls) as info:
        call()
    msg = str(info.value)
    assert msg and "\n" not in msg, msg
    for f in fragments:
        assert f in msg, (f, msg)
    return msg


# ------------------------------------------------------------------------------ structures
@pytest.mark.parametrize("n, fragments", [
    ("three", ("n_stories", "'three'", "str")),
    (2.5, ("n_stories", "2.5", "whole number")),
    (math.nan, ("n_stories", "nan")),
    (True, ("n_stories", "True", "bool")),
    (None, ("n_stories", "None")),
    (0, ("n_stories", "0")),
])
def test_shear_building_stories(n, fragments):
    one_line_error(ModelError, lambda: ShearBuilding(n), *fragments)


@pytest.mark.parametrize("floor, fragments", [
    (1.5, ("actuator_floor", "1.5", "whole number", "1..3")),
    ("1", ("actuator_floor", "'1'")),
    (4, ("actuator_floor", "1..3", "4")),
    (0, ("actuator_floor", "0")),
])
def test_shear_building_actuator_floor(floor, fragments):
    one_line_error(ModelError, lambda: ShearBuilding(3, actuator_floor=floor), *fragments)


def test_shear_building_accepts_whole_floats_and_numpy_integers():
    b = ShearBuilding(np.int64(3), actuator_floor=2.0)
    assert (b.n_stories, b.actuator_floor) == (3, 2)
    assert isinstance(b.n_stories, int) and isinstance(b.actuator_floor, int)


# ------------------------------------------------------------------------------ loop parts
@pytest.mark.parametrize("parts, fragments", [
    (("building", LQR, Delay()), ("structure must be a Structure", "'building'")),
    ((ShearBuilding(1), "lqr", Delay()), ("controller must be a Controller", "'lqr'")),
    ((ShearBuilding(1), LQR, 0.02), ("delay must be a Delay or None", "0.02", "Delay('tau')")),
    ((ShearBuilding(1), LQR, "tau"), ("delay must be a Delay or None", "'tau'", "Delay('tau')")),
])
def test_closed_loop_part_types(parts, fragments):
    one_line_error(ModelError, lambda: ClosedLoop(*parts), *fragments)


@pytest.mark.parametrize("kwargs, fragments", [
    ({"order": "three"}, ("Pade order", "'three'")),
    ({"order": 2.5}, ("Pade order", "2.5")),
    ({"order": math.inf}, ("Pade order", "inf")),
    ({"parameter": 0.02}, ("parameter", "0.02", "ParameterSpace")),
    ({"parameter": "not a name"}, ("parameter", "'not a name'")),
])
def test_delay_arguments(kwargs, fragments):
    one_line_error(ModelError, lambda: Delay(**kwargs), *fragments)


def test_delay_system_needs_a_positive_number():
    one_line_error(ModelError, lambda: Delay().system("0.02"), "'tau'", "'0.02'")
    one_line_error(ModelError, lambda: Delay().system(math.inf), "'tau'", "inf")


# ------------------------------------------------------------------------------ controllers
@pytest.mark.parametrize("gain, fragments", [
    ("big", ("gain must be finite numbers", "'big'")),
    ([1j, 2.0], ("gain", "1j")),
    ([[1.0, 2.0], [3.0]], ("gain",)),
    (None, ("gain", "None")),
    ([math.nan, 1.0], ("gain", "non-finite", "nan")),
    (np.zeros((1, 1, 2)), ("gain", "(1, 1, 2)")),
])
def test_static_gain_values(gain, fragments):
    one_line_error(ModelError, lambda: StaticGain(gain, ("x", "v")), *fragments)


def test_lti_controller_coefficients():
    one_line_error(ModelError, lambda: LTIController.from_polynomials([["a"]], [1.0, 2.0], ("x",)),
                   "numerator", "'a'")
    one_line_error(ModelError, lambda: LTIController.from_polynomials([[1.0]], "s+2", ("x",)),
                   "denominator", "'s+2'")
    assert LTIController.from_polynomials([[1.0]], [1.0, 2.0], ("x",)).n_states == 1


# ------------------------------------------------------------------------------ RMS questions
@pytest.mark.parametrize("threshold, fragments", [
    ("0.018", ("RMS threshold", "'0.018'", "str")),
    (True, ("RMS threshold", "True")),
    (None, ("RMS threshold", "None")),
    (math.nan, ("RMS threshold", "nan")),
    (-1.0, ("RMS threshold", "-1.0")),
])
def test_rms_thresholds(threshold, fragments):
    one_line_error(ModelError, lambda: RMSResponse(LOOP, "x", threshold), *fragments)
    one_line_error(ModelError, lambda: RMSControl(LOOP, threshold), *fragments)


@pytest.mark.parametrize("S, fragments", [
    (1j, ("spectral_density", "1j")),
    ("1", ("spectral_density", "'1'")),
    (math.nan, ("spectral_density", "nan", "not finite")),
    (-1.0, ("spectral_density", "-1.0", "positive semi-definite")),
    ([1.0, 2.0], ("spectral_density", "(2,)")),
    ([[1.0, 0.5], [0.0, 1.0]], ("spectral_density", "not symmetric")),
])
def test_spectral_density_at_construction(S, fragments):
    one_line_error(ModelError, lambda: RMSResponse(LOOP, "x", 0.018, spectral_density=S),
                   *fragments)
    one_line_error(ModelError, lambda: RMSControl(LOOP, 0.5, spectral_density=S), *fragments)


def test_spectral_density_numbers_keep_their_value():
    for S in (2, 2.0, np.float32(2.0), np.array(2.0), [[2.0]]):
        ls = RMSResponse(LOOP, "x", 0.018, spectral_density=S)
        x = {p.name: np.array([p.mean]) for p in sp.sdof_space().parameters}
        ref = RMSResponse(LOOP, "x", 0.018, spectral_density=2.0)
        np.testing.assert_allclose(ls.rms(x), ref.rms(x), rtol=1e-12)


# ------------------------------------------------------------------------------ marginals
@pytest.mark.parametrize("make, fragments", [
    (lambda: normal(0, "1", name="m"), ("standard deviation", "'m'", "'1'")),
    (lambda: normal("0", 1, name="m"), ("mean", "'m'", "'0'")),
    (lambda: normal(0, 1j, name="m"), ("'m'", "1j")),
    (lambda: lognormal(1j, 0.1, name="k"), ("mean", "'k'", "1j")),
    (lambda: lognormal(math.nan, 0.1, name="k"), ("'k'", "nan", "> 0")),
    (lambda: uniform("a", 1, name="u"), ("low", "'u'", "'a'")),
    (lambda: uniform(0, None, name="u"), ("high", "'u'", "None")),
    (lambda: truncated_normal(0, 1, None, name="t"), ("low", "'t'", "None")),
    (lambda: truncated_normal(math.inf, 1, name="t"), ("mean", "'t'", "inf")),
    (lambda: deterministic("3"), ("deterministic value", "'3'")),
    (lambda: rr.marginal(3), ("kind of distribution", "3")),
    (lambda: rr.marginal("gumbel_r", "a", 2, name="g"), ("'g'", "'a'")),
    (lambda: rr.marginal("gumbel_r", math.nan, 2, name="g"), ("'g'", "nan", "finite")),
    (lambda: rr.marginal("gumbel_r", 1, 2, 3, 4, name="g"), ("'gumbel_r'", "'g'", "arguments")),
    (lambda: rr.marginal("normal", 1.0, name="g"), ("'normal'", "'g'", "std")),
])
def test_marginal_arguments(make, fragments):
    one_line_error(ModelError, make, *fragments)


def test_marginals_accept_numpy_numbers():
    d = normal(np.float32(1.0), np.array(0.5))
    assert d.mean() == pytest.approx(1.0) and d.std() == pytest.approx(0.5)
    assert rr.marginal("deterministic", 2.0).value == 2.0


@pytest.mark.parametrize("dist", [stats.norm("a", 1), stats.norm(1j, 1), stats.norm([1, 2], 1)])
def test_parameter_of_scipy_distribution_with_bad_arguments(dist):
    one_line_error(ModelError, lambda: rr.Parameter("a", dist), "'a'", "real numbers")


# ------------------------------------------------------------------------------ correlation
TWO = {"a": normal(0, 1), "b": normal(0, 1)}


@pytest.mark.parametrize("R, fragments", [
    ("identity", ("correlation", "'identity'", "(2, 2)", "numpy.eye(2)")),
    ([[1, 1j], [1j, 1]], ("correlation", "real numbers")),
    ([[1, 0], [0]], ("correlation",)),
    ([[1, math.nan], [math.nan, 1]], ("symmetric with a unit diagonal", "non-finite")),
    ([[1, 0.5], [0.4, 1]], ("not symmetric", "0.4")),
    ([[2, 0], [0, 1]], ("diagonal", "2.0")),
    ([[1, 1.5], [1.5, 1]], ("|r| <= 1", "1.5")),
    (np.eye(3), ("(3, 3)", "(2, 2)", "('a', 'b')")),
])
def test_correlation_matrices(R, fragments):
    one_line_error(ModelError, lambda: ParameterSpace(TWO, R), "correlation", *fragments)


def test_correlation_not_positive_definite():
    R = [[1, 0.9, 0.9], [0.9, 1, -0.9], [0.9, -0.9, 1]]
    one_line_error(ModelError, lambda: ParameterSpace({**TWO, "c": normal(0, 1)}, R),
                   "not positive definite", "smallest eigenvalue")


def test_nataf_checks_its_correlation():
    one_line_error(ModelError, lambda: ParameterSpace.nataf(TWO, "x"), "correlation", "'x'")
    one_line_error(ModelError, lambda: ParameterSpace.nataf(TWO, [[1, 0.3], [0.2, 1]]),
                   "not symmetric")
    ok = ParameterSpace.nataf(TWO, [[1, 0.3], [0.3, 1]])
    np.testing.assert_allclose(ok.correlation, [[1, 0.3], [0.3, 1]], atol=1e-8)


# ------------------------------------------------------------------------------ result records
def record(**kw: Any) -> ReliabilityResult:
    base = {"method": "T", "backend": "t", "status": "converged", "failure_probability": 0.1,
            "beta": BETA_01}
    return ReliabilityResult(**{**base, **kw})


def test_record_status():
    for status in ("weird", None, 3):
        msg = one_line_error(ResultError, lambda s=status: record(status=s), repr(status))
        assert "converged" in msg
    assert issubclass(ResultError, ValueError) and issubclass(ResultError, RobustrelError)


def test_record_interval_upper_bound():
    one_line_error(ResultError, lambda: record(ci=(0.05, 1.2)), "(0.05, 1.2)", "above 1")
    one_line_error(ResultError, lambda: record(ci=(0.05, 1.0 + 1e-9)), "above 1")
    r = record(failure_probability=0.9, beta=-BETA_01, ci=(0.85, 1.0 + 1e-13))  # rounding
    assert r.ci == (0.85, 1.0 + 1e-13)


@pytest.mark.parametrize("text, fragments", [
    ("[1, 2]", ("mapping", "list", "[1, 2]")),
    ("3", ("mapping", "int")),
    ("not json", ("JSON", "'not json'")),
    (None, ("JSON", "None")),
    ('{"method": "T", "backend": "t", "status": "converged", "failure_probability": 0.1, '
     f'"beta": {BETA_01}, "design_points": [1]}}', ("design_points", "[1]")),
    ('{"method": "T", "backend": "t", "status": "converged", "failure_probability": 0.1, '
     f'"beta": {BETA_01}, "ci": 5}}', ("ci", "5")),
])
def test_from_json_of_something_else(text, fragments):
    one_line_error(ResultError, lambda: ReliabilityResult.from_json(text), *fragments)


def test_from_json_round_trip_still_works():
    r = record(ci=(0.09, 0.11))
    assert ReliabilityResult.from_json(r.to_json()) == r


# ------------------------------------------------------------------------------ analyze(require)
def linear() -> ReliabilityProblem:
    return ReliabilityProblem(ParameterSpace({"a": normal(0, 1)}),
                              FunctionLimitState(lambda a: 3.0 - a, ["a"]))


def test_require_one_string_is_one_capability():
    one_line_error(CapabilityError, lambda: rr.analyze(linear(), "mcs", require="design_point"),
                   "'mcs'", "cannot provide 'design_point'")
    assert rr.analyze(linear(), "form", require="design_point").status == "converged"
    assert rr.analyze(linear(), "form", require=None).status == "converged"


@pytest.mark.parametrize("require, fragments", [(5, ("require", "5")),
                                                ([3], ("require", "[3]"))])
def test_require_of_something_else(require, fragments):
    one_line_error(CapabilityError, lambda: rr.analyze(linear(), "form", require=require),
                   *fragments)


# ------------------------------------------------------------------------------ registry
def test_register_plugin_whose_hook_raises_is_rolled_back():
    class Half(Backend):
        name = "half_validation_test"
        method = "T"
        capabilities = Capabilities()

        def _analyze(self, problem, rng):  # pragma: no cover - never run
            raise AssertionError

    class Plugin:
        @hookimpl
        def robustrel_register_backends(self, registry):
            registry.add(Half)
            raise RuntimeError("plugin exploded")

    plugin = Plugin()
    with pytest.raises(ModelError) as info:
        register_plugin(plugin, name="validation-exploding")
    msg = str(info.value)
    assert "'validation-exploding'" in msg and "RuntimeError: plugin exploded" in msg, msg
    assert isinstance(info.value.__cause__, RuntimeError)
    assert "half_validation_test" not in get_registry().names()

    class Fixed:
        @hookimpl
        def robustrel_register_backends(self, registry):
            registry.add(Half)

    register_plugin(Fixed(), name="validation-exploding")  # the name is free again
    try:
        assert "half_validation_test" in get_registry().names()
    finally:
        get_registry().remove("half_validation_test")


def test_register_plugin_twice():
    class Plugin:
        @hookimpl
        def robustrel_register_backends(self, registry):
            pass

    plugin = Plugin()
    register_plugin(plugin, name="validation-twice")
    one_line_error(ModelError, lambda: register_plugin(plugin, name="validation-other"),
                   "already registered", "'validation-twice'")
    one_line_error(ModelError, lambda: register_plugin(Plugin(), name="validation-twice"),
                   "'validation-twice'", "already registered")


# ------------------------------------------------------------------------------ isolation
class _Quick(Backend):
    name = "quick_validation_test"
    method = "MCS"
    capabilities = Capabilities()

    def __init__(self, *, sleep_s: float = 0.0) -> None:
        self.sleep_s = sleep_s

    def _analyze(self, problem, rng):
        time.sleep(self.sleep_s)
        return ReliabilityResult(method=self.method, backend="", status="converged",
                                 failure_probability=0.1, beta=BETA_01)


needs_fork = pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(),
                                reason="needs the fork start method")


@needs_fork
@pytest.mark.parametrize("timeout", [math.inf, 1e300, 1e12])
def test_run_isolated_with_no_or_a_huge_deadline(timeout):
    r = run_isolated(_Quick(), linear(), seed=0, timeout_s=timeout)
    assert r.failure_probability == 0.1 and r.backend == "quick_validation_test"


@needs_fork
def test_run_isolated_waits_in_parts(monkeypatch):
    from robustrel.reliability import isolation as _isolation
    monkeypatch.setattr(_isolation, "MAX_WAIT_S", 0.05)
    r = run_isolated(_Quick(sleep_s=0.3), linear(), seed=0, timeout_s=math.inf)
    assert r.failure_probability == 0.1
    with pytest.raises(_isolation.WorkerError, match=r"timed out after 0\.2 s"):
        run_isolated(_Quick(sleep_s=5.0), linear(), seed=0, timeout_s=0.2)


@pytest.mark.parametrize("timeout", [0, -1.0, math.nan, "60", None, True])
def test_run_isolated_refuses_a_bad_deadline(timeout):
    one_line_error(rr.AnalysisError, lambda: run_isolated(_Quick(), linear(), seed=0,
                                                          timeout_s=timeout),
                   "timeout", repr(timeout))


# ------------------------------------------------------------------------------ the CLI
def cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


CASE = ["compare", "spencer1994-sdof", "--controller", "lqr", "--limit-state", "stability",
        "--backends", "form"]


@pytest.mark.parametrize("extra, fragments", [
    (["--timeout", "inf"], ("--timeout", "inf", "finite")),
    (["--timeout", "nan"], ("--timeout", "nan")),
    (["--timeout=-inf"], ("--timeout", "-inf")),
    (["--timeout", "0"], ("--timeout must be a positive number of seconds, got 0",)),
    (["--seed", "-1"], ("--seed must be a non-negative integer", "-1")),
    (["--seed", "1.5"], ("--seed", "'1.5'")),
])
def test_compare_refuses_bad_numbers_before_computing(extra, fragments, monkeypatch):
    import robustrel.compare

    computed: list[Any] = []

    def compare(*args: Any, **kwargs: Any) -> Any:
        computed.append(args)
        raise AssertionError("the comparison was computed")

    monkeypatch.setattr(robustrel.compare, "compare", compare)
    code, out, err = cli(*CASE, *extra)
    assert code == 2 and out == "", (code, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("robustrel: error: "), err
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    assert computed == []  # refused, not computed


# ------------------------------------------------------------------------------ neighbours
@pytest.mark.parametrize("kw, fragments", [
    ({"failure_probability": "abc"}, ("failure_probability", "'abc'", "real number")),
    ({"beta": None}, ("beta", "None")),
    ({"log_probability": "x"}, ("log_probability", "'x'")),
    ({"ci": 0.1}, ("ci", "0.1", "pair")),
    ({"ci": (0.05, "x")}, ("ci", "'x'")),
    ({"n_evaluations": "3"}, ("n_evaluations", "'3'", "integer")),
    ({"elapsed_s": "x"}, ("elapsed_s", "'x'")),
    ({"seed": "x"}, ("seed", "'x'")),
])
def test_record_fields_that_are_not_numbers(kw, fragments):
    one_line_error(ResultError, lambda: record(**kw), "'t'", *fragments)


def test_record_numbers_may_be_numpy_and_one_message_stays_one():
    r = record(failure_probability=np.float64(0.1), beta=np.array(BETA_01),
               n_evaluations=np.int64(3), seed=np.uint32(2), ci=[0.05, 0.2], messages="one note")
    assert r.n_evaluations == 3 and r.ci == (0.05, 0.2) and r.messages == ("one note",)


@pytest.mark.parametrize("parameters, fragments", [
    ("abc", ("parameters", "'abc'", "mapping")),
    (5, ("parameters", "5")),
    ([rr.Parameter("a", normal(0, 1)), "b"], ("Parameter objects", "'b'")),
])
def test_parameter_space_of_something_else(parameters, fragments):
    one_line_error(ModelError, lambda: ParameterSpace(parameters), *fragments)


def test_parameter_space_of_a_generator():
    space = ParameterSpace(rr.Parameter(n, normal(0, 1)) for n in "ab")
    assert space.names == ("a", "b")


def test_sensors_given_as_one_name():
    assert StaticGain([1.0], "x1").sensors == ("x1",)  # not ('x', '1')
    one_line_error(ModelError, lambda: StaticGain([1.0], 5), "sensors", "5")


@pytest.mark.parametrize("method", ["form", "sorm", "mcs", "is"])
def test_an_unknown_option_is_named_with_the_options_there_are(method):
    from robustrel.errors import OptionError
    from robustrel.reliability.registry import get_registry

    one_line_error(OptionError, lambda: get_registry().create(method, n_samples=10),
                   f"back-end '{method}' has no option 'n_samples'", "its options are")
    assert issubclass(OptionError, TypeError) and issubclass(OptionError, ModelError)
