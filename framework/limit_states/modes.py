"""Closed-loop modes followed by eigenvalue continuation (:class:`ModeTracker`)."""

from __future__ import annotations

from collections.abc import Callable, Generator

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
    nearly coincide taking their mean derivative (:func:`_separations_and_mean`).  Each path's
    steps are decided on their own (:meth:`_follow`, plain Python over the path's spectrum: at
    that size NumPy's per-call cost would dominate), while the matrices and eigenvalues of the
    next tries of all the paths still going are assembled and solved together.  Written here:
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
            (:class:`~robustrel.limit_states.stability.TrackedModes` starts later paths from such
            a point only when it is close by).
        """
        lam0, lab0 = np.asarray(start[0], dtype=complex), np.asarray(start[1])
        N = len(lam0)
        vel0 = (np.zeros_like(lam0) if velocity is None
                else np.asarray(velocity, dtype=complex))
        paths = {k: self._follow(lam0[k], lab0[k], vel0[k], None if first is None else first[k])
                 for k in range(N)}
        ends: dict[int, tuple[np.ndarray, np.ndarray, int, bool]] = {}
        # every path asks for the eigenvalues at its next try; the tries of all the paths
        # still going are assembled and solved together
        asked = {k: _advance(path, None, k, ends) for k, path in paths.items()}
        while True:
            asked = {k: t for k, t in asked.items() if t is not None}
            if not asked:
                break
            index = np.fromiter(asked, dtype=int, count=len(asked))
            lam = np.linalg.eigvals(matrices_at(index, np.array(list(asked.values()))))
            asked = {k: _advance(paths[k], lam_k, k, ends)
                     for k, lam_k in zip(index.tolist(), lam, strict=True)}
        lam_end = np.array([ends[k][0] for k in range(N)]).reshape(lam0.shape)
        lab_end = np.array([ends[k][1] for k in range(N)]).reshape(lab0.shape)
        forced = np.array([ends[k][3] for k in range(N)], dtype=bool)
        out = np.full((N, self.n_clusters), -np.inf)
        for c in range(self.n_clusters):
            out[:, c] = np.where(lab_end == c, lam_end.real, -np.inf).max(axis=1)
        return out, lam_end, lab_end, sum(ends[k][2] for k in range(N)), forced

    def _follow(self, lam: np.ndarray, lab: np.ndarray, vel: np.ndarray,
                end: np.ndarray | None
                ) -> Generator[float, np.ndarray, tuple[np.ndarray, np.ndarray, int, bool]]:
        """One path, as a generator: it yields each ``t`` whose eigenvalues it needs and is
        sent them back, and returns the eigenvalues and labels at ``t = 1``, the eigenvalue
        problems solved and whether a step was forced.  ``end`` holds the eigenvalues at
        ``t = 1`` when they are known (counted as one solve, at their first use)."""
        t, step, halvings, solves, forced = 0.0, 1.0, 0, 0, False
        unused = end is not None
        sep, vel = _separations_and_mean(lam, lab, vel)
        while t < 1.0:
            t_try = min(1.0, t + step)
            if end is not None and t_try >= 1.0:
                new = np.asarray(end, dtype=complex)
                solves, unused = solves + int(unused), False
            else:
                new = yield t_try
                solves += 1
            dt = t_try - t
            labels, src, ratio = _greedy_match(lab, sep, new, lam + vel * dt)
            clear = ratio <= self.max_move
            if clear or halvings >= self.max_halvings:
                forced = forced or not clear
                vel = (new - lam[src]) / dt
                lam, lab = new.astype(complex), labels
                t, step = t_try, min(2.0 * step, 1.0)
                if t < 1.0:
                    sep, vel = _separations_and_mean(lam, lab, vel)
            else:
                step *= 0.5
                halvings += 1
        return lam, lab, solves, forced


def _advance(path: Generator[float, np.ndarray, tuple[np.ndarray, np.ndarray, int, bool]],
             eigenvalues: np.ndarray | None, k: int,
             ends: dict[int, tuple[np.ndarray, np.ndarray, int, bool]]) -> float | None:
    """Send a path the eigenvalues it asked for (None to start it); the ``t`` it asks for
    next, or None when it has reached ``t = 1`` (its end state then in ``ends[k]``)."""
    try:
        return path.send(eigenvalues)  # type: ignore[arg-type]
    except StopIteration as done:
        ends[k] = done.value
        return None


def _separations_and_mean(lam: np.ndarray, lab: np.ndarray, vel: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray]:
    """The distance (n,) of each eigenvalue of one path to the nearest one of another
    cluster, and the predictor velocities with each eigenvalue's replaced by the mean over the
    eigenvalues of its cluster nearer to it than the cluster is to any other (itself
    included).  Nearly coincident eigenvalues have individual derivatives of the order of the
    inverse of their distance, valid only within about that distance, while their mean (a
    trace over the group) is as smooth as the matrix: a step predicted by the individual
    derivatives would be rejected down to the pair's own distance, one by the mean moves the
    group as a whole, and the matching within a cluster does not matter."""
    P = np.abs(lam[:, None] - lam[None, :])
    same = lab[:, None] == lab[None, :]
    sep = np.where(same, np.inf, P).min(axis=1)
    near = same & (P < np.minimum(sep[:, None], sep[None, :]))
    np.fill_diagonal(near, True)  # (itself even where a cluster touches)
    if np.count_nonzero(near) == len(lam):  # every eigenvalue near itself only (the rule)
        return sep, vel
    w = near.astype(float)
    return sep, (w @ vel) / w.sum(axis=1)


def _greedy_match(lab_prev: np.ndarray, sep: np.ndarray, new: np.ndarray, pred: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, float]:
    """Labels of the new eigenvalues of one path, the index of the previous eigenvalue each
    continues, and the largest distance from its prediction relative to the previous
    eigenvalue's separation ``sep`` from the other clusters.

    The matching is greedy over the distances between new eigenvalues and predictions, nearest
    pair first (ties in row-major order), each eigenvalue once; in plain Python over the sorted
    distances.  A move relative to an infinite separation (no other cluster) is 0; where
    clusters coincide (separation 0) it is 0 if nothing moved, infinite otherwise.
    """
    n = len(new)
    D = np.abs(new[:, None] - pred[None, :])
    seps, inf = sep.tolist(), float("inf")
    nearest = D.argmin(axis=1)
    if (D.argmin(axis=0)[nearest] == np.arange(n)).all():
        # every new eigenvalue and its nearest prediction are each other's nearest (the
        # rule): the greedy matching is that permutation
        pairs = list(enumerate(nearest.tolist()))
    else:
        pairs = []
        free_i, free_j = [True] * n, [True] * n
        for flat in np.argsort(D, axis=None, kind="stable").tolist():
            i, j = divmod(flat, n)
            if free_i[i] and free_j[j]:
                free_i[i] = free_j[j] = False
                pairs.append((i, j))
                if len(pairs) == n:
                    break
    src = [0] * n
    worst = 0.0
    moves = D.tolist()
    for i, j in pairs:
        src[i] = j
        s_j, d_ij = seps[j], moves[i][j]
        if s_j != inf:
            if s_j > 0:
                worst = max(worst, d_ij / s_j)
            elif d_ij > 0:
                worst = inf
    source = np.array(src)
    return lab_prev[source], source, worst
