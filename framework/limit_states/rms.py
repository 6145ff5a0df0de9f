"""RMS limit states: the stationary RMS of a response, or of the control action, exceeding a
target (the paper's Eq. (12)), from the Lyapunov equation of the closed loop."""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import scipy.linalg

from robustrel.arrays.blocks import stack_columns
from robustrel.control.closed_loop import ClosedLoop
from robustrel.control.spectral_density import spectral_density_values
from robustrel.errors import ModelError
from robustrel.limit_states.limit_state import (
    Batch,
    EvaluationCounter,
    LimitState,
    LimitStateEvaluator,
)
from robustrel.limit_states.loop_limit_state import LoopLimitState, one_point
from robustrel.limit_states.lyapunov import solve_lyapunov_batch
from robustrel.limit_states.sensitivities import (
    matrix_derivatives_x,
    modal_variance_gradient,
    rms_variance_derivatives,
)
from robustrel.limit_states.stability import Stability
from robustrel.limit_states.stationary_response import disturbances
from robustrel.limit_states.stationary_response import rms as response_rms

__all__ = ["RMSControl", "RMSResponse"]


def _balancing(A: np.ndarray) -> np.ndarray:
    """The diagonal of the similarity that balances ``A`` (without permutation)."""
    return scipy.linalg.matrix_balance(A, permute=False, separate=True)[1][0]


