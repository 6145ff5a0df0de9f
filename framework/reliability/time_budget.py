"""The time budget of a sampling analysis (``max_time_s``): its clock, the size of each batch,
and when the time is out.

With a time budget the batches are sized to the clock: the first holds one point, and each
later one is sized from the measured cost per point to take at most a quarter of the time left
(and at most ten times the previous one), so that a slow, unvectorised limit state overruns the
budget by at most one such batch.  The clock is ``time.perf_counter``, read here only; nothing
else in robustrel's analyses reads the clock, and only when a user asks for a budget.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator
from typing import Any

from robustrel.errors import ModelError

__all__ = ["BATCH_TIME_SHARE", "TimeBudget", "check_time_budget"]

#: Points of the first batch of a run with a time budget (its cost per point is not yet known).
FIRST_TIMED_BATCH = 1
#: Largest growth of a timed batch over the previous one (the cost per point may grow).
BATCH_GROWTH = 10
#: Share of the time left that one timed batch is sized to take.
BATCH_TIME_SHARE = 0.25
#: Smallest cost per point (s) a timed batch is sized by (a batch timed at zero must not size
#: the next one by a division by zero).
MIN_POINT_SECONDS = 1e-12


def check_time_budget(max_time_s: float | None) -> None:
    """Raise a :class:`ModelError` naming ``max_time_s`` unless it is ``None`` or a number > 0.

    Parameters
    ----------
    max_time_s : float or None
        Wall-clock budget of an analysis, seconds.
    """
    if max_time_s is None:
        return
    if (isinstance(max_time_s, bool) or not isinstance(max_time_s, int | float)
            or not max_time_s > 0):
        raise ModelError(f"max_time_s must be a number of seconds > 0 or None, got "
                         f"{max_time_s!r}")


class TimeBudget:
    """The wall clock of a sampling run: sizes its batches and says when the time is out.

    The clock starts at construction, so work done before the sampling (a design-point search)
    is charged to the budget.

    Parameters
    ----------
    max_time_s : float or None
        Budget in seconds; ``None`` for no time budget (batches are then ``batch_size``).
    batch_size : int
        Largest batch.
    """

    def __init__(self, max_time_s: float | None, batch_size: int) -> None:
        check_time_budget(max_time_s)
        self.max_time_s = None if max_time_s is None else float(max_time_s)
        self.batch_size = int(batch_size)
        self.start = time.perf_counter()
        self.points = 0
        self.seconds = 0.0
        self.last = 0
        self.ran_out = False

    @property
    def elapsed(self) -> float:
        """Seconds since the clock started."""
        return time.perf_counter() - self.start

    @property
    def remaining(self) -> float:
        """Seconds left (``inf`` without a budget; negative once overrun)."""
        return math.inf if self.max_time_s is None else self.max_time_s - self.elapsed

    def per_point(self) -> float | None:
        """Measured seconds per sampled point, ``None`` before the first batch."""
        return self.seconds / self.points if self.points else None

    def next_batch(self, samples_left: int) -> int:
        """Size of the next batch.

        Parameters
        ----------
        samples_left : int
            What is left of the sample budget.
        """
        cap = max(1, min(self.batch_size, int(samples_left)))
        cost = self.per_point()
        if self.max_time_s is None:
            return cap
        if cost is None:
            return min(cap, FIRST_TIMED_BATCH)
        return min(self.block_for(cost, cap), BATCH_GROWTH * self.last)

    def block_for(self, cost: float, cap: int) -> int:
        """The largest block of at most ``cap`` points (at least one) that takes at most
        :data:`BATCH_TIME_SHARE` of the time left at ``cost`` seconds a point.

        Parameters
        ----------
        cost : float
            Seconds a point.
        cap : int
            The largest block.
        """
        fit = BATCH_TIME_SHARE * max(self.remaining, 0.0) / max(cost, MIN_POINT_SECONDS)
        return int(max(1, min(cap, fit)))

    @contextlib.contextmanager
    def batch(self, points: int) -> Iterator[None]:
        """Time the block of code that evaluates a batch of ``points``, and charge it.

        Parameters
        ----------
        points : int
            The batch's points.
        """
        t0 = time.perf_counter()
        yield
        self.record(points, time.perf_counter() - t0)

    def record(self, points: int, seconds: float) -> None:
        """Charge one batch.

        Parameters
        ----------
        points : int
            Points in the batch.
        seconds : float
            Its wall time.
        """
        self.points += int(points)
        self.seconds += float(seconds)
        self.last = int(points)

    def out(self) -> bool:
        """Whether the time is out (remembered in ``ran_out``); always False without a budget."""
        if self.max_time_s is not None and self.remaining <= 0:
            self.ran_out = True
        return self.ran_out

    def message(self, n: int) -> str:
        """The head of the message of a run the clock stopped.

        Parameters
        ----------
        n : int
            Samples drawn.
        """
        return f"time budget of {self.max_time_s:g} s ran out after {n} samples"

    def diagnostics(self) -> dict[str, Any]:
        """What the clock saw, for a result's diagnostics."""
        return {"max_time_s": self.max_time_s, "time_budget_exhausted": self.ran_out,
                "sampling_s": self.seconds, "per_point_s": self.per_point()}
