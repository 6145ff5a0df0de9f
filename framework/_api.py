"""``analyze(problem, method=...)``: the one call most users need."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ._problem import ReliabilityProblem
from ._results import ReliabilityResult
from .registry import get_registry

__all__ = ["analyze", "backends"]


def analyze(problem: ReliabilityProblem, method: str = "sorm", *, seed: int | None = None,
            require: Sequence[str] = (), **options: Any) -> ReliabilityResult:
    """Analyse a reliability problem with the registered back-end ``method``.

    Parameters
    ----------
    problem : ReliabilityProblem
    method : str
        Name of a registered back-end (``robustrel backends`` lists them), e.g. ``"form"``,
        ``"sorm"``.
    seed : int, optional
        Seed for back-ends that sample.
    require : sequence of str
        Capabilities the answer must have (``"design_point"``, ``"importance_factors"``,
        ``"rare_events"``, ``"cdf"``, ``"correlated_inputs"``, ``"series_systems"``).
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
    for capability in require:
        backend.require(capability)
    return backend.analyze(problem, seed=seed)


def backends() -> list[str]:
    """Names of the registered back-ends."""
    return get_registry().names()
