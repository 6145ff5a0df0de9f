"""Limit states: vectorised functions of the physical parameters, each component <= 0 on failure.

A limit state with several components is a series system: the structure fails when any
component is <= 0.  Every limit state evaluates a whole batch of parameter vectors at once.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import scipy.linalg

from .closed_loop import ClosedLoop
from .errors import ModelError
from .linalg import ModeTracker, eig_stack, map_chunks, solve_lyapunov_batch, stack_columns
from .response import check_spectral_density
from .response import rms as response_rms
from .sensitivities import (
    eigenvalue_derivatives,
    matrix_derivatives_x,
    modal_variance_gradient,
    rms_variance_derivatives,
)

__all__ = ["FunctionLimitState", "LimitState", "RMSControl", "RMSResponse", "Stability"]

Batch = Mapping[str, np.ndarray]

#: Matrix entries (all points, all 2 P perturbed copies) one exact-gradient block may hold.
_GRADIENT_BUDGET = 2e6
#: Eigenvalue sensitivities (points x states x parameters) the continuation's warm-start cache
#: may hold.
_CACHE_ENTRIES = 2e5
#: How many times nearer than any certain start a point with uncertain labels must be to start
#: a continuation path.
_FORCED_REACH = 4.0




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

    @property
    def cached(self) -> tuple[np.ndarray, ...]:
        """The tracked points (not the nominal one): X, eigenvalues, labels, sensitivities,
        uncertain."""
        return self.X[1:], self.lam[1:], self.lab[1:], self.dlam[1:], self.uncertain[1:]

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


class LimitState(ABC):
    """A vectorised limit-state function ``g(x)`` with one or more series components."""

    #: Short name used in reports.
    name: str = "limit state"

    @property
    @abstractmethod
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the parameters the limit state reads."""

    @property
    def n_components(self) -> int:
        """Number of series components (the columns of :meth:`evaluate`)."""
        return len(self.component_labels)

    @property
    def component_labels(self) -> tuple[str, ...]:
        """What each component is."""
        return (self.name,)

    def prepare(self, nominal: Mapping[str, float]) -> None:  # noqa: B027 - optional hook
        """Called once with the mean values when a problem is built; may validate or precompute."""

    #: Closed-loop analyses done beyond one per point (e.g. eigenvalue continuation steps);
    #: :class:`~robustrel.problem.ReliabilityProblem` adds them to its evaluation count.
    extra_evaluations: int = 0

    @abstractmethod
    def evaluate(self, p: Batch) -> np.ndarray:
        """Component values (N, n_components) for parameters given as name -> (N,) arrays."""

    def evaluate_system(self, p: Batch) -> np.ndarray:
        """Series-system value ``min_j g_j`` (N,); limit states may have a faster route."""
        return self.evaluate(p).min(axis=1)

    #: Whether :meth:`gradient` returns exact (semi-analytic) derivatives.
    has_gradient: bool = False

    def gradient(self, p: Batch) -> tuple[np.ndarray, np.ndarray]:
        """Values (N, m) and derivatives (N, m, len(parameter_names)) with respect to the
        parameters, for limit states with ``has_gradient``; others raise NotImplementedError
        and are differentiated by the problem with finite differences."""
        raise NotImplementedError(f"{type(self).__name__} has no exact gradient")

    #: Whether :meth:`untracked_gradient` is offered.
    has_untracked_gradient: bool = False

    def untracked_gradient(self, p: Batch) -> tuple[np.ndarray, np.ndarray]:
        """Values (N, K) and exact derivatives (N, K, len(parameter_names)) of K functions
        whose failure sets make up the same failure set as the components' (the system fails
        where any is <= 0, and ``min_k`` of them is the series-system value) but which are not
        the components: their number, order and grouping may change from point to point, and
        they cost less (for :class:`Stability`: ``-Re lambda_k`` of every eigenvalue, without
        mode tracking).  Searches use them to find a failing point cheaply, never as
        component values.  Limit states with ``has_untracked_gradient`` override this."""
        raise NotImplementedError(f"{type(self).__name__} offers no untracked gradient")

    def describe(self, p: Batch, component: int) -> dict[str, Any]:
        """JSON-ready facts about ``component`` at one point (e.g. the mode it destabilises);
        empty by default."""
        return {}

    def nested_failure_modes(self) -> LimitState | None:
        """A limit state whose failure domain lies inside this one's, or None.

        Design-point searches use its design points as probes: a point that fails there fails
        here too, so the surface ``g = 0`` of this limit state is crossed between the mean and
        that point, and a search started at the crossing finds design points that a search from
        the mean alone would miss.  For an RMS limit state it is the loop's stability: RMS
        responses grow without bound on the road to instability.
        """
        return None

    def physical(self, p: Batch) -> tuple[np.ndarray, list[str]]:
        """Mask of physically meaningful samples and, for the others, the reasons."""
        n = len(next(iter(p.values())))
        return np.ones(n, dtype=bool), []


