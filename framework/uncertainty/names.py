"""Names that read as what they are: the one check of every name robustrel is given.

Parameter names, the names of responses, sensors, degrees of freedom, controllers and limit
states are read by people (in tables, messages, reports) and by Python, which reads an
identifier in its NFKC form (``𝑘``, U+1D458 MATHEMATICAL ITALIC SMALL K, *is* ``k`` in an
expression).  So a name is refused unless

- every character of it prints (no newline, tab, escape, zero-width or other invisible
  character: a name holding them can forge lines of a terminal table);
- it is in Unicode normal form NFC and holds no compatibility character, i.e. it equals its NFKC
  form (``µ`` MICRO SIGN is the compatibility twin of ``μ`` GREEK SMALL LETTER MU);
- where an identifier is needed (a parameter, a response), ``str.isidentifier`` holds;

and no two names of one collection fold (NFKC, then case folding) to one name.  Every message
names the offending code point(s) and says what to write instead.

May import :mod:`robustrel.errors` only.
"""

from __future__ import annotations

import unicodedata
from collections.abc import Iterable

from robustrel.errors import ModelError

__all__ = ["check_distinct", "check_name", "clashes", "describe", "fold", "name_problem",
           "printable_problem"]

#: Names of the control characters, which the Unicode database leaves unnamed.
_CONTROLS = {0x00: "NULL", 0x07: "BELL", 0x08: "BACKSPACE", 0x09: "CHARACTER TABULATION",
             0x0A: "LINE FEED", 0x0B: "LINE TABULATION", 0x0C: "FORM FEED",
             0x0D: "CARRIAGE RETURN", 0x1B: "ESCAPE", 0x7F: "DELETE"}


def describe(text: str) -> str:
    """``"U+1D458 MATHEMATICAL ITALIC SMALL K"`` for each character of ``text``, comma-separated.

    Parameters
    ----------
    text : str
        One or more characters.
    """
    out = []
    for ch in text:
        name = unicodedata.name(ch, "") or _CONTROLS.get(ord(ch), "")
        if not name:
            name = f"(a {'control' if unicodedata.category(ch) == 'Cc' else 'unnamed'} "\
                   "character)"
        out.append(f"U+{ord(ch):04X} {name}")
    return ", ".join(out)


def _codes(text: str) -> str:
    return " ".join(f"U+{ord(ch):04X}" for ch in text)


def printable_problem(text: str, what: str = "name") -> str | None:
    """What is wrong with a text shown on one line (a title, a unit) that holds a character
    which does not print, or None.

    Parameters
    ----------
    text : str
        The text.
    what : str
        What it is, for the message.
    """
    for ch in text:
        if not ch.isprintable():
            return (f"{what} {text!r} holds {describe(ch)}, a character that does not print "
                    "(a control, format or line-separating character, which can forge lines "
                    "of a terminal table); remove it")
    return None


def _normal_form_problem(name: str, what: str) -> str | None:
    """The message for a name that is not its own NFKC form, or None."""
    nfkc = unicodedata.normalize("NFKC", name)
    if nfkc == name:
        return None
    for ch in name:
        folded = unicodedata.normalize("NFKC", ch)
        if folded != ch:
            return (f"{what} {name!r} holds {describe(ch)}, a compatibility character that "
                    f"Python reads as {folded!r} ({_codes(folded)}); write {nfkc!r}")
    i = 0  # every character is its own NFKC form: a sequence composes (NFC) differently
    nfc = unicodedata.normalize("NFC", name)
    while i < min(len(name), len(nfc)) and name[i] == nfc[i]:
        i += 1
    j = 0
    while j < min(len(name), len(nfc)) - i and name[-1 - j] == nfc[-1 - j]:
        j += 1
    part, composed = name[i:len(name) - j], nfc[i:len(nfc) - j]
    return (f"{what} {name!r} is not in Unicode normal form NFC: its characters {describe(part)} "
            f"are written {composed!r} ({describe(composed)}) in NFC, as Python reads them; "
            f"write {nfkc!r} ({_codes(nfkc)})")


def name_problem(name: object, what: str = "name", *, identifier: bool = True) -> str | None:
    """What is wrong with a name, or None when it reads as what it is.

    Parameters
    ----------
    name : object
        The name given.
    what : str
        What it names, for the message (``"parameter name"``).
    identifier : bool
        Whether it must be a Python identifier (a parameter, a response); a label (a controller,
        a limit state, a degree of freedom) need only print and be normalised.
    """
    if not isinstance(name, str):
        return f"{what} must be a string, got {name!r} ({type(name).__name__})"
    if not name:
        return f"{what} is empty; give a name such as 'k1'"
    problem = printable_problem(name, what) or _normal_form_problem(name, what)
    if problem is None and identifier and not name.isidentifier():
        problem = (f"{what} {name!r} must be an identifier (letters, digits and underscores, "
                   "not starting with a digit)")
    return problem


def check_name(name: object, what: str = "name", *, identifier: bool = True) -> str:
    """The name, or a :class:`ModelError` saying what is wrong with it (:func:`name_problem`).

    Parameters
    ----------
    name : object
        The name given.
    what : str
        What it names, for the message.
    identifier : bool
        Whether it must be a Python identifier.
    """
    problem = name_problem(name, what, identifier=identifier)
    if problem is not None:
        raise ModelError(problem)
    return name  # type: ignore[return-value]


def fold(name: str) -> str:
    """The form two names that read alike share: NFKC, case-folded, NFKC again (``k`` and
    ``K`` are two names to Python, but one to a reader of a report: refused together).

    Parameters
    ----------
    name : str
        A name.
    """
    return unicodedata.normalize("NFKC", unicodedata.normalize("NFKC", name).casefold())


def _difference(a: str, b: str) -> str:
    """Where two names differ, by code point."""
    i = 0
    while i < min(len(a), len(b)) and a[i] == b[i]:
        i += 1
    j = 0
    while j < min(len(a), len(b)) - i and a[-1 - j] == b[-1 - j]:
        j += 1
    da, db = a[i:len(a) - j], b[i:len(b) - j]
    return f"{a!r} holds {describe(da) or 'nothing'} where {b!r} holds {describe(db) or 'nothing'}"


def clashes(names: Iterable[str], what: str = "name") -> list[tuple[str, str, str]]:
    """Every pair of distinct names that fold to one (:func:`fold`): ``(first, later,
    message)``, the later name being the one to rename (the one that is not its own NFKC form,
    when one of the two is not).

    Parameters
    ----------
    names : iterable of str
        The names of one collection, in order.
    what : str
        What they name, for the message (``"parameter name"``).
    """
    seen: dict[str, str] = {}
    out = []
    for name in names:
        if not isinstance(name, str):
            continue
        key = fold(name)
        first = seen.setdefault(key, name)
        if first != name and _normal_form_problem(first, "") and not _normal_form_problem(name,
                                                                                        ""):
            first, name = name, first  # the one to rename is the one Python reads otherwise
        if first != name:
            out.append((first, name, (
                f"{what}s {first!r} and {name!r} read as one name ({key!r} folded): "
                f"{_difference(first, name)}; rename one so that no two names read alike")))
    return out


def check_distinct(names: Iterable[str], what: str = "name") -> None:
    """A :class:`ModelError` when two names of one collection fold to one (:func:`clashes`).

    Parameters
    ----------
    names : iterable of str
        The names.
    what : str
        What they name, for the message.
    """
    found = clashes(names, what)
    if found:
        raise ModelError(found[0][2])