def _threshold(value: Any) -> float:
    """The RMS target as a float, or a :class:`ModelError` naming it (text, NaN, <= 0)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ModelError(f"RMS threshold must be a finite number > 0 (the target RMS in the "
                         f"response's units, e.g. 0.018), got {value!r} "
                         f"({type(value).__name__})")
    if not (math.isfinite(value) and value > 0):
        raise ModelError(f"RMS threshold must be a finite number > 0, got {value!r}")
    return float(value)


class RMSResponse(LoopLimitState):
    """Stationary RMS of a response exceeding a target: ``g = ln(threshold / sigma(x))``.

    The failure set ``sigma >= threshold`` is the paper's (Eq. (12)); the logarithmic form has
    the same surface ``g = 0``, hence the same design points and curvatures, and stays well
    scaled on the road to instability, where ``sigma`` grows without bound.  An unstable sample
    fails; its value is ``-ln 2`` (finite, never NaN), as if its RMS were twice the target.

    Parameters
    ----------
    loop : ClosedLoop
        The controlled structure.
    output : str
        Response name (``loop.output_names``), e.g. ``"x"`` or ``"x3"``.
    threshold : float
        Target RMS sigma_0 > 0.
    spectral_density : float or (l, l) array
        Two-sided spectral density S of the excitation (1 in the paper).
    """

    has_gradient = True

    def __init__(self, loop: ClosedLoop, output: str, threshold: float, *,
                 spectral_density: Any = 1.0) -> None:
        super().__init__(loop)
        loop.check_outputs([output])
        self.output = output
        self.threshold = _threshold(threshold)
        values = spectral_density_values(spectral_density)  # checked here, its size when used
        if isinstance(spectral_density, np.ndarray) or values.ndim:
            spectral_density = np.array(values, dtype=float)
            spectral_density.setflags(write=False)
        elif not isinstance(spectral_density, int | float):
            spectral_density = float(values)
        self.spectral_density = spectral_density
        self.name = f"rms_{output}"

    @property
    def component_labels(self) -> tuple[str, ...]:
        return (f"RMS {self.output} > {self.threshold:g}",)

    def check(self, nominal: Mapping[str, float]) -> None:
        s0 = self.rms(one_point(nominal))[0]
        if not np.isfinite(s0):
            raise ModelError(
                f"the closed loop is unstable at the mean parameters, so the RMS of "
                f"{self.output!r} is unbounded there; check the controller and its sign "
                "(feedback='negative' means u = -K y) or analyse Stability instead"
            )

    def evaluator(self, nominal: Mapping[str, float],
                  counter: EvaluationCounter) -> LimitStateEvaluator:
        return _RMSAndInstability(self, nominal, counter)

    def rms(self, p: Batch) -> np.ndarray:
        """RMS of the response (N,); inf where the loop is unstable.

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.

        Returns
        -------
        ndarray, shape (N,)
        """
        return response_rms(self.loop, p, [self.output], self.spectral_density)[:, 0]

    def nested_failure_modes(self) -> LimitState | None:
        """The loop's :class:`Stability`: every unstable sample exceeds any RMS target."""
        return Stability(self.loop)

    def evaluate(self, p: Batch) -> np.ndarray:
        s = self.rms(p)
        with np.errstate(divide="ignore"):
            g = np.where(np.isfinite(s), np.log(self.threshold / np.where(s > 0, s, 1e-300)),
                         -np.log(2.0))
        return g[:, None]

    def gradient(self, p: Batch) -> tuple[np.ndarray, np.ndarray]:
        return self.gradient_blocks(p, lambda q: self.gradient_balanced(q, None))

    def _pieces(self, q: Batch) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """State matrices, excitation terms ``2 pi E S E^T`` and the output row of a batch."""
        batch = self.loop.assemble(q)
        E, S = disturbances(batch, self.spectral_density)
        Q = 2.0 * np.pi * E @ S @ np.swapaxes(E, 1, 2)
        return batch.A, Q, batch.output_map([self.output])[:, 0, :]

    def gradient_balanced(self, p: Batch, scaling: np.ndarray | None
                          ) -> tuple[np.ndarray, np.ndarray]:
        """Values and exact derivatives of ``ln(threshold / sigma)`` from one
        eigendecomposition per point (modal covariance and adjoint,
        :func:`~robustrel.limit_states.sensitivities.modal_variance_gradient`, in the coordinates
        balanced by ``scaling``, by default those of the batch's mean stable matrix; an adjoint
        Lyapunov solve where the eigenvectors are ill-conditioned); zero derivative where the
        loop is unstable.

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        scaling : (n,) array or None
            Diagonal of the balancing similarity.

        Returns
        -------
        values : (N, 1) array
        derivatives : (N, 1, P) array
        """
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
            lam, V = np.linalg.eig(A if finite.size == N else A[finite])
            lam, V = lam.astype(complex, copy=False), V.astype(complex, copy=False)
            ok = lam.real.max(axis=1) < 0
            s = finite[ok]
            if s.size:
                pick = slice(None) if s.size == N else s  # (no copies when every point is)
                pieces = (Q[pick], c[pick], dA[:, pick], dQ[:, pick], dc[:, pick])
                if scaling is None or scaling.shape != (A.shape[1],):
                    scaling = _balancing(A[s].mean(axis=0))
                v, dv, good = modal_variance_gradient(lam[ok], V[ok], *pieces, scaling=scaling)
                var[s[good]], dvar[s[good]] = v[good], dv[good]
                bad = s[~good]
                if bad.size:  # ill-conditioned eigenvectors: the Lyapunov route
                    X = solve_lyapunov_batch(A[bad], Q[bad])
                    var[bad] = np.einsum("bj,bjk,bk->b", c[bad], X, c[bad])
                    dvar[bad] = rms_variance_derivatives(A[bad], X, c[bad], list(dA[:, bad]),
                                                         list(dQ[:, bad]), list(dc[:, bad]))
        stable = np.isfinite(var)
        sigma = np.full(N, np.inf)
        sigma[stable] = np.sqrt(np.maximum(var[stable], 0.0))
        with np.errstate(divide="ignore"):
            g = np.where(stable, np.log(self.threshold / np.where(sigma > 0, sigma, 1e-300)),
                         -np.log(2.0))
        grad = np.zeros((N, 1, len(keys)))
        grad[stable, 0, :] = -dvar[stable] / (2.0 * var[stable, None])
        return g[:, None], grad


