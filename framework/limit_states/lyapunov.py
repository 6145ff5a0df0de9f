"""Batched stationary Lyapunov solves and output variances on stacked ``(N, n, n)`` arrays.

NumPy batches eigen-decompositions but SciPy's Lyapunov solver takes one matrix at a time, so the
batched stationary Lyapunov solve is written here (diagonalisation, with SciPy's Bartels-Stewart
solver as the per-sample fallback where the eigenvectors are ill-conditioned).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from robustrel.arrays.blocks import map_chunks

__all__ = ["balanced_eigenvectors", "output_variance_batch", "solve_lyapunov_batch"]

#: The diagonalisation error grows like eps * cond(V)**2: above this the sample goes to SciPy.
_COND_LIMIT = 1e4


def balanced_eigenvectors(V: np.ndarray, d: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eigenvector matrices (N, n, n) in the coordinates balanced by the diagonal similarity
    ``d`` (n,), columns normalised, with their inverses and whether each is conditioned well
    enough for modal formulas (1-norm condition number below ``_COND_LIMIT``, from the inverse
    needed anyway: an SVD would cost more)."""
    Vb = V / d[None, :, None]
    Vb = Vb / np.linalg.norm(Vb, axis=1, keepdims=True)
    with np.errstate(all="ignore"):
        Vi = np.linalg.inv(Vb)
        cond = np.abs(Vb).sum(axis=1).max(axis=1) * np.abs(Vi).sum(axis=1).max(axis=1)
    return Vb, Vi, np.isfinite(cond) & (cond < _COND_LIMIT)


