"""Sensitivities of closed-loop eigenvalues and stationary RMS responses.

Eigenvalues: ``d lambda_k / d p = w_k (dA/dp) v_k`` with ``W = V^{-1}`` (left eigenvectors as
rows, so ``w_k v_k = 1``), valid for simple eigenvalues.  RMS responses: with ``A X + X A^T + Q
= 0`` and ``sigma^2 = c X c^T``, one adjoint solve ``A^T L + L A + c^T c = 0`` gives every
parameter's derivative, ``d sigma^2 / d p = 2 c X dc^T + tr(L (dA X + X dA^T + dQ))``.

The derivatives of the *matrices* (``dA/dp``, ``dQ/dp``, ``dc/dp``) are central differences of the
algebraic closed-loop assembly, which involves no eigenvalue or Lyapunov solve (a semi-analytic
sensitivity, as direct differentiation is in finite-element reliability).  No library offers
these for stacked matrices, so they are written here.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from robustrel.arrays.blocks import stack_columns
from robustrel.limit_states.lyapunov import balanced_eigenvectors, solve_lyapunov_batch

__all__ = ["eigenvalue_derivatives", "matrix_derivatives", "matrix_derivatives_x",
           "modal_variance_gradient", "rms_variance_derivatives"]

Batch = Mapping[str, np.ndarray]

#: Perturbed copies assembled per call by :func:`matrix_derivatives`.
_BLOCK = 64


def matrix_derivatives(build: Callable[[Batch], tuple[np.ndarray, ...]], p: Batch,
                       names: Sequence[str], *, rel_step: float = 1e-6,
                       with_base: bool = False, stacked: bool = False) -> Any:
    """Central differences of the arrays returned by ``build(p)`` for each parameter in ``names``.

    The step of parameter ``k`` is ``rel_step * |p_k|`` per sample (``rel_step`` where
    ``p_k = 0``).  ``build`` must act sample by sample (as a closed-loop assembly does): all
    ``2 len(names)`` perturbed copies of the batch go through it in one call.

    The derivatives are a list over the parameters of tuples (one array per array of
    ``build``), or with ``stacked`` a tuple over the arrays of ``build`` of arrays
    ``(P, N, ...)``.  With ``with_base`` the unperturbed batch goes through the same call, and
    the result is ``(build(p), derivatives)``: one assembly serves a value and its gradient.
    """
    keys = list(p)
    if not names and not with_base:
        return []
    return matrix_derivatives_x(build, keys, stack_columns(p, keys),
                                [keys.index(n) for n in names],
                                rel_step=rel_step, with_base=with_base, stacked=stacked)


def _stepped_copies(X: np.ndarray, where: Sequence[int], steps: np.ndarray,
                    b: int) -> np.ndarray:
    """The copies (2 P + b, N, K) of ``X`` (the base first if ``b``) with column ``where[k]``
    stepped by ``+steps[:, k]`` and ``-steps[:, k]`` in copies ``b + 2 k`` and ``b + 2 k + 1``."""
    P = len(where)
    Xb = np.empty((2 * P + b, *X.shape))
    Xb[...] = X
    if P:
        kk = b + 2 * np.arange(P)
        with np.errstate(invalid="ignore"):  # inf - inf in a non-finite sample: never read
            Xb[kk, :, where] += steps.T  # (P, N): parameter k's column in its + copies
            Xb[kk + 1, :, where] -= steps.T
    return Xb


def matrix_derivatives_x(build: Callable[[Batch], tuple[np.ndarray, ...]],
                         keys: Sequence[str], X: np.ndarray, where: Sequence[int], *,
                         rel_step: float = 1e-6, with_base: bool = False,
                         stacked: bool = False) -> Any:
    """:func:`matrix_derivatives` of the batch ``X`` (N, len(keys)) whose columns are the
    parameters ``keys``, for the columns ``where``: what a limit state that holds its points
    as one array calls, without a mapping built and taken apart again."""
    N, K = X.shape
    P = len(where)
    # copies ordered (base if asked,) (parameter k, sign +/-, sample): (2 P + b) N samples
    b = 1 if with_base else 0
    # relative to each value, whatever its units (a mass of 1e-11 is stepped by 1e-17); a
    # value of exactly 0 gets the absolute step rel_step
    mag = np.abs(X[:, where])
    steps = rel_step * np.where(mag > 0, mag, 1.0)  # (N, P)
    Xb = _stepped_copies(X, where, steps, b).reshape(-1, K)
    total = (2 * P + b) * N
    if total <= _BLOCK:  # one call
        arrays = list(build({k: Xb[:, i] for i, k in enumerate(keys)}))
    else:
        first = build({k: Xb[:_BLOCK, i] for i, k in enumerate(keys)})
        arrays = [np.empty((total, *f.shape[1:]), dtype=f.dtype) for f in first]
        for arr, f in zip(arrays, first, strict=True):
            arr[: len(f)] = f
        for i in range(_BLOCK, total, _BLOCK):  # blocks of copies keep large matrices in cache
            for arr, f in zip(arrays, build({k: Xb[i:i + _BLOCK, j]
                                             for j, k in enumerate(keys)}), strict=True):
                arr[i:i + len(f)] = f
    diffs = []
    if P:
        h2 = 2.0 * steps.T  # (P, N)
        with np.errstate(invalid="ignore"):  # copies of non-finite samples: never read
            for arr in arrays:
                a4 = arr[b * N:].reshape(P, 2, N, *arr.shape[1:])
                diffs.append((a4[:, 0] - a4[:, 1]) / h2.reshape(P, N, *(1,) * (arr.ndim - 1)))
    if stacked:
        out: Any = tuple(diffs) if P else tuple(np.empty((0, N, *a.shape[1:])) for a in arrays)
    else:
        out = [tuple(d[k] for d in diffs) for k in range(P)]
    if with_base:
        return tuple(arr[:N].copy() for arr in arrays), out  # the copies' memory goes
    return out


def eigenvalue_derivatives(lam: np.ndarray, V: np.ndarray,
                           dA: Sequence[np.ndarray] | np.ndarray) -> np.ndarray:
    """``d lambda / d p`` (N, n, P) for eigenvalues ``lam`` (N, n), eigenvectors ``V`` (N, n, n)
    and matrix derivatives ``dA[k]`` (N, n, n) of P parameters (a sequence, or one array
    (P, N, n, n)): ``w_k (dA/dp) v_k`` with ``W = V^-1``, over the rows of ``dA/dp`` that are
    not zero anywhere in the batch (a story parameter touches a few rows of a building's
    ``A``).

    Parameters
    ----------
    lam : (N, n) array
        Eigenvalues (simple).
    V : (N, n, n) array
        Their eigenvectors, as columns.
    dA : sequence of (N, n, n) arrays, or (P, N, n, n) array
        The matrix derivatives.

    Returns
    -------
    (N, n, P) complex array
    """
    W = np.linalg.inv(V)
    dA = np.asarray(dA)  # (P, N, n, n)
    if not len(dA):
        return np.zeros((*lam.shape, 0), dtype=complex)
    # each parameter's rows of dA/dp that are not zero anywhere in the batch, nonzero ones
    # first, as many per parameter as the widest needs (the others' extra rows are zero rows)
    nonzero = np.any(dA != 0, axis=(1, 3))  # (P, n)
    width = max(int(nonzero.sum(axis=1).max()), 1)
    rows = np.argsort(~nonzero, axis=1, kind="stable")[:, :width]  # (P, R)
    dA_rows = dA[np.arange(len(dA))[:, None], :, rows]  # (P, R, N, n): row r of dA_p
    dAV = (dA_rows[:, :, :, None, :] @ V)[:, :, :, 0, :]  # (P, R, N, n): (dA_p V)_rk
    return np.einsum("bkpr,prbk->bkp", W[:, :, rows], dAV).astype(complex, copy=False)


def rms_variance_derivatives(A: np.ndarray, X: np.ndarray, c: np.ndarray,
                             dA: Sequence[np.ndarray], dQ: Sequence[np.ndarray],
                             dc: Sequence[np.ndarray],
                             eig: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """``d (c X c^T) / d p`` (N, P) for stable ``A`` (N, n, n), covariance ``X``, output row
    ``c`` (N, n) and the derivatives of ``A``, of the excitation term ``Q`` and of ``c``.
    ``eig = np.linalg.eig(A)``, when the caller has it, spares the adjoint solve its own
    eigendecomposition (``A^T`` has the eigenvalues of ``A`` and the rows of ``V^-1`` as
    eigenvectors)."""
    cc = c[:, :, None] * c[:, None, :]
    adj = None
    if eig is not None:
        lam, V = eig
        with np.errstate(all="ignore"):
            W = np.swapaxes(np.linalg.inv(V), 1, 2)
        if np.all(np.isfinite(W)):
            adj = (lam, W)
    L = solve_lyapunov_batch(np.swapaxes(A, 1, 2), cc, eig=adj)
    cols = []
    for dAk, dQk, dck in zip(dA, dQ, dc, strict=True):
        M = dAk @ X
        term = np.einsum("bij,bji->b", L, M + np.swapaxes(M, 1, 2) + dQk)
        cols.append(term + 2.0 * np.einsum("bi,bij,bj->b", c, X, dck))
    return np.stack(cols, axis=1)


def modal_variance_gradient(lam: np.ndarray, V: np.ndarray, Q: np.ndarray, c: np.ndarray,
                            dA: np.ndarray, dQ: np.ndarray, dc: np.ndarray,
                            scaling: np.ndarray | None = None
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Variance ``c X c^T`` and its derivatives (N, P) from one eigendecomposition.

    With ``A = V diag(lambda) V^-1`` both the covariance of ``A X + X A^T + Q = 0`` and the
    adjoint ``L`` of ``A^T L + L A + c^T c = 0`` are diagonal in modal coordinates:
    ``X = V Y V^H`` with ``Y_ij = -(V^-1 Q V^-H)_ij / (lambda_i + conj(lambda_j))`` and
    ``L = V^-H Z V^-1`` with ``Z_ij = -conj(w_i) w_j / (conj(lambda_i) + lambda_j)``,
    ``w = c V``.  So one inverse serves the value and every parameter's derivative
    ``d var / d p = tr(L dQ) + 2 tr(L dA X) + 2 c X dc^T`` (see
    :func:`rms_variance_derivatives`, the Lyapunov route that this one short-cuts).  The work
    is done in the coordinates balanced by ``scaling`` (a diagonal similarity ``D``, as in
    :func:`~robustrel.limit_states.lyapunov.solve_lyapunov_batch`), where the eigenvector matrices
    of badly scaled loops are well conditioned.

    Parameters
    ----------
    lam, V : eigenvalues (N, n) and eigenvectors (N, n, n) of stable state matrices.
    Q : (N, n, n) symmetric excitation terms; c : (N, n) output rows.
    dA, dQ : (P, N, n, n) and dc : (P, N, n), their derivatives per parameter.
    scaling : (n,) diagonal of the balancing similarity (none by default).

    Returns
    -------
    var : (N,) variances; dvar : (N, P) their derivatives; good : (N,) bool, the samples
    whose eigenvector matrix is conditioned well enough for these to be trusted (the others
    must take the Lyapunov route).
    """
    d = np.ones(V.shape[1]) if scaling is None else scaling
    Vb, Vi, conditioned = balanced_eigenvectors(V, d)  # as the Lyapunov solver's modal route
    dd = d[:, None] * d[None, :]
    with np.errstate(all="ignore"):
        ViH = np.conj(np.swapaxes(Vi, 1, 2))
        den = lam[:, :, None] + np.conj(lam)[:, None, :]  # lambda_i + conj(lambda_j)
        Y = (Vi @ (Q / dd) @ ViH) / -den
        w = np.einsum("bi,bij->bj", c * d, Vb)  # the balanced output row times V
        Z = (np.conj(w)[:, :, None] * w[:, None, :]) / -np.conj(den)
        # back in the model's coordinates: X = D Xb D and L = D^-1 Lb D^-1 (their
        # antisymmetric rounding parts change nothing below rounding)
        X = (Vb @ Y @ np.conj(np.swapaxes(Vb, 1, 2))).real * dd
        L = (ViH @ Z @ Vi).real / dd
    cX = np.einsum("bi,bij->bj", c, X)
    var = np.einsum("bj,bj->b", cX, c)
    dvar = (np.einsum("bij,pbji->bp", L, dQ) + 2.0 * np.einsum("bij,pbji->bp", X @ L, dA)
            + 2.0 * np.einsum("bj,pbj->bp", cX, dc))
    good = conditioned & np.isfinite(var) & np.isfinite(dvar).all(axis=1)
    return var, dvar, good
