"""How a number is shown in a table, in the terminal and on the HTML page alike.

Every function takes what a record may hold: a float, an int, None, an infinite or NaN float,
or a number that arrived as a string (from JSON, say); none of them raises on any of these.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["as_float", "fixed", "interval", "number", "page_number"]


def as_float(v: Any) -> float | None:
    """``v`` as a float: None for None, NaN for what is no number (``"inf"``, ``"nan"`` and
    numeric strings are read).

    Parameters
    ----------
    v : object
        A number, a string holding one, or None.
    """
    if v is None:
        return None
    try:
        return float(v)
    except (TypeError, ValueError, OverflowError):
        return math.nan


def number(v: Any, digits: int = 4, *, infinity: str = "inf") -> str:
    """``v`` with ``digits`` significant digits (exponent form outside [1e-3, 1e5)); ``-`` for
    none, ``infinity``/``-infinity``/``nan`` for those; a string that holds no number is shown
    as it is.

    Parameters
    ----------
    v : float, str or None
        The number.
    digits : int
        Significant digits.
    infinity : str
        How infinity is written (``inf`` in the terminal, ``∞`` on the page).
    """
    if v is None:
        return "-"
    x = as_float(v)
    if x is None or (math.isnan(x) and isinstance(v, str) and v.strip().lower() != "nan"):
        return str(v)
    if not math.isfinite(x):
        return "nan" if math.isnan(x) else (infinity if x > 0 else f"-{infinity}")
    if x == 0:
        return "0"
    return f"{x:.{digits}g}" if 1e-3 <= abs(x) < 1e5 else f"{x:.{digits - 1}e}"


def page_number(v: Any, digits: int = 4) -> str:
    """:func:`number` as the HTML page writes it: infinity as ``∞``.

    Parameters
    ----------
    v : float, str or None
        The number.
    digits : int
        Significant digits.
    """
    return number(v, digits, infinity="∞")


def fixed(v: Any, decimals: int, *, infinity: str = "inf") -> str:
    """``v`` with ``decimals`` decimals (a share in percent, a wall time), never raising.

    Parameters
    ----------
    v : float, str or None
        The number.
    decimals : int
        Decimals.
    infinity : str
        How infinity is written.
    """
    x = as_float(v)
    if x is None:
        return "-"
    if not math.isfinite(x):
        return number(v, infinity=infinity)
    return f"{x:.{decimals}f}"


def interval(low: Any, high: Any, *, infinity: str = "inf") -> str:
    """A confidence interval as ``[low, high]`` (3 significant digits), ``-`` for none.

    Parameters
    ----------
    low, high : float or None
        Its bounds.
    infinity : str
        How infinity is written.
    """
    if low is None or high is None:
        return "-"
    return f"[{number(low, 3, infinity=infinity)}, {number(high, 3, infinity=infinity)}]"
