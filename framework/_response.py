"""Stationary response of the closed loop to white-noise excitation.

With ground acceleration of two-sided spectral density S, the stationary covariance of the
closed-loop state solves ``A_cl X + X A_cl^T + 2 pi E_cl S E_cl^T = 0`` (Eq. (13) of the paper
with dX/dt = 0), and the RMS of a response ``y = C_cl z`` is ``sqrt(C_cl X C_cl^T)``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import scipy.linalg

from ._blocks import map_chunks
from ._closed_loop import ClosedLoop, ClosedLoopBatch
from ._lyapunov import output_variance_batch, solve_lyapunov_batch
from ._numbers import real_array
from .errors import ModelError

__all__ = ["check_spectral_density", "disturbances", "rms", "stationary_covariance"]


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


def disturbances(batch: ClosedLoopBatch, spectral_density: Any) -> tuple[np.ndarray, np.ndarray]:
    """The loop's white-noise inputs and their spectral density: the excitation's ``(E, S)``,
    with the sensor noise's columns ``G`` and density appended where the loop has it.

    Parameters
    ----------
    batch : ClosedLoopBatch
        The assembled loop.
    spectral_density : float or (l, l) array
        Two-sided spectral density S of the excitation.
    """
    S = check_spectral_density(spectral_density, batch.E.shape[2])
    if batch.G is None:
        return batch.E, S
    return (np.concatenate([batch.E, batch.G], axis=2),
            scipy.linalg.block_diag(S, batch.loop.sensor_noise))


def stationary_covariance(batch: ClosedLoopBatch, spectral_density: Any = 1.0) -> np.ndarray:
    """Stationary state covariance (N, n_cl, n_cl); rows of unstable samples are +inf.

    Parameters
    ----------
    batch : ClosedLoopBatch
    spectral_density : float or (l, l) array
        Two-sided spectral density S of the excitation.
    """
    E, S = disturbances(batch, spectral_density)
    Q = 2.0 * np.pi * E @ S @ np.swapaxes(E, 1, 2)
    finite = np.flatnonzero(np.all(np.isfinite(batch.A), axis=(1, 2)))
    X = np.full(batch.A.shape, np.inf)
    if finite.size:
        lam, V = np.linalg.eig(batch.A[finite])
        ok = lam.real.max(axis=1) < 0
        stable = finite[ok]
        if stable.size:
            X[stable] = solve_lyapunov_batch(batch.A[stable], Q[stable], eig=(lam[ok], V[ok]))
    return X


def rms(loop: ClosedLoop, params: Mapping[str, Any], outputs: Sequence[str],
        spectral_density: Any = 1.0) -> np.ndarray:
    """Stationary RMS of named responses for a batch of parameter values.

    Parameters
    ----------
    loop : ClosedLoop
    params : mapping name -> float or (N,) array
    outputs : sequence of str
        Response names (``loop.output_names``), e.g. ``["x", "v", "u"]``.
    spectral_density : float or (l, l) array

    Returns
    -------
    ndarray, shape (N, len(outputs))
        RMS values; ``inf`` where the closed loop is unstable.
    """
    loop.check_outputs(outputs)
    keys = list(params)
    p = [np.atleast_1d(np.asarray(params[k], dtype=float)) for k in keys]
    n = max(len(v) for v in p)
    X = np.column_stack([np.broadcast_to(v, (n,)) for v in p])
    def block(xb: np.ndarray) -> np.ndarray:  # assembly and modal variances, block by block
        batch = loop.assemble(dict(zip(keys, xb.T, strict=True)))
        E, S = disturbances(batch, spectral_density)
        return np.sqrt(output_variance_batch(batch.A, E, S, batch.output_map(outputs)))

    return map_chunks(block, X)
