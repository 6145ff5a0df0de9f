"""The text of a problem file: TOML parsing, key paths, and the line each key stands on.

A key path is a tuple of table keys and array indices, written ``structure.mass[1][0]`` or
``parameters.k1.std``.  :class:`KeyLines` scans the text once (after :mod:`tomllib` has accepted
it) for table headers (``[a.b]``, ``[[a]]``), ``key = value`` lines (dotted keys included),
inline tables and the elements of arrays, so that an error about any value can name the line it
stands on.  A key that the file does not contain (a missing one) gets the line of the nearest
enclosing table that it does; a path none of whose prefixes is in the file gets no line.  The
scan is linear in the file's length, and it bounds how deep arrays and inline tables nest
(:data:`MAX_ARRAY_DEPTH`, :data:`MAX_NESTING`).  A UTF-8 byte-order mark at the start of the
text is skipped (Windows editors write one).
"""

from __future__ import annotations

import bisect
import re
import tomllib
from array import array
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from robustrel.errors import ModelError
from robustrel.uncertainty.names import describe

__all__ = ["MAX_ARRAY_DEPTH", "MAX_NESTING", "Issue", "KeyLines", "Path", "ProblemFileError",
           "format_path", "read_toml"]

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
            key = part if _BARE.fullmatch(part) else _quoted(part)
            out += f".{key}" if out else key
    return out or "(top level)"


def _quoted(key: str) -> str:
    """A key as a TOML basic string, every character that does not print escaped (so that a
    key holding a newline or an escape sequence cannot forge a line of a message)."""
    out = []
    for ch in key:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ch.isprintable():
            out.append(ch)
        else:
            out.append(f"\\u{ord(ch):04X}" if ord(ch) < 0x10000 else f"\\U{ord(ch):08X}")
    return '"' + "".join(out) + '"'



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


def _error_position(text: str, line: int, column: int) -> str:
    """What stands at a (1-based) line and column when it is a character that cannot be seen
    (a byte-order mark, a zero-width space, a control character), for a syntax error's message."""
    offsets = [0] + [m.end() for m in re.finditer("\n", text)]
    if not 1 <= line <= len(offsets):
        return ""
    pos = offsets[line - 1] + column - 1
    ch = text[pos] if 0 <= pos < len(text) else ""
    if not ch or (ch.isprintable() and not ch.isspace() and ord(ch) != 0xFEFF) or ch in " \t\n":
        return ""
    mark = ", a byte-order mark where only the file's start may hold one" if ch == "\ufeff" else ""
    return f" (the character there is {describe(ch)}{mark}, which cannot be seen: delete it)"


def read_toml(text: str, source: str = "") -> dict[str, Any]:
    """The file's tables, or a :class:`ProblemFileError` with the line and column of a TOML
    syntax error (and of values nested too deeply for the parser).

    Parameters
    ----------
    text : str
        The file's text (a byte-order mark at its start is skipped).
    source : str
        Its name, for the message.
    """
    text = text.removeprefix("\ufeff")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        line = int(m.group(1)) if m else None
        what = msg[: m.start()].strip() if m else msg
        col = f" at column {m.group(2)}" if m else ""
        seen = _error_position(text, int(m.group(1)), int(m.group(2))) if m else ""
        raise ProblemFileError([Issue("TOML syntax", f"{what}{col}{seen}; the file is not valid "
                                      "TOML (https://toml.io)", line)], source) from None
    except RecursionError:
        deep = KeyLines(text).too_deep
        issue = deep or Issue("TOML syntax", "values are nested too deeply for the TOML parser; "
                              f"a problem file nests arrays at most {MAX_ARRAY_DEPTH} deep")
        raise ProblemFileError([issue], source) from None