class _BalancedRMS(LimitStateEvaluator):
    """An analysis' evaluator of an RMS limit state: its gradients are taken in the
    coordinates that balance the state matrix at the mean (worked out at their first use)."""

    def __init__(self, limit_state: RMSResponse, nominal: Mapping[str, float]) -> None:
        super().__init__(limit_state)
        self.rms_limit_state = limit_state
        self._nominal = dict(nominal)
        self._scaling: np.ndarray | None = None
        self._scaled = False

    def gradient(self, p: Batch) -> tuple[np.ndarray, np.ndarray]:
        ls = self.rms_limit_state
        if not self._scaled:
            A0 = ls.loop.assemble(one_point(self._nominal)).A[0]
            self._scaling = _balancing(A0) if np.all(np.isfinite(A0)) else None
            self._scaled = True
        return ls.gradient_blocks(p, lambda q: ls.gradient_balanced(q, self._scaling))


class _RMSAndInstability(_BalancedRMS):
    """An analysis' evaluator of an RMS limit state as the series system it is: the RMS
    target, then every closed-loop mode of the loop's :class:`Stability` (its components, tracked
    from the mean).

    An unstable sample fails the RMS target already (its RMS is unbounded), so the failure set
    is the RMS one: the system value is the RMS component's.  The instability components make
    the design points of that set explicit, so that a design-point method integrates the
    instability region with the RMS one and ``P(RMS > b) >= P(instability)`` holds by
    construction, instead of relying on a search from the mean to find the region.
    """

    def __init__(self, limit_state: RMSResponse, nominal: Mapping[str, float],
                 counter: EvaluationCounter) -> None:
        super().__init__(limit_state, nominal)
        self.modes = Stability(limit_state.loop).evaluator(nominal, counter)

    @property
    def component_labels(self) -> tuple[str, ...]:
        return (*self.rms_limit_state.component_labels,
                *(f"unstable {label}" for label in self.modes.component_labels))

    @property
    def nested_components(self) -> tuple[int, ...]:
        return tuple(range(1, 1 + len(self.modes.component_labels)))

    def evaluate(self, p: Batch) -> np.ndarray:
        return np.hstack([self.rms_limit_state.evaluate(p), self.modes.evaluate(p)])

    def evaluate_system(self, p: Batch) -> np.ndarray:
        return self.rms_limit_state.evaluate(p)[:, 0]

    def evaluate_components(self, p: Batch, components: Sequence[int]) -> np.ndarray:
        if list(components) == [0]:  # the RMS target alone: no modes tracked
            return self.rms_limit_state.evaluate(p)
        return super().evaluate_components(p, components)

    def gradient_components(self, p: Batch, components: Sequence[int]
                            ) -> tuple[np.ndarray, np.ndarray]:
        if list(components) == [0]:
            return super().gradient(p)
        return super().gradient_components(p, components)

    def gradient(self, p: Batch) -> tuple[np.ndarray, np.ndarray]:
        g, J = super().gradient(p)
        g_m, J_m = self.modes.gradient(p)
        return np.hstack([g, g_m]), np.concatenate([J, J_m], axis=1)

    def describe(self, p: Batch, component: int) -> dict[str, Any]:
        if component == 0:
            return {}
        return {"instability": True, **self.modes.describe(p, component - 1)}


class RMSControl(RMSResponse):
    """Stationary RMS control action (actuator position after the delay) exceeding a target.

    Parameters
    ----------
    loop : ClosedLoop
        The controlled structure.
    threshold : float
        Target RMS of the control signal, > 0.
    spectral_density : float or (l, l) array
        Two-sided spectral density S of the excitation.
    signal : str
        ``"u"`` (actuator position after the delay) or ``"u_command"`` (before it); with
        several actuators ``"u2"``, ``"u_command2"``, ... (the channel, from 1).
    """

    def __init__(self, loop: ClosedLoop, threshold: float, *, spectral_density: Any = 1.0,
                 signal: str = "u") -> None:
        super().__init__(loop, signal, threshold, spectral_density=spectral_density)
        self.name = "rms_control"
