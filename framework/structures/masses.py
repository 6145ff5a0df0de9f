"""The mass matrix of a linear structure must be positive definite: the checks that say so.

A mass matrix that is fixed (a constant, or a diagonal entry no parameter scales) is checked when
the structure is built, naming the degree of freedom whose mass is zero, negative or missing.
A mass that depends on random parameters is checked per sample: :func:`lowest_mass` gives what
:meth:`~robustrel.LinearStructure.physical` needs to put a sample whose mass matrix is not
positive definite (or not finite) outside the physical domain, and :func:`singular_mass` says,
for a sample that reached the solve anyway, which degree of freedom and which parameter values
made it singular.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from robustrel.errors import ModelError
from robustrel.structures.affine import Affine

__all__ = ["SINGULAR", "check_fixed_mass", "lowest_mass", "singular_mass"]

#: A mass matrix whose smallest eigenvalue is at most this fraction of its largest is singular
#: to working precision (eigenvalues are computed to about n * 1e-16 of the largest).
SINGULAR = 1e-12


def _fixed_diagonal(mass: Affine, labels: Sequence[str]) -> None:
    """A ModelError for a diagonal entry that no parameter scales and is not > 0 (a positive
    definite matrix has every diagonal entry > 0)."""
    for i, label in enumerate(labels):
        if any(t[i, i] != 0 for t in mass.terms.values()):
            continue
        v = float(mass.constant[i, i])
        if not v > 0:
            raise ModelError(
                f"the mass matrix must be symmetric positive definite, but the mass of degree "
                f"of freedom {label!r} (mass[{i}][{i}]) is fixed at {v!r}: a mass must be a "
                "finite number > 0; give it its mass (or a parameter, with domain 'positive')")


def check_fixed_mass(mass: Affine, labels: Sequence[str]) -> None:
    """A ModelError naming the degree of freedom when an Affine mass matrix can never be
    positive definite: a fixed diagonal entry <= 0, or a constant matrix that is not symmetric
    positive definite.

    Parameters
    ----------
    mass : Affine
        The structure's own mass matrix (n, n).
    labels : sequence of str
        The labels of its n degrees of freedom.
    """
    _fixed_diagonal(mass, labels)
    if mass.terms:
        return
    M = mass.constant
    try:
        np.linalg.cholesky(M)  # (reads the lower triangle: the symmetry is checked apart)
        if np.array_equal(M, M.T):
            return
    except np.linalg.LinAlgError:
        pass
    if not np.allclose(M, M.T):
        i, j = np.unravel_index(np.argmax(abs(M - M.T)), M.shape)
        raise ModelError(f"the mass matrix must be symmetric positive definite, but "
                         f"mass[{i}][{j}] = {float(M[i, j])!r} and mass[{j}][{i}] = "
                         f"{float(M[j, i])!r}: make it symmetric")
    lam, V = np.linalg.eigh(0.5 * (M + M.T))
    if lam[0] <= SINGULAR * max(abs(lam[-1]), 1e-300):
        k = int(np.argmax(abs(V[:, 0])))
        shown = f" {M.tolist()}" if len(M) <= 6 else ""
        raise ModelError(
            f"the mass matrix{shown} must be symmetric positive "
            f"definite, but it is singular or indefinite (smallest eigenvalue {lam[0]:.3g}, its "
            f"vector mostly on degree of freedom {labels[k]!r}): every degree of freedom needs "
            "a mass > 0")


def lowest_mass(M: np.ndarray, diagonal: bool) -> np.ndarray:
    """The smallest eigenvalue (N,) of each of a batch of mass matrices (N, n, n), 0 where it is
    singular to working precision (:data:`SINGULAR`) and NaN where a matrix is not finite, so
    that ``lowest > 0`` is the positive definite samples.

    Parameters
    ----------
    M : (N, n, n) array
        The mass matrices (the devices' included).
    diagonal : bool
        Whether they are diagonal (the smallest diagonal entry is then the answer).
    """
    finite = np.isfinite(M).all(axis=(1, 2))
    out = np.full(len(M), np.nan)
    if finite.any():
        Mf = M[finite]
        if diagonal:
            out[finite] = np.diagonal(Mf, axis1=1, axis2=2).min(axis=1)
        else:
            lam = np.linalg.eigvalsh(Mf)
            out[finite] = np.where(lam[:, 0] > SINGULAR * abs(lam[:, -1]), lam[:, 0], 0.0)
    return out


def singular_mass(M: np.ndarray, p: Mapping[str, np.ndarray], names: Sequence[str],
                  labels: Sequence[str]) -> ModelError:
    """The error for a batch whose mass matrices are not all positive definite: the first such
    sample, the degree of freedom its singular direction is on, and its parameter values.

    Parameters
    ----------
    M : (N, n, n) array
        The mass matrices.
    p : mapping name -> (N,) array
        The batch.
    names : sequence of str
        The parameters the mass reads.
    labels : sequence of str
        The labels of every degree of freedom.
    """
    low = lowest_mass(M, diagonal=False)
    bad = np.flatnonzero(~(low > 0))
    s = int(bad[0]) if bad.size else 0
    n_bad = max(int(bad.size), 1)
    if np.isfinite(M[s]).all():
        lam, V = np.linalg.eigh(0.5 * (M[s] + M[s].T))
        k = int(np.argmax(abs(V[:, 0])))
        what = (f"its mass matrix is singular or indefinite (smallest eigenvalue {lam[0]:.3g}, "
                f"on degree of freedom {labels[k]!r}, whose mass is {M[s, k, k]:.6g})")
    else:
        what = "its mass matrix has entries that are not finite"
    values = ", ".join(f"{n} = {float(np.broadcast_to(p[n], (len(M),))[s]):.6g}"
                       for n in names if n in p) or "the fixed values"
    where = (f"at {values}" if len(M) == 1 else
             f"{n_bad} of {len(M)} samples have no dynamics; the first, sample {s}, at {values}")
    return ModelError(
        f"{where}: {what}; every mass must be > 0 (give the mass parameters the domain "
        "'positive', or evaluate only the samples the structure's physical() accepts)")
