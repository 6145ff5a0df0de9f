"""Closed-loop modes followed by eigenvalue continuation (:class:`ModeTracker`)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["ModeTracker"]


def _clusters(lam: np.ndarray, tolerance: float) -> list[list[int]]:
    """Group eigenvalues closer than ``tolerance * |lambda|``, and conjugate pairs."""
    n = len(lam)
    parent = list(range(n))

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    for i in range(n):
        for j in range(i + 1, n):
            scale = max(abs(lam[i]), abs(lam[j]), 1e-12)
            close = abs(lam[i] - lam[j]) <= tolerance * scale
            conj = abs(lam[i].imag) > 1e-9 * scale and abs(lam[j] - np.conj(lam[i])) <= 1e-6 * scale
            if close or conj:
                parent[root(j)] = root(i)
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(root(i), []).append(i)
    return sorted(groups.values(), key=lambda g: -max(lam[g].real))


class ModeTracker:
    """Follows closed-loop modes from a start matrix to perturbed ones by continuation.

    The nominal eigenvalues are grouped into *mode clusters*: a real eigenvalue, a conjugate pair,
    or modes closer than ``cluster_tolerance * |lambda|`` (whose identities swap under small
    perturbations and so cannot be told apart).  Eigenvalues are carried along a straight path
    ``A(t)``, ``t: 0 -> 1``, supplied by the caller: at each step every eigenvalue is matched to
    the nearest one of the previous step, and the step is accepted only when each moved less than
    ``max_move`` times its distance to the nearest eigenvalue of another cluster (so that the
    matching between clusters is unambiguous); otherwise the step is halved.  Moves are
    measured from a prediction by the derivatives along the path, eigenvalues of a cluster that
    nearly coincide taking their mean derivative (:meth:`_near_mean`).  Written here:
    neither NumPy nor SciPy tracks eigenvalues.

    Parameters
    ----------
    A0 : ndarray, shape (n, n)
        The nominal matrix.
    cluster_tolerance : float
        Relative eigenvalue distance below which nominal modes form one cluster.
    max_move : float
        Largest accepted move of an eigenvalue in one step, relative to its separation from the
        other clusters.
    max_halvings : int
        Rejected steps a path may have in all (a step is halved after each, doubled after each
        accepted one); after that its steps are accepted as they are, the smallest being at
        least ``2**-max_halvings``, and the path is flagged as forced.  A budget per path, not
        a smallest step: it bounds the cost of a path through several close approaches.
    """

    def __init__(self, A0: np.ndarray, *, cluster_tolerance: float = 0.05,
                 max_move: float = 0.4, max_halvings: int = 10) -> None:
        lam0 = np.linalg.eigvals(np.asarray(A0, dtype=float)).astype(complex)  # real if all are
        self.eigenvalues = lam0
        self.clusters = _clusters(lam0, cluster_tolerance)
        self.n = len(lam0)
        self._label0 = np.empty(self.n, dtype=int)
        for c, members in enumerate(self.clusters):
            self._label0[members] = c
        self.max_move = max_move
        self.max_halvings = max_halvings

    @property
    def n_clusters(self) -> int:
        """Number of mode clusters (components)."""
        return len(self.clusters)

    def start_states(self, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
        """Nominal eigenvalues and their cluster labels repeated for ``n_samples``."""
        return (np.broadcast_to(self.eigenvalues, (n_samples, self.n)).copy(),
                np.broadcast_to(self._label0, (n_samples, self.n)).copy())

    @staticmethod
    def _match(prev: np.ndarray, lab_prev: np.ndarray, new: np.ndarray,
               pred: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Labels of the new eigenvalues (N, n), the index of the previous eigenvalue each one
        continues, and the largest distance from its predicted position relative to the
        previous eigenvalue's separation from the other clusters.

        The matching is greedy over the distances between new eigenvalues and predictions,
        nearest pair first (:func:`_greedy`); where every new eigenvalue and its nearest
        prediction are each other's nearest (the rule) that is the permutation of nearest
        neighbours, found for the whole batch at once.
        """
        n = prev.shape[1]
        D = np.abs(new[:, :, None] - pred[:, None, :])  # (N, new i, prev j)
        src = D.argmin(axis=2)  # (N, i)
        mutual = (np.take_along_axis(D.argmin(axis=1), src, axis=1)
                  == np.arange(n)[None, :]).all(axis=1)
        for r in np.flatnonzero(~mutual):
            src[r] = _greedy(D[r])
        other = lab_prev[:, :, None] != lab_prev[:, None, :]
        P = np.abs(prev[:, :, None] - prev[:, None, :])
        sep = np.where(other, P, np.inf).min(axis=2)  # (N, prev j)
        moved = np.take_along_axis(D, src[:, :, None], axis=2)[:, :, 0]
        ratio = _relative_move(moved, np.take_along_axis(sep, src, axis=1)).max(axis=1)
        return np.take_along_axis(lab_prev, src, axis=1), src, ratio

    @staticmethod
    def _near_mean(lam: np.ndarray, lab: np.ndarray, vel: np.ndarray) -> np.ndarray:
        """The predictor velocities (N, n) with each eigenvalue's replaced by the mean over
        the eigenvalues of its cluster nearer to it than the cluster is to any other (itself
        included).  Nearly coincident eigenvalues have individual derivatives of the order of
        the inverse of their distance, valid only within about that distance, while their mean
        (a trace over the group) is as smooth as the matrix: a step predicted by the
        individual derivatives would be rejected down to the pair's own distance, one by the
        mean moves the group as a whole, and the matching within a cluster does not matter."""
        P = np.abs(lam[..., :, None] - lam[..., None, :])
        same = lab[..., :, None] == lab[..., None, :]
        sep = np.where(same, np.inf, P).min(axis=-1)
        near = same & (P < np.minimum(sep[..., :, None], sep[..., None, :]))
        near |= np.eye(lam.shape[-1], dtype=bool)  # (itself even where a cluster touches)
        w = near.astype(float)
        return np.einsum("...ij,...j->...i", w, vel) / w.sum(axis=-1)

    def track(self, matrices_at: Callable[[np.ndarray, np.ndarray], np.ndarray],
              start: tuple[np.ndarray, np.ndarray], velocity: np.ndarray | None = None,
              first: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, np.ndarray]:
        """Carry eigenvalues along the paths ``A(t)`` and group them by cluster.

        Parameters
        ----------
        matrices_at : callable
            ``matrices_at(index, t)`` returns the stacked matrices ``A(t)`` (k, n, n) of the
            samples ``index`` (k,) at path parameters ``t`` (k,); ``A(0)`` is the start matrix.
        start : (eigenvalues, labels)
            Eigenvalues (N, n) and cluster labels (N, n) at ``t = 0`` (:meth:`start_states`
            for paths that start at the nominal matrix).
        velocity : ndarray (N, n), optional
            ``d lambda / d t`` at ``t = 0`` (from eigenvalue sensitivities at the start), the
            predictor of the first step; without it the first step predicts no motion.  With
            it the prediction error is of second order in the step, so far fewer steps are
            rejected.
        first : ndarray (N, n), optional
            The eigenvalues at ``t = 1`` when the caller has them already (a gradient needs
            the eigenvectors there): every step to ``t = 1`` uses them instead of solving
            again (they count as one solve per path), so the eigenvalues returned are these,
            in their order.

        Returns
        -------
        max_real : (N, n_clusters) largest real part per cluster at ``t = 1``.
        eigenvalues, labels : the states at ``t = 1`` (to start later paths from).
        n_solves : int, eigenvalue problems solved.
        forced : (N,) bool, paths on which a step was accepted only because the halvings ran
            out (two clusters came too close to tell apart): their labels may be swapped
            (:class:`~robustrel._stability.TrackedModes` starts later paths from such a point
            only when it is close by).
        """
        paths = _Paths(start, velocity, first)
        if velocity is not None:
            paths.vel = self._near_mean(paths.lam, paths.lab, paths.vel)
        while paths.index.size:
            t_try = np.minimum(1.0, paths.t + paths.step)
            new = paths.eigenvalues_at(matrices_at, t_try)
            dt = (t_try - paths.t)[:, None]
            labels, src, ratio = self._match(paths.lam, paths.lab, new, paths.lam + paths.vel * dt)
            clear = ratio <= self.max_move
            ok = clear | (paths.halvings >= self.max_halvings)
            vel = self._near_mean(new, labels,
                                  (new - np.take_along_axis(paths.lam, src, axis=1)) / dt)
            paths.advance(ok, ok & ~clear, t_try, new, labels, vel)
        out = np.full((len(paths.lam_end), self.n_clusters), -np.inf)
        for c in range(self.n_clusters):
            out[:, c] = np.where(paths.lab_end == c, paths.lam_end.real, -np.inf).max(axis=1)
        return out, paths.lam_end, paths.lab_end, paths.solves, paths.forced


