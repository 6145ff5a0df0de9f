"""Run many back-ends on one problem and say where they agree.

:func:`compare` gives every capable back-end the same problem, keeps each answer (or the error
that stopped it: one back-end that raises does not lose the others' results), and marks each row
as agreeing or not with the consensus.  The consensus is the in-house reference back-end (SORM by
default) when it converged, otherwise the median index of the converged answers; nothing is
averaged away: a back-end that disagrees keeps its own number and is flagged.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from robustrel.errors import AnalysisError, RobustrelError
from robustrel.reliability.backend import Backend
from robustrel.reliability.isolation import run_isolated
from robustrel.reliability.problem import ReliabilityProblem
from robustrel.reliability.registry import get_registry
from robustrel.reliability.results import ReliabilityResult
from robustrel.uncertainty import standard_normal as standard_normal

__all__ = ["AGREEMENT_CLASSES", "ComparisonInterrupted", "ComparisonRow", "agreement",
           "agreement_class", "compare", "judge", "to_dataframe"]

#: Relative tolerance on beta for back-ends that do not sample (FORM, SORM, surrogates).
BETA_TOLERANCE = 0.03
#: Relative tolerance on p for sampling back-ends whose interval misses the consensus.
SAMPLING_TOLERANCE = 0.10
#: How a row stands against the consensus: it agrees; its sampled interval holds the consensus
#: but the answer did not reach its own precision (more samples would tell); it disagrees (a
#: converged answer off the consensus, or an untrusted one that does not hold it); it failed
#: (an error, or no answer).
AGREEMENT_CLASSES = ("agrees", "consistent but underpowered", "disagrees", "failed")


@dataclass(frozen=True)
class ComparisonRow:
    """One back-end's answer to one problem, with its agreement flag.

    Attributes
    ----------
    case : mapping
        Labels of the problem (controller, limit state).
    backend, method, status : str
        Who answered, how, and how well.
    probability, beta : float or None
        The answer (None for an error).
    ci_low, ci_high : float or None
        Its interval, where sampled.
    n_evaluations : int or None
        Its cost.
    wall_s : float
        Its wall time.
    agrees : bool
        Whether it agrees with the consensus.
    message : str
        Why not, or what went wrong.
    result : ReliabilityResult or None
        The whole result.
    agreement : str
        Its class in :data:`AGREEMENT_CLASSES` (from ``agrees`` and ``status`` when not given).
    """

    case: Mapping[str, str]
    backend: str
    method: str
    status: str
    probability: float | None
    beta: float | None
    ci_low: float | None
    ci_high: float | None
    n_evaluations: int | None
    wall_s: float
    agrees: bool
    message: str
    result: ReliabilityResult | None = field(default=None, repr=False, compare=False)
    agreement: str = ""

    def __post_init__(self) -> None:
        if not self.agreement:  # a row built without its class: from its flag and status
            kind = ("failed" if self.status in ("error", "failed")
                    else "agrees" if self.agrees else "disagrees")
            object.__setattr__(self, "agreement", kind)
        if self.agreement not in AGREEMENT_CLASSES:
            raise ValueError(f"agreement must be one of {AGREEMENT_CLASSES}, got "
                             f"{self.agreement!r}")

    def to_dict(self) -> dict[str, Any]:
        """JSON record (case keys first)."""
        d = dict(self.case)

        def num(v: float | None) -> float | str | None:
            if v is None or math.isfinite(v):
                return v
            if math.isnan(v):  # as robustrel.reliability.results writes it
                return "nan"
            return "inf" if v > 0 else "-inf"

        d.update(backend=self.backend, method=self.method, status=self.status,
                 probability=num(self.probability), beta=num(self.beta),
                 ci_low=num(self.ci_low), ci_high=num(self.ci_high),
                 n_evaluations=self.n_evaluations, wall_s=round(self.wall_s, 4),
                 agrees=self.agrees, agreement=self.agreement, message=self.message)
        return d


def agreement(result: ReliabilityResult, reference: ReliabilityResult) -> tuple[bool, str]:
    """Whether ``result`` agrees with ``reference``, and why not.

    Sampled answers agree when the reference probability lies in their interval or within 10 %;
    the others when beta is within 3 %.  A first-order answer is compared like with like, with
    the reference's own first-order index where it reports one (the FORM-to-SORM difference is
    curvature, not disagreement).  An answer whose status is not ``converged`` does not agree
    (it says itself that it cannot be trusted).

    Parameters
    ----------
    result : ReliabilityResult
        The answer judged.
    reference : ReliabilityResult
        The consensus.
    """
    if result.status != "converged":
        return False, f"status {result.status}"
    p, b = reference.failure_probability, reference.beta
    form_p = reference.approximations.get("form")
    if result.method == "FORM" and result.ci is None and form_p:
        b_form = float(-standard_normal.ppf(form_p))
        if abs(result.beta - b_form) <= BETA_TOLERANCE * abs(b_form):
            return True, ""
        return False, (f"beta = {result.beta:.4g} differs from the consensus FORM index "
                       f"{b_form:.4g} by > 3 %")
    if result.ci is not None:
        lo, hi = result.ci
        if lo <= p <= hi or abs(result.failure_probability - p) <= SAMPLING_TOLERANCE * p:
            return True, ""
        return False, (f"p = {result.failure_probability:.4g}, interval [{lo:.3g}, {hi:.3g}] "
                       f"excludes the consensus {p:.4g}")
    if abs(result.beta - b) <= BETA_TOLERANCE * abs(b):
        return True, ""
    return False, f"beta = {result.beta:.4g} differs from the consensus {b:.4g} by > 3 %"


def agreement_class(result: ReliabilityResult, reference: ReliabilityResult | None
                    ) -> tuple[str, str]:
    """The class of :data:`AGREEMENT_CLASSES` of ``result`` against ``reference``, and why.

    A sampled answer whose interval holds the consensus never ``disagrees``: converged, it
    ``agrees``; short of its own precision (its status not ``converged``), it is ``consistent
    but underpowered``.

    Parameters
    ----------
    result : ReliabilityResult
        The answer judged.
    reference : ReliabilityResult or None
        The consensus (None when no back-end gave a converged answer).
    """
    if result.status == "failed" or not math.isfinite(result.failure_probability):
        return "failed", f"status {result.status}"
    if reference is None:
        return "disagrees", "no converged answer to compare with"
    agrees, why = agreement(result, reference)
    if agrees:
        return "agrees", ""
    p = reference.failure_probability
    if result.ci is not None and result.ci[0] <= p <= result.ci[1]:
        return "consistent but underpowered", (
            f"its interval [{result.ci[0]:.3g}, {result.ci[1]:.3g}] holds the consensus "
            f"{p:.4g}, but it is {result.status}: more samples would tell")
    return "disagrees", why


def _consensus(results: Mapping[str, ReliabilityResult],
               reference: str) -> ReliabilityResult | None:
    ref = results.get(reference)
    if ref is not None and ref.status == "converged":
        return ref
    ok = [r for r in results.values() if r.status == "converged" and math.isfinite(r.beta)]
    if not ok:
        return None
    return sorted(ok, key=lambda r: r.beta)[len(ok) // 2]


class ComparisonInterrupted(KeyboardInterrupt):
    """A comparison stopped by SIGINT (Ctrl-C); it carries the rows that had finished.

    Parameters
    ----------
    rows : list of ComparisonRow
        The finished rows, then one error row for the back-end that was running.
    """

    def __init__(self, rows: list[ComparisonRow]) -> None:
        super().__init__(f"comparison interrupted after {len(rows)} rows")
        self.rows = rows


def _failure(exc: BaseException, name: str) -> tuple[str, str]:
    """(kind, text) of an exception that cost back-end ``name`` its row; the text names it."""
    kind = getattr(exc, "error_type", "") or type(exc).__name__
    text = str(exc) or repr(exc)
    return kind, text if repr(name) in text else f"back-end {name!r}: {text}"


def _run_one(item: Backend | str, problem: ReliabilityProblem, seed: int | None,
             timeout_s: float | None) -> ReliabilityResult:
    """One back-end's answer, in-process or (with a timeout) in its own worker process."""
    backend = get_registry().create(item) if isinstance(item, str) else item
    if timeout_s is None:
        result = backend.analyze(problem, seed=seed)
    else:
        result = run_isolated(backend, problem, seed=seed, timeout_s=timeout_s)
    if not isinstance(result, ReliabilityResult):
        raise AnalysisError(f"back-end {backend.name!r} returned {type(result).__name__}, not "
                            "a ReliabilityResult: fix its _analyze")
    return result


