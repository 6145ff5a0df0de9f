"""How a number is shown in a table, in the terminal and on the HTML page alike."""

from __future__ import annotations

import math

__all__ = ["interval", "number"]


def number(v: float | None, digits: int = 4) -> str:
    """``v`` with ``digits`` significant digits (exponent form outside [1e-3, 1e5)); ``-`` for
    none, ``inf``/``-inf``/``nan`` for those.

    Parameters
    ----------
    v : float or None
        The number.
    digits : int
        Significant digits.
    """
    if v is None:
        return "-"
    if not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if v == 0:
        return "0"
    return f"{v:.{digits}g}" if 1e-3 <= abs(v) < 1e5 else f"{v:.{digits - 1}e}"


def interval(low: float | None, high: float | None) -> str:
    """A confidence interval as ``[low, high]`` (3 significant digits), ``-`` for none.

    Parameters
    ----------
    low, high : float or None
        Its bounds.
    """
    if low is None or high is None:
        return "-"
    return f"[{number(low, 3)}, {number(high, 3)}]"
