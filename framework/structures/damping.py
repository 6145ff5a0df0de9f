"""Damping models of a linear structure: Rayleigh's ``C = a0 M + a1 K`` (coefficients numbers or
parameters) and classical damping of given modal ratios, each built for a batch of samples
from the samples' mass and stiffness matrices.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robustrel.arrays.real_numbers import real_array
from robustrel.errors import ModelError
from robustrel.structures.structure import Batch
from robustrel.uncertainty.names import check_name

__all__ = ["ModalDamping", "RayleighDamping"]


class RayleighDamping:
    """``C = a0 M + a1 K``; each coefficient a number or the name of a parameter.

    Parameters
    ----------
    a0, a1 : float or str
        Mass- and stiffness-proportional coefficients.
    """

    def __init__(self, a0: float | str = 0.0, a1: float | str = 0.0) -> None:
        for name, v in (("a0", a0), ("a1", a1)):
            if isinstance(v, str):
                check_name(v, f"{name}, the name of a parameter,")
            else:
                real_array(name, v, "a number or the name of a parameter")
        self.a0, self.a1 = a0, a1

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """The coefficients given as parameter names."""
        return tuple(v for v in (self.a0, self.a1) if isinstance(v, str))

    def matrix(self, p: Batch, M: np.ndarray, K: np.ndarray) -> np.ndarray:
        """The damping matrices of a batch (N, n, n).

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        M, K : (N, n, n) arrays
            Its mass and stiffness matrices.
        """
        def coef(v: float | str) -> Any:
            return np.asarray(p[v], dtype=float)[:, None, None] if isinstance(v, str) else v
        return coef(self.a0) * M + coef(self.a1) * K


class ModalDamping:
    """Classical damping with given modal ratios: ``C = M Phi diag(2 zeta_j omega_j) Phi^T M``
    with the mass-normalised modes ``Phi`` of each sample (one batched symmetric eigenproblem).

    Parameters
    ----------
    ratios : float or sequence of float
        The damping ratio of every mode, or one per mode (lowest first).
    """

    def __init__(self, ratios: Any) -> None:
        r = np.atleast_1d(real_array("ratios", ratios, "damping ratios (numbers >= 0)"))
        if r.ndim != 1 or np.any(r < 0) or not np.all(np.isfinite(r)):
            raise ModelError(f"modal damping ratios must be finite numbers >= 0, got {ratios!r}")
        self.ratios = r

    parameter_names: tuple[str, ...] = ()

    def matrix(self, p: Batch, M: np.ndarray, K: np.ndarray) -> np.ndarray:
        """The damping matrices of a batch (N, n, n).

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch (unused: the ratios are fixed).
        M, K : (N, n, n) arrays
            Its mass and stiffness matrices.
        """
        n = M.shape[1]
        zeta = np.broadcast_to(self.ratios, (n,)) if self.ratios.size == 1 else self.ratios
        if zeta.size != n:
            raise ModelError(f"ModalDamping has {zeta.size} ratios for {n} modes")
        L = np.linalg.cholesky(M)  # M = L L^T
        Linv = np.linalg.inv(L)
        lam, V = np.linalg.eigh(Linv @ K @ np.swapaxes(Linv, 1, 2))
        phi = np.swapaxes(Linv, 1, 2) @ V  # mass-normalised modes
        omega = np.sqrt(np.maximum(lam, 0.0))
        MP = M @ phi
        return MP @ ((2.0 * zeta * omega)[:, :, None] * np.swapaxes(MP, 1, 2))
