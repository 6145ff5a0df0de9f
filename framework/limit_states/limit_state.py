"""Limit states: vectorised functions of the physical parameters, each component <= 0 on failure.

A limit state with several components is a series system: the structure fails when any
component is <= 0.  Every limit state evaluates a whole batch of parameter vectors at once.

A limit state is a value: its constructor stores its arguments and nothing changes them later.
What one analysis learns while evaluating it (the warm starts of a stability limit state's mode
tracking, the extra eigenvalue solves to count) lives in a :class:`LimitStateEvaluator` that the
analysis owns (:meth:`LimitState.evaluator`), so that analyses of one limit state can run side
by side in threads or processes.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from robustrel.errors import ModelError
from robustrel.uncertainty.domains import Domain, physical_mask
from robustrel.uncertainty.names import check_distinct, check_name

__all__ = ["EvaluationCounter", "FunctionLimitState", "LimitState", "LimitStateEvaluator"]

Batch = Mapping[str, np.ndarray]

@dataclass
class EvaluationCounter:
    """Mutable tally of one analysis: limit-state points evaluated, and calls made.

    Attributes
    ----------
    n : int
        Points evaluated, plus the extra closed-loop analyses an evaluator reports (eigenvalue
        continuation steps).
    calls : int
        Calls that evaluated points.
    """

    n: int = 0
    calls: int = 0

    def add(self, n: int) -> None:
        """Record one call that evaluated ``n`` points.

        Parameters
        ----------
        n : int
            Points evaluated by the call.
        """
        self.n += int(n)
        self.calls += 1

    def add_extra(self, n: int) -> None:
        """Record ``n`` closed-loop analyses done beyond one per point (no call counted).

        Parameters
        ----------
        n : int
            Extra analyses (for instance eigenvalue solves of a continuation path).
        """
        self.n += int(n)


class LimitState(ABC):
    """A vectorised limit-state function ``g(x)`` with one or more series components.

    Subclasses store their arguments in ``__init__`` and implement :attr:`parameter_names` and
    :meth:`evaluate`; optionally :meth:`gradient` (with ``has_gradient = True``),
    :meth:`untracked_gradient`, :meth:`describe`, :meth:`nested_failure_modes`,
    :meth:`physical` and :meth:`check`.  A limit state that learns during an analysis returns
    its own :class:`LimitStateEvaluator` from :meth:`evaluator`.
    """

    #: Short name used in reports.
    name: str = "limit state"

    @property
    @abstractmethod
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the parameters the limit state reads."""

    @property
    def n_components(self) -> int:
        """Number of series components (the columns of :meth:`evaluate`)."""
        return len(self.component_labels)

    @property
    def component_labels(self) -> tuple[str, ...]:
        """What each component is."""
        return (self.name,)

    def check(self, nominal: Mapping[str, float]) -> None:  # noqa: B027 - optional hook
        """Validate the limit state at the mean values (a problem calls it when it is built).

        Parameters
        ----------
        nominal : mapping name -> float
            The mean of every parameter.

        Raises
        ------
        ModelError
            If the limit state cannot be analysed around these values.
        """

    @abstractmethod
    def evaluate(self, p: Batch) -> np.ndarray:
        """Component values (N, n_components) for parameters given as name -> (N,) arrays.

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        """

    def evaluate_system(self, p: Batch) -> np.ndarray:
        """Series-system value ``min_j g_j`` (N,); limit states may have a faster route.

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.

        Returns
        -------
        ndarray, shape (N,)
        """
        return self.evaluate(p).min(axis=1)

    #: Whether :meth:`gradient` returns exact (semi-analytic) derivatives.
    has_gradient: bool = False

    def gradient(self, p: Batch) -> tuple[np.ndarray, np.ndarray]:
        """Values (N, m) and derivatives (N, m, len(parameter_names)) with respect to the
        parameters, for limit states with ``has_gradient``; the others are differentiated by
        the problem with finite differences.

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.

        Returns
        -------
        values : ndarray, shape (N, m)
        derivatives : ndarray, shape (N, m, len(parameter_names))
        """
        raise ModelError(f"{type(self).__name__} has no exact gradient (has_gradient is False)")

    #: Whether :meth:`untracked_gradient` is offered.
    has_untracked_gradient: bool = False

    def untracked_gradient(self, p: Batch) -> tuple[np.ndarray, np.ndarray]:
        """Values (N, K) and exact derivatives (N, K, len(parameter_names)) of K functions
        whose failure sets make up the same failure set as the components' (the system fails
        where any is <= 0, and ``min_k`` of them is the series-system value) but which are not
        the components: their number, order and grouping may change from point to point, and
        they cost less (for a stability limit state: ``-Re lambda_k`` of every eigenvalue,
        without mode tracking).  Searches use them to find a failing point cheaply, never as
        component values.  Limit states with ``has_untracked_gradient`` override this.

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.

        Returns
        -------
        values : ndarray, shape (N, K)
        derivatives : ndarray, shape (N, K, len(parameter_names))
        """
        raise ModelError(f"{type(self).__name__} offers no untracked gradient")

    def describe(self, p: Batch, component: int) -> dict[str, Any]:
        """JSON-ready facts about ``component`` at one point (e.g. the mode it destabilises);
        empty by default.

        Parameters
        ----------
        p : mapping name -> (1,) array
            The point.
        component : int
            The component described.

        Returns
        -------
        dict
        """
        return {}

    def nested_failure_modes(self) -> LimitState | None:
        """A limit state whose failure domain lies inside this one's, or None.

        Design-point searches use its design points as probes: a point that fails there fails
        here too, so the surface ``g = 0`` of this limit state is crossed between the mean and
        that point, and a search started at the crossing finds design points that a search from
        the mean alone would miss.  For an RMS limit state it is the loop's stability: RMS
        responses grow without bound on the road to instability.
        """
        return None

    @property
    def domains(self) -> Mapping[str, Domain]:
        """The physical domain of each parameter that has one (masses > 0, delay > 0, ...);
        none by default.  Samples outside are not evaluated: they count as failures (see
        :class:`~robustrel.reliability.problem.ReliabilityProblem`)."""
        return {}

    def physical(self, p: Batch) -> tuple[np.ndarray, list[str]]:
        """Mask of physically meaningful samples and, for the others, the reasons (from
        :attr:`domains` unless a limit state overrides it).

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.

        Returns
        -------
        mask : ndarray of bool, shape (N,)
        reasons : list of str
        """
        return physical_mask(self.domains, p)

    def evaluator(self, nominal: Mapping[str, float],
                  counter: EvaluationCounter) -> LimitStateEvaluator:
        """The object through which one analysis evaluates this limit state.

        The default evaluates the limit state's own methods and learns nothing.  A limit state
        whose components are defined from the mean values, or that keeps what it learns for
        later points, returns an evaluator of its own.

        Parameters
        ----------
        nominal : mapping name -> float
            The mean of every parameter.
        counter : EvaluationCounter
            The analysis' counter, to which the evaluator adds the extra work it does.

        Returns
        -------
        LimitStateEvaluator
        """
        return LimitStateEvaluator(self)


