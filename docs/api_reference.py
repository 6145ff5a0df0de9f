"""The ``robustrel`` section of the API reference, generated from ``robustrel.__all__``.

``robustrel/__init__.py`` lists its public names in groups, each started by a comment; this
module reads that list from the source (its comments are the group titles) and writes one
mkdocstrings block per name under each group's heading.  The MkDocs hook (``hooks.py``) puts it
in place of the marker in ``reference/api.md``; ``tests/test_docs.py`` checks that it names
every entry of ``__all__`` once.
"""

from __future__ import annotations

import importlib.util
import io
import tokenize
from pathlib import Path

#: The line of reference/api.md that the generated section replaces.
MARKER = "<!-- robustrel.__all__ -->"


def groups(source: str) -> list[tuple[str, list[str]]]:
    """``(title, names)`` of each group of ``__all__`` in a module's source, in order.

    Parameters
    ----------
    source : str
        The text of ``robustrel/__init__.py``.
    """
    out: list[tuple[str, list[str]]] = []
    tokens = list(tokenize.generate_tokens(io.StringIO(source).readline))
    start = next(i for i, t in enumerate(tokens) if t.type == tokenize.NAME
                 and t.string == "__all__" and t.start[1] == 0)
    depth = 0
    for tok in tokens[start:]:
        if tok.type == tokenize.OP and tok.string == "[":
            depth += 1
        elif tok.type == tokenize.OP and tok.string == "]":
            break
        elif depth and tok.type == tokenize.COMMENT and tok.start[1] > 0 and tok.line.strip() \
                == tok.string:
            out.append((tok.string.lstrip("# ").strip(), []))
        elif depth and tok.type == tokenize.STRING:
            if not out:
                raise ValueError("robustrel.__all__ must start with a comment naming its group")
            out[-1][1].append(tok.string.strip("\"'"))
    return out


def package_source() -> str:
    """The text of the installed ``robustrel/__init__.py``."""
    spec = importlib.util.find_spec("robustrel")
    assert spec is not None and spec.origin is not None
    return Path(spec.origin).read_text()


def markdown(source: str | None = None) -> str:
    """The generated section: a count line, then each group with its names.

    Parameters
    ----------
    source : str, optional
        The text of ``robustrel/__init__.py`` (the installed one by default).
    """
    grouped = groups(package_source() if source is None else source)
    n = sum(len(names) for _, names in grouped)
    lines = [f"`robustrel` exports {n} names, in {len(grouped)} groups.", ""]
    for title, names in grouped:
        lines += [f"### {title}", ""]
        for name in names:
            lines += [f"::: robustrel.{name}", "    options:", "      heading_level: 4", ""]
    return "\n".join(lines)