#: How deep arrays may nest in arrays: what the deepest value of a problem file needs, a
#: transfer-function controller's numerators (actuator, sensor, coefficients); a matrix needs 2.
MAX_ARRAY_DEPTH = 3
#: How deep arrays and inline tables may nest together (a parameter's inline table holding its
#: domain's array is 2; deeper nesting is refused before anything walks it recursively).
MAX_NESTING = 8
_BLANKS = re.compile(r"(?:[ \t\r\n]++|#[^\n]*+)*+")
_SPACES = re.compile(r"[ \t\r]*")
_SCALAR = re.compile(r"[^,\]}\s#]+")
#: An array element that is a number (or another bare value) with the blanks, comments and
#: comma around it; possessive, so that a word of a comment is never taken for an element.
_ELEMENT = re.compile(r"(?:[ \t\r\n]++|#[^\n]*+)*+([^,\[\]{}\s#\"']++)(?:[ \t\r\n]++|#[^\n]*+)*+,?")


class KeyLines:
    """The line of every key, table and array element of a (valid) TOML text, read in one pass
    in linear time: positions are recorded as the scan meets them and turned into lines (by
    bisection in the offsets of the newlines) only when a line is asked for.

    Parameters
    ----------
    text : str
        The file's text.

    Attributes
    ----------
    too_deep : Issue or None
        The first value nested deeper than :data:`MAX_ARRAY_DEPTH` arrays or
        :data:`MAX_NESTING` arrays and inline tables, where the scan stopped.
    """

    def __init__(self, text: str) -> None:
        self.text = text.removeprefix("\ufeff")
        self._keys_at: dict[Path, int] = {}
        self._elements: dict[Path, array] = {}
        self._arrays: dict[Path, int] = {}
        self._newlines = array("q", (m.start() for m in re.finditer("\n", self.text)))
        self._pos = 0
        self._depth = [0, 0]  # arrays, arrays and inline tables
        self.too_deep: Issue | None = None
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
            if path in self._keys_at:
                return self._line(self._keys_at[path])
            last, parent = path[-1], path[:-1]
            if isinstance(last, int) and parent in self._elements:
                positions = self._elements[parent]
                if 0 <= last < len(positions):
                    return self._line(positions[last])
            path = parent
        return None

    # ------------------------------------------------------------------ the scanner
    def _line(self, pos: int) -> int:
        return bisect.bisect_left(self._newlines, pos) + 1

    def _record(self, path: Path, pos: int) -> None:
        self._keys_at.setdefault(path, pos)

    def _skip_blank(self, newlines: bool) -> None:
        pattern = _BLANKS if newlines else _SPACES
        self._pos = pattern.match(self.text, self._pos).end()  # type: ignore[union-attr]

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
            self._nested(path, is_array=True)
        elif c == "{":
            self._nested(path, is_array=False)
        else:
            m = _SCALAR.match(t, self._pos)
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

    def _nested(self, path: Path, *, is_array: bool) -> None:
        """An array or an inline table, its depth bounded (a ValueError stops the scan)."""
        self._depth[0] += is_array
        self._depth[1] += 1
        if self._depth[0] > MAX_ARRAY_DEPTH or self._depth[1] > MAX_NESTING:
            self.too_deep = Issue(format_path(path), self._too_deep_message(),
                                  self._line(self._pos))
            raise ValueError("nested too deeply")
        (self._array if is_array else self._inline_table)(path)
        self._depth[0] -= is_array
        self._depth[1] -= 1

    def _too_deep_message(self) -> str:
        if self._depth[0] > MAX_ARRAY_DEPTH:
            return (f"holds arrays nested more than {MAX_ARRAY_DEPTH} deep; a matrix is an array "
                    "of rows (2 deep), and the deepest value of a problem file, a "
                    "transfer-function controller's numerators (one array per actuator of one "
                    f"per sensor of coefficients), is {MAX_ARRAY_DEPTH} deep")
        return (f"holds arrays and inline tables nested more than {MAX_NESTING} deep; write the "
                "deeper tables as [table] sections")

    def _array(self, path: Path) -> None:
        self._pos += 1
        t = self.text
        positions = self._elements.setdefault(path, array("q"))
        element = _ELEMENT.match
        while True:
            m = element(t, self._pos)
            if m is not None:  # a number (or a bare word) and its comma, the common case
                positions.append(m.start(1))
                self._pos = m.end()
                continue
            self._skip_blank(True)
            if t[self._pos] == "]":
                self._pos += 1
                return
            positions.append(self._pos)
            self._value((*path, len(positions) - 1))
            self._skip_blank(True)
            if t[self._pos] == ",":
                self._pos += 1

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
