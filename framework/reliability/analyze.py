"""``analyze(problem, method=...)``: the one call most users need."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from robustrel.errors import CapabilityError
from robustrel.execution.executors import Executor
from robustrel.reliability.problem import ReliabilityProblem
from robustrel.reliability.registry import get_registry
from robustrel.reliability.results import ReliabilityResult

__all__ = ["analyze", "backends"]


def analyze(problem: ReliabilityProblem, method: str = "sorm", *, seed: int | None = None,
            require: str | Sequence[str] = (), executor: Executor | None = None,
            checkpoint: Any = None, **options: Any) -> ReliabilityResult:
    """Analyse a reliability problem with the registered back-end ``method``.

    Parameters
    ----------
    problem : ReliabilityProblem
    method : str
        Name of a registered back-end (``robustrel backends`` lists them), e.g. ``"form"``,
        ``"sorm"``.
    seed : int, optional
        Seed for back-ends that sample.
    require : str or sequence of str
        Capability, or capabilities, the answer must have (``"design_point"``,
        ``"importance_factors"``, ``"rare_events"``, ``"cdf"``, ``"correlated_inputs"``,
        ``"series_systems"``).
    executor : Executor, optional
        Where its sampling runs (:func:`robustrel.execution.executors.make_executor`: local
        processes or a Dask cluster); the answer is the same on any.
    checkpoint : str or Path, optional
        A file its finished sampling chunks are written to, to resume from after a kill.
    **options
        Options of the back-end; an unknown option raises ``TypeError``.

    Returns
    -------
    ReliabilityResult

    Raises
    ------
    BackendNotFoundError
        If no back-end is registered as ``method`` (the message lists those that are).
    CapabilityError
        If the back-end lacks a required capability.
    """
    backend = get_registry().create(method, **options)
    for capability in _capabilities(require):
        backend.require(capability)
    return backend.analyze(problem, seed=seed, executor=executor, checkpoint=checkpoint)


def _capabilities(require: Any) -> tuple[str, ...]:
    """``require`` as a tuple of names: one name, a sequence of them, or None for none."""
    if require is None:
        return ()
    if isinstance(require, str):
        return (require,)
    try:
        wanted = tuple(require)
    except TypeError:
        raise CapabilityError(f"require must be a capability name or a sequence of them, e.g. "
                              f"require=('design_point',), got {require!r}") from None
    bad = [c for c in wanted if not isinstance(c, str)]
    if bad:
        raise CapabilityError(f"require lists {bad!r}, which are not capability names; give "
                              "names such as 'design_point'")
    return wanted


def backends() -> list[str]:
    """Names of the registered back-ends."""
    return get_registry().names()
