"""MkDocs hook: keep the ``robustrel`` console script out of griffe's way.

``mkdocs`` runs as a script, so its directory (the environment's ``bin``) is first on
``sys.path``; that directory holds the ``robustrel`` console script, which griffe would take for
a namespace package named ``robustrel`` and then find none of its members. Dropping such
directories from ``sys.path`` before mkdocstrings starts lets griffe find the installed package
(an editable install maps ``robustrel`` to ``framework/``).
"""

from __future__ import annotations

import os
import sys

from mkdocs.plugins import event_priority

sys.path.insert(0, os.path.dirname(__file__))
import api_reference


@event_priority(100)  # before mkdocstrings reads sys.path
def on_config(config):
    sys.path[:] = [p for p in sys.path if not os.path.isfile(os.path.join(p or ".", "robustrel"))]
    return config


def on_page_markdown(markdown, page, config, files):
    """Put the section generated from ``robustrel.__all__`` in place of its marker."""
    if api_reference.MARKER in markdown:
        return markdown.replace(api_reference.MARKER, api_reference.markdown())
    return markdown
