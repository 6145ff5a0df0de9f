"""The plumbing shared by the limit states built on a closed loop (stability, RMS responses):
the loop's parameters, domains and physical samples, and exact gradients in blocks of points
small enough for memory.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from robustrel.control.closed_loop import ClosedLoop
from robustrel.errors import ModelError
from robustrel.limit_states.limit_state import Batch, LimitState
from robustrel.uncertainty.domains import Domain

__all__ = ["LoopLimitState", "one_point"]

#: Matrix entries (all points, all 2 P perturbed copies) one exact-gradient block may hold.
_GRADIENT_BUDGET = 2e6


class LoopLimitState(LimitState):
    """Shared plumbing of the limit states built on a closed loop.

    Parameters
    ----------
    loop : ClosedLoop
        The controlled structure.
    """

    def __init__(self, loop: ClosedLoop) -> None:
        if not isinstance(loop, ClosedLoop):
            raise ModelError(f"expected a ClosedLoop, got {type(loop).__name__}")
        self.loop = loop

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return self.loop.parameter_names

    @property
    def domains(self) -> Mapping[str, Domain]:
        return self.loop.domains

    def physical(self, p: Batch) -> tuple[np.ndarray, list[str]]:
        """The loop's physical samples (its parameters' domains and what its structure
        requires besides, such as a positive definite mass matrix).

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        """
        return self.loop.physical(p)

    def gradient_blocks(self, p: Batch, fn: Callable[[Batch], tuple[np.ndarray, np.ndarray]]
                        ) -> tuple[np.ndarray, np.ndarray]:
        """``fn(p)`` (values and exact derivatives) over blocks of points small enough that
        the ``2 P`` perturbed copies of each point's matrices stay within about 32 MB (a
        30-story loop: five points at a time).

        Parameters
        ----------
        p : mapping name -> (N,) array
            The batch.
        fn : callable
            Values and derivatives of a block.

        Returns
        -------
        values, derivatives : ndarray
            ``fn``'s, concatenated over the blocks.
        """
        N = max(np.size(v) for v in p.values())
        size = max(1, int(_GRADIENT_BUDGET
                          // (len(self.parameter_names) * self.loop.n_states ** 2)))
        if N <= size:
            return fn(p)
        parts = [fn({k: np.broadcast_to(np.asarray(v, dtype=float), (N,))[i:i + size]
                     for k, v in p.items()}) for i in range(0, N, size)]
        return (np.concatenate([g for g, _ in parts]), np.concatenate([d for _, d in parts]))


def one_point(nominal: Mapping[str, float]) -> dict[str, np.ndarray]:
    """The batch of one point ``nominal`` (name -> (1,) array).

    Parameters
    ----------
    nominal : mapping name -> float
        The point.

    Returns
    -------
    dict
    """
    return {k: np.array([float(v)]) for k, v in nominal.items()}
