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

from robustrel.arrays.blocks import map_chunks
from robustrel.control.closed_loop import ClosedLoop, ClosedLoopBatch
from robustrel.control.spectral_density import check_spectral_density
from robustrel.limit_states.lyapunov import output_variance_batch, solve_lyapunov_batch

__all__ = ["disturbances", "rms", "stationary_covariance"]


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