class LimitStateEvaluator:
    """One analysis' view of a limit state: the methods a :class:`ReliabilityProblem` calls,
    and the memory of what the analysis learned (none here; see :meth:`LimitState.evaluator`).

    Parameters
    ----------
    limit_state : LimitState
        The limit state evaluated.
    """

    def __init__(self, limit_state: LimitState) -> None:
        self.limit_state = limit_state

    @property
    def component_labels(self) -> tuple[str, ...]:
        """What each component is."""
        return self.limit_state.component_labels

    @property
    def nested_components(self) -> tuple[int, ...]:
        """The components that are the limit state's nested failure modes (see
        :meth:`LimitState.nested_failure_modes`) carried as components of its own: for an RMS
        limit state, the loop's modes.  None by default."""
        return ()

    def evaluate(self, p: Batch) -> np.ndarray:
        """Component values (N, m): see :meth:`LimitState.evaluate`.

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        """
        return self.limit_state.evaluate(p)

    def evaluate_system(self, p: Batch) -> np.ndarray:
        """Series-system values (N,): see :meth:`LimitState.evaluate_system`.

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        """
        return self.limit_state.evaluate_system(p)

    def gradient(self, p: Batch) -> tuple[np.ndarray, np.ndarray]:
        """Values and exact derivatives: see :meth:`LimitState.gradient`.

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        """
        return self.limit_state.gradient(p)

    def evaluate_components(self, p: Batch, components: Sequence[int]) -> np.ndarray:
        """The values (N, len(components)) of some components only; all are computed by
        default, an evaluator whose components cost differently computes only those asked.

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        components : sequence of int
            The components.
        """
        return self.evaluate(p)[:, list(components)]

    def gradient_components(self, p: Batch, components: Sequence[int]
                            ) -> tuple[np.ndarray, np.ndarray]:
        """Values and exact derivatives of some components only (see
        :meth:`evaluate_components`).

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        components : sequence of int
            The components.
        """
        g, J = self.gradient(p)
        return g[:, list(components)], J[:, list(components)]

    def untracked_gradient(self, p: Batch) -> tuple[np.ndarray, np.ndarray]:
        """Untracked functions and their derivatives: see :meth:`LimitState.untracked_gradient`.

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        """
        return self.limit_state.untracked_gradient(p)

    def describe(self, p: Batch, component: int) -> dict[str, Any]:
        """Facts about a component at one point: see :meth:`LimitState.describe`.

        Parameters
        ----------
        p : mapping name -> (1,) array
            The point.
        component : int
            The component described.
        """
        return self.limit_state.describe(p, component)


