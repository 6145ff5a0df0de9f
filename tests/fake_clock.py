"""A clock for the time budgets of robustrel's sampling back-ends that does not depend on the
machine's speed.

A sampling analysis with a time budget reads its clock through
:class:`robustrel.plugin.TimeBudget`, which reads ``time.perf_counter`` and nothing else of
``time``: :func:`fake_clock` replaces that module's ``time`` with a clock that moves only
when the limit state says so, by :data:`COST` seconds a point, so that a budget of ``s`` seconds
holds exactly ``s / COST`` evaluations on any machine.  Only the sampling back-ends read it; the
template method's ``elapsed_s`` and the answer checks keep the real clock.
"""

from __future__ import annotations

import contextlib
import types
from collections.abc import Iterator
from unittest import mock

import numpy as np

import robustrel
from robustrel.reliability import time_budget

#: Seconds of the fake clock one limit-state point costs: a power of two, so that every sum of
#: costs and budgets below is exact in floating point.
COST = 2.0 ** -10


class FakeClock:
    """A clock that stands still until :meth:`spend` moves it.

    Attributes
    ----------
    now : float
        Seconds since the clock was made.
    calls : list of (int, float)
        Points and start time of every call of the limit state that spent time.
    """

    def __init__(self) -> None:
        self.now = 0.0
        self.calls: list[tuple[int, float]] = []

    def perf_counter(self) -> float:
        """The time, as ``time.perf_counter`` gives it."""
        return self.now

    def spend(self, points: int) -> None:
        """Move the clock by ``points`` evaluations.

        Parameters
        ----------
        points : int
            Limit-state points evaluated.
        """
        self.calls.append((int(points), self.now))
        self.now += COST * int(points)


@contextlib.contextmanager
def fake_clock() -> Iterator[FakeClock]:
    """Within the block, robustrel's sampling back-ends read a :class:`FakeClock`."""
    clock = FakeClock()
    fake_time = types.SimpleNamespace(perf_counter=clock.perf_counter)
    with mock.patch.object(time_budget, "time", fake_time):
        yield clock


def priced_problem(clock: FakeClock, threshold: float, *,
                   vectorized: bool = False) -> robustrel.ReliabilityProblem:
    """``g = threshold - x`` with x, y ~ N(0, 1), each point costing :data:`COST` on ``clock``.

    Parameters
    ----------
    clock : FakeClock
        The clock the evaluations move.
    threshold : float
        Where g changes sign (``P(g <= 0) = Phi(-threshold)``).
    vectorized : bool
        Evaluate whole batches (one call a batch) instead of one point a call.
    """

    def g(x, y):
        clock.spend(np.size(x))
        return threshold - x + 0.0 * y

    space = robustrel.ParameterSpace({"x": robustrel.normal(0, 1), "y": robustrel.normal(0, 1)})
    return robustrel.ReliabilityProblem(
        space, robustrel.FunctionLimitState(g, ["x", "y"], vectorized=vectorized))
