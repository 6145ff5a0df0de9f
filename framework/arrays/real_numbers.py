"""Arguments that must be real numbers: one conversion with one kind of message."""

from __future__ import annotations

from typing import Any

import numpy as np

from robustrel.errors import ModelError

__all__ = ["real_array"]


def real_array(name: str, value: Any, what: str) -> np.ndarray:
    """``value`` as a float array, or a :class:`ModelError` naming ``name``, the value and what
    to give (``what``) when it is not real numbers (text, complex values, ragged rows, None).

    Parameters
    ----------
    name : str
        The argument, as the message names it.
    value : array_like
        What was given.
    what : str
        What to give instead, completing "``name`` must be ...".
    """
    try:
        arr = np.asarray(value)
        if arr.dtype.kind not in "iuf":
            raise TypeError(arr.dtype)
        return np.asarray(arr, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be {what}; got {value!r}") from None
