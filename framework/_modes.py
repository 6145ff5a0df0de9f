"""Closed-loop modes followed by eigenvalue continuation (:class:`ModeTracker`)."""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping

import numpy as np

__all__ = ["ModeTracker"]

#: One continuation path of loops up to this many states assembles the matrices of the tries
#: that may follow a try (its halvings, and the doublings of its acceptance) together with it:
#: at this size an assembly costs its per-call overhead, whatever the number of matrices.
_PREFETCH_STATES = 40
#: Tries assembled ahead: halvings, and doublings.
_PREFETCH_HALVINGS, _PREFETCH_DOUBLINGS = 6, 4
#: A batch of continuation paths goes on path by path (:meth:`ModeTracker._track_one`, the same
#: steps) once this few are left: the batched loop's cost per step is that of its NumPy calls,
#: whatever the number of paths, and the last paths of a batch are often one or two through a
#: close approach, with many short steps.
_ONE_BY_ONE_PATHS = 4


@functools.cache
def _arange(n: int) -> np.ndarray:
    """``np.arange(n)``, read only (shared by the continuation's small per-step tables)."""
    out = np.arange(n)
    out.setflags(write=False)
    return out


@functools.cache
def _identity(n: int) -> np.ndarray:
    """The boolean identity (n, n), read only."""
    out = np.eye(n, dtype=bool)
    out.setflags(write=False)
    return out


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
        previous eigenvalue's separation from the other clusters."""
        N, n = prev.shape
        D = np.abs(new[:, :, None] - pred[:, None, :])  # (N, new i, prev j)
        other = lab_prev[:, :, None] != lab_prev[:, None, :]
        P = np.abs(prev[:, :, None] - prev[:, None, :])
        sep = np.where(other, P, np.inf).min(axis=2)  # (N, prev j)
        # paths on which every new eigenvalue and its nearest prediction are each other's
        # nearest (the rule): the greedy matching is that permutation (as in _match_one)
        nearest = D.argmin(axis=2)  # (N, i)
        mutual = (np.take_along_axis(D.argmin(axis=1), nearest, axis=1)
                  == np.arange(n)[None, :]).all(axis=1)
        if mutual.all():
            d_ij = np.take_along_axis(D, nearest[:, :, None], axis=2)[:, :, 0]
            s_j = np.take_along_axis(sep, nearest, axis=1)
            with np.errstate(divide="ignore", invalid="ignore"):
                r = np.where(np.isfinite(s_j),
                             np.where(s_j > 0, d_ij / s_j, np.where(d_ij > 0, np.inf, 0.0)),
                             0.0)
            return np.take_along_axis(lab_prev, nearest, axis=1), nearest, r.max(axis=1)
        labels = np.empty((N, n), dtype=int)
        src = np.empty((N, n), dtype=int)
        ratio = np.zeros(N)
        rows = np.arange(N)
        Dk = D.copy()
        for _ in range(n):
            flat = Dk.reshape(N, -1).argmin(axis=1)
            i, j = np.divmod(flat, n)
            labels[rows, i] = lab_prev[rows, j]
            src[rows, i] = j
            s_j, d_ij = sep[rows, j], D[rows, i, j]
            with np.errstate(divide="ignore", invalid="ignore"):  # as in _match_one:
                r = np.where(np.isfinite(s_j),  # coinciding clusters: 0 if nothing moved
                             np.where(s_j > 0, d_ij / s_j, np.where(d_ij > 0, np.inf, 0.0)),
                             0.0)
            ratio = np.maximum(ratio, r)
            Dk[rows, i, :] = np.inf
            Dk[rows, :, j] = np.inf
        return labels, src, ratio

    @staticmethod
    def _separations_and_mean(lam: np.ndarray, lab: np.ndarray, vel: np.ndarray
                              ) -> tuple[np.ndarray, np.ndarray]:
        """The distance (n,) of each eigenvalue of one path to the nearest one of another
        cluster, and :meth:`_near_mean` of its velocities, from one table of distances."""
        P = np.abs(lam[:, None] - lam[None, :])
        same = lab[:, None] == lab[None, :]
        sep = np.where(same, np.inf, P).min(axis=1)
        w = ModeTracker._near_weights(P, same, sep)
        return sep, (vel if w is None else (w @ vel) / w.sum(axis=1))

    @staticmethod
    def _near_weights(P: np.ndarray, same: np.ndarray, sep: np.ndarray) -> np.ndarray | None:
        """The weights (..., n, n) of :meth:`_near_mean` from the distance table ``P``, the
        same-cluster mask and the separations ``sep`` (..., n) from other clusters; None when
        every eigenvalue is only near itself (the rule)."""
        near = same & (P < np.minimum(sep[..., :, None], sep[..., None, :]))
        near |= _identity(P.shape[-1])  # (itself even where a cluster touches)
        if np.count_nonzero(near) == near.size // near.shape[-1]:  # only the diagonals
            return None
        return near.astype(float)

    @staticmethod
    def _near_mean(lam: np.ndarray, lab: np.ndarray, vel: np.ndarray) -> np.ndarray:
        """The predictor velocities (..., n) with each eigenvalue's replaced by the mean over
        the eigenvalues of its cluster nearer to it than the cluster is to any other (itself
        included).  Nearly coincident eigenvalues have individual derivatives of the order of the
        inverse of their distance, valid only within about that distance, while their mean
        (a trace over the group) is as smooth as the matrix: a step predicted by the
        individual derivatives would be rejected down to the pair's own distance, one by the
        mean moves the group as a whole, and the matching within a cluster does not matter."""
        P = np.abs(lam[..., :, None] - lam[..., None, :])
        same = lab[..., :, None] == lab[..., None, :]
        w = ModeTracker._near_weights(P, same, np.where(same, np.inf, P).min(axis=-1))
        if w is None:
            return vel
        return np.einsum("...ij,...j->...i", w, vel) / w.sum(axis=-1)

    @staticmethod
    def _match_one(lab_prev: np.ndarray, sep: np.ndarray, new: np.ndarray,
                   pred: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """:meth:`_match` for one path (a design-point search), in plain Python over the
        sorted distances (the same greedy matching; NumPy's per-call cost dominates at this
        size), given the separations of the previous eigenvalues (:meth:`_separations_and_mean`)."""
        n = len(new)
        D = np.abs(new[:, None] - pred[None, :])
        nearest = D.argmin(axis=1)
        rows = _arange(n)
        if (D.argmin(axis=0)[nearest] == rows).all():
            # every new eigenvalue and its nearest prediction are each other's nearest (the
            # rule): the greedy matching is that permutation, found without the loop; its
            # largest move relative to the separation in plain Python (as below)
            worst, inf = 0.0, float("inf")
            for d_ij, s_j in zip(D[rows, nearest].tolist(), sep[nearest].tolist(), strict=True):
                if s_j != inf:  # coinciding clusters (s_j = 0): 0 if nothing moved
                    if s_j > 0:
                        worst = max(worst, d_ij / s_j)
                    elif d_ij > 0:
                        worst = inf
            return lab_prev[nearest], nearest, worst
        order = np.argsort(D, axis=None, kind="stable").tolist()
        dist, seps, lab0 = D.ravel().tolist(), sep.tolist(), lab_prev.tolist()
        labels, src = [0] * n, [0] * n
        free_i, free_j = [True] * n, [True] * n
        worst, left, inf = 0.0, n, float("inf")
        for flat in order:
            i, j = divmod(flat, n)
            if free_i[i] and free_j[j]:
                free_i[i] = free_j[j] = False
                labels[i], src[i] = lab0[j], j
                s_j = seps[j]
                if s_j != inf:  # coinciding clusters (s_j = 0): 0 if nothing moved
                    d_ij = dist[flat]
                    if s_j > 0:
                        worst = max(worst, d_ij / s_j)
                    elif d_ij > 0:
                        worst = inf
                left -= 1
                if not left:
                    break
        return np.array(labels), np.array(src), worst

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
            (:class:`~robustrel._stability.Stability` starts later paths from such a point
            only when it is close by).
        """
        lam_prev, lab_prev = np.array(start[0], dtype=complex), np.array(start[1])
        N = len(lam_prev)
        vel = (np.zeros_like(lam_prev) if velocity is None  # d lambda / dt (predictor)
               else np.array(velocity, dtype=complex))
        if N == 1:  # one path (a design-point search): the same steps without batch indexing
            lam1, lab1, solves, forced1 = self._track_one(
                matrices_at, lam_prev[0], lab_prev[0], vel[0],
                None if first is None else np.asarray(first, dtype=complex)[0])
            lam_prev, lab_prev = lam1[None, :], lab1[None, :]
            out = np.full((1, self.n_clusters), -np.inf)
            np.maximum.at(out[0], lab1, lam1.real)
            return out, lam_prev, lab_prev, solves, np.array([forced1])
        if velocity is not None:
            vel = self._near_mean(lam_prev, lab_prev, vel)
        t_prev = np.zeros(N)
        step = np.ones(N)
        halvings = np.zeros(N, dtype=int)
        active = np.arange(N)
        solves = 0
        forced = np.zeros(N, dtype=bool)
        unused = np.ones(N, dtype=bool)  # (with first) counted as a solve when first used
        if first is not None:
            first = np.asarray(first, dtype=complex)
        while active.size:
            if active.size <= _ONE_BY_ONE_PATHS:  # the last few: path by path
                for k in active.tolist():
                    lam_k, lab_k, solves_k, forced_k = self._track_one(
                        lambda idx, t, k=k: matrices_at(np.full(len(idx), k), t),
                        lam_prev[k], lab_prev[k], vel[k], None if first is None else first[k],
                        t_prev=float(t_prev[k]), step=float(step[k]),
                        halvings=int(halvings[k]), unused=bool(unused[k]), averaged=True)
                    lam_prev[k], lab_prev[k] = lam_k, lab_k
                    solves += solves_k
                    forced[k] |= forced_k
                break
            t_try = np.minimum(1.0, t_prev[active] + step[active])
            if first is None:
                lam = np.linalg.eigvals(matrices_at(active, t_try))
                solves += len(active)
            else:  # steps to t = 1 take the eigenvalues handed over, the others are solved
                end = t_try >= 1.0
                lam = np.empty((len(active), self.n), dtype=complex)
                lam[end] = first[active[end]]
                if not end.all():
                    lam[~end] = np.linalg.eigvals(matrices_at(active[~end], t_try[~end]))
                solves += int((~end).sum() + unused[active[end]].sum())
                unused[active[end]] = False
            dt = t_try - t_prev[active]
            pred = lam_prev[active] + vel[active] * dt[:, None]
            labels, src, ratio = self._match(lam_prev[active], lab_prev[active], lam, pred)
            clear = ratio <= self.max_move
            ok = clear | (halvings[active] >= self.max_halvings)
            forced[active[ok & ~clear]] = True
            acc = active[ok]
            rows = np.arange(ok.sum())[:, None]
            before = lam_prev[acc][rows, src[ok]]
            vel[acc] = self._near_mean(lam[ok], labels[ok], (lam[ok] - before) / dt[ok][:, None])
            lam_prev[acc], lab_prev[acc] = lam[ok], labels[ok]
            t_prev[acc] = t_try[ok]
            step[acc] = np.minimum(2.0 * step[acc], 1.0)
            rej = active[~ok]
            step[rej] *= 0.5
            halvings[rej] += 1
            active = active[t_prev[active] < 1.0]
        out = np.full((N, self.n_clusters), -np.inf)
        for c in range(self.n_clusters):
            out[:, c] = np.where(lab_prev == c, lam_prev.real, -np.inf).max(axis=1)
        return out, lam_prev, lab_prev, solves, forced

    @staticmethod
    def _tries_ahead(t_prev: float, step: float, end_known: bool,
                     ahead: Mapping[float, np.ndarray]) -> list[float]:
        """The try ``t_prev + step`` and those that may follow it, computed as
        :meth:`_track_one` computes them (so they are the same floats): its halvings, and the
        tries after it if it and the next ones are accepted; without those at ``t = 1`` when
        the end's eigenvalues are known, and without those assembled already."""
        ts = []
        s = step
        for _ in range(_PREFETCH_HALVINGS):
            ts.append(min(1.0, t_prev + s))
            s *= 0.5
        t, s = ts[0], min(2.0 * step, 1.0)
        for _ in range(_PREFETCH_DOUBLINGS):
            if t >= 1.0:
                break
            t = min(1.0, t + s)
            s = min(2.0 * s, 1.0)
            ts.append(t)
        return [t for t in dict.fromkeys(ts)
                if t not in ahead and not (end_known and t >= 1.0)]

    def _track_one(self, matrices_at: Callable[[np.ndarray, np.ndarray], np.ndarray],
                   lam_prev: np.ndarray, lab_prev: np.ndarray, vel: np.ndarray,
                   first: np.ndarray | None, *, t_prev: float = 0.0, step: float = 1.0,
                   halvings: int = 0, unused: bool = True, averaged: bool = False
                   ) -> tuple[np.ndarray, np.ndarray, int, bool]:
        """:meth:`track` for one path: the eigenvalues (n,) and labels at ``t = 1``, the
        solves and whether a step was forced.  A path taken over from the batched loop passes
        its state: ``t_prev``, ``step``, ``halvings``, whether ``first`` is still to be counted
        (``unused``) and that its ``vel`` is averaged over near eigenvalues already."""
        solves, forced = 0, False
        unused = unused and first is not None
        sep, vel_mean = self._separations_and_mean(lam_prev, lab_prev, vel)
        if not averaged:
            vel = vel_mean
        ahead: dict[float, np.ndarray] = {}  # matrices assembled before their try
        prefetch = self.n <= _PREFETCH_STATES
        while t_prev < 1.0:
            t_try = min(1.0, t_prev + step)
            if first is not None and t_try >= 1.0:
                lam = first
                solves += int(unused)
                unused = False
            else:
                if t_try not in ahead:
                    ts = (self._tries_ahead(t_prev, step, first is not None, ahead) if prefetch
                          else [t_try])
                    ahead.update(zip(ts, matrices_at(np.zeros(len(ts), dtype=int),
                                                     np.array(ts)), strict=True))
                lam = np.linalg.eigvals(ahead[t_try])
                solves += 1
            dt = t_try - t_prev
            labels, src, ratio = self._match_one(lab_prev, sep, lam, lam_prev + vel * dt)
            clear = ratio <= self.max_move
            if clear or halvings >= self.max_halvings:
                forced = forced or not clear
                vel = (lam - lam_prev[src]) / dt
                lam_prev, lab_prev = lam.astype(complex), labels
                t_prev, step = t_try, min(2.0 * step, 1.0)
                if t_prev < 1.0:
                    sep, vel = self._separations_and_mean(lam_prev, lab_prev, vel)
            else:
                step *= 0.5
                halvings += 1
        return lam_prev, lab_prev, solves, forced
