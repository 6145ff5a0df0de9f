"""The OpenTURNS plugin: FORM, SORM, importance sampling, subset sampling and crude Monte Carlo
on OpenTURNS (``"openturns-form"``, ``"openturns-sorm"``, ``"openturns-is"``,
``"openturns-subset"``, ``"openturns-mcs"``).

:mod:`.translation` turns a robustrel problem into OpenTURNS objects and OpenTURNS' errors back;
:mod:`.simulation` drives OpenTURNS' simulation algorithms (its one random generator, time
budgets, the two stages of importance sampling, subset sampling that stalls);
:mod:`.analytical` holds FORM, :mod:`.sorm` SORM and :mod:`.backends` the sampling back-ends.
Like every plugin it imports only :mod:`robustrel` and :mod:`robustrel.plugin` from the core.
"""

from __future__ import annotations

from typing import Any

from robustrel.plugin import hookimpl

from .backends import OpenTURNSFORM, OpenTURNSIS, OpenTURNSMCS, OpenTURNSSORM, OpenTURNSSubset

__all__ = ["OpenTURNSFORM", "OpenTURNSIS", "OpenTURNSMCS", "OpenTURNSSORM", "OpenTURNSSubset",
           "robustrel_register_backends"]


@hookimpl
def robustrel_register_backends(registry: Any) -> None:
    """Register the OpenTURNS back-ends."""
    for cls in (OpenTURNSFORM, OpenTURNSSORM, OpenTURNSIS, OpenTURNSSubset, OpenTURNSMCS):
        registry.add(cls)