class FunctionLimitState(LimitState):
    """Any reliability question as a Python function of named parameters.

    Parameters
    ----------
    fn : callable
        Called as ``fn(**{name: (N,) array})`` and returning (N,) or (N, n_components) values,
        failure where a value is <= 0.  With ``vectorized=False`` it is called once per sample
        with floats.
    parameters : sequence of str
        Names of the parameters ``fn`` takes.
    labels : sequence of str, optional
        One label per component (defaults to ``name``).
    vectorized : bool
    name : str
    domains : mapping name -> Domain, optional
        Physical domains of parameters (``{"m": positive("mass")}``); samples outside are
        not passed to ``fn`` and count as failures.

    Examples
    --------
    >>> ls = FunctionLimitState(lambda r, s: r - s, ["r", "s"])
    """

    def __init__(self, fn: Callable[..., Any], parameters: Sequence[str], *,
                 labels: Sequence[str] | None = None, vectorized: bool = True,
                 name: str = "g", domains: Mapping[str, Domain] | None = None) -> None:
        if not callable(fn):
            raise ModelError(f"fn must be callable, got {type(fn).__name__}")
        if isinstance(parameters, str) or not parameters:
            raise ModelError("parameters must be a non-empty sequence of parameter names")
        for p in parameters:
            check_name(p, "parameter name")
        check_distinct(parameters, "parameter name")
        check_name(name, "limit-state name", identifier=False)
        self.fn = fn
        self._names = tuple(parameters)
        self.vectorized = vectorized
        self.name = name
        self._labels = tuple(labels) if labels else (name,)
        self._domains = dict(domains or {})
        for k, d in self._domains.items():
            if k not in self._names or not isinstance(d, Domain):
                raise ModelError(f"domains[{k!r}] must be a Domain of one of the parameters "
                                 f"{list(self._names)}, got {d!r}")

    @property
    def domains(self) -> Mapping[str, Domain]:
        return self._domains

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return self._names

    @property
    def component_labels(self) -> tuple[str, ...]:
        return self._labels

    def evaluate(self, p: Batch) -> np.ndarray:
        args = {n: np.asarray(p[n], dtype=float) for n in self._names}
        n = len(next(iter(args.values())))
        if self.vectorized:
            out = np.asarray(self.fn(**args))
        else:
            out = np.array([self.fn(**{k: float(v[i]) for k, v in args.items()})
                            for i in range(n)])
        if np.iscomplexobj(out) or out.dtype.kind not in "biuf":
            raise ModelError(
                f"limit-state function {self.name!r} returned {out.dtype} values; it must "
                "return real numbers (take .real or abs() of a complex quantity)")
        out = out.astype(float)
        if out.ndim == 0:
            out = np.full(n, float(out))
        if out.ndim == 1:
            out = out[:, None]
        if out.shape != (n, self.n_components):
            raise ModelError(
                f"limit-state function {self.name!r} returned shape {out.shape} for {n} samples; "
                f"expected ({n},) or ({n}, {self.n_components})"
            )
        if np.isnan(out).any():
            raise ModelError(f"limit-state function {self.name!r} returned NaN"
                             f"{where_nan(out, args)}: it is undefined there, which is neither "
                             "a failure nor a safe point; restrict the parameters' domains (a "
                             "truncated or lognormal marginal) or define it on the whole space")
        return out


def where_nan(values: np.ndarray, p: Batch) -> str:
    """`` at k of n points, the first at name = value, ...`` for the rows of ``values`` that
    hold a NaN: where a limit state is undefined, in words.

    Parameters
    ----------
    values : (N, ...) array
        The values, with a NaN somewhere.
    p : mapping name -> (N,) array
        The points.
    """
    rows = np.isnan(values.reshape(len(values), -1)).any(axis=1)
    if not rows.any():
        return ""
    first = int(np.flatnonzero(rows)[0])
    at = ", ".join(f"{k} = {float(np.asarray(v).ravel()[first]):.6g}"
                   for k, v in list(p.items())[:8])
    return f" at {int(rows.sum())} of {len(rows)} points, the first at {at}"