class FunctionLimitState(LimitState):
    """Any reliability question as a Python function of named parameters.

    Parameters
    ----------
    fn : callable
        Called as ``fn(**{name: (N,) array})`` and returning (N,) or (N, n_components) values,
        failure where a value is <= 0.  With ``vectorized=False`` it is called once per sample
        with floats.
    parameters : sequence of str
        Names of the parameters ``fn`` takes.
    labels : sequence of str, optional
        One label per component (defaults to ``name``).
    vectorized : bool
    name : str

    Examples
    --------
    >>> ls = FunctionLimitState(lambda r, s: r - s, ["r", "s"])
    """

    def __init__(self, fn: Callable[..., Any], parameters: Sequence[str], *,
                 labels: Sequence[str] | None = None, vectorized: bool = True,
                 name: str = "g") -> None:
        if not callable(fn):
            raise ModelError(f"fn must be callable, got {type(fn).__name__}")
        if isinstance(parameters, str) or not parameters:
            raise ModelError("parameters must be a non-empty sequence of parameter names")
        self.fn = fn
        self._names = tuple(parameters)
        self.vectorized = vectorized
        self.name = name
        self._labels = tuple(labels) if labels else (name,)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return self._names

    @property
    def component_labels(self) -> tuple[str, ...]:
        return self._labels

    def evaluate(self, p: Batch) -> np.ndarray:
        args = {n: np.asarray(p[n], dtype=float) for n in self._names}
        n = len(next(iter(args.values())))
        if self.vectorized:
            out = np.asarray(self.fn(**args), dtype=float)
        else:
            out = np.array([self.fn(**{k: float(v[i]) for k, v in args.items()})
                            for i in range(n)], dtype=float)
        if out.ndim == 0:
            out = np.full(n, float(out))
        if out.ndim == 1:
            out = out[:, None]
        if out.shape != (n, self.n_components):
            raise ModelError(
                f"limit-state function {self.name!r} returned shape {out.shape} for {n} samples; "
                f"expected ({n},) or ({n}, {self.n_components})"
            )
        if np.isnan(out).any():
            raise ModelError(f"limit-state function {self.name!r} returned NaN")
        return out


