"""The text of a problem file: TOML parsing, key paths, and the line each key stands on.

A key path is a tuple of table keys and array indices, written ``structure.mass[1][0]`` or
``parameters.k1.std``.  :class:`KeyLines` scans the text once (after :mod:`tomllib` has accepted
it) for table headers (``[a.b]``, ``[[a]]``), ``key = value`` lines (dotted keys included),
inline tables and the elements of arrays, so that an error about any value can name the line it
stands on.  A key that the file does not contain (a missing one) gets the line of the nearest
enclosing table that it does; a path none of whose prefixes is in the file gets no line.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from robustrel.errors import ModelError

__all__ = ["Issue", "KeyLines", "Path", "ProblemFileError", "format_path", "read_toml"]

Path = tuple[str | int, ...]
_BARE = re.compile(r"[A-Za-z0-9_-]+")


def format_path(path: Sequence[str | int]) -> str:
    """``("structure", "mass", 1, 0)`` as ``structure.mass[1][0]``; keys that are not bare
    TOML keys are quoted.

    Parameters
    ----------
    path : sequence of str or int
        Table keys and array indices.
    """
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            key = part if _BARE.fullmatch(part) else '"' + part.replace('"', '\\"') + '"'
            out += f".{key}" if out else key
    return out or "(top level)"


@dataclass(frozen=True)
class Issue:
    """One error of a problem file.

    Attributes
    ----------
    key : str
        The key path it is about (``parameters.k1.std``).
    message : str
        What is wrong and how to fix it.
    line : int or None
        The line the key stands on, where it can be told.
    """

    key: str
    message: str
    line: int | None = None

    def format(self, source: str = "") -> str:
        """``source:line: key: message`` on one line.

        Parameters
        ----------
        source : str
            The file's name.
        """
        where = ":".join(str(s) for s in (source, self.line) if s not in ("", None))
        return f"{where + ': ' if where else ''}{self.key}: {' '.join(self.message.split())}"


class ProblemFileError(ModelError):
    """A problem file that cannot be run: every error found, each naming its key and line.

    Parameters
    ----------
    issues : sequence of Issue
        The errors, in the order of the file.
    source : str
        The file's name, for the messages.
    """

    def __init__(self, issues: Sequence[Issue], source: str = "") -> None:
        self.issues = tuple(issues)
        self.source = source
        super().__init__("\n".join(i.format(source) for i in self.issues))

    def lines(self) -> list[str]:
        """One line per error."""
        return [i.format(self.source) for i in self.issues]


def read_toml(text: str, source: str = "") -> dict[str, Any]:
    """The file's tables, or a :class:`ProblemFileError` with the line and column of a TOML
    syntax error.

    Parameters
    ----------
    text : str
        The file's text.
    source : str
        Its name, for the message.
    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        line = int(m.group(1)) if m else None
        what = msg[: m.start()].strip() if m else msg
        col = f" at column {m.group(2)}" if m else ""
        raise ProblemFileError([Issue("TOML syntax", f"{what}{col}; the file is not valid TOML "
                                      "(https://toml.io)", line)], source) from None