def compare(problem: ReliabilityProblem, backends: Iterable[Backend | str] | None = None, *,
            case: Mapping[str, str] | None = None, reference: str = "sorm",
            seed: int | None = 0, timeout_s: float | None = None) -> list[ComparisonRow]:
    """Answer one problem with every back-end and flag disagreements.

    A back-end that raises, returns something that is not a result, or (with ``timeout_s``)
    hangs or crashes its worker costs only its own row (status ``error``).

    Parameters
    ----------
    problem : ReliabilityProblem
        The problem every back-end answers.
    backends : iterable of Backend or str, optional
        Back-end instances or registered names; all registered back-ends by default.
    case : mapping, optional
        Labels copied into every row (e.g. controller and limit state).
    reference : str
        Name of the back-end whose converged answer is the consensus.
    seed : int, optional
        Seed handed to every back-end.
    timeout_s : float, optional
        Deadline of each back-end in seconds.  ``None`` (default) runs them in this process;
        a number runs each in a forked worker process that is killed at the deadline.

    Raises
    ------
    ComparisonInterrupted
        On SIGINT (a ``KeyboardInterrupt``), with the rows finished so far.
    """
    items: Sequence[Backend | str] = (list(backends) if backends is not None
                                      else get_registry().names())
    results: dict[str, ReliabilityResult] = {}
    failures: dict[str, tuple[str, str, float]] = {}
    order: list[str] = []
    for item in items:
        t0 = time.perf_counter()
        name = item if isinstance(item, str) else item.name
        order.append(name)
        try:
            results[name] = _run_one(item, problem, seed, timeout_s)
        except KeyboardInterrupt:
            failures[name] = ("KeyboardInterrupt", "interrupted before it finished",
                              time.perf_counter() - t0)
            raise ComparisonInterrupted(_rows(order, results, failures, case,
                                              reference)) from None
        except Exception as exc:
            partial = getattr(exc, "result", None)
            if isinstance(exc, RobustrelError) and isinstance(partial, ReliabilityResult):
                results[name] = partial
            else:
                failures[name] = (*_failure(exc, name), time.perf_counter() - t0)
    return _rows(order, results, failures, case, reference)


