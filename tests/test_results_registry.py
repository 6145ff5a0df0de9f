"""Result records (frozen, JSON round trip) and the back-end registry (entry points, plugins)."""

from __future__ import annotations

import dataclasses
import importlib.metadata
import math
from collections.abc import Mapping

import numpy as np
import pytest
from scipy import special, stats

import robustrel
from robustrel import (
    BackendNotFoundError,
    DesignPoint,
    FunctionLimitState,
    ModelError,
    ParameterSpace,
    ReliabilityProblem,
    ReliabilityResult,
    analyze,
    normal,
)
from robustrel.plugin import Backend, hookimpl
from robustrel.reliability import registry as reg

pytestmark = pytest.mark.filterwarnings("ignore:The balance properties of Sobol:UserWarning")


def _same(a, b) -> bool:
    """Deep equality that treats nan == nan, compares arrays elementwise and keeps types apart
    (the string "inf" is not the float inf)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.shape == b.shape and a.dtype.kind == b.dtype.kind and bool(
            np.all((a == b) | (np.isnan(a) & np.isnan(b))))
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        return set(a) == set(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if type(a) is not type(b) and not (isinstance(a, int | float) and isinstance(b, int | float)):
        return False
    return a == b


def _assert_results_equal(r1: ReliabilityResult, r2: ReliabilityResult) -> None:
    for f in dataclasses.fields(ReliabilityResult):
        v1, v2 = getattr(r1, f.name), getattr(r2, f.name)
        if f.name == "design_points":
            assert len(v1) == len(v2)
            for p1, p2 in zip(v1, v2, strict=True):
                for g in dataclasses.fields(DesignPoint):
                    assert _same(getattr(p1, g.name), getattr(p2, g.name)), g.name
        else:
            assert _same(v1, v2), (f.name, v1, v2)


def _rs_problem(fn=None, **kw) -> ReliabilityProblem:
    space = ParameterSpace({"r": normal(10.0, 1.5), "s": normal(5.0, 1.0)})
    return ReliabilityProblem(space, FunctionLimitState(fn or (lambda r, s: r - s), ["r", "s"],
                                                        **kw))


def _constructed_result() -> ReliabilityResult:
    dp = DesignPoint(u=[1.0, 2.0], x=[3.0, np.inf, 4.0], alpha=[0.6, 0.8], beta=np.inf,
                     importance={"a": 0.36, "b": 0.64}, component=1, label="mode 1",
                     probability=0.0, residual=1e-9, alignment=1e-7, converged=False,
                     physical=False, details={"curvatures": [0.1, -0.2], "iterations": 3})
    dp_nan = DesignPoint(u=[0.0, -1.0], x=[1.0, 2.0, 3.0], alpha=[0.0, -1.0], beta=-np.inf,
                         importance={"a": 0.0, "b": 1.0})  # probability defaults to nan
    return ReliabilityResult(
        method="FORM", backend="form", status="partial", failure_probability=0.0, beta=np.inf,
        ci=(0.0, 1e-9), n_evaluations=12, elapsed_s=0.5, seed=7, options={"a": 1, "b": None},
        design_points=(dp, dp_nan), importance={"a": 0.36, "b": 0.64},
        approximations={"form": 1e-3, "breitung": None}, messages=("m1", "m2"),
        diagnostics={"k": [1, 2], "nested": {"x": 1.5}})


# ---------------------------------------------------------------------------------- results
def test_json_round_trip_constructed_result_with_infinite_beta():
    r = _constructed_result()
    text = r.to_json()
    assert "Infinity" not in text and "NaN" not in text  # strict JSON
    r2 = ReliabilityResult.from_json(text)
    _assert_results_equal(r, r2)
    assert r2.beta == math.inf and r2.design_points[0].beta == math.inf
    assert r2.design_points[1].beta == -math.inf
    assert math.isnan(r2.design_points[1].probability)
    assert r2.approximations["breitung"] is None
    assert r2.ci == (0.0, 1e-9)
    # the copy is frozen as well
    with pytest.raises(ValueError, match="read-only"):
        r2.design_points[0].x[0] = 1.0


def test_json_round_trip_of_an_analysis_result():
    r = analyze(_rs_problem(lambda r, s: r - s ** 2 / 5.0), method="sorm")
    _assert_results_equal(r, ReliabilityResult.from_json(r.to_json()))


def test_a_probability_below_the_float_range_keeps_its_index_and_logarithm():
    space = ParameterSpace({"r": normal(100.0, 1.0), "s": normal(5.0, 1.0)})
    prob = ReliabilityProblem(space, FunctionLimitState(lambda r, s: r - s, ["r", "s"]))
    r = analyze(prob, method="form")
    exact = 95.0 / math.sqrt(2.0)
    assert r.failure_probability == 0.0
    assert r.beta == pytest.approx(exact, rel=1e-9)
    assert r.log_probability == pytest.approx(float(special.log_ndtr(-exact)), rel=1e-9)
    back = ReliabilityResult.from_json(r.to_json())
    _assert_results_equal(r, back)
    assert back.log_probability == r.log_probability


def test_results_are_frozen():
    r = analyze(_rs_problem(), method="form")
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.beta = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.design_points[0].beta = 1.0
    for arr in (r.design_points[0].u, r.design_points[0].x, r.design_points[0].alpha):
        assert not arr.flags.writeable
        with pytest.raises(ValueError):
            arr[0] = 0.0
    with pytest.raises(TypeError):
        r.importance["r"] = 0.0
    with pytest.raises(TypeError):
        r.options["max_iterations"] = 1
    with pytest.raises(TypeError):
        r.design_points[0].details["x"] = 1
    assert isinstance(r.design_points, tuple) and isinstance(r.messages, tuple)


def test_result_rejects_unknown_status():
    with pytest.raises(ValueError, match="status"):
        ReliabilityResult(method="FORM", backend="x", status="done", failure_probability=0.1,
                          beta=1.28)


# ---------------------------------------------------------------------------------- registry
@pytest.fixture
def fresh_registry():
    """A registry rebuilt from the entry points, forgotten again after the test."""
    reg.reset()
    yield reg.get_registry()
    reg.reset()


def test_builtin_backends_come_from_the_entry_point_group(fresh_registry):
    eps = {ep.name: ep.value for ep in importlib.metadata.entry_points(group="robustrel")}
    assert eps.get("form_sorm") == "robustrel.plugins.form_sorm"
    assert {"form", "sorm"} <= set(robustrel.backends())
    from robustrel.plugins import form_sorm
    info = {i.name: i for i in fresh_registry.info()}
    assert info["form"].cls is form_sorm.FORMBackend
    assert info["sorm"].cls is form_sorm.SORMBackend
    assert info["form"].plugin == "form_sorm" and info["sorm"].plugin == "form_sorm"
    assert info["form"].version == importlib.metadata.version("robustrel")
    assert fresh_registry.names() == sorted(fresh_registry.names())


def test_unknown_method_lists_registered_names():
    with pytest.raises(BackendNotFoundError) as exc:
        analyze(_rs_problem(), method="frm")
    msg = str(exc.value)
    assert "'frm'" in msg and "form" in msg and "sorm" in msg
    assert isinstance(exc.value, LookupError)


def test_unknown_option_is_a_type_error():
    with pytest.raises(TypeError, match="bogus"):
        analyze(_rs_problem(), method="form", bogus=1)
    with pytest.raises(TypeError):
        analyze(_rs_problem(), method="sorm", not_an_option=True)


class _CountingBackend(Backend):
    """Evaluates n random points; records the counter it saw."""

    name = "counting_test"
    method = "MCS"
    seen: list[int] = []  # noqa: RUF012 - test bookkeeping

    def __init__(self, *, n: int = 5) -> None:
        self.n = n

    def _analyze(self, problem, rng):
        u = rng.standard_normal((self.n, problem.n_random))
        problem.g_u(u[:2])
        g = problem.g_u(u[2:])
        type(self).seen.append(problem.n_evaluations)
        p = float((g.min(axis=1) <= 0).mean())
        return ReliabilityResult(method=self.method, backend="", status="converged",
                                 failure_probability=p, beta=-stats.norm.ppf(p))


def test_runtime_registered_backend(fresh_registry):
    class Plugin:
        @hookimpl
        def robustrel_register_backends(self, registry):
            registry.add(_CountingBackend)

    reg.register_plugin(Plugin(), name="counting_plugin")
    assert "counting_test" in robustrel.backends()
    (info,) = [i for i in fresh_registry.info() if i.name == "counting_test"]
    assert info.plugin == "counting_plugin"
    _CountingBackend.seen.clear()
    res = analyze(_rs_problem(), method="counting_test", seed=3, n=9)
    assert res.backend == "counting_test" and res.method == "MCS"
    assert res.seed == 3 and dict(res.options) == {"n": 9}
    assert res.method_evaluations == 9 == _CountingBackend.seen[-1]
    assert res.n_evaluations == 9 + res.diagnostics["checks"]["evaluations"]
    # the seed is honoured
    again = analyze(_rs_problem(), method="counting_test", seed=3, n=9)
    assert again.failure_probability == res.failure_probability
    reg.reset()
    assert "counting_test" not in robustrel.backends()


def test_duplicate_backend_name_is_a_model_error(fresh_registry):
    class Impostor(Backend):
        name = "form"

        def _analyze(self, problem, rng):  # pragma: no cover - never run
            raise AssertionError

    class Plugin:
        @hookimpl
        def robustrel_register_backends(self, registry):
            registry.add(Impostor)

    with pytest.raises(ModelError, match="'form'"):
        reg.register_plugin(Plugin(), name="impostor")
    from robustrel.plugins.form_sorm import FORMBackend

    assert fresh_registry.get("form") is FORMBackend


@pytest.mark.parametrize("method", ["form", "sorm"])
def test_n_evaluations_counts_every_point(method):
    count = {"points": 0, "calls": 0}

    def fn(r, s):
        count["points"] += len(r)
        count["calls"] += 1
        return r - s ** 2 / 5.0

    prob = _rs_problem(fn)
    res = analyze(prob, method=method)
    assert res.n_evaluations > 0
    assert res.n_evaluations == count["points"]
    assert count["calls"] < count["points"]  # batched

    n_scalar = {"calls": 0}

    def fs(r, s):
        assert isinstance(r, float)
        n_scalar["calls"] += 1
        return r - s ** 2 / 5.0

    res2 = analyze(_rs_problem(fs, vectorized=False), method=method)
    assert res2.n_evaluations == n_scalar["calls"] == res.n_evaluations
    assert res2.beta == pytest.approx(res.beta, rel=1e-12)


def test_problem_counter_counts_points():
    prob = _rs_problem()
    assert prob.n_evaluations == 0
    prob.g_u(np.zeros((7, 2)))
    prob.gradient_u(np.zeros(2))
    assert prob.n_evaluations == 7 + 5
    assert prob.fresh().n_evaluations == 0
