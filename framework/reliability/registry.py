"""Back-end lookup: a registry filled by the plugins of the ``robustrel`` entry-point group.

Plugins are loaded lazily by :func:`get_registry`, never at import time.  A plugin whose optional
dependency is missing is skipped with a logged reason (see :meth:`BackendRegistry.skipped`).  A
plugin that is broken (its module raises anything else on import, or its registration hook
raises) is skipped too and recorded with its error (see :meth:`BackendRegistry.broken`): one bad
plugin never disables the others.
"""

from __future__ import annotations

import importlib.metadata
import threading
from typing import Any

import pluggy

from robustrel import hookspecs
from robustrel.errors import ModelError
from robustrel.reliability.backend_registry import BackendRegistry

__all__ = ["get_registry", "register_plugin", "reset"]

ENTRY_POINT_GROUP = "robustrel"


_REGISTRY: BackendRegistry | None = None
_MANAGER: pluggy.PluginManager | None = None
#: Analyses in threads may ask for the registry at once: it is built once.
_LOCK = threading.Lock()


def _build() -> tuple[BackendRegistry, pluggy.PluginManager]:
    registry = BackendRegistry()
    pm = pluggy.PluginManager("robustrel")
    pm.add_hookspecs(hookspecs)
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        try:
            module = ep.load()
        except ImportError as exc:
            registry._skip(ep.name, f"missing dependency: {exc}")
            continue
        except (Exception, SystemExit) as exc:  # any error of a plugin's code: that plugin only
            registry._mark_broken(ep.name, "import", exc)
            continue
        dist = getattr(ep, "dist", None)
        version = dist.version if dist is not None else ""
        if pm.is_registered(module):
            continue
        _load_one(pm, registry, module, ep.name, version)
    return registry, pm


def _load_one(pm: pluggy.PluginManager, registry: BackendRegistry, module: Any, label: str,
              version: str) -> None:
    """Register one entry-point plugin; if it raises, undo what it added and mark it broken."""
    before = set(registry._items)
    try:
        pm.register(module, name=label)
        _call_register(pm, module, registry, label, version)
    except (Exception, SystemExit) as exc:
        for name in set(registry._items) - before:
            del registry._items[name]
        if pm.is_registered(module):
            pm.unregister(module)
        registry._mark_broken(label, "registration", exc)


def _call_register(pm: pluggy.PluginManager, plugin: Any, registry: BackendRegistry,
                   label: str, version: str) -> None:
    """Fire the registration hook of one plugin only, so each back-end knows its plugin."""
    others = [p for p in pm.get_plugins() if p is not plugin]
    caller = pm.subset_hook_caller("robustrel_register_backends", remove_plugins=others)
    registry._current_plugin = (label, version)
    try:
        caller(registry=registry)
    finally:
        registry._current_plugin = ("runtime", "")


def _one_line(exc: BaseException, limit: int = 300) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def get_registry() -> BackendRegistry:
    """The process-wide registry, built from the entry points on first use."""
    global _REGISTRY, _MANAGER
    with _LOCK:
        if _REGISTRY is None:
            _REGISTRY, _MANAGER = _build()
        return _REGISTRY


def register_plugin(plugin: Any, name: str | None = None) -> None:
    """Register a plugin object at run time and let it add its back-ends.

    Parameters
    ----------
    plugin : object
        A module or object implementing the hooks.
    name : str, optional
        Its name in the plugin manager.

    Raises
    ------
    ModelError
        If the plugin cannot be registered or its hook raises (the original error is chained);
        the back-ends it added before raising are removed and the plugin is unregistered.
    """
    registry = get_registry()
    assert _MANAGER is not None
    label = name or getattr(plugin, "__name__", type(plugin).__name__)
    if _MANAGER.is_registered(plugin):
        raise ModelError(f"plugin {label!r} is already registered (as "
                         f"{_MANAGER.get_name(plugin)!r}); register each plugin object once")
    taken = name if name is not None else _MANAGER.get_canonical_name(plugin)
    if _MANAGER.has_plugin(taken):
        raise ModelError(f"a plugin named {taken!r} is already registered; give this one "
                         "another name (register_plugin(plugin, name=...))")
    try:
        _MANAGER.register(plugin, name=name)
    except Exception as exc:  # invalid hook implementations, say
        raise ModelError(f"plugin {label!r} cannot be registered: {type(exc).__name__}: "
                         f"{_one_line(exc)}") from exc
    before = set(registry._items)
    try:
        _call_register(_MANAGER, plugin, registry, label, "")
    except (Exception, SystemExit) as exc:  # undo what it added, as for entry points
        for added in set(registry._items) - before:
            del registry._items[added]
        if _MANAGER.is_registered(plugin):
            _MANAGER.unregister(plugin)
        raise ModelError(f"plugin {label!r}: its robustrel_register_backends hook raised "
                         f"{type(exc).__name__}: {_one_line(exc)}; nothing it registered was "
                         "kept (fix the plugin and register it again)") from exc


def reset() -> None:
    """Forget the registry; the next :func:`get_registry` reloads the entry points."""
    global _REGISTRY, _MANAGER
    _REGISTRY = None
    _MANAGER = None
