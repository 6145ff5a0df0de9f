"""The registry of back-end classes by name: what each plugin added, skipped or broke.

A :class:`BackendRegistry` is filled by the plugins' ``robustrel_register_backends`` hooks
(:mod:`robustrel.reliability.registry` loads them); looking a name up gives the class, or an error
that lists the names there are.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

from robustrel.errors import BackendNotFoundError, ModelError
from robustrel.reliability.backend import Backend

__all__ = ["BackendInfo", "BackendRegistry"]

log = logging.getLogger("robustrel.reliability.registry")


@dataclass(frozen=True)
class BackendInfo:
    """Where a registered back-end comes from.

    Attributes
    ----------
    name : str
        The registered name.
    cls : type
        The back-end class.
    plugin : str
        The plugin that registered it.
    version : str
        That plugin's distribution version.
    """

    name: str
    cls: type[Backend]
    plugin: str
    version: str

    def to_dict(self) -> dict[str, Any]:
        """JSON record: name, plugin, version, capabilities, method."""
        return {"name": self.name, "plugin": self.plugin, "version": self.version,
                "method": self.cls.method, "capabilities": self.cls.capabilities.as_list()}


class BackendRegistry:
    """Registered back-end classes by name."""

    def __init__(self) -> None:
        self._items: dict[str, BackendInfo] = {}
        self._skipped: dict[str, str] = {}
        self._broken: dict[str, str] = {}
        self._current_plugin = ("runtime", "")

    def add(self, cls: type[Backend], *, plugin: str | None = None,
            version: str | None = None) -> None:
        """Register a back-end class under ``cls.name``.

        Parameters
        ----------
        cls : type
            A :class:`Backend` subclass.
        plugin, version : str, optional
            Where it comes from (the plugin being loaded by default).

        Raises
        ------
        ModelError
            If the class is not a Backend, has no valid name, or the name is taken.
        """
        if not (isinstance(cls, type) and issubclass(cls, Backend)):
            raise ModelError(f"{cls!r} is not a subclass of robustrel.Backend")
        name = cls.name
        if not name or name != name.lower() or " " in name:
            raise ModelError(f"back-end {cls.__name__} needs a lower-case name without spaces, "
                             f"got {name!r}")
        if name in self._items:
            other = self._items[name]
            raise ModelError(f"back-end name {name!r} is already registered by plugin "
                             f"{other.plugin!r} ({other.cls.__qualname__})")
        p, v = self._current_plugin
        self._items[name] = BackendInfo(name, cls, plugin or p, version or v)

    def remove(self, name: str) -> None:
        """Unregister a back-end (for tests and run-time plugins).

        Parameters
        ----------
        name : str
            The registered name.
        """
        self.get(name)
        del self._items[name]

    def get(self, name: str) -> type[Backend]:
        """The class registered as ``name``.

        Parameters
        ----------
        name : str
            The registered name.
        """
        try:
            return self._items[name].cls
        except KeyError:
            known = ", ".join(sorted(self._items)) or "none"
            hint = ""
            if self._skipped:
                hint = "; skipped plugins: " + "; ".join(f"{k} ({v})"
                                                         for k, v in self._skipped.items())
            raise BackendNotFoundError(
                f"unknown method {name!r}; registered back-ends: {known}{hint}"
            ) from None

    def create(self, name: str, **options: Any) -> Backend:
        """Instantiate back-end ``name`` with options (an unknown option is a TypeError).

        Parameters
        ----------
        name : str
            The registered name.
        **options
            The back-end's options.
        """
        return self.get(name)(**options)

    def names(self) -> list[str]:
        """Registered names, sorted."""
        return sorted(self._items)

    def info(self) -> list[BackendInfo]:
        """One record per registered back-end, sorted by name."""
        return [self._items[n] for n in self.names()]

    def skipped(self) -> dict[str, str]:
        """Plugins that could not be loaded, with the reason (broken ones included)."""
        return dict(self._skipped)

    def broken(self) -> dict[str, str]:
        """Plugins that failed to load or to register, with their error (``"Type: message"``).

        Each is also listed by :meth:`skipped`, its reason starting with ``"broken: "``.
        """
        return dict(self._broken)

    def _skip(self, plugin: str, reason: str) -> None:
        self._skipped[plugin] = reason
        log.info("robustrel plugin %r skipped: %s", plugin, reason)

    def _mark_broken(self, plugin: str, stage: str, exc: BaseException) -> None:
        error = f"{type(exc).__name__}: {exc}"
        self._broken[plugin] = error
        self._skipped[plugin] = f"broken: {stage} raised {error}"
        log.warning("robustrel plugin %r is broken and was skipped: %s raised %s",
                    plugin, stage, error)