class KeyLines:
    """The line of every key, table and array element of a (valid) TOML text.

    Parameters
    ----------
    text : str
        The file's text.
    """

    def __init__(self, text: str) -> None:
        self.text = text
        self.lines: dict[Path, int] = {}
        self._arrays: dict[Path, int] = {}
        self._pos = 0
        try:
            self._scan()
        except (IndexError, ValueError):  # text tomllib accepted but this scanner does not
            pass  # read: the lines found so far are kept, the rest are not told

    def line_of(self, path: Sequence[str | int]) -> int | None:
        """The line of ``path``, or of its nearest prefix that the file contains.

        Parameters
        ----------
        path : sequence of str or int
            The key path.
        """
        path = tuple(path)
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return None

    # ------------------------------------------------------------------ the scanner
    def _line(self, pos: int) -> int:
        return self.text.count("\n", 0, pos) + 1

    def _record(self, path: Path, pos: int) -> None:
        self.lines.setdefault(path, self._line(pos))

    def _skip_blank(self, newlines: bool) -> None:
        t = self.text
        while self._pos < len(t):
            c = t[self._pos]
            if c in " \t\r" or (newlines and c == "\n"):
                self._pos += 1
            elif c == "#" and newlines:
                end = t.find("\n", self._pos)
                self._pos = len(t) if end < 0 else end
            else:
                return

    def _scan(self) -> None:
        t = self.text
        table: Path = ()
        while True:
            self._skip_blank(True)
            if self._pos >= len(t):
                return
            if t[self._pos] == "[":
                table = self._header()
            else:
                self._key_value(table)
            self._skip_blank(False)
            if self._pos < len(t) and t[self._pos] == "#":
                self._skip_blank(True)

    def _header(self) -> Path:
        start = self._pos
        many = self.text.startswith("[[", start)
        self._pos += 2 if many else 1
        keys = self._keys()
        self._pos = self.text.index("]]" if many else "]", self._pos) + (2 if many else 1)
        resolved: Path = ()
        for i, key in enumerate(keys):
            resolved += (key,)
            last = i == len(keys) - 1
            if last and many:
                self._arrays[resolved] = self._arrays.get(resolved, -1) + 1
                self._record(resolved, start)
                resolved += (self._arrays[resolved],)
            elif resolved in self._arrays:
                resolved += (self._arrays[resolved],)
            self._record(resolved, start)
        return resolved

    def _keys(self) -> list[str]:
        """A dotted key at the cursor, its parts unquoted."""
        t, out = self.text, []
        while True:
            self._skip_blank(False)
            c = t[self._pos]
            if c in "\"'":
                out.append(self._string())
            else:
                m = _BARE.match(t, self._pos)
                if m is None:
                    raise ValueError(f"no key at {self._pos}")
                out.append(m.group())
                self._pos = m.end()
            self._skip_blank(False)
            if self._pos < len(t) and t[self._pos] == ".":
                self._pos += 1
                continue
            return out

    def _key_value(self, table: Path) -> None:
        start = self._pos
        path = table + tuple(self._keys())
        for i in range(len(table) + 1, len(path) + 1):
            self._record(path[:i], start)
        self._skip_blank(False)
        self._pos += 1  # "="
        self._skip_blank(False)
        self._value(path)

    def _value(self, path: Path) -> None:
        t = self.text
        c = t[self._pos]
        if c in "\"'":
            self._string()
        elif c == "[":
            self._array(path)
        elif c == "{":
            self._inline_table(path)
        else:
            m = re.compile(r"[^,\]}\s#]+").match(t, self._pos)
            self._pos = m.end() if m else self._pos + 1

    def _string(self) -> str:
        t, q = self.text, self.text[self._pos]
        if t.startswith(q * 3, self._pos):
            end = t.index(q * 3, self._pos + 3)
            while t.startswith(q, end + 3):  # up to two quotes may close the content
                end += 1
            value = t[self._pos + 3: end]
            self._pos = end + 3
            return value
        i = self._pos + 1
        while t[i] != q:
            i += 2 if (q == '"' and t[i] == "\\") else 1
        value = t[self._pos + 1: i]
        self._pos = i + 1
        return value.replace('\\"', '"') if q == '"' else value

    def _array(self, path: Path) -> None:
        self._pos += 1
        index = 0
        while True:
            self._skip_blank(True)
            if self.text[self._pos] == "]":
                self._pos += 1
                return
            self._record((*path, index), self._pos)
            self._value((*path, index))
            self._skip_blank(True)
            if self.text[self._pos] == ",":
                self._pos += 1
            index += 1

    def _inline_table(self, path: Path) -> None:
        self._pos += 1
        while True:
            self._skip_blank(True)
            if self.text[self._pos] == "}":
                self._pos += 1
                return
            self._key_value(path)
            self._skip_blank(True)
            if self.text[self._pos] == ",":
                self._pos += 1
