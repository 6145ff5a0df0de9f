"""Limit states that are undefined somewhere or fail everywhere, and plugins refused by name:
a clear error or the right answer, never a quiet number."""

from __future__ import annotations

import types
import warnings

import numpy as np
import pytest

import robustrel
from robustrel.plugin import Backend, get_registry, hookimpl, register_plugin


def _space():
    return robustrel.ParameterSpace({"k": robustrel.normal(7000.0, 300.0),
                                     "m": robustrel.normal(1.0, 0.1)})


@pytest.mark.parametrize("method", ["mcs", "form", "sorm"])
def test_nan_in_the_tail_is_an_error_naming_where(method):
    def g(k, m):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return 7500.0 - k + 0.0 * np.sqrt(k - 6500.0)  # undefined below k = 6500
    problem = robustrel.ReliabilityProblem(_space(), robustrel.FunctionLimitState(g, ["k", "m"]))
    with pytest.raises(robustrel.RobustrelError, match="NaN") as info:
        robustrel.analyze(problem, method, seed=1)
    text = str(info.value)
    k_first = float(text.split("k = ")[1].split(",")[0])
    assert k_first < 6500.0  # the point named is where it is undefined
    assert "domain" in text


@pytest.mark.parametrize("value", [-np.inf, -1.0])
def test_failing_everywhere_is_p_1_by_sampling_and_an_error_by_form(value):
    ls = robustrel.FunctionLimitState(lambda k, m: np.full_like(k, value), ["k", "m"])
    problem = robustrel.ReliabilityProblem(_space(), ls)
    assert robustrel.analyze(problem, "mcs", seed=2).failure_probability == 1.0
    for method in ("form", "sorm"):
        with pytest.raises(robustrel.AnalysisError, match="fails at the mean"):
            robustrel.analyze(problem, method)


def test_a_plugin_refused_for_its_name_registers_once_renamed():
    class Constant(Backend):
        name = "constant-test-backend"
        method = "constant"

        def _analyze(self, problem, rng):
            raise AssertionError("not run")

    def robustrel_register_backends(registry):
        registry.add(Constant)

    plugin = types.ModuleType("form_sorm")  # the built-in plugin's name
    plugin.robustrel_register_backends = hookimpl(robustrel_register_backends)
    with pytest.raises(robustrel.RobustrelError, match="already registered; give this one"):
        register_plugin(plugin)
    register_plugin(plugin, name="constant_test_plugin")
    assert "constant-test-backend" in get_registry().names()
    get_registry().remove("constant-test-backend")
