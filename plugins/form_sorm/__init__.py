"""The in-house FORM and SORM plugin: registers ``"form"`` and ``"sorm"``."""

from __future__ import annotations

from typing import Any

from robustrel.plugin import hookimpl

from .form import FORMBackend
from .sorm import SORMBackend

__all__ = ["FORMBackend", "SORMBackend", "robustrel_register_backends"]


@hookimpl
def robustrel_register_backends(registry: Any) -> None:
    """Register the in-house FORM and SORM back-ends."""
    registry.add(FORMBackend)
    registry.add(SORMBackend)
