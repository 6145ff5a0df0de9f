"""Random parameters and the transformation between physical and standard normal space.

A :class:`ParameterSpace` holds named parameters, each a scipy.stats continuous distribution or a
deterministic value, joined by a Gaussian copula (the Nataf model).  ``to_physical`` maps standard
normal vectors ``u`` of shape ``(N, n_random)`` to physical vectors ``x`` of shape
``(N, n_parameters)``; ``to_standard`` is its inverse.  Tails are evaluated through survival
functions so that ``u = 10`` maps to a finite ``x``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import stats
from scipy.optimize import brentq

from robustrel.arrays.real_numbers import real_array
from robustrel.errors import ModelError
from robustrel.uncertainty.distributions import _Deterministic, _norm_parts, _x_to_z, _z_to_x
from robustrel.uncertainty.names import check_distinct, check_name

__all__ = ["Parameter", "ParameterSpace"]


@dataclass(frozen=True)
class Parameter:
    """A named physical parameter with its marginal distribution.

    Parameters
    ----------
    name : str
        Identifier used by structures, delays and limit states (``"m"``, ``"k2"``, ``"tau"``).
    distribution : scipy.stats frozen continuous distribution or ``deterministic(value)``
        The marginal.
    unit : str, optional
        For reports only; by default the distribution's (``normal(10.0, 1.5, unit="kN")``, as a
        problem file's ``unit``).  Given both ways, the two must agree.
    """

    name: str
    distribution: Any
    unit: str = ""

    def __post_init__(self) -> None:
        check_name(self.name, "parameter name")
        object.__setattr__(self, "unit", _unit_of(self.name, self.unit, self.distribution))
        d = self.distribution
        if isinstance(d, _Deterministic):
            return
        if not hasattr(d, "ppf") or not hasattr(getattr(d, "dist", None), "_pdf"):
            raise ModelError(
                f"distribution of parameter {self.name!r} is {d!r}; give a frozen scipy.stats "
                "continuous distribution (e.g. scipy.stats.norm(10, 1)) or deterministic(value)"
            )
        try:
            m, s = float(d.mean()), float(d.std())
        except (TypeError, ValueError) as exc:  # arguments that are not numbers
            raise ModelError(
                f"distribution of parameter {self.name!r} has no numeric mean and std "
                f"({type(exc).__name__}: {exc}); give its arguments as real numbers, e.g. "
                "scipy.stats.norm(10.0, 1.0)") from None
        if not (np.isfinite(m) and np.isfinite(s) and s > 0):
            raise ModelError(
                f"distribution of parameter {self.name!r} has mean {m!r} and std {s!r}; both must "
                "be finite and the std > 0 (use deterministic(value) for a fixed parameter)"
            )

    @property
    def is_random(self) -> bool:
        """Whether the parameter has a standard normal coordinate."""
        return not isinstance(self.distribution, _Deterministic)

    @property
    def mean(self) -> float:
        """Mean of the marginal."""
        return float(self.distribution.mean())

    @property
    def std(self) -> float:
        """Standard deviation of the marginal (0 for a deterministic parameter)."""
        return float(self.distribution.std())


def _unit_of(name: str, unit: Any, distribution: Any) -> str:
    """A parameter's unit: the one given, else its distribution's (``unit`` attribute)."""
    own = getattr(distribution, "unit", "")
    for where, u in (("unit", unit), ("the distribution's unit", own)):
        if not isinstance(u, str):
            raise ModelError(f"{where} of parameter {name!r} must be a string (e.g. 'kN'), got "
                             f"{u!r} ({type(u).__name__})")
    if unit and own and unit != own:
        raise ModelError(f"parameter {name!r} is given the unit {unit!r} but its distribution "
                         f"carries {own!r}; give the unit once")
    return unit or own


def _correlation_matrix(correlation: Any, names: Sequence[str]) -> np.ndarray:
    """``correlation`` as a float matrix over the random parameters ``names``: square numbers
    of the right size, finite, symmetric, a unit diagonal, |r| <= 1 (a :class:`ModelError`
    naming what is wrong otherwise; positive definiteness is checked by the caller)."""
    n = len(names)
    fix = (f"give a ({n}, {n}) matrix of numbers, one row and column per random parameter "
           f"{tuple(names)} in order, e.g. numpy.eye({n}) for independent ones")
    R = np.array(real_array("correlation", correlation, f"a matrix of real numbers; {fix}"))
    if R.shape != (n, n):
        raise ModelError(f"correlation has shape {R.shape}; it must be ({n}, {n}), one row per "
                         f"random parameter {tuple(names)}")
    problems = []
    if not np.all(np.isfinite(R)):
        problems.append("it has non-finite entries")
    elif not np.allclose(R, R.T):
        problems.append("it is not symmetric")
    if np.all(np.isfinite(R)) and not np.allclose(np.diag(R), 1.0):
        problems.append(f"its diagonal is {np.diag(R).tolist()}, not 1")
    if np.any(abs(R) > 1):
        problems.append(f"it has entries of magnitude {float(abs(R).max()):g} > 1")
    if problems:
        shown = R.tolist() if n <= 6 else f"({n}, {n}) matrix"
        raise ModelError("correlation must be symmetric with a unit diagonal and |r| <= 1, but "
                         f"{'; '.join(problems)}: {shown}")
    return R


@dataclass(frozen=True)
class ParameterSpace:
    """Named random parameters joined by a Gaussian copula.

    Parameters
    ----------
    parameters : sequence of Parameter, or mapping name -> distribution
        The parameters, in order.  Deterministic ones have no standard normal coordinate.
    correlation : (n_random, n_random) array_like, optional
        Correlation matrix of the Gaussian copula, over the random parameters in order.
        Use :meth:`ParameterSpace.nataf` to start from the correlation of the physical variables.

    Examples
    --------
    >>> space = ParameterSpace({"m": normal(16.69, 1.669), "k_c": deterministic(2124.0)})
    >>> space.n_random
    1
    """

    parameters: tuple[Parameter, ...]
    correlation: np.ndarray | None = None
    _cholesky: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    def __init__(
        self,
        parameters: Sequence[Parameter] | Mapping[str, Any],
        correlation: Any = None,
    ) -> None:
        if isinstance(parameters, Mapping):
            check_distinct([n for n in parameters if isinstance(n, str)], "parameter name")
            items = tuple(Parameter(n, d) for n, d in parameters.items())
        elif isinstance(parameters, str) or not isinstance(parameters, Iterable):
            raise ModelError(f"parameters must be a mapping name -> distribution or a sequence "
                             f"of Parameter, got {parameters!r} ({type(parameters).__name__}); "
                             "e.g. ParameterSpace({'m': normal(16.69, 1.669)})")
        else:
            items = tuple(parameters)
            bad = [p for p in items if not isinstance(p, Parameter)]
            if bad:
                raise ModelError(f"parameters given as a sequence must be Parameter objects, "
                                 f"got {bad[0]!r} ({type(bad[0]).__name__}); write "
                                 "Parameter(name, distribution) or give a mapping name -> "
                                 "distribution")
        if not items:
            raise ModelError("a ParameterSpace needs at least one parameter")
        names = [p.name for p in items]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ModelError(f"duplicate parameter names {sorted(dup)}; each name must be unique")
        check_distinct(names, "parameter name")
        object.__setattr__(self, "parameters", items)
        object.__setattr__(self, "_names", tuple(names))
        object.__setattr__(self, "_random_names", tuple(p.name for p in items if p.is_random))
        n_r = sum(p.is_random for p in items)
        if n_r == 0:
            raise ModelError("every parameter is deterministic: nothing is random to analyse")
        chol = None
        if correlation is not None:
            R = _correlation_matrix(correlation, self.random_names)
            try:
                chol = np.linalg.cholesky(R)
            except np.linalg.LinAlgError:
                low = float(np.linalg.eigvalsh(R).min())
                raise ModelError(
                    f"correlation matrix is not positive definite (smallest eigenvalue {low:.3g}); "
                    "some of its correlations contradict each other: weaken the largest ones, "
                    "or build it as a product C C^T normalised to a unit diagonal") from None
            R.setflags(write=False)
            object.__setattr__(self, "correlation", R)
        else:
            object.__setattr__(self, "correlation", None)
        object.__setattr__(self, "_cholesky", chol)
        # what every transform reads, worked out once (they run on the hot path of searches)
        rand = [i for i, p in enumerate(items) if p.is_random]
        normal = all(getattr(items[i].distribution.dist, "name", "") == "norm" for i in rand)
        object.__setattr__(self, "_random_index", np.array(rand, dtype=int))
        object.__setattr__(self, "_fixed", [(i, p.distribution.value) for i, p in enumerate(items)
                                            if not p.is_random])
        # all marginals normal: x = loc + scale z, and d x / d z is constant
        parts = np.array([_norm_parts(items[i].distribution) for i in rand]) if normal else None
        object.__setattr__(self, "_normal_parts", parts)
        linear = None
        if parts is not None:
            linear = np.zeros((len(items), n_r))
            linear[rand, np.arange(n_r)] = parts[:, 1]
            if chol is not None:
                linear = linear @ chol
            linear.setflags(write=False)
        object.__setattr__(self, "_linear_jacobian", linear)
        # the moments, once: a frozen scipy distribution's mean() costs tens of microseconds,
        # and every (nested) problem built on the space reads them
        object.__setattr__(self, "_means", np.array([p.mean for p in items]))
        object.__setattr__(self, "_stds", np.array([p.std for p in items]))

    # ------------------------------------------------------------------ names and moments
    @property
    def names(self) -> tuple[str, ...]:
        """All parameter names, in order."""
        return self._names  # type: ignore[attr-defined, no-any-return]

    @property
    def random_names(self) -> tuple[str, ...]:
        """Names of the random parameters (the coordinates of u), in order."""
        return self._random_names  # type: ignore[attr-defined, no-any-return]

    @property
    def n_parameters(self) -> int:
        """Number of parameters, random and deterministic."""
        return len(self.parameters)

    @property
    def n_random(self) -> int:
        """Dimension of the standard normal space."""
        return len(self.random_names)

    @property
    def means(self) -> np.ndarray:
        """Mean of every parameter, shape (n_parameters,)."""
        return self._means.copy()  # type: ignore[attr-defined, no-any-return]

    @property
    def stds(self) -> np.ndarray:
        """Standard deviation of every parameter, shape (n_parameters,)."""
        return self._stds.copy()  # type: ignore[attr-defined, no-any-return]

    def __getitem__(self, name: str) -> Parameter:
        for p in self.parameters:
            if p.name == name:
                return p
        raise ModelError(f"no parameter named {name!r}; the space has {list(self.names)}")

    def with_parameter(self, name: str, distribution: Any) -> ParameterSpace:
        """A copy with the marginal of ``name`` replaced (the copula is kept if shapes allow; the
        unit is the new distribution's if it carries one, else the parameter's).

        Parameters
        ----------
        name : str
            The parameter replaced.
        distribution : frozen scipy.stats distribution or deterministic(value)
            Its new marginal.
        """
        self[name]
        unit = getattr(distribution, "unit", "") or self[name].unit
        new = [Parameter(p.name, distribution, unit) if p.name == name else p
               for p in self.parameters]
        corr = self.correlation
        if corr is not None and sum(p.is_random for p in new) != self.n_random:
            raise ModelError(f"changing whether {name!r} is random would invalidate the copula")
        return ParameterSpace(new, corr)

    # ------------------------------------------------------------------ transformations
    def _as_u(self, u: Any) -> np.ndarray:
        arr = np.asarray(u, dtype=float)
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != self.n_random:
            raise ModelError(
                f"u has shape {np.shape(u)}; expected (N, {self.n_random}) for the random "
                f"parameters {self.random_names}"
            )
        return arr

    def to_physical(self, u: Any) -> np.ndarray:
        """Map standard normal points to physical parameter vectors.

        Parameters
        ----------
        u : array_like, shape (N, n_random) or (n_random,)

        Returns
        -------
        x : ndarray, shape (N, n_parameters)
        """
        u = self._as_u(u)
        z = u if self._cholesky is None else u @ self._cholesky.T
        x = np.empty((u.shape[0], self.n_parameters))
        parts = self._normal_parts  # type: ignore[attr-defined]
        if parts is not None:
            x[:, self._random_index] = parts[:, 0] + parts[:, 1] * z  # type: ignore[attr-defined]
            for i, value in self._fixed:  # type: ignore[attr-defined]
                x[:, i] = value
            return x
        j = 0
        for i, p in enumerate(self.parameters):
            if p.is_random:
                x[:, i] = _z_to_x(p.distribution, z[:, j])
                j += 1
            else:
                x[:, i] = p.distribution.value
        return x

    def to_standard(self, x: Any) -> np.ndarray:
        """Map physical vectors (N, n_parameters) to standard normal points (N, n_random).

        Parameters
        ----------
        x : array_like, shape (N, n_parameters) or (n_parameters,)
            Physical points.
        """
        arr = np.asarray(x, dtype=float)
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != self.n_parameters:
            raise ModelError(
                f"x has shape {np.shape(x)}; expected (N, {self.n_parameters}) for {self.names}"
            )
        z = np.column_stack([
            _x_to_z(p.distribution, arr[:, i])
            for i, p in enumerate(self.parameters) if p.is_random
        ])
        if self._cholesky is None:
            return z
        return np.linalg.solve(self._cholesky, z.T).T

    @property
    def linear_jacobian(self) -> np.ndarray | None:
        """``d x / d u`` (n_parameters, n_random) where the map from u to x is linear (every
        marginal normal, with or without correlation), read only; None otherwise."""
        return self._linear_jacobian  # type: ignore[attr-defined, no-any-return]

    def jacobian_x_u(self, u: Any, x: np.ndarray | None = None) -> np.ndarray:
        """d x / d u at points u, shape (N, n_parameters, n_random) (zero rows for fixed ones);
        ``x = to_physical(u)`` when the caller has it.

        Parameters
        ----------
        u : array_like, shape (N, n_random)
            Standard normal points.
        x : ndarray, optional
            ``to_physical(u)``, when the caller has it.
        """
        u = self._as_u(u)
        if self.linear_jacobian is not None:
            return np.broadcast_to(self.linear_jacobian, (u.shape[0], *self.linear_jacobian.shape))
        z = u if self._cholesky is None else u @ self._cholesky.T
        dxdz = np.zeros((u.shape[0], self.n_parameters, self.n_random))
        if x is None:
            x = self.to_physical(u)
        j = 0
        for i, p in enumerate(self.parameters):
            if p.is_random:
                if getattr(p.distribution.dist, "name", "") == "norm":
                    dxdz[:, i, j] = _norm_parts(p.distribution)[1]
                else:
                    pdf = p.distribution.pdf(x[:, i])
                    with np.errstate(divide="ignore", invalid="ignore"):
                        dxdz[:, i, j] = np.where(pdf > 0, stats.norm.pdf(z[:, j]) / pdf, 0.0)
                j += 1
        if self._cholesky is not None:
            dxdz = dxdz @ self._cholesky
        return dxdz

    def sample(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Draw ``n`` samples; returns ``(u, x)``.

        Parameters
        ----------
        n : int
            Number of samples.
        rng : numpy.random.Generator
            The generator.
        """
        u = rng.standard_normal((int(n), self.n_random))
        return u, self.to_physical(u)

    def as_mapping(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Columns of a batch ``x`` (N, n_parameters) by parameter name.

        Parameters
        ----------
        x : ndarray, shape (N, n_parameters)
            The batch.
        """
        return {n: x[:, i] for i, n in enumerate(self.names)}

    def describe(self) -> list[dict[str, Any]]:
        """One JSON-ready record per parameter (name, distribution, mean, std)."""
        out = []
        for p in self.parameters:
            kind = "deterministic" if not p.is_random else p.distribution.dist.name
            out.append({"name": p.name, "distribution": kind, "mean": p.mean, "std": p.std})
        return out

    # ------------------------------------------------------------------ Nataf
    @classmethod
    def nataf(
        cls, parameters: Sequence[Parameter] | Mapping[str, Any], correlation: Any
    ) -> ParameterSpace:
        """Build the space from the (Pearson) correlation of the physical variables.

        The Gaussian-copula correlation that reproduces each pairwise Pearson correlation is found
        by solving Nataf's integral equation with a 2-D Gauss-Hermite rule (written here because
        SciPy has no Nataf transform).

        Parameters
        ----------
        parameters : sequence of Parameter, or mapping name -> distribution
            The parameters, in order.
        correlation : (n_random, n_random) array_like
            Pearson correlation of the physical random variables, in order.
        """
        base = cls(parameters)
        R = _correlation_matrix(correlation, base.random_names)
        n = base.n_random
        nodes, weights = np.polynomial.hermite_e.hermegauss(48)
        weights = weights / weights.sum()
        Z1, Z2 = np.meshgrid(nodes, nodes, indexing="ij")
        W = np.outer(weights, weights)
        rand = [p for p in base.parameters if p.is_random]
        R0 = np.eye(n)
        for i in range(n):
            for j in range(i + 1, n):
                target = R[i, j]
                if target == 0:
                    continue
                di, dj = rand[i].distribution, rand[j].distribution
                mi, si, mj, sj = di.mean(), di.std(), dj.mean(), dj.std()
                xi = (_z_to_x(di, Z1.ravel()).reshape(Z1.shape) - mi) / si

                def rho_x(r0: float, xi: np.ndarray = xi, dj: Any = dj, mj: float = mj,
                          sj: float = sj) -> float:
                    zj = r0 * Z1 + np.sqrt(1 - r0 * r0) * Z2
                    xj = (_z_to_x(dj, zj.ravel()).reshape(zj.shape) - mj) / sj
                    return float(np.sum(W * xi * xj))

                lo, hi = -0.9999, 0.9999
                if not rho_x(lo) <= target <= rho_x(hi):
                    raise ModelError(
                        f"correlation {target} between {rand[i].name!r} and {rand[j].name!r} "
                        "cannot be reached with these marginals under a Gaussian copula"
                    )
                R0[i, j] = R0[j, i] = brentq(lambda r, t=target: rho_x(r) - t, lo, hi, xtol=1e-10)
        return cls(base.parameters, R0)