class _LoopLimitState(LimitState):
    """Shared plumbing of the limit states built on a closed loop."""

    def __init__(self, loop: ClosedLoop) -> None:
        if not isinstance(loop, ClosedLoop):
            raise ModelError(f"expected a ClosedLoop, got {type(loop).__name__}")
        self.loop = loop

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return self.loop.parameter_names

    def physical(self, p: Batch) -> tuple[np.ndarray, list[str]]:
        return self.loop.physical(p)

    @staticmethod
    def _one(nominal: Mapping[str, float]) -> dict[str, np.ndarray]:
        return {k: np.array([float(v)]) for k, v in nominal.items()}

    def gradient(self, p: Batch) -> tuple[np.ndarray, np.ndarray]:
        """Values and exact derivatives (see the subclasses), taken over blocks of points small
        enough that the ``2 P`` perturbed copies of each point's matrices stay within about
        32 MB (a 30-story loop: five points at a time)."""
        N = max(np.size(v) for v in p.values())
        size = max(1, int(_GRADIENT_BUDGET
                          // (len(self.parameter_names) * self.loop.n_states ** 2)))
        if N <= size:
            return self._gradient(p)
        parts = [self._gradient({k: np.broadcast_to(np.asarray(v, dtype=float), (N,))[i:i + size]
                                 for k, v in p.items()}) for i in range(0, N, size)]
        return (np.concatenate([g for g, _ in parts]), np.concatenate([d for _, d in parts]))

    def _gradient(self, p: Batch) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError(f"{type(self).__name__} has no exact gradient")


class Stability(_LoopLimitState):
    """Probability of instability: one component ``-Re lambda`` per closed-loop mode.

    Components follow the nominal modes (a real eigenvalue or a complex-conjugate pair), tracked
    by eigenvalue continuation from the mean or from a nearby point tracked before
    (:class:`~robustrel.linalg.ModeTracker`); a pair's component is
    ``-max(Re lambda)`` over the pair, so a pair that splits into two real eigenvalues is still
    covered.  Modes whose nominal eigenvalues lie within ``cluster_tolerance * |lambda|`` of each
    other are one component, since their identities swap under small perturbations.  The system
    value ``min_j g_j = -max Re lambda`` is the paper's Eq. (7).

    Parameters
    ----------
    loop : ClosedLoop
    cluster_tolerance : float
        Relative eigenvalue distance below which nominal modes are merged into one component.
    """

    name = "stability"

    def __init__(self, loop: ClosedLoop, *, cluster_tolerance: float = 0.05) -> None:
        super().__init__(loop)
        if not 0 <= cluster_tolerance < 1:
            raise ModelError(f"cluster_tolerance must be in [0, 1), got {cluster_tolerance!r}")
        self.cluster_tolerance = float(cluster_tolerance)
        self._tracker: ModeTracker | None = None
        self._A0: np.ndarray | None = None  # the state matrix at the mean (set by prepare)
        self._labels: tuple[str, ...] = ()
        self._nominal: dict[str, float] = {}
        self._keys: list[str] = list(loop.parameter_names)
        self._starts: _WarmStarts | None = None
        self._fresh = np.zeros(0, dtype=int)  # rows of the last batch just cached
        self.cache_size = 64

    def prepare(self, nominal: Mapping[str, float]) -> None:
        A0 = self.loop.assemble(self._one(nominal)).A[0]
        if not np.all(np.isfinite(A0)):
            raise ModelError("the closed loop has non-finite entries at the mean parameters")
        self._A0 = A0
        self._nominal = {k: float(nominal[k]) for k in self._keys}
        self._x0 = np.array([self._nominal[k] for k in self._keys])
        self._scale = np.where(self._x0 != 0, np.abs(self._x0), 1.0)
        # the modes are set up at their first use (_modes), from this mean
        self._tracker, self._labels, self._starts = None, (), None

    def _modes(self) -> ModeTracker:
        """The mode tracker, set up at its first use after :meth:`prepare`: the mode clusters
        at the mean, their labels, the eigenvalue sensitivities there and the first warm
        start.  An analysis that needs only the untracked functions (the pilot of an RMS
        limit state's nested search) never pays for them."""
        if self._tracker is not None:
            return self._tracker
        if self._A0 is None:
            raise ModelError("call prepare(nominal) first (ReliabilityProblem does)")
        tracker = ModeTracker(self._A0, cluster_tolerance=self.cluster_tolerance)
        lam = tracker.eigenvalues
        labels = []
        for k, group in enumerate(tracker.clusters, start=1):
            parts = []
            for lj in sorted((lam[i] for i in group if lam[i].imag >= 0), key=lambda z: -z.real):
                hz = abs(lj) / (2 * np.pi)
                kind = f"{lj.real:.4g} ± {lj.imag:.4g}j" if lj.imag > 0 else f"{lj.real:.4g}"
                parts.append(f"{kind} ({hz:.3g} Hz)")
            labels.append(f"mode {k}: lambda = " + ", ".join(parts))
        # eigenvalue sensitivities at the mean: the predictor of paths that start there
        self._dlam0 = self._tracked_derivatives(self._one(self._nominal), lam[None, :])[0]
        self._starts = _WarmStarts(self._x0, self._scale, lam, tracker.start_states(1)[1][0],
                                   self._dlam0)
        self._tracker, self._labels = tracker, tuple(labels)
        return tracker

    def _matrices(self, q: Batch) -> tuple[np.ndarray]:
        """The closed-loop state matrices of a batch (what the stability sensitivities need)."""
        return (self.loop.assemble(q).A,)

    def _sensitivities(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, Any, Any]:
        """The state matrices (N, n, n) of the points ``X`` (N, P), the indices of the finite
        ones, and their eigenvalues (F, n) and ``d lambda / d x`` (F, n, P) in LAPACK's order
        (None where no matrix is finite): one assembly of the points with their perturbed
        copies and one ``eig``."""
        keys = self._keys
        (A,), (dA,) = matrix_derivatives_x(self._matrices, keys, X, range(len(keys)),
                                           with_base=True, stacked=True)  # dA (P, N, n, n)
        finite = np.flatnonzero(np.isfinite(A).all(axis=(1, 2)))
        if not finite.size:
            return A, finite, None, None
        Af, dAf = (A, dA) if finite.size == len(A) else (A[finite], dA[:, finite])
        lam, V = eig_stack(Af)
        return A, finite, lam, eigenvalue_derivatives(lam, V, dAf)

    def _tracked_derivatives(self, p: Batch, lam_t: np.ndarray) -> np.ndarray:
        """``d lambda / d x`` (N, n, P) of the eigenvalues ``lam_t`` (N, n), in their order."""
        X = stack_columns(p, self._keys)
        _, finite, lam, dlam = self._sensitivities(X)
        if finite.size != len(X):
            raise ModelError("eigenvalue sensitivities asked at points whose closed loop is not "
                             "finite")
        k = np.abs(lam_t[:, :, None] - lam[:, None, :]).argmin(axis=2)
        return np.take_along_axis(dlam, k[:, :, None], axis=1)

    @property
    def _cache(self) -> tuple[np.ndarray, ...] | None:
        """The points kept as continuation starts (X, eigenvalues, labels, sensitivities,
        uncertain), None before any is tracked."""
        if self._starts is None or len(self._starts.X) == 1:
            return None
        return self._starts.cached

    @property
    def component_labels(self) -> tuple[str, ...]:
        if self._A0 is None:
            raise ModelError("Stability components are known once the problem is built "
                             "(ReliabilityProblem calls prepare with the mean values)")
        self._modes()
        return self._labels

    @property
    def nominal_eigenvalues(self) -> np.ndarray:
        """Closed-loop eigenvalues at the mean parameters."""
        return self._modes().eigenvalues

    def max_real_part(self, p: Batch) -> np.ndarray:
        """``max_j Re lambda_j`` (N,) without tracking (inf where the matrix is not finite)."""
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
        assert self._starts is not None
        pool = self._starts
        rows = pool.nearest(X)
        starts, lam, lab = pool.X[rows], pool.lam[rows], pool.lab[rows]
        dlam, uncertain = pool.dlam[rows], pool.uncertain[rows]
        velocity = np.einsum("bnp,bp->bn", dlam, X - starts)
        return starts, (lam, lab), velocity, uncertain

    def evaluate(self, p: Batch) -> np.ndarray:
        return self._track(p)[0]

    has_gradient = True

    def _gradient(self, p: Batch) -> tuple[np.ndarray, np.ndarray]:
        """Component values and their exact derivatives: for each point, the eigenvalue of the
        component's cluster with the largest real part is differentiated (simple-eigenvalue
        formula, matrix derivatives of the assembly).  One assembly of the points and their
        perturbed copies serves the continuation's end point and the derivatives, and one
        eigendecomposition its last step and the sensitivities."""
        keys = self._keys
        X = stack_columns(p, keys)
        final, finite, lam, dlam = self._sensitivities(X)  # dlam (F, n, P)
        out, lam_t, lab_t, finite = self._track(p, X=X, final=final, finite=finite, first=lam)
        grad = np.zeros((*out.shape, len(keys)))
        if finite.size:
            # the continuation ends on the eigenvalues handed to it (lam), in their order
            rows = np.arange(finite.size)[:, None]
            clusters = np.arange(out.shape[1])[None, :, None]
            # per cluster, the eigenvalue with the largest real part: (F, clusters)
            k = np.where(lab_t[:, None, :] == clusters, lam_t.real[:, None, :],
                         -np.inf).argmax(axis=2)
            grad[finite] = -dlam[rows, k, :].real
            fresh = self._fresh
            if self._starts is not None and fresh.size:  # the sensitivities of the points
                pool = self._starts  # just cached, the last rows
                pool.dlam[len(pool.dlam) - fresh.size:] = dlam[fresh]
        return out, grad

    def _track(self, p: Batch, *, X: np.ndarray | None = None, final: np.ndarray | None = None,
               finite: np.ndarray | None = None, first: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Component values, tracked eigenvalues and cluster labels of the finite samples, and
        the indices of those samples.  ``X`` (N, P), the assembled matrices ``final`` (N, n, n),
        the indices ``finite`` of its finite ones and their eigenvalues ``first`` are passed
        when the caller has them."""
        tracker = self._modes()
        keys = self._keys
        if X is None:
            X = stack_columns(p, keys)
        if final is None:
            final = self.loop.assemble(dict(zip(keys, X.T, strict=True))).A
        if finite is None:
            finite = np.flatnonzero(np.isfinite(final).all(axis=(1, 2)))
        out = np.full((len(X), tracker.n_clusters), -np.inf)
        n = final.shape[1]
        if not finite.size:
            return out, np.zeros((0, n), dtype=complex), np.zeros((0, n), dtype=int), finite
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
        self.extra_evaluations += solves - finite.size
        # the latest points are kept as starts of later paths, with whether their labels
        # are uncertain, and without sensitivities (a cached point then predicts no
        # motion) until gradient() adds them; at most _CACHE_ENTRIES sensitivities (a
        # 100-story loop keeps three points)
        size = max(1, min(self.cache_size, int(_CACHE_ENTRIES // (n * len(keys)))))
        self._fresh = np.arange(finite.size)[-size:]
        assert self._starts is not None
        self._starts.add(Xf, lam_t, lab_t, forced | uncertain, size)
        return out, lam_t, lab_t, finite

    def evaluate_system(self, p: Batch) -> np.ndarray:
        return -self.max_real_part(p)

    has_untracked_gradient = True

    def untracked_gradient(self, p: Batch) -> tuple[np.ndarray, np.ndarray]:
        """``-Re lambda_k`` (N, n) of every eigenvalue in LAPACK's order, with exact
        derivatives (N, n, P), no mode tracking (``-inf`` and zero where the matrix is not
        finite)."""
        A, finite, lam, dlam = self._sensitivities(stack_columns(p, self._keys))
        out = np.full(A.shape[:2], -np.inf)
        grad = np.zeros((*A.shape[:2], len(self._keys)))
        if finite.size:
            out[finite], grad[finite] = -lam.real, -dlam.real
        return out, grad

    def describe(self, p: Batch, component: int) -> dict[str, Any]:
        """The eigenvalue of the component's cluster with the largest real part at one point,
        its frequency and its mode shape (floor displacements, scaled to unit largest modulus,
        phase of the largest set to zero)."""
        A = self.loop.assemble(p).A[0]
        if not np.all(np.isfinite(A)):
            return {}
        _, lam_all, lab_all, _ = self._track(p)
        lam_t, lab_t = lam_all[0], lab_all[0]
        members = np.flatnonzero(lab_t == component)
        if members.size == 0:
            return {}
        lam_c = lam_t[members[np.argmax(lam_t[members].real)]]
        lam, V = np.linalg.eig(A)
        k = int(np.argmin(np.abs(lam - lam_c)))
        n = self.loop.structure.n_states // 2
        shape = V[:n, k]
        shape = shape / shape[np.argmax(np.abs(shape))]
        return {"eigenvalue": [float(lam[k].real), float(abs(lam[k].imag))],
                "frequency_hz": float(abs(lam[k].imag) / (2 * np.pi)),
                "mode_shape": [float(abs(v)) * (1.0 if np.real(v) >= 0 else -1.0)
                               for v in shape]}


class RMSResponse(_LoopLimitState):
    """Stationary RMS of a response exceeding a target: ``g = ln(threshold / sigma(x))``.

    The failure set ``sigma >= threshold`` is the paper's (Eq. (12)); the logarithmic form has
    the same surface ``g = 0``, hence the same design points and curvatures, and stays well
    scaled on the road to instability, where ``sigma`` grows without bound.  An unstable sample
    fails; its value is ``-ln 2`` (finite, never NaN), as if its RMS were twice the target.

    Parameters
    ----------
    loop : ClosedLoop
    output : str
        Response name (``loop.output_names``), e.g. ``"x"`` or ``"x3"``.
    threshold : float
        Target RMS sigma_0 > 0.
    spectral_density : float or (l, l) array
        Two-sided spectral density S of the excitation (1 in the paper).
    """

    def __init__(self, loop: ClosedLoop, output: str, threshold: float, *,
                 spectral_density: Any = 1.0) -> None:
        super().__init__(loop)
        loop.check_outputs([output])
        if not (np.isfinite(threshold) and threshold > 0):
            raise ModelError(f"RMS threshold must be a finite number > 0, got {threshold!r}")
        self.output = output
        self.threshold = float(threshold)
        self.spectral_density = spectral_density  # (validated at first use, see _pieces)
        self.name = f"rms_{output}"
        #: diagonal of the similarity that balances the nominal state matrix (set by prepare):
        #: the coordinates of the modal gradient
        self._scaling: np.ndarray | None = None
        #: (disturbances, 2 pi S validated) of the spectral density set: see _pieces
        self._excitation: tuple[int, np.ndarray] | None = None

    @property
    def spectral_density(self) -> Any:
        """Two-sided spectral density S of the excitation (a read-only copy of what was set:
        assign a new value to change it)."""
        return self._spectral_density

    @spectral_density.setter
    def spectral_density(self, value: Any) -> None:
        if isinstance(value, np.ndarray):
            value = np.array(value, dtype=float)
            value.setflags(write=False)
        self._spectral_density = value
        self._excitation = None  # the gradient's 2 pi S, worked out again at its next use

    @property
    def component_labels(self) -> tuple[str, ...]:
        return (f"RMS {self.output} > {self.threshold:g}",)

    def rms(self, p: Batch) -> np.ndarray:
        """RMS of the response (N,); inf where the loop is unstable."""
        return response_rms(self.loop, p, [self.output], self.spectral_density)[:, 0]

    def nested_failure_modes(self) -> LimitState | None:
        """The loop's :class:`Stability`: every unstable sample exceeds any RMS target."""
        return Stability(self.loop)

    has_gradient = True

    def _pieces(self, q: Batch) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        batch = self.loop.assemble(q)
        n_dist = batch.E.shape[2]
        if self._excitation is None or self._excitation[0] != n_dist:  # validated once
            self._excitation = (n_dist, 2.0 * np.pi * check_spectral_density(
                self._spectral_density, n_dist))
        Q = batch.E @ self._excitation[1] @ np.swapaxes(batch.E, 1, 2)
        return batch.A, Q, batch.output_map([self.output])[:, 0, :]

    def _gradient(self, p: Batch) -> tuple[np.ndarray, np.ndarray]:
        """Values and exact derivatives of ``ln(threshold / sigma)`` from one
        eigendecomposition per point (modal covariance and adjoint,
        :func:`~robustrel.sensitivities.modal_variance_gradient`; an adjoint Lyapunov solve
        where the eigenvectors are ill-conditioned); zero derivative where the loop is
        unstable."""
        keys = list(self.parameter_names)
        xs = stack_columns(p, keys)
        N = len(xs)
        # one assembly of the points and their perturbed copies: values and derivatives
        (A, Q, c), (dA, dQ, dc) = matrix_derivatives_x(self._pieces, keys, xs, range(len(keys)),
                                                       with_base=True, stacked=True)
        var = np.full(N, np.inf)
        dvar = np.zeros((N, len(keys)))
        finite = np.flatnonzero(np.isfinite(A).all(axis=(1, 2)))
        if finite.size:
            lam, V = eig_stack(A if finite.size == N else A[finite])
            ok = lam.real.max(axis=1) < 0
            s = finite[ok]
            if s.size:
                if s.size == N:  # every point stable (the rule): no copies
                    pieces = (Q, c, dA, dQ, dc)
                else:
                    lam, V = lam[ok], V[ok]
                    pieces = (Q[s], c[s], dA[:, s], dQ[:, s], dc[:, s])
                if self._scaling is None or self._scaling.shape != (A.shape[1],):
                    self._scaling = scipy.linalg.matrix_balance(
                        A[s].mean(axis=0), permute=False, separate=True)[1][0]
                v, dv, good = modal_variance_gradient(lam, V, *pieces, scaling=self._scaling)
                if s.size == N and good.all() and (v > 0).all():
                    # the rule (every point stable, by the modal route, with a positive
                    # variance): the formulas below without their bookkeeping
                    return (np.log(self.threshold / np.sqrt(v))[:, None],
                            (-dv / (2.0 * v[:, None]))[:, None, :])
                if good.all():
                    var[s], dvar[s] = v, dv
                else:
                    var[s[good]], dvar[s[good]] = v[good], dv[good]
                bad = np.flatnonzero(~good)
                if bad.size:  # ill-conditioned eigenvectors: the Lyapunov route
                    sb = s[bad]
                    X = solve_lyapunov_batch(A[sb], Q[sb])
                    var[sb] = np.einsum("bj,bjk,bk->b", c[sb], X, c[sb])
                    dvar[sb] = rms_variance_derivatives(A[sb], X, c[sb], list(dA[:, sb]),
                                                        list(dQ[:, sb]), list(dc[:, sb]))
        stable = np.isfinite(var)
        sigma = np.full(N, np.inf)
        sigma[stable] = np.sqrt(np.maximum(var[stable], 0.0))
        with np.errstate(divide="ignore"):
            g = np.where(stable, np.log(self.threshold / np.where(sigma > 0, sigma, 1e-300)),
                         -np.log(2.0))
        grad = np.zeros((N, 1, len(keys)))
        grad[stable, 0, :] = -dvar[stable] / (2.0 * var[stable, None])
        return g[:, None], grad

    def prepare(self, nominal: Mapping[str, float]) -> None:
        A0 = self.loop.assemble(self._one(nominal)).A[0]
        self._scaling = (scipy.linalg.matrix_balance(A0, permute=False, separate=True)[1][0]
                         if np.all(np.isfinite(A0)) else None)
        s0 = self.rms(self._one(nominal))[0]
        if not np.isfinite(s0):
            raise ModelError(
                f"the closed loop is unstable at the mean parameters, so the RMS of "
                f"{self.output!r} is unbounded there; check the controller and its sign "
                "(feedback='negative' means u = -K y) or analyse Stability instead"
            )

    def evaluate(self, p: Batch) -> np.ndarray:
        s = self.rms(p)
        with np.errstate(divide="ignore"):
            g = np.where(np.isfinite(s), np.log(self.threshold / np.where(s > 0, s, 1e-300)),
                         -np.log(2.0))
        return g[:, None]


class RMSControl(RMSResponse):
    """Stationary RMS control action (actuator position after the delay) exceeding a target."""

    def __init__(self, loop: ClosedLoop, threshold: float, *, spectral_density: Any = 1.0,
                 signal: str = "u") -> None:
        super().__init__(loop, signal, threshold, spectral_density=spectral_density)
        self.name = "rms_control"
