"""The plugin API: everything a back-end uses, in one documented namespace.

A back-end (built in or a third party's) imports from :mod:`robustrel` and from here, and from
nowhere else in robustrel; the built-in plugins are held to this by a test that reads their
source.  What is here:

- the seam: :class:`Backend` (subclass it), :class:`Capabilities`, :data:`hookimpl` (mark the
  ``robustrel_register_backends`` hook) and the registry (:func:`get_registry`,
  :func:`register_plugin`, :class:`BackendRegistry`);
- what ``_analyze`` receives and returns: :class:`ReliabilityProblem`,
  :class:`ReliabilityResult`, :class:`DesignPoint` and the allowed :data:`STATUSES`;
- the errors a back-end raises: :class:`ModelError` (bad input), :class:`CapabilityError`,
  :class:`AnalysisError` (no trustworthy answer; carries the partial result);
- helpers every reliability back-end needs: :func:`beta_from_probability`,
  :func:`clopper_pearson`, :func:`empirical_cdf`, :func:`check_sampling_budget`, the
  series-system integral (:func:`series_system`, :func:`series_probability`) and
  :mod:`standard_normal` (``cdf``, ``sf``, ``pdf``, ``logpdf``, ``logsf``, ``ppf`` of the
  standard normal distribution, straight from :mod:`scipy.special`);
- the option ranges :data:`COUNT`, :data:`POSITIVE` and :data:`PROBABILITY` for
  ``option_bounds``, and :class:`TimeBudget`, the clock of a sampling analysis with a time
  budget (``max_time_s``: batches sized to the time left, the time-out, its diagnostics);
- sampling in seeded chunks, the same answer on any number of workers and resumable from a
  checkpoint: :func:`run_chunks` (with :class:`Chunk`, :class:`Tally`, :func:`chunk_root`,
  :func:`chunk_sizes`), and a crude sample's CDF over chunks (:func:`cdf_summary`,
  :func:`merged_cdf`);
- :func:`progress`: a progress bar for a long loop (``with progress(total, "mcs") as bar:`` and
  ``bar.update(n)``), drawn on standard error only when that is a terminal.

``docs/plugins.md`` writes a complete back-end with these names.
"""

from __future__ import annotations

from robustrel.errors import AnalysisError, CapabilityError, ModelError, RobustrelError
from robustrel.execution.chunks import Chunk, Tally, chunk_root, chunk_sizes, run_chunks
from robustrel.hookspecs import hookimpl
from robustrel.reliability.backend import Backend, Capabilities
from robustrel.reliability.backend_registry import BackendRegistry
from robustrel.reliability.design_point import DesignPoint
from robustrel.reliability.estimators import (
    beta_from_probability,
    cdf_summary,
    check_sampling_budget,
    clopper_pearson,
    empirical_cdf,
    merged_cdf,
)
from robustrel.reliability.options import COUNT, POSITIVE, PROBABILITY
from robustrel.reliability.problem import ReliabilityProblem
from robustrel.reliability.progress import progress
from robustrel.reliability.registry import get_registry, register_plugin
from robustrel.reliability.results import STATUSES, ReliabilityResult
from robustrel.reliability.series_system import SeriesSystem, series_probability, series_system
from robustrel.reliability.time_budget import TimeBudget, check_time_budget
from robustrel.uncertainty import standard_normal as standard_normal

__all__ = [
    "COUNT",
    "POSITIVE",
    "PROBABILITY",
    "STATUSES",
    "AnalysisError",
    "Backend",
    "BackendRegistry",
    "Capabilities",
    "CapabilityError",
    "Chunk",
    "DesignPoint",
    "ModelError",
    "ReliabilityProblem",
    "ReliabilityResult",
    "RobustrelError",
    "SeriesSystem",
    "Tally",
    "TimeBudget",
    "beta_from_probability",
    "cdf_summary",
    "check_sampling_budget",
    "check_time_budget",
    "chunk_root",
    "chunk_sizes",
    "clopper_pearson",
    "empirical_cdf",
    "get_registry",
    "hookimpl",
    "merged_cdf",
    "progress",
    "register_plugin",
    "run_chunks",
    "series_probability",
    "series_system",
    "standard_normal",
]
