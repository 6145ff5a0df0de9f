"""The hook specification of robustrel's plugin seam (pluggy project name ``"robustrel"``).

A plugin is any importable module or object registered through the ``robustrel`` entry-point
group (or with :func:`robustrel.plugin.register_plugin` at run time) that implements some of
these hooks with ``@robustrel.hookimpl``.
"""

from __future__ import annotations

from typing import Protocol

import pluggy

__all__ = ["BackendAdder", "hookimpl", "hookspec"]

hookspec = pluggy.HookspecMarker("robustrel")
hookimpl = pluggy.HookimplMarker("robustrel")


class BackendAdder(Protocol):
    """What a plugin's hook does with the registry it is given: add back-end classes.

    The registry passed in is a :class:`~robustrel.plugin.BackendRegistry`; this is the part of
    it a hook uses, stated here so that the hook specification depends on nothing else.
    """

    def add(self, cls: type) -> None:
        """Register a back-end class under its ``name``; a name already taken is an error.

        Parameters
        ----------
        cls : type
            A :class:`~robustrel.plugin.Backend` subclass.
        """


@hookspec
def robustrel_register_backends(registry: BackendAdder) -> None:
    """Add back-end classes to the registry.

    Fires once, when the registry is first built (plugin loading is lazy: importing robustrel
    loads nothing).  Every implementation is called; each adds its classes with
    ``registry.add(cls)``.  Return values are ignored.  A name already taken is an error, so a
    plugin cannot silently shadow another one's back-end.

    Parameters
    ----------
    registry : BackendAdder
        The registry to add to (a :class:`~robustrel.plugin.BackendRegistry`).
    """
