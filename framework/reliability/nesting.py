"""Failure sets that nest: an RMS limit state's failure set holds the loop's instability set.

Every unstable sample exceeds any RMS target (its stationary RMS is unbounded), so for the same
loop and the same parameters ``P(RMS > b) >= P(instability)``.  Two answers that break this
inequality beyond what their intervals allow cannot both be right, whatever the paper printed:
:func:`check_nesting` finds such pairs among the answers a run, a comparison or a reproduction
holds, so that a report flags them as ours.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from robustrel.limit_states.limit_state import LimitState
from robustrel.limit_states.stability import Stability
from robustrel.reliability.results import ReliabilityResult

__all__ = ["NestingCheck", "check_nesting"]


@dataclass(frozen=True)
class NestingCheck:
    """One pair of answers whose failure sets nest, and whether their probabilities do.

    Attributes
    ----------
    outer, inner : str
        Names of the outer (RMS) and inner (stability) limit states.
    backend : str
        The back-end that gave both answers.
    outer_probability, inner_probability : float
        The two answers.
    outer_interval, inner_interval : (float, float) or None
        Their intervals, where sampled.
    holds : bool
        False when the outer answer lies below the inner one beyond their intervals.
    message : str
        The finding in one sentence.
    """

    outer: str
    inner: str
    backend: str
    outer_probability: float
    inner_probability: float
    outer_interval: tuple[float, float] | None
    inner_interval: tuple[float, float] | None
    holds: bool
    message: str


def _same_loop(outer: LimitState, inner: LimitState) -> bool:
    """Whether ``inner`` is the stability of the loop whose instability ``outer`` contains."""
    nested = outer.nested_failure_modes()
    return (isinstance(nested, Stability) and isinstance(inner, Stability)
            and getattr(inner, "loop", None) is getattr(nested, "loop", None))


def _bounds(result: ReliabilityResult) -> tuple[float, float]:
    """The lowest and highest probability an answer allows: its interval, or the point."""
    p = result.failure_probability
    if result.ci is None:
        return p, p
    return min(result.ci[0], p), max(result.ci[1], p)


def check_nesting(answers: Sequence[tuple[str, LimitState, ReliabilityResult]]
                  ) -> list[NestingCheck]:
    """Check ``P(outer) >= P(inner)`` for every pair of answers of one back-end whose failure
    sets nest.

    Parameters
    ----------
    answers : sequence of (name, limit state, result)
        The answers held, each with the name of its limit state and the limit state itself
        (as built in this process: pairs are found by the identity of their loop).  Failed
        answers are left out.

    Returns
    -------
    list of NestingCheck
        One per nested pair, in the order of the outer answers.
    """
    held = [(n, ls, r) for n, ls, r in answers
            if r.status != "failed" and math.isfinite(r.failure_probability)]
    checks = []
    for o_name, o_ls, o_res in held:
        for i_name, i_ls, i_res in held:
            if o_res.backend != i_res.backend or o_ls is i_ls or not _same_loop(o_ls, i_ls):
                continue
            o_hi, i_lo = _bounds(o_res)[1], _bounds(i_res)[0]
            holds = o_hi >= i_lo
            po, pi = o_res.failure_probability, i_res.failure_probability
            verdict = ("holds" if holds else
                       "is broken beyond the answers' intervals: an error of the analysis, "
                       "not of the model (every unstable sample exceeds any RMS target)")
            checks.append(NestingCheck(
                outer=o_name, inner=i_name, backend=o_res.backend, outer_probability=po,
                inner_probability=pi, outer_interval=o_res.ci, inner_interval=i_res.ci,
                holds=holds,
                message=f"{o_res.backend}: P({o_name}) = {po:.4g} >= P({i_name}) = {pi:.4g} "
                        f"{verdict}"))
    return checks
