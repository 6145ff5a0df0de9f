"""A reliability problem: random parameters plus a limit state, evaluated in u-space and counted.

Back-ends see only this object.  ``g_u`` maps standard normal points to component values;
``gradient_u`` returns component values and their Jacobian, at one point or a batch.  Every
point at which the limit state is evaluated is counted (a finite-difference gradient counts as
the points it needs).

The problem is a value (its space, limit state and name); each problem object also carries a
counter and the limit state's evaluator, the memory of what was learned while evaluating it.
:meth:`ReliabilityProblem.fresh` gives the same problem with a counter and a memory of its own:
what one analysis owns, so that analyses of one problem can run side by side.

**Samples outside the physical domain.**  A limit state declares the domain of its physical
parameters (:attr:`LimitState.domains`: masses and stiffnesses > 0, damping >= 0, delay > 0).
A point outside it is not a structure: it is not evaluated (nor counted), and its value is 0,
on the limit-state surface, which counts as a failure.  A result reports how much probability
the marginals put there (:meth:`ReliabilityProblem.probability_outside_domain`) and is not
``converged`` when that is not negligible beside its answer.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from robustrel.errors import ModelError, RobustrelError
from robustrel.limit_states.limit_state import (
    EvaluationCounter,
    LimitState,
    LimitStateEvaluator,
    where_nan,
)
from robustrel.uncertainty.domains import probability_outside
from robustrel.uncertainty.names import printable_problem
from robustrel.uncertainty.parameter_space import ParameterSpace

__all__ = ["ReliabilityProblem"]


@dataclass(frozen=True)
class ReliabilityProblem:
    """Random parameters and the limit state to integrate over them.

    Parameters
    ----------
    space : ParameterSpace
        Every parameter the limit state reads must be in it.
    limit_state : LimitState
        The question asked of them.
    name : str, optional
        Label for reports.
    counter : EvaluationCounter, optional
        The tally this problem object counts its evaluations in (a new one by default; a
        nested problem shares its parent's).
    """

    space: ParameterSpace
    limit_state: LimitState
    name: str = ""
    counter: EvaluationCounter = field(default_factory=EvaluationCounter, compare=False,
                                       repr=False)
    #: The limit state's evaluator for this problem object (set in __post_init__).
    evaluator: LimitStateEvaluator = field(init=False, compare=False, repr=False)
    #: Positions in the space of the random parameters the limit state reads, their
    #: positions among the limit state's parameters, and their rows of d x / d u where that is
    #: constant (set in __post_init__).
    _read: tuple[np.ndarray, np.ndarray, np.ndarray | None] = field(init=False, compare=False,
                                                                    repr=False)
    #: Central-difference step of a gradient without an exact one, in standard deviations:
    #: near the cube root of the machine epsilon (6e-6), where truncation and round-off errors
    #: of a central difference of a value of order one balance.
    DIFFERENCE_STEP: ClassVar[float] = 1e-5

    def __post_init__(self) -> None:
        problem = printable_problem(self.name, "problem name") if self.name else None
        if problem:
            raise ModelError(problem)
        if not isinstance(self.space, ParameterSpace):
            raise ModelError(f"space must be a ParameterSpace, got {type(self.space).__name__}")
        if not isinstance(self.limit_state, LimitState):
            raise ModelError(
                f"limit_state must be a LimitState, got {type(self.limit_state).__name__}"
            )
        read = self.limit_state.parameter_names
        missing = [n for n in read if n not in self.space.names]
        if missing:
            raise ModelError(
                f"the limit state reads parameters {missing} that the ParameterSpace lacks; add "
                "them (deterministic(value) for fixed ones)"
            )
        random = set(self.space.random_names)
        unread = [n for n in self.space.random_names if n not in read]
        if unread:
            raise ModelError(
                f"random parameters {unread} are read by nothing in the limit state "
                f"{self.limit_state.name!r} (it reads {list(read)}); the answer would be for "
                "another problem: remove them from the ParameterSpace, make them "
                "deterministic(value), or add them to the model (e.g. a Delay for a delay)")
        in_space = [self.space.names.index(n) for n in read if n in random]
        in_ls = [i for i, n in enumerate(read) if n in random]
        linear = self.space.linear_jacobian
        object.__setattr__(self, "_read", (np.array(in_space, dtype=int),
                                           np.array(in_ls, dtype=int),
                                           None if linear is None else linear[in_space]))
        self.limit_state.check(self.nominal)
        object.__setattr__(self, "evaluator",
                           self.limit_state.evaluator(self.nominal, self.counter))

    @property
    def nominal(self) -> dict[str, float]:
        """The mean of every parameter, by name."""
        return dict(zip(self.space.names, self.space.means.tolist(), strict=True))

    # ------------------------------------------------------------------ bookkeeping
    def fresh(self) -> ReliabilityProblem:
        """The same problem with a counter and a limit-state memory of its own (what one
        analysis owns; :meth:`Backend.analyze` runs every analysis on one)."""
        return ReliabilityProblem(self.space, self.limit_state, self.name)

    def nested(self) -> ReliabilityProblem | None:
        """The problem of the limit state's nested failure modes, counted with this one."""
        inner = self.limit_state.nested_failure_modes()
        if inner is None:
            return None
        return ReliabilityProblem(self.space, inner, name=f"{self.name} (nested)",
                                  counter=self.counter)

    @property
    def n_evaluations(self) -> int:
        """Points evaluated so far through this problem object."""
        return self.counter.n

    @property
    def n_random(self) -> int:
        """Dimension of the standard normal space."""
        return self.space.n_random

    @property
    def n_components(self) -> int:
        """Number of series components."""
        return len(self.component_labels)

    @property
    def component_labels(self) -> tuple[str, ...]:
        """Labels of the components."""
        return self.evaluator.component_labels

    @property
    def nested_components(self) -> tuple[int, ...]:
        """The components that are nested failure modes of the others (an RMS limit state's
        instability components): their failure sets lie inside the rest's."""
        return self.evaluator.nested_components

    # ------------------------------------------------------------------ evaluation
    def g_x(self, x: Any) -> np.ndarray:
        """Component values (N, n_components) at physical points (N, n_parameters).

        Parameters
        ----------
        x : array_like, shape (N, n_parameters)
            Physical points.
        """
        return self._call(self.evaluator.evaluate, x)

    def _call(self, fn: Any, x: Any, width: int | None = None) -> np.ndarray:
        """``fn`` at the physical points among ``x`` (counted); 0 (failure) at the others."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        p = self.space.as_mapping(x)
        ok, _ = self.limit_state.physical(p)
        if ok.all():
            out = self._checked(self._guarded(fn, p), p)
            self.counter.add(x.shape[0])
            return out
        inside = int(ok.sum())
        out = None
        if inside:
            p_in = self.space.as_mapping(x[ok])
            part = self._checked(self._guarded(fn, p_in), p_in)
            out = np.zeros((len(x), *part.shape[1:]))
            out[ok] = part
            self.counter.add(inside)
        else:
            m = (None if fn == self.evaluator.evaluate_system
                 else self.n_components if width is None else width)
            out = np.zeros(len(x) if m is None else (len(x), m))
        return out

    def _guarded(self, fn: Any, p: Any) -> Any:
        """``fn(p)``, with an exception from inside the limit state turned into a ModelError
        that names it and the point (robustrel's own errors pass unchanged)."""
        try:
            return fn(p)
        except RobustrelError:
            raise
        except Exception as exc:
            first = {k: float(np.asarray(v).ravel()[0]) for k, v in list(p.items())[:6]}
            hint = (" (a function written for one sample at a time needs "
                    "FunctionLimitState(..., vectorized=False))"
                    if "truth value of an array" in str(exc) else "")
            raise ModelError(
                f"limit state {self.limit_state.name!r} raised {type(exc).__name__}: {exc}"
                f"{hint}; evaluated at {len(next(iter(p.values())))} point(s), the first "
                f"{first}") from exc

    def _checked(self, values: Any, p: Any = None) -> np.ndarray:
        """Real, non-NaN values of the limit state, or a ModelError naming it."""
        arr = np.asarray(values)
        if np.iscomplexobj(arr):
            raise ModelError(f"limit state {self.limit_state.name!r} returned complex values; "
                             "a limit state must be real (take .real or abs() of what it "
                             "computes)")
        arr = np.asarray(arr, dtype=float)
        if np.isnan(arr).any():
            where = where_nan(arr, p) if p is not None else ""
            raise ModelError(f"limit state {self.limit_state.name!r} produced NaN{where}: it "
                             "is undefined there, which is "
                             "neither a failure nor a safe point; restrict the parameters' "
                             "domains (a truncated or lognormal marginal) or define the limit "
                             "state on the whole space")
        return arr

    def g_u(self, u: Any, *, components: Any = None) -> np.ndarray:
        """Component values (N, n_components) at standard normal points (N, n_random).

        Parameters
        ----------
        u : array_like, shape (N, n_random)
            Standard normal points.
        components : sequence of int, optional
            Only these components (N, len(components)); all by default.
        """
        x = self.space.to_physical(u)
        if components is None:
            return self.g_x(x)
        comps = [int(c) for c in components]
        return self._call(lambda p: self.evaluator.evaluate_components(p, comps), x,
                          width=len(comps))

    def system_g_x(self, x: Any) -> np.ndarray:
        """Series-system value ``min_j g_j`` (N,) at physical points (N, n_parameters).

        Parameters
        ----------
        x : array_like, shape (N, n_parameters)
            Physical points.
        """
        return self._call(self.evaluator.evaluate_system, x)

    def system_g_u(self, u: Any) -> np.ndarray:
        """Series-system value ``min_j g_j`` (N,) at standard normal points.

        Parameters
        ----------
        u : array_like, shape (N, n_random)
            Standard normal points.
        """
        return self.system_g_x(self.space.to_physical(u))

    @property
    def has_exact_gradient(self) -> bool:
        """Whether the limit state differentiates itself (see :meth:`LimitState.gradient`)."""
        return bool(self.limit_state.has_gradient)

    def _gradient_call(self, fn: Any, u: Any) -> tuple[np.ndarray, np.ndarray]:
        """``fn`` (a limit state's gradient method) at points u, counted, NaN-checked, with its
        derivatives mapped to u-space."""
        u = np.atleast_2d(np.asarray(u, dtype=float))
        x = self.space.to_physical(u)
        p = self.space.as_mapping(x)
        g, G = self._guarded(fn, p)
        self.counter.add(len(u))
        g = self._checked(g, p)
        if np.isnan(G).any():
            raise ModelError(f"the gradient of limit state {self.limit_state.name!r} is NaN"
                             f"{where_nan(np.asarray(G), p)}")
        return g, self._to_u(np.asarray(G, dtype=float), u, x)

    @property
    def has_untracked_gradient(self) -> bool:
        """Whether the limit state offers :meth:`LimitState.untracked_gradient`."""
        return bool(self.limit_state.has_untracked_gradient)

    def untracked_gradient_u(self, u: Any) -> tuple[np.ndarray, np.ndarray]:
        """Values (K,) and u-space Jacobian (K, n_random) of the limit state's untracked
        functions at one point (:meth:`LimitState.untracked_gradient`), counted as one
        evaluation.

        Parameters
        ----------
        u : (n_random,) array
            The point.
        """
        g, J = self._gradient_call(self.evaluator.untracked_gradient,
                                   np.asarray(u, dtype=float).reshape(1, -1))
        return g[0], J[0]

    def _to_u(self, G: np.ndarray, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Derivatives (N, m, len(parameter_names)) in physical parameters to u-space (only
        the random parameters read contribute)."""
        in_space, in_ls, linear = self._read
        if linear is not None:  # (read random, n_random), the same at every point
            return G[:, :, in_ls] @ linear
        return G[:, :, in_ls] @ self.space.jacobian_x_u(u, x)[:, in_space, :]

    def gradient_u(self, u: Any, *, step: float = DIFFERENCE_STEP,
                   components: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Values and Jacobians in u-space at one point or at a batch of points: exact where
        the limit state offers it (one evaluation a point, the batch in one call), otherwise
        central differences (``2 n_random + 1`` evaluations a point).

        Parameters
        ----------
        u : (n_random,) or (N, n_random) array
            One standard normal point, or a batch of them.
        step : float
            Difference step in standard deviations (finite differences only).
        components : index array, optional
            Components to return (all by default).

        Returns
        -------
        g : (m,) values at one point, (N, m) at a batch
        J : (m, n_random) Jacobian at one point, (N, m, n_random) at a batch
        """
        u = np.asarray(u, dtype=float)
        one = u.ndim == 1
        if self.has_exact_gradient and components is not None:
            comps = [int(c) for c in np.atleast_1d(components)]
            g, J = self._gradient_call(
                lambda p: self.evaluator.gradient_components(p, comps), u)
        elif self.has_exact_gradient:
            g, J = self._gradient_call(self.evaluator.gradient, u)
        else:
            g, J = self._differences(np.atleast_2d(u), step)
            if components is not None:
                g, J = g[:, components], J[:, components]
        return (g[0], J[0]) if one else (g, J)

    def _differences(self, u: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
        """Values (N, m) and central-difference Jacobians (N, m, n_random) at the points
        ``u`` (N, n_random), every point's ``2 n_random + 1`` evaluations in one call."""
        n, q = u.shape
        E = step * np.eye(q)
        pts = np.concatenate([u[:, None, :], u[:, None, :] + E, u[:, None, :] - E], axis=1)
        G = self.g_u(pts.reshape(n * (2 * q + 1), q)).reshape(n, 2 * q + 1, -1)
        Gp, Gm = G[:, 1:q + 1], G[:, q + 1:]
        with np.errstate(invalid="ignore"):  # (equal infinities: no slope, not NaN)
            J = np.where(Gp == Gm, 0.0, Gp - Gm).transpose(0, 2, 1) / (2 * step)
        return G[:, 0], J

    def describe(self, u: Any, component: int) -> dict[str, Any]:
        """What the limit state says about one component at one point (counted as one
        evaluation when the limit state analyses the point; see
        :meth:`LimitState.describe`).

        Parameters
        ----------
        u : (n_random,) array
            The point.
        component : int
            The component described.
        """
        x = self.space.to_physical(np.asarray(u, dtype=float).reshape(1, -1))
        info = dict(self.evaluator.describe(self.space.as_mapping(x), component))
        if info:
            self.counter.add(1)
        return info

    def probability_outside_domain(self) -> dict[str, float]:
        """Probability each random parameter's marginal puts outside its physical domain
        (only those with some); their sum bounds the probability of a non-physical sample."""
        marginals = {n: self.space[n].distribution for n in self.space.random_names}
        return probability_outside(self.limit_state.domains, marginals)

    def is_physical(self, u: Any) -> tuple[np.ndarray, list[str]]:
        """Whether standard normal points map into the model's physical domain (not counted).

        Parameters
        ----------
        u : array_like, shape (N, n_random)
            Standard normal points.
        """
        x = self.space.to_physical(u)
        return self.limit_state.physical(self.space.as_mapping(x))
