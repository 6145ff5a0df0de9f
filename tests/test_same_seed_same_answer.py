"""The same seed gives the same answer whatever the clock says: an analysis' check sample has
a size in points, so its evaluations, messages and status do not follow the machine's speed or
load; only a time budget the user asks for (``max_time_s``) reads the clock."""

from __future__ import annotations

import itertools
import time

import pytest

import robustrel


def _problem() -> robustrel.ReliabilityProblem:
    """A curved limit state (FORM is off by a margin the check may see), cheap to evaluate."""
    space = robustrel.ParameterSpace({"r": robustrel.normal(0, 1), "s": robustrel.normal(0, 1)})
    return robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(
        lambda r, s: 2.5 - r - 0.3 * s**2, ["r", "s"]))


def _slow_clock(monkeypatch, step_s: float) -> None:
    """Every reading of the clock is ``step_s`` seconds after the previous one: a machine so
    slow or so loaded that any time limit is always out."""
    ticks = itertools.count()
    monkeypatch.setattr(time, "perf_counter", lambda: step_s * next(ticks))


@pytest.mark.parametrize("method", ["form", "sorm"])
def test_a_slow_clock_changes_nothing_of_a_seeded_analysis(monkeypatch, method):
    quick = robustrel.analyze(_problem(), method, seed=4)
    _slow_clock(monkeypatch, 30.0)
    slow = robustrel.analyze(_problem(), method, seed=4)
    assert slow.n_evaluations == quick.n_evaluations
    assert slow.status == quick.status and slow.messages == quick.messages
    assert slow.failure_probability == quick.failure_probability
    sample = slow.diagnostics["checks"]["sample"]
    assert sample == quick.diagnostics["checks"]["sample"]
    assert sample["target_reached"]  # sized by its stop rule, in points: never cut by the clock

