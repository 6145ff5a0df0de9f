"""Run many back-ends on one problem and say where they agree.

:func:`compare` gives every capable back-end the same problem, keeps each answer (or the error
that stopped it: one back-end that raises does not lose the others' results), and classes each
row against a consensus built from evidence (:class:`Consensus`): the intersection of the
confidence intervals of the sampling answers that passed their checks.  A design-point answer
or a surrogate agrees when its probability lies in that interval (within
:data:`BETA_TOLERANCE` in beta); a sampling answer when its interval overlaps the intersection
of the *others'* intervals.  An answer with nothing independent to be judged against (no
interval, only its own, or only answers of its own method family) is ``unchecked``, never
``agrees``; sampling answers whose intervals have no common value leave every verdict
``unchecked``.  Nothing is averaged away: a back-end that disagrees keeps its own number and is
flagged, with the reason in its row's ``message``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robustrel.errors import AnalysisError, RobustrelError
from robustrel.execution.executors import Executor
from robustrel.limit_states.stability import Stability
from robustrel.reliability.backend import Backend
from robustrel.reliability.estimators import beta_from_probability, clopper_pearson
from robustrel.reliability.isolation import run_isolated
from robustrel.reliability.nesting import NestingCheck, check_nesting
from robustrel.reliability.problem import ReliabilityProblem
from robustrel.reliability.registry import get_registry
from robustrel.reliability.results import ReliabilityResult

__all__ = ["AGREEMENT_CLASSES", "BETA_TOLERANCE", "ComparisonInterrupted", "ComparisonRow",
           "Consensus", "Evidence", "agreement", "agreement_class", "compare", "compare_cases",
           "consensus", "consensus_notes", "evidence_of", "judge", "method_family",
           "nesting_checks", "rows_consensus", "to_dataframe"]

#: Relative tolerance on beta of an answer without an interval (FORM, SORM, a surrogate)
#: against the consensus interval: 3 % in beta is a factor of about 1.3 in p at beta = 3, what
#: an approximate index is read to (beyond it a FORM answer usually misses curvature).
BETA_TOLERANCE = 0.03
#: Confidence of the interval a crude Monte Carlo count is judged on (Clopper-Pearson), the same
#: for every back-end, so that one count gets one verdict.
COUNT_CONFIDENCE = 0.95
#: How a row stands against the consensus: it agrees; its sampled interval overlaps the
#: consensus but the answer did not reach its own precision (more samples would tell); it
#: disagrees (off the consensus, or an untrusted answer without an interval); it is unchecked
#: (nothing independent to judge it against); it failed (an error, or no answer).
AGREEMENT_CLASSES = ("agrees", "consistent but underpowered", "disagrees", "unchecked",
                     "failed")
#: The method family of each method: answers of one family share their assumptions, so
#: agreement among them checks the implementations, not the method.
METHOD_FAMILIES = {"FORM": "design point", "SORM": "design point", "MCS": "crude Monte Carlo",
                   "IS": "importance sampling", "SUBSET": "subset sampling",
                   "PCE": "surrogate"}


def method_family(method: str) -> str:
    """The family of ``method`` (:data:`METHOD_FAMILIES`; an unknown method is its own).

    Parameters
    ----------
    method : str
        A result's ``method`` (``"FORM"``, ``"MCS"``, ...).
    """
    return METHOD_FAMILIES.get(str(method).upper(), str(method))


def _g(v: float) -> str:
    """Three significant digits, in exponent form outside [1e-3, 1e5) (as the reports write
    numbers)."""
    if v == 0 or not math.isfinite(v):
        return f"{v:g}"
    return f"{v:.3g}" if 1e-3 <= abs(v) < 1e5 else f"{v:.2e}"


def _iv(interval: tuple[float, float]) -> str:
    return f"[{_g(interval[0])}, {_g(interval[1])}]"


@dataclass(frozen=True)
class Evidence:
    """One sampled answer's interval as the consensus reads it.

    Attributes
    ----------
    backend : str
        Who answered.
    family : str
        Its method family (:func:`method_family`).
    interval : (float, float)
        The interval judged on: for crude Monte Carlo the Clopper-Pearson interval of its count
        (at :data:`COUNT_CONFIDENCE`, whatever the back-end reported), else its own interval
        widened to hold its estimate.
    converged : bool
        Whether the answer passed its checks (only those make the consensus).
    basis : str
        Where the interval comes from, in words (empty: the back-end's own interval).
    """

    backend: str
    family: str
    interval: tuple[float, float]
    converged: bool
    basis: str = ""


def _count(result: ReliabilityResult) -> tuple[int, int] | None:
    """(failures, samples) of a crude Monte Carlo answer, where its diagnostics give them."""
    if method_family(result.method) != "crude Monte Carlo":
        return None
    n, k = result.diagnostics.get("n_samples"), result.diagnostics.get("n_failures")
    try:
        n = int(n)
        k = int(k) if k is not None else round(result.failure_probability * n)
    except (TypeError, ValueError, OverflowError):
        return None
    if n < 1 or not 0 <= k <= n or abs(k - result.failure_probability * n) > 1e-6 * n + 1e-9:
        return None
    return k, n


def evidence_of(result: ReliabilityResult, name: str | None = None) -> Evidence | None:
    """The interval a sampled answer is judged on, or None for an answer without one.

    Parameters
    ----------
    result : ReliabilityResult
        The answer.
    name : str, optional
        Its back-end's name in the comparison (``result.backend`` by default).
    """
    p = result.failure_probability
    if result.ci is None or result.status == "failed" or not math.isfinite(p):
        return None
    counted = _count(result)
    if counted is not None:
        k, n = counted
        interval = clopper_pearson(k, n, COUNT_CONFIDENCE)
        basis = f"{k} failures in {n} samples, Clopper-Pearson at {COUNT_CONFIDENCE:.0%}"
    else:
        lo, hi = result.ci
        if not (math.isfinite(lo) and math.isfinite(hi)):
            return None
        interval, basis = (min(lo, p), max(hi, p)), ""
    return Evidence(name or result.backend, method_family(result.method), interval,
                    result.status == "converged", basis)


@dataclass(frozen=True)
class Consensus:
    """The evidence a comparison judges against: the intervals of the sampling answers that
    passed their checks, and their intersection.

    Attributes
    ----------
    evidence : tuple of Evidence
        The converged sampled answers' intervals.
    """

    evidence: tuple[Evidence, ...] = ()

    @property
    def interval(self) -> tuple[float, float] | None:
        """The intersection of the intervals; None with no evidence or none in common."""
        if not self.evidence:
            return None
        lo = max(e.interval[0] for e in self.evidence)
        hi = min(e.interval[1] for e in self.evidence)
        return (lo, hi) if lo <= hi else None

    @property
    def members(self) -> tuple[str, ...]:
        """The back-ends whose intervals make it."""
        return tuple(e.backend for e in self.evidence)

    @property
    def disjoint(self) -> bool:
        """True when the sampling answers disagree among themselves (no common value)."""
        return bool(self.evidence) and self.interval is None

    def without(self, backend: str) -> Consensus:
        """The consensus of the others: an answer is never judged by its own interval.

        Parameters
        ----------
        backend : str
            The back-end left out.
        """
        return Consensus(tuple(e for e in self.evidence if e.backend != backend))

    def _listing(self) -> str:
        return ", ".join(f"{e.backend} {_iv(e.interval)}" + (f" ({e.basis})" if e.basis else "")
                         for e in self.evidence)

    @property
    def message(self) -> str:
        """The consensus in one sentence."""
        if not self.evidence:
            return ("no consensus: no sampling answer passed its checks (converged, with a "
                    "confidence interval)")
        if self.interval is None:
            return ("no consensus: the sampling answers that passed their checks disagree "
                    f"among themselves, their intervals have no common value ({self._listing()})")
        if len(self.evidence) == 1:
            (only,) = self.evidence
            basis = f" ({only.basis})" if only.basis else ""
            return (f"consensus {_iv(self.interval)}: the interval of {only.backend}{basis}, the "
                    "only sampling answer that passed its checks")
        return (f"consensus {_iv(self.interval)}: the intersection of the intervals of the "
                f"sampling answers that passed their checks ({self._listing()})")


def consensus(results: Mapping[str, ReliabilityResult]) -> Consensus:
    """The consensus of a comparison's answers: the intervals of its converged sampled ones.

    Parameters
    ----------
    results : mapping name -> ReliabilityResult
        The answers, by back-end name.
    """
    found = [evidence_of(r, name) for name, r in results.items()]
    return Consensus(tuple(e for e in found if e is not None and e.converged))


def rows_consensus(rows: Sequence[ComparisonRow]) -> Consensus:
    """The consensus of one case's rows, as :func:`compare` built it (rows without a result, or
    whose status was changed from their result's, are left out).

    Parameters
    ----------
    rows : sequence of ComparisonRow
        The rows of one case.
    """
    return consensus({r.backend: r.result for r in rows
                      if r.result is not None and r.status == r.result.status})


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


def _failed(result: ReliabilityResult) -> str:
    """Why ``result`` is no answer at all, or "" when it is one."""
    if result.status == "failed":
        return "status failed: no answer"
    if math.isnan(result.failure_probability) or math.isnan(result.beta):
        return f"status {result.status}, but no probability (NaN)"
    return ""


def _sampled_verdict(result: ReliabilityResult, mine: Evidence, against: tuple[float, float],
                     whom: str) -> tuple[str, str]:
    """An interval against the others' consensus: overlapping, it agrees (converged) or is
    consistent but underpowered; apart, it disagrees."""
    lo, hi = against
    a, b = mine.interval
    shown = f"its interval {_iv(mine.interval)}" + (f" ({mine.basis})" if mine.basis else "")
    if a <= hi and lo <= b:
        if result.status == "converged":
            return "agrees", f"{shown} overlaps {whom}"
        return "consistent but underpowered", (
            f"{shown} overlaps {whom}, but it is {result.status} (short of its own precision): "
            "more samples would tell")
    return "disagrees", f"{shown} misses {whom}"


def _point_verdict(result: ReliabilityResult, against: tuple[float, float],
                   whom: str) -> tuple[str, str]:
    """A probability without an interval against the consensus, within BETA_TOLERANCE in beta
    of its ends."""
    top, bottom = beta_from_probability(against[0]), beta_from_probability(against[1])
    b_max = top + BETA_TOLERANCE * abs(top) if math.isfinite(top) else top
    b_min = bottom - BETA_TOLERANCE * abs(bottom) if math.isfinite(bottom) else bottom
    tol = f"{BETA_TOLERANCE:.0%} in beta"
    shown = (f"p = {result.failure_probability:.4g} (beta = {result.beta:.4g}) "
             f"{{}} {whom} (beta from {bottom:.4g} to {top:.4g}, {tol} allowed for the "
             "approximation)")
    if b_min <= result.beta <= b_max:
        if result.status == "converged":
            return "agrees", shown.format("lies in")
        return "disagrees", (shown.format("lies in") + f", but it is {result.status}: its own "
                             "checks failed, so it is not counted as agreeing")
    why = shown.format("lies outside")
    if method_family(result.method) == "design point":
        why += ("; a design-point answer off the sampling consensus has likely missed a failure "
                "region (a second design point)" + (", or the curvature SORM corrects"
                                                    if result.method == "FORM" else ""))
    return "disagrees", why


def _verdict(name: str, result: ReliabilityResult, full: Consensus) -> tuple[str, str]:
    """The class of ``result`` (back-end ``name``) against ``full`` and why, in a sentence."""
    failed = _failed(result)
    if failed:
        return "failed", failed
    if full.disjoint:
        return "unchecked", f"{full.message}: nothing to judge it against"
    others = full.without(name)
    if not others.evidence:
        if full.evidence:
            return "unchecked", (
                "it is the only sampling answer that passed its checks, and no answer is "
                "judged by its own interval: nothing independent to judge it against")
        return "unchecked", (
            "no sampling answer passed its checks (converged, with a confidence interval): "
            "nothing to judge it against")
    family = method_family(result.method)
    if all(e.family == family for e in others.evidence):
        return "unchecked", (
            f"the only evidence ({', '.join(others.members)}) is of its own method family, "
            f"{family}: agreement with its own kind would check the implementation, not the "
            "method")
    interval = others.interval or (0.0, 1.0)  # never empty: it holds the whole intersection
    whom = (f"the consensus {_iv(interval)} of {', '.join(others.members)}"
            if len(others.evidence) > 1 else
            f"the consensus {_iv(interval)}, the interval of {others.members[0]}")
    mine = evidence_of(result, name)
    if mine is not None:
        return _sampled_verdict(result, mine, interval, whom)
    return _point_verdict(result, interval, whom)


def agreement_class(result: ReliabilityResult,
                    reference: Consensus | ReliabilityResult
                    | Mapping[str, ReliabilityResult] | None) -> tuple[str, str]:
    """The class of :data:`AGREEMENT_CLASSES` of ``result``, and why in a sentence.

    Parameters
    ----------
    result : ReliabilityResult
        The answer judged (by its ``backend``: its own interval is left out of the consensus).
    reference : Consensus, ReliabilityResult, mapping or None
        What it is judged against: a :class:`Consensus`; one other answer, or a mapping name ->
        answer, whose converged sampled answers make the consensus; None for nothing (the
        answer is then ``unchecked``, or ``failed``).
    """
    if isinstance(reference, Consensus):
        full = reference
    elif isinstance(reference, ReliabilityResult):
        key = ("reference" if reference.backend == result.backend else reference.backend)
        full = Consensus() if reference is result else consensus({key: reference})
    else:
        full = consensus(reference or {})
    return _verdict(result.backend, result, full)


def agreement(result: ReliabilityResult,
              reference: Consensus | ReliabilityResult | Mapping[str, ReliabilityResult] | None
              ) -> tuple[bool, str]:
    """Whether ``result`` agrees with ``reference`` (:func:`agreement_class` says
    ``agrees``), and why or why not.

    Parameters
    ----------
    result : ReliabilityResult
        The answer judged.
    reference : Consensus, ReliabilityResult, mapping or None
        What it is judged against (see :func:`agreement_class`).
    """
    kind, why = agreement_class(result, reference)
    return kind == "agrees", why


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
        Kept for callers, unused: the consensus is built from the sampling answers' intervals
        (:class:`Consensus`), never from one back-end picked by name.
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


def _compare_task(shared: tuple[Mapping[Any, ReliabilityProblem], Sequence[Backend],
                                int | None, float | None], item: tuple[Any, int]
                  ) -> dict[str, Any]:
    """One (case, back-end) of a sweep, on a worker: its answer as JSON, or why it has none."""
    problems, backends, seed, timeout_s = shared
    key, index = item
    backend = backends[index]
    t0 = time.perf_counter()
    try:
        return {"result": _run_one(backend, problems[key], seed, timeout_s).to_json()}
    except Exception as exc:  # the task's own row says what went wrong; the others are kept
        partial = getattr(exc, "result", None)
        if isinstance(exc, RobustrelError) and isinstance(partial, ReliabilityResult):
            return {"result": partial.to_json()}
        return {"failure": [*_failure(exc, backend.name), time.perf_counter() - t0]}


def compare_cases(problems: Mapping[Any, ReliabilityProblem], backends: Sequence[Backend], *,
                  executor: Executor, cases: Mapping[Any, Mapping[str, str]] | None = None,
                  seed: int | None = 0, timeout_s: float | None = None
                  ) -> Iterator[tuple[Any, list[ComparisonRow]]]:
    """Every problem with every back-end, each (problem, back-end) a task on ``executor``.

    Parameters
    ----------
    problems : mapping key -> ReliabilityProblem
        The cases.
    backends : sequence of Backend
        The back-ends, in the order of each case's rows.
    executor : Executor
        Where the tasks run (:func:`robustrel.execution.executors.make_executor`).
    cases : mapping key -> mapping, optional
        The labels of each case's rows (as ``compare``'s ``case``).
    seed : int, optional
        Seed handed to every back-end.
    timeout_s : float, optional
        Deadline of each back-end, in its own forked process on the worker.

    Yields
    ------
    (key, rows)
        Each case's rows, as :func:`compare` makes them, in the order of ``problems``, as
        soon as every back-end of it (and of the cases before it) has answered.
    """
    keys = list(problems)
    steps = [(key, i) for key in keys for i in range(len(backends))]
    answers: dict[Any, dict[int, dict[str, Any]]] = {key: {} for key in keys}
    following = 0
    for position, got in executor.map_unordered(
            _compare_task, (problems, list(backends), seed, timeout_s), steps):
        key, index = steps[position]
        answers[key][index] = got
        while following < len(keys) and len(answers[keys[following]]) == len(backends):
            done = answers.pop(keys[following])
            order = [b.name for b in backends]
            results = {order[i]: ReliabilityResult.from_json(a["result"])
                       for i, a in done.items() if "result" in a}
            failures = {order[i]: tuple(a["failure"]) for i, a in done.items()
                        if "failure" in a}
            yield keys[following], _rows(order, results, failures,
                                         (cases or {}).get(keys[following]), "")
            following += 1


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
        Kept for callers, unused (see :func:`compare`).
    """
    return _rows(order, results, failures or {}, case, reference)


