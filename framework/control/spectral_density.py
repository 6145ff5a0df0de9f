"""Two-sided spectral densities of white noise, checked: the ground excitation of the closed loop
and the sensor noise its controller reads.

A density is a real number >= 0 (the paper's S = 1) or a symmetric positive semi-definite
matrix, one row per input it drives; anything else is a :class:`~robustrel.ModelError` that
names the argument and says what to give instead.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robustrel.arrays.real_numbers import real_array
from robustrel.errors import ModelError

__all__ = ["check_spectral_density", "spectral_density_values"]


_SPECTRAL_DENSITY = ("give a real number >= 0 (two-sided, 1 in the paper) or a symmetric "
                     "positive semi-definite matrix of real numbers")


def spectral_density_values(S: Any, name: str = "spectral_density",
                            hint: str = _SPECTRAL_DENSITY) -> np.ndarray:
    """S as a real array (0-d or (l, l)), finite and positive semi-definite; a
    :class:`ModelError` naming ``name`` and its value otherwise (text, complex, NaN, a negative
    or asymmetric matrix).

    Parameters
    ----------
    S : float or (l, l) array_like
        A two-sided spectral density (of the excitation by default).
    name : str
        The argument, as the messages name it.
    hint : str
        What to give instead, ending every message.
    """
    arr = real_array(name, S, f"numbers; {hint}")
    if arr.ndim > 2 or (arr.ndim == 2 and arr.shape[0] != arr.shape[1]) or arr.ndim == 1:
        raise ModelError(f"{name} has shape {arr.shape}; {hint}")
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{name} {S!r} is not finite; {hint}")
    if arr.ndim == 2 and not np.allclose(arr, arr.T):
        raise ModelError(f"{name} {S!r} is not symmetric; {hint}")
    if np.linalg.eigvalsh(0.5 * (np.atleast_2d(arr) + np.atleast_2d(arr).T)).min() < 0:
        raise ModelError(f"{name} {S!r} is not positive semi-definite; {hint}")
    return arr


def check_spectral_density(S: Any, n_disturbances: int) -> np.ndarray:
    """Validate S as a scalar or an (l, l) symmetric positive semi-definite matrix.

    Parameters
    ----------
    S : float or (l, l) array_like
        The two-sided spectral density of the excitation.
    n_disturbances : int
        The number l of disturbance inputs.
    """
    if isinstance(S, (int, float)) and not isinstance(S, bool):  # the common case, cheaply
        if not (np.isfinite(S) and S >= 0):
            raise ModelError(f"spectral_density {S!r} must be finite and positive semi-definite")
        return float(S) * np.eye(n_disturbances)
    arr = np.atleast_2d(spectral_density_values(S))
    if arr.shape == (1, 1) and n_disturbances > 1:
        arr = arr[0, 0] * np.eye(n_disturbances)
    if arr.shape != (n_disturbances, n_disturbances):
        raise ModelError(
            f"spectral_density has shape {np.shape(S)}; give a scalar or a "
            f"({n_disturbances}, {n_disturbances}) matrix"
        )
    return arr
