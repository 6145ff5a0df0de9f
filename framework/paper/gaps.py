"""The stated tolerances of a reproduction of the paper, and the known reasons for its gaps.

A published number and ours agree when their difference is within the tolerance stated for
that kind of number; the tolerances are fixed from what the paper prints and what the methods
can resolve, never from the gaps themselves:

- **reliability index** (``beta``): within 0.5 % of the paper's, relative (0.005 absolute
  below an index of 1).  The paper prints four significant figures (a rounding of at most
  0.05 %); the converged searches of both examples agree with it within 0.1 %.  0.5 % is ten
  times the rounding: a larger difference is a different answer, not a numerical one.
- **probability** (``p``, ``p_...``): within tolerance when its generalised index
  ``-Phi^-1(p)`` is within 0.5 % of the paper's, by the same rule as an index.  A relative
  tolerance on ``p`` itself would be meaningless in the far tail (``beta`` 6.72 against 6.724
  is already a 3 % difference in ``p``).
- **squared importance factors** (``importance_...``, percent): within 2 points.  The paper
  prints them as whole percents (a rounding of 0.5 point); the rest allows for the gradient
  at the design point, which PROBAN and we compute differently.
- **anything else** (the nominal RMS responses and ``J`` of Table 3, the percentages of the
  text's claims): within 1 %, relative.  These involve no search; the paper prints four
  significant figures (Table 3) or whole percents (the text).

A record outside its tolerance gets a reason: :func:`gap_reason` looks it up in a table of
known reasons (keyed by table, controller, quantity and design point), written from
``docs/reproducing-the-paper.md``.  Where we have no explanation the reason says so and gives
what is known.  A gap that no rule covers gets a generic reason starting with
:data:`GENERIC_REASON_PREFIX`: a gap nobody has looked at yet.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from fnmatch import fnmatchcase
from typing import Any

from robustrel.uncertainty import standard_normal as standard_normal

__all__ = ["GENERIC_REASON_PREFIX", "annotate", "gap_reason", "known_reason",
           "tolerance_text", "within_tolerance"]

#: Relative tolerance of a reliability index (and of a probability's generalised index).
INDEX_TOLERANCE = 0.005
#: Tolerance of a squared importance factor, in percentage points.
IMPORTANCE_POINTS = 2.0
#: Relative tolerance of every other number.
OTHER_TOLERANCE = 0.01
#: The tolerances in one line (for the terminal table).
TOLERANCES = ("reliability index within 0.5 % relative; probability: its generalised index "
              "-Phi^-1(p) within 0.5 % of the paper's; squared importance factors within 2 "
              "percentage points; anything else (nominal RMS, the text's percentages) within "
              "1 % relative. Rows outside are marked [a], [b], ... (reasons under each table).")
#: How the reason of a gap that no rule covers starts.
GENERIC_REASON_PREFIX = "Not yet explained (no known reason recorded"


def _kind(quantity: str) -> str:
    if quantity == "beta":
        return "beta"
    if quantity == "p" or quantity.startswith("p_"):
        return "p"
    if quantity.startswith("importance_"):
        return "importance"
    return "other"


def _index(p: float) -> float:
    return float(-standard_normal.ppf(p))


def _index_within(paper: float, ours: float) -> bool:
    if not (math.isfinite(paper) and math.isfinite(ours)):
        return paper == ours
    return abs(ours - paper) <= INDEX_TOLERANCE * max(abs(paper), 1.0)


def within_tolerance(record: Any) -> bool:
    """Whether a record's value agrees with the paper's within the stated tolerance.

    Parameters
    ----------
    record : Record
        A record of :func:`robustrel.paper.reproduction.reproduce` (``quantity``, ``paper``,
        ``computed``); a value that is not a number (NaN) is never within tolerance.
    """
    paper, ours = float(record.paper), float(record.computed)
    if math.isnan(paper) or math.isnan(ours):
        return False
    kind = _kind(record.quantity)
    if kind == "beta":
        return _index_within(paper, ours)
    if kind == "p":
        return _index_within(_index(paper), _index(ours))
    if kind == "importance":
        return abs(ours - paper) <= IMPORTANCE_POINTS
    return abs(ours - paper) <= OTHER_TOLERANCE * abs(paper)


def tolerance_text(record: Any) -> str:
    """The stated tolerance for a record's kind of number, in words.

    Parameters
    ----------
    record : Record
        A record of :func:`robustrel.paper.reproduction.reproduce`.
    """
    return {"beta": f"reliability index within {100 * INDEX_TOLERANCE:g} % relative",
            "p": f"generalised index -Phi^-1(p) within {100 * INDEX_TOLERANCE:g} % of the "
                 "paper's",
            "importance": f"squared importance factor within {IMPORTANCE_POINTS:g} "
                          "percentage points",
            "other": f"other numbers (nominal RMS responses, the text's percentages) within "
                     f"{100 * OTHER_TOLERANCE:g} % relative"}[_kind(record.quantity)]


Reason = str | Callable[[Any, Sequence[Any]], str]


@dataclass(frozen=True)
class _Rule:
    """A known reason: applies to records matching every pattern (``fnmatch``)."""

    table: str
    controller: str
    quantity: str  # alternatives separated by '|'
    design_point: str
    reason: Reason

    def matches(self, record: Any) -> bool:
        """Whether the rule covers the record."""
        dp = str(record.extra.get("design_point", ""))
        return (fnmatchcase(record.table, self.table)
                and fnmatchcase(record.controller, self.controller)
                and any(fnmatchcase(record.quantity, q) for q in self.quantity.split("|"))
                and fnmatchcase(dp, self.design_point))


def _beta_of(record: Any, siblings: Sequence[Any]) -> Any:
    """The beta record of the same row (the record itself when it is one)."""
    if record.quantity == "beta":
        return record
    for r in siblings:
        if (r.quantity == "beta" and r.table == record.table
                and r.controller == record.controller
                and r.extra.get("design_point") == record.extra.get("design_point")):
            return r
    return None


#: A nominal-RMS change beyond this (percent) is more than compensator differences explain.
COMPENSATOR_RMS_PERCENT = 2.0


def _compensator(record: Any, siblings: Sequence[Any]) -> str:
    beta = _beta_of(record, siblings)
    extra = {} if beta is None else beta.extra
    change = extra.get("rms_change_for_paper_beta_percent")
    cos = extra.get("pattern_cosine")
    point = "the design point is the paper's" + ("" if cos is None else
                                                 f" (importance pattern cosine {cos:.2f})")
    head = point[0].upper() + point[1:]
    if change is None:
        return (head + "; the index differs by more than the stated tolerance, within the "
                "1-1.5 % of nominal RMS that small compensator differences can make elsewhere "
                "(the paper gives its recipe, not its matrices).")
    if abs(change) > COMPENSATOR_RMS_PERCENT:
        return (f"Not explained: {point}, but the paper's index would need a change of "
                f"{change:+.1f} % in the nominal RMS, more than the "
                f"{COMPENSATOR_RMS_PERCENT:g} % that small compensator differences can make.")
    return (f"{head}; a change of {change:+.1f} % in the nominal RMS would give the paper's "
            "index (to first order): within what small differences in the compensator can "
            "make (the paper gives its recipe, not its matrices).")


def _table9_g5000(record: Any, siblings: Sequence[Any]) -> str:
    return (_compensator(record, siblings) + " The text's P(sigma >= 0.30) = 9.631e-2 for this "
            "case disagrees with the table itself.")


def _table10_accel_importance(record: Any, siblings: Sequence[Any]) -> str:
    beta = _beta_of(record, siblings)
    cos = "" if beta is None else f" (pattern cosine {beta.extra.get('pattern_cosine', 0):.2f})"
    worst = max((abs(r.computed - r.paper) for r in siblings
                 if r.table == record.table and r.controller == record.controller
                 and r.quantity.startswith("importance_")), default=abs(record.computed
                                                                        - record.paper))
    return ("Not explained separately: the point is the paper's" + cos + " and its index is "
            "within the 1-1.5 % of nominal RMS that compensator differences can make; the "
            f"factors of the largest contributors differ by up to {worst:.1f} points, which we "
            "attribute to the same compensator differences (not verified).")


def _table8_series_accel(record: Any, siblings: Sequence[Any]) -> str:
    p_is = record.extra.get("importance_sampling_p")
    sampled = "" if p_is is None else f" (p {p_is:.4g})"
    return ("Ours combines all three design points, which are nearly independent: the union "
            "is close to the sum of their probabilities; the paper's series (p 0.01074) adds "
            "little to its first point (0.01033). Importance sampling at the design points "
            f"confirms the larger probability{sampled}.")


def _table9_accel_g200(record: Any, siblings: Sequence[Any]) -> str:
    stab = next((r for r in siblings if r.table == "8" and r.controller == record.controller
                 and r.quantity == "beta" and r.extra.get("design_point") == "series"), None)
    index = "" if stab is None else f" ({stab.computed:.4g}, Table 8)"
    return ("No design point of ours has the paper's importance pattern. Every unstable sample "
            "exceeds every RMS target, so the RMS index cannot exceed the loop's stability "
            f"index{index}; the paper's 3.513 can only be a point on the RMS-growth side with "
            "the instability region left out. The row shows our most probable point.")


def _table9_state_p(record: Any, siblings: Sequence[Any]) -> str:
    beta = _beta_of(record, siblings)
    if beta is None:
        return GENERIC_REASON_PREFIX + ")."
    own = float(standard_normal.cdf(-beta.paper))
    return (f"Read as a misprint: the paper's p is not the probability of its own index "
            f"(Phi(-{beta.paper:.4g}) = {own:.4g}; its {record.paper:.4g} would be an index of "
            f"{_index(record.paper):.3g}, and a second-order correction this large would need "
            f"curvatures the point does not have). Ours has the paper's index ({beta.computed:.4g})"
            " and importance pattern, and the probability that goes with it.")


def _claim_1ms(record: Any, siblings: Sequence[Any]) -> str:
    how = ("kept as designed for 36 ms" if record.quantity.endswith("_kept")
           else "redesigned for 1 ms")
    cap = float(standard_normal.cdf(-10.0))
    return (f"Not reproduced: for a 1 ms mean delay (c.o.v. 10 %) the text gives "
            f"{record.paper:.4g}; ours is {record.computed:.2g} with the compensator {how}, and "
            "crude Monte Carlo of the same model agrees. These loops fail through the mismatch "
            "of the random building with its nominal model (masses and stiffnesses), not "
            "through the delay, whose importance is 0 at their design points; even without any "
            "delay the acceleration LQG fails that often. The paper's numbers look like the "
            "probability of the Gaussian delay itself turning negative, P(tau < 0) = Phi(-10) = "
            f"{cap:.3g} (gamma 5000 within 2 %; gamma 200's index of 12.1 lies beyond it), as if "
            "only the delay were random; we have no reading that gives them with the building "
            "random.")


_SERIES_IMPORTANCE = (
    "The paper does not define its series importance factors (PROBAN's); ours are the squares "
    "of the series system's sensitivity direction, alpha_sys ~ -d beta_sys / d mu "
    "(robustrel.reliability.series_system.series_system), each point's direction weighted by "
    "its share of the "
    "slope of the union's probability. The paper's are not a mean of its own points' squared "
    "factors either (state feedback: m2 8 % in the series against 6 % at both points).")

_RULES: tuple[_Rule, ...] = (
    _Rule("5", "phase", "beta|p", "*",
          "A second design point that the paper does not list (on the road to instability, "
          "through the nested failure mode): the series system over both gives 0.004123 "
          "against the paper's single-point 0.003261."),
    _Rule("5", "kalman", "beta|p", "*",
          "A second design point that the paper does not list: the series system over both "
          "gives 3.8795e-4 against the paper's single-point 3.83e-4."),
    _Rule("6", "kalman", "importance_*", "*",
          "Read as a misprint: the paper's Kalman-row factors (21 % delay, 78 % mass) disagree "
          "with the other rows' pattern while its index agrees; the text also gives 6.320e-4 "
          "for that row against the table's 7.55e-4."),
    _Rule("8", "accel_feedback_g200", "beta|p", "series", _table8_series_accel),
    _Rule("8", "accel_feedback_g200", "importance_*", "series",
          _SERIES_IMPORTANCE + " Here ours also spreads over all three design points, the "
          "paper's is nearly its first point's."),
    _Rule("8", "*", "importance_*", "series", _SERIES_IMPORTANCE),
    _Rule("9", "accel_feedback_g200", "*", "*", _table9_accel_g200),
    _Rule("9", "accel_feedback_g5000", "beta|p", "*", _table9_g5000),
    _Rule("9", "state_feedback_g200", "p", "*", _table9_state_p),
    _Rule("9", "state_feedback_g200", "beta", "*", _compensator),
    _Rule("10", "accel_feedback_*", "beta|p", "*", _compensator),
    _Rule("10", "accel_feedback_g200", "importance_*", "*", _table10_accel_importance),
    _Rule("text", "accel_feedback_*", "p_instability_tau_1ms_*", "*", _claim_1ms),
)


def known_reason(record: Any, siblings: Sequence[Any] = ()) -> str | None:
    """The recorded reason for a record's gap, or None when no rule covers it.

    Parameters
    ----------
    record : Record
        A record of :func:`robustrel.paper.reproduction.reproduce`.
    siblings : sequence of Record
        The other records of the reproduction (a probability's reason may quote its index).
    """
    for rule in _RULES:
        if rule.matches(record):
            if isinstance(rule.reason, str):
                return rule.reason
            return rule.reason(record, siblings)
    return None


def gap_reason(record: Any, siblings: Sequence[Any] = ()) -> str:
    """The reason for a record's gap: the known one, or a generic one saying it is unexplained.

    Parameters
    ----------
    record : Record
        A record of :func:`robustrel.paper.reproduction.reproduce`.
    siblings : sequence of Record
        The other records of the reproduction (a probability's reason may quote its index).
    """
    reason = known_reason(record, siblings)
    if reason:
        return reason
    return (f"{GENERIC_REASON_PREFIX} for table {record.table}, {record.controller}, "
            f"{record.quantity}): ours {record.computed:.4g} against the paper's "
            f"{record.paper:.4g}, outside the stated tolerance ({tolerance_text(record)}).")


#: The method whose answers the recorded reasons explain (the paper's own).
REASONS_METHOD = "sorm"


def _other_method(record: Any, method: str) -> str:
    return (f"The paper's numbers are SORM's (PROBAN's); these are the back-end {method!r}'s, "
            "which differ from SORM by what that method leaves out or adds (FORM: the "
            "curvature at the design point; a sampler: its own error and every design point). "
            "The reasons "
            f"recorded for the {REASONS_METHOD!r} reproduction do not apply; rerun with "
            f"--method {REASONS_METHOD} to read them.")


def annotate(records: Sequence[Any], method: str = REASONS_METHOD) -> None:
    """Add ``within_tolerance``, ``tolerance`` and, outside it, ``gap_reason`` to each record's
    ``extra`` (in place).

    Parameters
    ----------
    records : sequence of Record
        The records of a reproduction.
    method : str
        The back-end of its analyses: the recorded reasons explain SORM's answers, so the
        analyses' gaps of another method get a reason saying so.
    """
    for r in records:
        ok = within_tolerance(r)
        r.extra["within_tolerance"] = ok
        r.extra["tolerance"] = tolerance_text(r)
        if ok:
            continue
        analysed = _kind(r.quantity) != "other"  # an index, a probability or a factor
        r.extra["gap_reason"] = (_other_method(r, method)
                                 if analysed and method != REASONS_METHOD
                                 else gap_reason(r, records))