def _rows(order: Sequence[str], results: Mapping[str, ReliabilityResult],
          failures: Mapping[str, tuple[str, str, float]], case: Mapping[str, str] | None,
          reference: str) -> list[ComparisonRow]:
    del reference  # the consensus is the evidence's, whatever back-end a caller names
    full = consensus({n: r for n, r in results.items() if n not in failures})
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
        kind, why = _verdict(name, r, full)
        notes = [why] if why else []
        if kind != "agrees" or r.status != "converged":
            notes += [m for m in r.messages[-2:] if m not in why]
        rows.append(ComparisonRow(
            case=dict(case or {}), backend=name, method=r.method, status=r.status,
            probability=r.failure_probability, beta=r.beta,
            ci_low=None if r.ci is None else r.ci[0], ci_high=None if r.ci is None else r.ci[1],
            n_evaluations=r.n_evaluations, wall_s=r.elapsed_s, agrees=kind == "agrees",
            message="; ".join(notes), result=r, agreement=kind))
    return rows


def consensus_notes(rows: Sequence[ComparisonRow]) -> list[str]:
    """What one case's rows say as a whole: the consensus, sampling answers that disagree among
    themselves, design-point answers off the sampling consensus.

    Crude Monte Carlo is unbiased over the whole failure domain, whereas importance sampling
    (centred on design points) and subset sampling see the neighbourhood of their centres or
    levels; design-point methods see the points they found.  So when intervals part, crude
    Monte Carlo is the likelier, and converged design-point answers off the consensus have
    likely missed a failure region.

    Parameters
    ----------
    rows : sequence of ComparisonRow
        The rows of one case.
    """
    full = rows_consensus(rows)
    notes = [full.message]
    if full.disjoint:
        notes[0] += "; every verdict is unchecked"
        crude = [e.backend for e in full.evidence if e.family == "crude Monte Carlo"]
        if crude and len(crude) < len(full.evidence):
            notes.append(
                f"crude Monte Carlo ({', '.join(crude)}) samples the whole failure domain; "
                "importance and subset sampling see the neighbourhood of their centres or "
                "levels, and a centre that misses a failure region gives a narrow interval off "
                "the truth: the crude interval is the likelier")
        return notes
    off = [r.backend for r in rows if r.agreement == "disagrees" and r.status == "converged"
           and method_family(r.method) == "design point"]
    if off:
        notes.append(f"converged design-point answers ({', '.join(off)}) lie off the sampling "
                     "consensus: the design-point methods may miss part of the failure domain "
                     "(e.g. a second design point)")
    return notes