def _greedy(D: np.ndarray) -> list[int]:
    """The greedy matching of one path: for each new eigenvalue ``i`` the previous one
    ``j`` it continues, taking the pairs of the distance table ``D`` (n, n) nearest first
    (ties in row-major order), each row and column once.  In plain Python over the sorted
    distances: at the size of a loop's spectrum NumPy's per-call cost would dominate."""
    n = len(D)
    src, free_i, free_j, left = [0] * n, [True] * n, [True] * n, n
    for flat in np.argsort(D, axis=None, kind="stable").tolist():
        i, j = divmod(flat, n)
        if free_i[i] and free_j[j]:
            free_i[i] = free_j[j] = False
            src[i] = j
            left -= 1
            if not left:
                break
    return src


def _relative_move(d: np.ndarray, sep: np.ndarray) -> np.ndarray:
    """An eigenvalue's move ``d`` relative to its separation ``sep`` from the other clusters:
    0 where it has no other cluster (``sep`` infinite), or where clusters coincide (``sep``
    0) and nothing moved; infinite where they coincide and it moved."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.isfinite(sep),
                        np.where(sep > 0, d / sep, np.where(d > 0, np.inf, 0.0)), 0.0)


class _Paths:
    """A batch of continuation paths: the paths still going (their sample ``index``, and at
    their last accepted ``t`` the eigenvalues, labels and velocities, with the next step and
    the halvings so far), the end states of those done, the forced ones, and the solves."""

    def __init__(self, start: tuple[np.ndarray, np.ndarray], velocity: np.ndarray | None,
                 first: np.ndarray | None) -> None:
        self.lam, self.lab = np.array(start[0], dtype=complex), np.array(start[1])
        N = len(self.lam)
        self.vel = (np.zeros_like(self.lam) if velocity is None
                    else np.array(velocity, dtype=complex))
        self.index = np.arange(N)
        self.t, self.step = np.zeros(N), np.ones(N)
        self.halvings = np.zeros(N, dtype=int)
        self.lam_end, self.lab_end = self.lam.copy(), self.lab.copy()
        self.forced = np.zeros(N, dtype=bool)
        self.solves = 0
        self.first = None if first is None else np.asarray(first, dtype=complex)
        self.unused = np.ones(N, dtype=bool)  # (with first) counted as a solve when first used

    def eigenvalues_at(self, matrices_at: Callable[[np.ndarray, np.ndarray], np.ndarray],
                       t_try: np.ndarray) -> np.ndarray:
        """The eigenvalues of the paths still going at ``t_try``: solved, or at ``t = 1``
        those handed over (counted once per path)."""
        index = self.index
        if self.first is None:
            self.solves += len(index)
            return np.linalg.eigvals(matrices_at(index, t_try))
        end = t_try >= 1.0
        lam = np.empty((len(index), self.lam.shape[1]), dtype=complex)
        lam[end] = self.first[index[end]]
        if not end.all():
            lam[~end] = np.linalg.eigvals(matrices_at(index[~end], t_try[~end]))
        self.solves += int((~end).sum() + self.unused[index[end]].sum())
        self.unused[index[end]] = False
        return lam

    def advance(self, ok: np.ndarray, forced: np.ndarray, t_try: np.ndarray, lam: np.ndarray,
                lab: np.ndarray, vel: np.ndarray) -> None:
        """Accept the steps ``ok`` (to ``t_try``, with their eigenvalues, labels and
        velocities; ``forced`` those accepted only because the halvings ran out), halve the
        others, and set aside the paths that reached ``t = 1``."""
        self.forced[self.index[forced]] = True
        keep = ok[:, None]
        self.lam = np.where(keep, lam, self.lam)
        self.lab = np.where(keep, lab, self.lab)
        self.vel = np.where(keep, vel, self.vel)
        self.t = np.where(ok, t_try, self.t)
        self.step = np.where(ok, np.minimum(2.0 * self.step, 1.0), 0.5 * self.step)
        self.halvings = self.halvings + ~ok
        done = self.t >= 1.0
        if done.any():
            self.lam_end[self.index[done]] = self.lam[done]
            self.lab_end[self.index[done]] = self.lab[done]
            going = ~done
            self.index, self.t, self.step = self.index[going], self.t[going], self.step[going]
            self.halvings = self.halvings[going]
            self.lam, self.lab, self.vel = self.lam[going], self.lab[going], self.vel[going]
