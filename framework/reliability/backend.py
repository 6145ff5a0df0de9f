"""The back-end base class: the one seam between the core and every uncertainty propagator.

A back-end receives a :class:`~robustrel.reliability.problem.ReliabilityProblem` and returns a
:class:`~robustrel.reliability.results.ReliabilityResult`.  Subclasses implement ``_analyze``;
the public
:meth:`Backend.analyze` (template method) validates, seeds, counts evaluations, times the run and
stamps the bookkeeping, so every back-end is measured the same way.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import math
import os
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from typing import Any, ClassVar

import numpy as np

from robustrel.errors import AnalysisError, CapabilityError, ModelError, ResultError, RobustrelError
from robustrel.execution.checkpoints import Checkpoint, fingerprint, options_digest
from robustrel.execution.chunks import recording
from robustrel.execution.executors import Executor, using
from robustrel.reliability.options import check_option_names, validate_options
from robustrel.reliability.problem import ReliabilityProblem
from robustrel.reliability.result_checks import CheckReport, check_answer
from robustrel.reliability.results import ReliabilityResult
from robustrel.reliability.sample_check import CAP, TIME_SHARE, sample_check

__all__ = ["Backend", "Capabilities"]


@dataclasses.dataclass(frozen=True)
class Capabilities:
    """What a back-end can do.

    Attributes
    ----------
    design_point : finds design points (FORM-like).
    importance_factors : reports squared importance factors.
    rare_events : resolves probabilities far below 1e-3 at a modest cost.
    cdf : produces the distribution function of a scalar response.
    correlated_inputs : handles a ParameterSpace with a copula correlation.
    series_systems : answers for a series system as such (every component's design point, or
        sampling of the exact union); a back-end without it still accepts several components
        but sees only the scalar system value ``min_j g_j``.
    """

    design_point: bool = False
    importance_factors: bool = False
    rare_events: bool = False
    cdf: bool = False
    correlated_inputs: bool = True
    series_systems: bool = False

    def as_list(self) -> list[str]:
        """Names of the capabilities that are present."""
        return [f.name for f in dataclasses.fields(self) if getattr(self, f.name)]


class Backend(ABC):
    """Base class of every back-end.

    Subclasses set the class attributes ``name`` (lower-case id), ``method`` (what is computed)
    and ``capabilities``, take their options as keyword-only ``__init__`` arguments with type
    hints that are only stored (as attributes of the same name), may declare numeric ranges of
    options in ``option_bounds``, and implement :meth:`_analyze`.  The options are validated
    when the back-end is constructed (:mod:`robustrel.reliability.options`).

    Every answer is checked by :meth:`analyze` (:mod:`robustrel.reliability.result_checks`) and by a
    check sample of at most ``sample_check`` points (:mod:`robustrel.reliability.sample_check`; a
    back-end may take ``sample_check`` as an option; 0, as for crude Monte Carlo, switches it off).
    """

    name: ClassVar[str] = ""
    method: ClassVar[str] = ""
    capabilities: ClassVar[Capabilities] = Capabilities()
    #: Closed ranges of numeric options, checked at construction.
    option_bounds: ClassVar[Mapping[str, tuple[float, float]]] = {}
    #: Cap in points of the check sample of an answer (0: no check, as for crude Monte Carlo);
    #: the check stops earlier, once it has its stated power (``reliability.sample_check``).
    sample_check: int = CAP

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        init = cls.__dict__.get("__init__")
        if init is not None:
            cls.__init__ = _validating(init)  # type: ignore[method-assign]

    def validate_options(self) -> None:
        """Raise a :class:`ModelError` naming any option of the wrong type or out of range."""
        validate_options(self, {"sample_check": (0, math.inf), **self.option_bounds})

    def get_options(self) -> dict[str, Any]:
        """The options of this instance, read from the ``__init__`` signature."""
        sig = inspect.signature(type(self).__init__)
        named = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
        return {n: getattr(self, n) for n, p in sig.parameters.items()
                if n != "self" and p.kind in named and hasattr(self, n)}

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self.get_options().items())
        return f"{type(self).__name__}({opts})"

    def require(self, capability: str) -> None:
        """Raise :class:`CapabilityError` unless this back-end has ``capability``.

        Parameters
        ----------
        capability : str
            A field of :class:`Capabilities`.
        """
        known = [f.name for f in dataclasses.fields(Capabilities)]
        if capability not in known:
            raise CapabilityError(f"unknown capability {capability!r}; use one of {known}")
        if not getattr(self.capabilities, capability):
            raise CapabilityError(
                f"back-end {self.name!r} cannot provide {capability!r}; it offers "
                f"{self.capabilities.as_list()}"
            )

    def analyze(self, problem: ReliabilityProblem, *, seed: int | None = None,
                executor: Executor | None = None,
                checkpoint: str | os.PathLike[str] | Checkpoint | None = None
                ) -> ReliabilityResult:
        """Run the analysis and return its frozen, fully stamped result.

        Parameters
        ----------
        problem : ReliabilityProblem
        seed : int, optional
            Seed of the random generator handed to ``_analyze`` (sampling back-ends).
        executor : Executor, optional
            Where the chunks of its sampling run (:func:`robustrel.execution.executors.
            make_executor`); by default the current executor, serial unless a caller chose
            one.  The answer is the same on any executor.
        checkpoint : str, Path or Checkpoint, optional
            A file the finished chunks of its sampling are written to; an analysis given the
            file of a killed run resumes from it.  Needs a seed.

        Raises
        ------
        CapabilityError
            If the problem needs something the back-end does not declare.
        AnalysisError
            If the back-end could not produce an answer; ``.result`` holds what it had.
        """
        if not isinstance(problem, ReliabilityProblem):
            raise ModelError(f"analyze expects a ReliabilityProblem, got {type(problem).__name__}")
        if problem.space.correlation is not None and not self.capabilities.correlated_inputs:
            raise CapabilityError(f"back-end {self.name!r} does not handle correlated inputs")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)
                                 or seed < 0):
            raise ModelError(f"seed must be a non-negative integer or None, got {seed!r}")
        counted = problem.fresh()  # this analysis' own counter and limit-state memory
        rng = np.random.default_rng(seed)
        record = self._checkpoint(problem, seed, checkpoint)
        t0 = time.perf_counter()
        try:
            with using(executor), recording(*record):
                result = self._analyze(counted, rng)
        except AnalysisError as exc:
            if exc.result is not None:
                exc.result = self._stamp(exc.result, counted, t0, seed)
            raise
        except ResultError as exc:
            raise AnalysisError(f"back-end {self.name!r} returned an invalid result: {exc}; "
                                "this is a fault of the back-end") from exc
        except RobustrelError:
            raise
        except Exception as exc:
            raise AnalysisError(
                f"back-end {self.name!r} ({self.method}) failed with {type(exc).__name__}: "
                f"{exc}; this is a fault of the back-end or of what it calls, not of the "
                "problem's input (which it accepted)") from exc
        if not isinstance(result, ReliabilityResult):
            raise AnalysisError(f"back-end {self.name!r} returned {type(result).__name__} "
                                "instead of a ReliabilityResult")
        result = self._checked(result, counted, seed, time.perf_counter() - t0)
        return self._stamp(result, counted, t0, seed)

    def _checkpoint(self, problem: ReliabilityProblem, seed: int | None,
                    checkpoint: str | os.PathLike[str] | Checkpoint | None
                    ) -> tuple[Checkpoint | None, str]:
        """The checkpoint of this analysis and its section's name in it."""
        if checkpoint is None:
            return None, ""
        if seed is None:
            raise ModelError(f"back-end {self.name!r}: a checkpoint needs a seed (the chunks "
                             "written are those of one seed); pass seed=...")
        print_ = fingerprint(problem)
        if not isinstance(checkpoint, Checkpoint):
            checkpoint = Checkpoint(checkpoint, {"seed": seed, "problem": print_})
        digest = options_digest({k: _plain(v) for k, v in self.get_options().items()})
        return checkpoint, f"{print_}/{self.name}/{digest}"

    def _checked(self, result: ReliabilityResult, problem: ReliabilityProblem,
                 seed: int | None, elapsed: float) -> ReliabilityResult:
        """The result with the checks' messages and figures; not ``converged`` if one failed."""
        n0 = problem.n_evaluations
        reports = {"answer": _guarded(lambda: check_answer(
            problem, result, series_systems=self.capabilities.series_systems))}
        cap = int(getattr(self, "sample_check", 0) or 0)
        limit = None  # the check's size is in points: no clock is read without a budget
        budget = getattr(self, "max_time_s", None)
        if isinstance(budget, int | float) and not isinstance(budget, bool):
            limit = min(max(1.0, TIME_SHARE * elapsed), budget - elapsed)  # part of the budget
        if cap > 0 and result.status != "failed" and (limit is None or limit > 0):
            # a fixed stream without a seed: a deterministic method keeps a reproducible status
            rng = np.random.default_rng([0x5A4D, 0 if seed is None else seed])
            reports["sample"] = _guarded(lambda: sample_check(problem, result, cap, rng, limit))
        passed = all(r.passed for r in reports.values())
        status = result.status if passed or result.status != "converged" else "not_converged"
        diag = dict(result.diagnostics)
        diag["checks"] = {k: r.figures for k, r in reports.items()}
        diag["checks"]["evaluations"] = problem.n_evaluations - n0  # (in n_evaluations too)
        messages = list(dict.fromkeys(  # (an inner analysis' notes may repeat the checks')
            [*result.messages, *(m for r in reports.values() for m in r.messages)]))
        return dataclasses.replace(result, status=status, messages=tuple(messages),
                                   diagnostics=diag)

    def _stamp(self, result: ReliabilityResult, problem: ReliabilityProblem, t0: float,
               seed: int | None) -> ReliabilityResult:
        return dataclasses.replace(
            result, backend=self.name, n_evaluations=problem.n_evaluations,
            elapsed_s=time.perf_counter() - t0, seed=seed,
            options={k: _plain(v) for k, v in self.get_options().items()},
        )

    @abstractmethod
    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        """Compute the answer.  ``problem`` counts its evaluations; bookkeeping is stamped later."""


def _validating(init: Callable[..., None]) -> Callable[..., None]:
    """``init`` followed, in the outermost ``__init__`` of a construction, by the options'
    validation."""
    @functools.wraps(init)
    def run(self: Backend, *args: Any, **kwargs: Any) -> None:
        if type(self).__init__ is run:
            check_option_names(type(self), kwargs)
        init(self, *args, **kwargs)
        if type(self).__init__ is run:
            self.validate_options()
    return run


def _guarded(check: Callable[[], CheckReport]) -> CheckReport:
    """A check's report, or a failed one saying why the check itself could not run."""
    try:
        return check()
    except RobustrelError as exc:
        report = CheckReport()
        report.fail(f"the check could not be completed: {exc}")
        return report


def _plain(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    return v