def _same_loop(outer: ReliabilityProblem, inner: ReliabilityProblem) -> bool:
    """Whether two problems pose their questions of one closed loop on one parameter space:
    the same object, or the same parameters, samples and closed-loop matrices (a loop built
    twice, as a comparison on a built-in example builds one per problem)."""
    a, b = outer.limit_state.loop, inner.limit_state.loop
    if a is b and outer.space is inner.space:
        return True
    if a.parameter_names != b.parameter_names or outer.space.names != inner.space.names:
        return False
    _, x = outer.space.sample(4, np.random.default_rng(0))
    _, y = inner.space.sample(4, np.random.default_rng(0))
    if x.shape != y.shape or not np.array_equal(x, y):
        return False
    batch = outer.space.as_mapping(np.vstack([outer.space.means, x]))
    try:
        A, B = a.assemble(batch).A, b.assemble(batch).A
    except (RobustrelError, ValueError, np.linalg.LinAlgError):  # not provably one loop
        return False
    return A.shape == B.shape and bool(np.allclose(A, B, rtol=1e-12, atol=0.0, equal_nan=True))


def _label(group: str, name: str) -> str:
    return f"{group} / {name}" if group else name


def nesting_checks(cases: Iterable[tuple[str, str, ReliabilityProblem, Sequence[ComparisonRow]]]
                   ) -> list[NestingCheck]:
    """Check ``P(RMS > b) >= P(instability)`` between every pair of cases of one loop.

    An RMS limit state's failure set holds its loop's instability set (every unstable sample
    has an unbounded RMS), so each back-end's two answers must nest
    (:func:`robustrel.reliability.nesting.check_nesting`); a broken pair is an error of ours.

    Parameters
    ----------
    cases : iterable of (group, name, problem, rows)
        Each case's group (its controller: only cases of one group are paired, and only when
        their problems are of one closed loop and parameter space), its name (the limit
        state), its problem and its rows.

    Returns
    -------
    list of NestingCheck
        One per back-end and pair of cases, the outer (RMS) cases in order; the names are
        ``"group / name"``.
    """
    cases = list(cases)
    checks: list[NestingCheck] = []
    for group, o_name, o_prob, o_rows in cases:
        nested = o_prob.limit_state.nested_failure_modes()
        if not isinstance(nested, Stability):
            continue
        for i_group, i_name, i_prob, i_rows in cases:
            if (i_group != group or not isinstance(i_prob.limit_state, Stability)
                    or not _same_loop(o_prob, i_prob)):
                continue
            answers = ([(_label(group, o_name), o_prob.limit_state, r.result) for r in o_rows
                        if r.result is not None and r.status == r.result.status]
                       + [(_label(group, i_name), nested, r.result) for r in i_rows
                          if r.result is not None and r.status == r.result.status])
            checks += check_nesting(answers)
    return checks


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
