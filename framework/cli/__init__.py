"""The ``robustrel`` command line: its parser and commands, and the HTML pages the commands write.

The top layer: it may import anything in the core, never a plugin module.
"""

from robustrel.cli.commands import main

__all__ = ["main"]