def solve_lyapunov_batch(A: np.ndarray, Q: np.ndarray,
                         eig: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Solve ``A X + X A^T + Q = 0`` for each matrix of a stack.

    Parameters
    ----------
    A : ndarray, shape (N, n, n)
        Stable (Hurwitz) state matrices.
    Q : ndarray, shape (N, n, n) or (n, n)
        Symmetric right-hand sides.
    eig : (eigenvalues (N, n), eigenvectors (N, n, n)), optional
        ``np.linalg.eig(A)`` when the caller already has it.

    Returns
    -------
    X : ndarray, shape (N, n, n)
        Symmetric solutions.  Samples whose eigenvector matrix is ill-conditioned (near-defective
        A) are solved one at a time with :func:`scipy.linalg.solve_continuous_lyapunov`.
    """
    A = np.asarray(A, dtype=float)
    Q = np.broadcast_to(np.asarray(Q, dtype=float), A.shape)
    lam, V = np.linalg.eig(A) if eig is None else eig
    # one diagonal similarity, from balancing the batch's mean matrix, conditions the
    # eigenvectors of badly scaled loops (companion-form compensators) for every sample
    _, T = scipy.linalg.matrix_balance(A.mean(axis=0), permute=False, separate=True)
    d = T[0]
    V, Vi, good = balanced_eigenvectors(V, d)
    Qb = Q / d[None, :, None] / d[None, None, :]
    X = np.empty_like(A)
    if good.any():
        Vg, Vig = V[good], Vi[good]
        Qt = Vig @ Qb[good] @ np.conj(np.swapaxes(Vig, 1, 2))
        denom = lam[good][:, :, None] + np.conj(lam[good][:, None, :])
        Xt = -Qt / denom
        Xg = (Vg @ Xt @ np.conj(np.swapaxes(Vg, 1, 2))).real * d[None, :, None] * d[None, None, :]
        X[good] = 0.5 * (Xg + np.swapaxes(Xg, 1, 2))
    for i in np.flatnonzero(~good):
        X[i] = scipy.linalg.solve_continuous_lyapunov(A[i], -Q[i])
    return X

#: Largest accepted ratio of the summed magnitudes of the modal terms to the variance they add
#: up to (the rounding error of the sum is about eps times it): above it the sample goes to the
#: full Lyapunov solve.
_CANCELLATION_LIMIT = 1e6
#: Samples per block of the batched kernels.
_CHUNK = 1024

def output_variance_batch(A: np.ndarray, E: np.ndarray, S: np.ndarray,
                          C: np.ndarray) -> np.ndarray:
    """Stationary variances of outputs ``y = C z`` of ``dz = A z dt + E dw`` (white noise of
    two-sided spectral density ``S``), for each system of a stack, without forming the
    covariance.

    With ``A = V diag(lambda) V^-1``, ``B = V^-1 E`` and ``W = C V`` the covariance
    ``X`` of ``A X + X A^T + 2 pi E S E^T = 0`` gives ``C X C^T`` with entries
    ``-2 pi sum_ij W_ki (B S B^H)_ij conj(W_kj) / (lambda_i + conj(lambda_j))`` (the modal
    H2 formula), which costs one eigendecomposition and one solve per system instead of the
    Lyapunov solve's inverse and four products.  Where the modal terms cancel to fewer than
    ten significant digits (near-defective A), the sample goes to
    :func:`solve_lyapunov_batch` instead.  Written here: no library batches either.

    Parameters
    ----------
    A : (N, n, n) state matrices; E : (N, n, l) noise inputs; S : (l, l) spectral density;
    C : (N, m, n) output rows.

    Returns
    -------
    var : (N, m) variances; ``inf`` where A is not finite or not Hurwitz.
    """
    A = np.asarray(A, dtype=float)
    if len(A) > _CHUNK:  # blocks keep the complex temporaries in cache (5x faster at 1e5)
        return map_chunks(lambda a, e, c: output_variance_batch(a, e, S, c), A, E, C,
                          chunk=_CHUNK)
    N = A.shape[0]
    m = C.shape[1]
    out = np.full((N, m), np.inf)
    finite = np.flatnonzero(np.isfinite(A).all(axis=(1, 2)))
    if not finite.size:
        return out
    Af = A[finite] if finite.size < N else A
    lam, V = np.linalg.eig(Af)
    stable = lam.real.max(axis=1) < 0
    if not stable.any():
        return out
    # the diagonal similarity that balances the batch's mean matrix conditions the eigenvector
    # matrices of badly scaled loops (it cancels from the result in exact arithmetic); every
    # finite sample is carried along (no copies) and the unstable ones are dropped at the end
    _, T = scipy.linalg.matrix_balance(Af[stable].mean(axis=0), permute=False, separate=True)
    d = T[0]
    # (the columns need no normalising: each term pairs a column of V with the same row of
    # V^-1, so their scales cancel, and the solve's pivoting does not depend on them)
    Vb = V / d[None, :, None]
    Ef = E[finite] if finite.size < N else E
    Cf = C[finite] if finite.size < N else C
    with np.errstate(all="ignore"):
        B = np.linalg.solve(Vb, (Ef / d[None, :, None]).astype(complex))  # (k, n, l)
        W = (Cf * d[None, None, :]) @ Vb  # (k, m, n)
        M = 1.0 / (lam[:, :, None] + np.conj(lam[:, None, :]))  # (k, n, n)
        G = (B @ S @ np.conj(np.swapaxes(B, 1, 2))) * M
        var = -2.0 * np.pi * np.einsum("bki,bij,bkj->bk", W, G, np.conj(W)).real
        aW = np.abs(W)
        # the summed magnitudes of the terms bound the rounding error of their sum
        size = 2.0 * np.pi * np.einsum("bki,bij,bkj->bk", aW, np.abs(G), aW)
        good = (stable & np.isfinite(var).all(axis=1) & np.isfinite(size).all(axis=1)
                & (size <= _CANCELLATION_LIMIT * np.maximum(np.abs(var), 1e-300)).all(axis=1))
    idx = finite
    out[idx[good]] = np.maximum(var[good], 0.0)
    rest = idx[stable & ~good]
    if rest.size:
        Q = 2.0 * np.pi * E[rest] @ S @ np.swapaxes(E[rest], 1, 2)
        X = solve_lyapunov_batch(A[rest], Q)
        out[rest] = np.maximum(np.einsum("bkj,bjl,bkl->bk", C[rest], X, C[rest]), 0.0)
    return out
