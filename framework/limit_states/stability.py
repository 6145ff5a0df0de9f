"""The stability limit state: one component ``-Re lambda`` per closed-loop mode (the paper's
Eq. (7) as a series system), with the modes followed from the mean by eigenvalue continuation.

:class:`Stability` is the value a user builds; :class:`TrackedModes` is what one analysis
evaluates it through: the mode clusters at the mean, their labels, and the points tracked so far
as warm starts of later continuation paths.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from robustrel.arrays.blocks import map_chunks, stack_columns
from robustrel.control.closed_loop import ClosedLoop
from robustrel.errors import ModelError
from robustrel.limit_states.limit_state import (
    Batch,
    EvaluationCounter,
    LimitStateEvaluator,
)
from robustrel.limit_states.loop_limit_state import LoopLimitState, one_point
from robustrel.limit_states.modes import ModeTracker
from robustrel.limit_states.sensitivities import eigenvalue_derivatives, matrix_derivatives_x

__all__ = ["Stability", "TrackedModes"]

#: Eigenvalue sensitivities (points x states x parameters) the warm starts may hold.
_CACHE_ENTRIES = 2e5
#: How many times nearer than any certain start a point with uncertain labels must be to start
#: a continuation path.
_FORCED_REACH = 4.0


class Stability(LoopLimitState):
    """Probability of instability: one component ``-Re lambda`` per closed-loop mode.

    Components follow the nominal modes (a real eigenvalue or a complex-conjugate pair), tracked
    by eigenvalue continuation from the mean or from a nearby point tracked before
    (:class:`TrackedModes`); a pair's component is ``-max(Re lambda)`` over the pair, so a pair
    that splits into two real eigenvalues is still covered.  Modes whose nominal eigenvalues lie
    within ``cluster_tolerance * |lambda|`` of each other are one component, since their
    identities swap under small perturbations.  The system value ``min_j g_j = -max Re lambda``
    is the paper's Eq. (7).

    The components are defined from the mean values, so they are evaluated through a
    :class:`~robustrel.ReliabilityProblem` (``problem.g_x``), which knows them; the system
    value (:meth:`evaluate_system`, :meth:`max_real_part`) needs no mean.

    Parameters
    ----------
    loop : ClosedLoop
        The controlled structure.
    cluster_tolerance : float
        Relative eigenvalue distance below which nominal modes are merged into one component.
    warm_starts : int
        Points an analysis keeps as starts of later continuation paths (at most; fewer for
        large loops).
    """

    name = "stability"
    has_gradient = True
    has_untracked_gradient = True

    def __init__(self, loop: ClosedLoop, *, cluster_tolerance: float = 0.05,
                 warm_starts: int = 64) -> None:
        super().__init__(loop)
        if not 0 <= cluster_tolerance < 1:
            raise ModelError(f"cluster_tolerance must be in [0, 1), got {cluster_tolerance!r}")
        if isinstance(warm_starts, bool) or int(warm_starts) != warm_starts or warm_starts < 1:
            raise ModelError(f"warm_starts must be an integer >= 1, got {warm_starts!r}")
        self.cluster_tolerance = float(cluster_tolerance)
        self.warm_starts = int(warm_starts)

    def check(self, nominal: Mapping[str, float]) -> None:
        A0 = self.loop.assemble(one_point(nominal)).A[0]
        if not np.all(np.isfinite(A0)):
            raise ModelError("the closed loop has non-finite entries at the mean parameters")

    def evaluator(self, nominal: Mapping[str, float],
                  counter: EvaluationCounter) -> TrackedModes:
        return TrackedModes(self, nominal, counter)

    def _needs_mean(self) -> ModelError:
        return ModelError("Stability's components are the closed-loop modes at the mean values, "
                          "followed from there: evaluate them through a ReliabilityProblem "
                          "(problem.g_x(x), problem.component_labels), which knows the means")

    @property
    def component_labels(self) -> tuple[str, ...]:
        raise self._needs_mean()

    def evaluate(self, p: Batch) -> np.ndarray:
        raise self._needs_mean()

    def gradient(self, p: Batch) -> tuple[np.ndarray, np.ndarray]:
        raise self._needs_mean()

    def describe(self, p: Batch, component: int) -> dict[str, Any]:
        raise self._needs_mean()

    def max_real_part(self, p: Batch) -> np.ndarray:
        """``max_j Re lambda_j`` (N,) without tracking (inf where the matrix is not finite).

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.

        Returns
        -------
        ndarray, shape (N,)
        """
        keys = list(p)
        n = max(np.size(p[k]) for k in keys)
        X = np.column_stack([np.broadcast_to(np.asarray(p[k], dtype=float), (n,)) for k in keys])

        def block(xb: np.ndarray) -> np.ndarray:  # assembly and eigenvalues, block by block
            A = self.loop.assemble(dict(zip(keys, xb.T, strict=True))).A
            out = np.full(len(A), np.inf)
            finite = np.isfinite(A).all(axis=(1, 2))
            if finite.any():
                out[finite] = np.linalg.eigvals(A[finite]).real.max(axis=1)
            return out

        return map_chunks(block, X)

    def evaluate_system(self, p: Batch) -> np.ndarray:
        return -self.max_real_part(p)

    def untracked_gradient(self, p: Batch) -> tuple[np.ndarray, np.ndarray]:
        """``-Re lambda_k`` (N, n) of every eigenvalue in LAPACK's order, with exact
        derivatives (N, n, P), no mode tracking (``-inf`` and zero where the matrix is not
        finite).

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        """
        keys = list(self.parameter_names)
        A, finite, lam, dlam = mode_sensitivities(self.loop, stack_columns(p, keys))
        out = np.full(A.shape[:2], -np.inf)
        grad = np.zeros((*A.shape[:2], len(keys)))
        if finite.size:
            out[finite], grad[finite] = -lam.real, -dlam.real
        return out, grad


def mode_sensitivities(loop: ClosedLoop, X: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, Any, Any]:
    """The state matrices (N, n, n) of the points ``X`` (N, P) (columns in the order of
    ``loop.parameter_names``), the indices of the finite ones, and their eigenvalues (F, n) and
    ``d lambda / d x`` (F, n, P) in LAPACK's order (None where no matrix is finite): one
    assembly of the points with their perturbed copies and one ``eig``.

    Parameters
    ----------
    loop : ClosedLoop
        The loop assembled.
    X : ndarray, shape (N, P)
        The points.

    Returns
    -------
    A, finite, eigenvalues, derivatives
    """
    keys = list(loop.parameter_names)
    (A,), (dA,) = matrix_derivatives_x(lambda q: (loop.assemble(q).A,), keys, X,
                                       range(len(keys)), with_base=True, stacked=True)
    finite = np.flatnonzero(np.isfinite(A).all(axis=(1, 2)))
    if not finite.size:
        return A, finite, None, None
    Af, dAf = (A, dA) if finite.size == len(A) else (A[finite], dA[:, finite])
    lam, V = np.linalg.eig(Af)
    lam, V = lam.astype(complex, copy=False), V.astype(complex, copy=False)
    return A, finite, lam, eigenvalue_derivatives(lam, V, dAf)


class _WarmStarts:
    """Starts of continuation paths: the nominal point (row 0, labels certain) and the latest
    points tracked, with their eigenvalues, cluster labels, eigenvalue sensitivities (zero
    until a gradient adds them) and whether their labels are uncertain.  Distances are
    measured in parameters scaled by their nominal magnitudes; a point with uncertain labels
    counts as ``_FORCED_REACH`` times farther than it is."""

    def __init__(self, x0: np.ndarray, scale: np.ndarray, lam0: np.ndarray, lab0: np.ndarray,
                 dlam0: np.ndarray) -> None:
        self.scale = scale
        self.X = x0[None].copy()
        self.Xs = (x0 / scale)[None]
        self.lam, self.lab = lam0[None].astype(complex), lab0[None].copy()
        self.dlam = dlam0[None].astype(complex)
        self.uncertain = np.zeros(1, dtype=bool)
        self.weight = np.ones(1)  # squared-distance factor

    def nearest(self, X: np.ndarray) -> np.ndarray:
        """Row of the start of each point of ``X`` (N, P): the nearest in weighted distance,
        the nominal one on ties."""
        d = ((X / self.scale)[:, None, :] - self.Xs[None]) ** 2
        return (d.sum(axis=2) * self.weight[None, :]).argmin(axis=1)

    def add(self, X: np.ndarray, lam: np.ndarray, lab: np.ndarray, uncertain: np.ndarray,
            size: int) -> None:
        """Keep the last ``size`` tracked points, these ``(N, ...)`` ones last."""
        k = min(len(X), size)
        old = min(len(self.X) - 1, size - k)
        start = len(self.X) - old

        def cat(mine: np.ndarray, new: np.ndarray) -> np.ndarray:
            return np.concatenate([mine[:1], mine[start:], new[len(new) - k:]])

        self.X = cat(self.X, X)
        self.Xs = cat(self.Xs, X / self.scale)
        self.lam, self.lab = cat(self.lam, lam), cat(self.lab, lab)
        self.dlam = cat(self.dlam, np.zeros((len(X), *self.dlam.shape[1:]), dtype=complex))
        self.uncertain = cat(self.uncertain, uncertain)
        self.weight = np.where(self.uncertain, _FORCED_REACH ** 2, 1.0)

    def set_latest_sensitivities(self, dlam: np.ndarray) -> None:
        """The sensitivities of the last ``len(dlam)`` points added."""
        self.dlam[len(self.dlam) - len(dlam):] = dlam


class TrackedModes(LimitStateEvaluator):
    """One analysis' evaluator of a :class:`Stability` limit state.

    The mode clusters at the mean, their labels and the eigenvalue sensitivities there are set
    up at their first use (an analysis that needs only the untracked functions, such as the
    pilot of an RMS limit state's nested search, never pays for them).  Every point tracked is
    kept as a start of later paths (a warm start): a point reaches its modes from the nominal
    point, or from the nearest point tracked before when that is nearer.  The extra eigenvalue
    solves of the continuation are added to the analysis' counter.

    Parameters
    ----------
    limit_state : Stability
        The limit state evaluated.
    nominal : mapping name -> float
        The mean of every parameter.
    counter : EvaluationCounter
        The analysis' counter.
    """

    def __init__(self, limit_state: Stability, nominal: Mapping[str, float],
                 counter: EvaluationCounter) -> None:
        super().__init__(limit_state)
        self.stability = limit_state
        self.loop = limit_state.loop
        self._counter = counter
        self._keys = list(limit_state.parameter_names)
        self._nominal = {k: float(nominal[k]) for k in self._keys}
        self._x0 = np.array([self._nominal[k] for k in self._keys])
        self._scale = np.where(self._x0 != 0, np.abs(self._x0), 1.0)
        self._tracker: ModeTracker | None = None
        self._labels: tuple[str, ...] = ()
        self._starts: _WarmStarts | None = None

    def _modes(self) -> tuple[ModeTracker, _WarmStarts]:
        """The mode tracker and the warm starts, set up at their first use."""
        if self._tracker is not None and self._starts is not None:
            return self._tracker, self._starts
        A0 = self.loop.assemble(one_point(self._nominal)).A[0]
        tracker = ModeTracker(A0, cluster_tolerance=self.stability.cluster_tolerance)
        lam = tracker.eigenvalues
        self._labels = tuple(_mode_label(k, lam[group])
                             for k, group in enumerate(tracker.clusters, start=1))
        # eigenvalue sensitivities at the mean: the predictor of paths that start there
        dlam0 = self._tracked_derivatives(self._x0[None], lam[None, :])[0]
        self._starts = _WarmStarts(self._x0, self._scale, lam, tracker.start_states(1)[1][0],
                                   dlam0)
        self._tracker = tracker
        return tracker, self._starts

    @property
    def component_labels(self) -> tuple[str, ...]:
        self._modes()
        return self._labels

    def _tracked_derivatives(self, X: np.ndarray, lam_t: np.ndarray) -> np.ndarray:
        """``d lambda / d x`` (N, n, P) of the eigenvalues ``lam_t`` (N, n) at the points
        ``X``, in their order."""
        _, finite, lam, dlam = mode_sensitivities(self.loop, X)
        if finite.size != len(X):
            raise ModelError("eigenvalue sensitivities asked at points whose closed loop is not "
                             "finite")
        k = np.abs(lam_t[:, :, None] - lam[:, None, :]).argmin(axis=2)
        return np.take_along_axis(dlam, k[:, :, None], axis=1)

    def _anchors(self, X: np.ndarray
                 ) -> tuple[np.ndarray, tuple[np.ndarray, ...], np.ndarray, np.ndarray]:
        """Start of each continuation path: the nominal point, or the nearest point tracked
        before when that is nearer (a warm start; labels are unambiguous along either path
        whenever the continuation accepts its steps), the predicted ``d lambda / d t`` at the
        start (zero where the start's sensitivities are not known), and whether the start's
        labels are uncertain.  A point whose labels are uncertain (its path was forced, or
        started from such a point) starts a path only when it is ``_FORCED_REACH`` times
        nearer than any certain start: a close neighbour (a difference stencil, a converging
        iterate) then costs one solve, while a distant point goes back to a certain start
        instead of inheriting a label that may be swapped."""
        _, pool = self._modes()
        rows = pool.nearest(X)
        starts, lam, lab = pool.X[rows], pool.lam[rows], pool.lab[rows]
        dlam, uncertain = pool.dlam[rows], pool.uncertain[rows]
        velocity = np.einsum("bnp,bp->bn", dlam, X - starts)
        return starts, (lam, lab), velocity, uncertain

    def evaluate(self, p: Batch) -> np.ndarray:
        return self._track(stack_columns(p, self._keys))[0]

    def gradient(self, p: Batch) -> tuple[np.ndarray, np.ndarray]:
        return self.stability.gradient_blocks(p, self._gradient)

    def _gradient(self, p: Batch) -> tuple[np.ndarray, np.ndarray]:
        """Component values and their exact derivatives: for each point, the eigenvalue of the
        component's cluster with the largest real part is differentiated (simple-eigenvalue
        formula, matrix derivatives of the assembly).  One assembly of the points and their
        perturbed copies serves the continuation's end point and the derivatives, and one
        eigendecomposition its last step and the sensitivities."""
        X = stack_columns(p, self._keys)
        final, finite, lam, dlam = mode_sensitivities(self.loop, X)  # dlam (F, n, P)
        out, lam_t, lab_t, finite, fresh = self._track(X, final=final, finite=finite, first=lam)
        grad = np.zeros((*out.shape, len(self._keys)))
        if finite.size:
            # the continuation ends on the eigenvalues handed to it (lam), in their order
            rows = np.arange(finite.size)[:, None]
            clusters = np.arange(out.shape[1])[None, :, None]
            # per cluster, the eigenvalue with the largest real part: (F, clusters)
            k = np.where(lab_t[:, None, :] == clusters, lam_t.real[:, None, :],
                         -np.inf).argmax(axis=2)
            grad[finite] = -dlam[rows, k, :].real
            if fresh:  # the sensitivities of the points just kept as warm starts
                self._modes()[1].set_latest_sensitivities(dlam[finite.size - fresh:])
        return out, grad

    def _track(self, X: np.ndarray, *, final: np.ndarray | None = None,
               finite: np.ndarray | None = None, first: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """Component values of the points ``X`` (N, P), tracked eigenvalues and cluster labels
        of the finite ones, their indices, and how many of them (the last) were kept as warm
        starts.  The assembled matrices ``final`` (N, n, n), the indices ``finite`` of its
        finite ones and their eigenvalues ``first`` are passed when the caller has them."""
        tracker, pool = self._modes()
        keys = self._keys
        if final is None:
            final = self.loop.assemble(dict(zip(keys, X.T, strict=True))).A
        if finite is None:
            finite = np.flatnonzero(np.isfinite(final).all(axis=(1, 2)))
        out = np.full((len(X), tracker.n_clusters), -np.inf)
        n = final.shape[1]
        if not finite.size:
            return out, np.zeros((0, n), dtype=complex), np.zeros((0, n), dtype=int), finite, 0
        Xf = X if finite.size == len(X) else X[finite]
        starts, state, velocity, uncertain = self._anchors(Xf)

        def matrices_at(idx: np.ndarray, t: np.ndarray) -> np.ndarray:
            A = np.empty((len(idx), *final.shape[1:]))
            full = t >= 1.0
            A[full] = final[finite[idx[full]]]
            part = ~full
            if part.any():
                s0, x1 = starts[idx[part]], Xf[idx[part]]
                xt = s0 + t[part, None] * (x1 - s0)
                A[part] = self.loop.assemble(dict(zip(keys, xt.T, strict=True))).A
            return A

        re, lam_t, lab_t, solves, forced = tracker.track(matrices_at, state, velocity,
                                                         first=first)
        out[finite] = -re
        self._counter.add_extra(solves - finite.size)
        # the latest points are kept as starts of later paths, with whether their labels
        # are uncertain, and without sensitivities (a cached point then predicts no
        # motion) until a gradient adds them; at most _CACHE_ENTRIES sensitivities (a
        # 100-story loop keeps three points)
        size = max(1, min(self.stability.warm_starts, int(_CACHE_ENTRIES // (n * len(keys)))))
        pool.add(Xf, lam_t, lab_t, forced | uncertain, size)
        return out, lam_t, lab_t, finite, min(size, finite.size)

    def describe(self, p: Batch, component: int) -> dict[str, Any]:
        """The eigenvalue of the component's cluster with the largest real part at one point,
        its frequency and its mode shape: the eigenvector's entries at the structure's own map
        of its coordinates (:attr:`~robustrel.Structure.mode_shape_states`: a
        :class:`~robustrel.LinearStructure`'s degrees of freedom, an active mass driver's
        included), scaled to unit largest modulus with the phase of the largest set to zero,
        signed by the real part, with their labels (``mode_shape_labels``)."""
        A = self.loop.assemble(p).A[0]
        if not np.all(np.isfinite(A)):
            return {}
        _, lam_all, lab_all, _, _ = self._track(stack_columns(p, self._keys))
        lam_t, lab_t = lam_all[0], lab_all[0]
        members = np.flatnonzero(lab_t == component)
        if members.size == 0:
            return {}
        lam_c = lam_t[members[np.argmax(lam_t[members].real)]]
        lam, V = np.linalg.eig(A)
        k = int(np.argmin(np.abs(lam - lam_c)))
        states = self.loop.structure.mode_shape_states  # the plant's states come first
        shape = V[np.fromiter(states.values(), dtype=int, count=len(states)), k]
        largest = shape[np.argmax(np.abs(shape))] if shape.size else 0.0
        if largest != 0:
            shape = shape / largest
        return {"eigenvalue": [float(lam[k].real), float(abs(lam[k].imag))],
                "frequency_hz": float(abs(lam[k].imag) / (2 * np.pi)),
                "mode_shape": [float(abs(v)) * (1.0 if np.real(v) >= 0 else -1.0)
                               for v in shape],
                "mode_shape_labels": list(states)}


def _mode_label(k: int, eigenvalues: np.ndarray) -> str:
    """``mode k: lambda = ...`` with each eigenvalue of a cluster (upper half-plane) and its
    frequency."""
    parts = []
    for lj in sorted((z for z in eigenvalues if z.imag >= 0), key=lambda z: -z.real):
        hz = abs(lj) / (2 * np.pi)
        kind = f"{lj.real:.4g} ± {lj.imag:.4g}j" if lj.imag > 0 else f"{lj.real:.4g}"
        parts.append(f"{kind} ({hz:.3g} Hz)")
    return f"mode {k}: lambda = " + ", ".join(parts)