def judge(order: Sequence[str], results: Mapping[str, ReliabilityResult],
          failures: Mapping[str, tuple[str, str, float]] | None = None, *,
          case: Mapping[str, str] | None = None, reference: str = "sorm") -> list[ComparisonRow]:
    """Rows of answers obtained elsewhere (a problem file's run), classed as :func:`compare`
    classes its own.

    Parameters
    ----------
    order : sequence of str
        The back-ends' names, in the order of the rows.
    results : mapping name -> ReliabilityResult
        Their answers.
    failures : mapping name -> (kind, message, wall seconds), optional
        The back-ends that gave no answer, and why.
    case : mapping, optional
        Labels copied into every row.
    reference : str
        Name of the back-end whose converged answer is the consensus.
    """
    return _rows(order, results, failures or {}, case, reference)


def _rows(order: Sequence[str], results: Mapping[str, ReliabilityResult],
          failures: Mapping[str, tuple[str, str, float]], case: Mapping[str, str] | None,
          reference: str) -> list[ComparisonRow]:
    ref = _consensus(results, reference)
    rows = []
    for name in order:
        if name in failures:
            kind, text, wall = failures[name]
            rows.append(ComparisonRow(
                case=dict(case or {}), backend=name, method="", status="error",
                probability=None, beta=None, ci_low=None, ci_high=None, n_evaluations=None,
                wall_s=wall, agrees=False, message=f"{kind}: {text}"))
            continue
        r = results[name]
        kind, why = agreement_class(r, ref)
        agrees = kind == "agrees"
        notes = [why] if why else []
        if not agrees or r.status != "converged":
            notes += list(r.messages[-2:])
        rows.append(ComparisonRow(
            case=dict(case or {}), backend=name, method=r.method, status=r.status,
            probability=r.failure_probability, beta=r.beta,
            ci_low=None if r.ci is None else r.ci[0], ci_high=None if r.ci is None else r.ci[1],
            n_evaluations=r.n_evaluations, wall_s=r.elapsed_s, agrees=agrees,
            message="; ".join(notes), result=r, agreement=kind))
    return rows


def sampling_notes(rows: Sequence[ComparisonRow]) -> list[str]:
    """Warn when converged crude Monte Carlo disagrees with the design-point consensus.

    Crude Monte Carlo is unbiased over the whole failure domain, whereas a design-point method
    (and any sampling centred on its points) sees the neighbourhood of the points it found: such
    a pattern usually means the consensus missed part of the failure domain (for instance a
    second design point).  Every converged sampled estimate that disagrees must agree with the
    others, and at least one of them must be crude Monte Carlo.
    """
    sampled = [r for r in rows if r.result is not None and r.result.ci is not None
               and r.status == "converged" and r.probability]
    dissent = [r for r in sampled if not r.agrees]
    notes = []
    if dissent and any(r.method == "MCS" for r in dissent):
        lo = max(r.ci_low or 0.0 for r in dissent)
        hi = min(r.ci_high or 1.0 for r in dissent)
        if lo <= hi:
            names = ", ".join(r.backend for r in dissent)
            notes.append(
                f"converged sampling estimates ({names}) agree with each other, on "
                f"[{lo:.3g}, {hi:.3g}], and not with the consensus: the design-point methods "
                "may miss part of the failure domain (e.g. a second design point)")
    return notes


def to_dataframe(rows: Sequence[ComparisonRow]) -> Any:
    """The rows as a pandas DataFrame, one row each: the case's labels, then backend, method,
    status, probability, beta, ci_low, ci_high, n_evaluations, wall_s, agrees, agreement and
    message
    (missing numbers are NaN; pandas, extra ``pandas``, is imported only here).

    Parameters
    ----------
    rows : sequence of ComparisonRow
        The rows of :func:`compare`.
    """
    import pandas as pd

    columns = ["backend", "method", "status", "probability", "beta", "ci_low", "ci_high",
               "n_evaluations", "wall_s", "agrees", "agreement", "message"]
    cases = list(dict.fromkeys(k for r in rows for k in r.case))
    records = []
    for r in rows:
        rec: dict[str, Any] = {k: r.case.get(k, "") for k in cases}
        rec.update({c: getattr(r, c) for c in columns})
        for c in ("probability", "beta", "ci_low", "ci_high", "n_evaluations"):
            rec[c] = math.nan if rec[c] is None else rec[c]
        records.append(rec)
    return pd.DataFrame(records, columns=cases + columns)
