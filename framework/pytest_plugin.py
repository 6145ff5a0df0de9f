"""pytest plugin (entry point ``pytest11``): a ``robustrel_backend`` fixture over every back-end.

A test that takes ``robustrel_backend`` runs once per registered back-end (default options)::

    def test_linear(robustrel_backend):
        result = robustrel_backend.analyze(problem)
"""

from __future__ import annotations

from typing import Any


def pytest_generate_tests(metafunc: Any) -> None:
    """Parametrise ``robustrel_backend`` over the registered back-end names."""
    if "robustrel_backend" in metafunc.fixturenames:
        from robustrel.reliability.registry import get_registry

        names = get_registry().names()
        metafunc.parametrize("robustrel_backend", names, indirect=True, ids=names)


def pytest_configure(config: Any) -> None:
    """Make the fixture known (fixtures of a pytest11 plugin module are collected from it)."""


import pytest  # noqa: E402


@pytest.fixture
def robustrel_backend(request: Any) -> Any:
    """A fresh instance of one registered back-end (parametrised over all of them)."""
    from robustrel.reliability.registry import get_registry

    return get_registry().create(request.param)
