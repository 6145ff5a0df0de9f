"""The exception hierarchy of robustrel.

Every error raised on purpose by robustrel derives from :class:`RobustrelError`, and each also
subclasses the builtin exception a Python user would expect (``ValueError``, ``LookupError``,
``RuntimeError``), so that ``except ValueError`` keeps working.  Messages name the offending input
and say how to fix it.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "AnalysisError",
    "BackendNotFoundError",
    "CapabilityError",
    "ModelError",
    "OptionError",
    "ResultError",
    "RobustrelError",
]


class RobustrelError(Exception):
    """Root of every exception raised by robustrel."""


class ModelError(RobustrelError, ValueError):
    """A structure, controller, parameter or limit state was specified wrongly."""


class OptionError(ModelError, TypeError):
    """A back-end was given an option it does not have; a ``TypeError`` too, as an unknown
    keyword argument is in Python."""


class ResultError(RobustrelError, ValueError):
    """A result record is not a consistent answer (a probability outside [0, 1], a beta that
    does not match it, NaN with a status other than ``failed``)."""


class BackendNotFoundError(RobustrelError, LookupError):
    """No back-end of the requested name is registered."""


class CapabilityError(RobustrelError, ValueError):
    """A back-end was asked for something it declares it cannot do."""


class AnalysisError(RobustrelError, RuntimeError):
    """An analysis could not produce a trustworthy answer.

    Parameters
    ----------
    message : str
        What went wrong and what to try.
    result : ReliabilityResult, optional
        The partial result, so that nothing computed is lost.
    """

    def __init__(self, message: str, result: Any = None) -> None:
        super().__init__(message)
        self.result = result
