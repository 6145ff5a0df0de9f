"""The translation of a robustrel problem into OpenTURNS objects, and of OpenTURNS' errors back.

The random parameters become a ``JointDistribution`` (normal, lognormal, uniform and truncated
normal marginals; a ``NormalCopula`` for the Gaussian-copula correlation), and the limit state
one counted, timed ``PythonFunction`` of the random parameters whose value is the series-system
value ``min_j g_j`` or one component ``g_j`` (failure: ``g <= 0``).

Every call into OpenTURNS goes through :meth:`SystemFunction.guard`: an error robustrel raised
(a :class:`ModelError` of the limit state, say) comes out as it was, although OpenTURNS turns it
into its own ``RuntimeError`` on the way; any other exception from inside OpenTURNS becomes an
:class:`AnalysisError` that names the back-end, the algorithm and the likely cause, with the
original chained.  No value that is not finite reaches OpenTURNS' linear algebra (a NaN Hessian
makes LAPACK end the whole process): for the searches an infinite value is replaced by a finite
one of the same sign (:meth:`SystemFunction.finite_values`), which leaves the failure set as it
is, and a NaN is refused.

The simulation algorithms are driven by :mod:`.simulation`.
"""

from __future__ import annotations

import contextlib
import math
import re
import time
from collections.abc import Callable, Iterator, Mapping
from typing import Any

import numpy as np
import openturns as ot

from robustrel.plugin import (
    AnalysisError,
    CapabilityError,
    ModelError,
    ReliabilityProblem,
    RobustrelError,
    standard_normal,
)

__all__ = ["CLIP_SCALE", "FOREIGN_ERRORS", "FORMULAS", "OT_COUNT", "SOLVERS", "TOLERANCES",
           "CheckedOptions", "SystemFunction", "interval", "joint_distribution", "quiet_warnings",
           "stopped_at"]

#: Closed range of a count OpenTURNS takes (an unsigned integer: iterations, blocks, samples).
OT_COUNT = (1, 1e15)

#: Exceptions from inside OpenTURNS that become an AnalysisError (robustrel's own pass through).
FOREIGN_ERRORS = (RuntimeError, TypeError, ValueError, ArithmeticError, LookupError,
                  np.linalg.LinAlgError)


#: The scale of the finite values that stand in for ``g = -inf`` and ``+inf`` in a search, as
#: a multiple of ``|g|`` at the mean (:meth:`SystemFunction.finite_values`).
CLIP_SCALE = 1e3


@contextlib.contextmanager
def quiet_warnings() -> Iterator[None]:
    """OpenTURNS' own warnings off while one of its algorithms runs, and back as they were
    after: its log writes them to standard error in terminal colours ("WRN - AbdoRackwitz
    algorithm failed ..."), where the adapters report what failed in the answer's messages.
    Its errors stay on.  (The log is process-wide: the adapters run OpenTURNS under their
    process-wide lock.)"""
    flags = ot.Log.Flags()
    ot.Log.Show(flags & ~ot.Log.WARN)
    try:
        yield
    finally:
        ot.Log.Show(flags)


#: The OpenTURNS solvers of a FORM search, the SORM formulas and the solvers' tolerances.
SOLVERS = {"AbdoRackwitz": ot.AbdoRackwitz, "SQP": ot.SQP, "Cobyla": ot.Cobyla}
FORMULAS = ("hohenbichler", "breitung", "tvedt")
TOLERANCES = ("absolute", "relative", "residual", "constraint")


class CheckedOptions:
    """Mixin of the OpenTURNS back-ends: after the checks of types and ranges
    (:meth:`Backend.validate_options`, at construction), the names in ``solver`` and
    ``formula`` and the ``tolerances`` mapping, where the back-end has them."""

    def validate_options(self) -> None:
        """Raise a :class:`ModelError` naming the first option that is wrong."""
        super().validate_options()  # type: ignore[misc]
        name = getattr(self, "name", "openturns")
        for option, choices in (("solver", SOLVERS), ("formula", FORMULAS)):
            value = getattr(self, option, None)
            if hasattr(self, option) and not (isinstance(value, str) and value in choices):
                raise ModelError(f"back-end {name!r}: option {option}={value!r} is unknown; "
                                 f"use one of {list(choices)}")
        tolerances = getattr(self, "tolerances", None)
        if tolerances is not None and not isinstance(tolerances, Mapping):
            raise ModelError(f"back-end {name!r}: option tolerances={tolerances!r} must be a "
                             f"mapping of some of {TOLERANCES} to numbers > 0, or None")
        for kind, value in (tolerances or {}).items():
            if kind not in TOLERANCES:
                raise ModelError(f"back-end {name!r}: option tolerances names an unknown "
                                 f"tolerance {kind!r}; use some of {TOLERANCES}")
            if (isinstance(value, bool) or not isinstance(value, int | float)
                    or not 0 < value < math.inf):
                raise ModelError(f"back-end {name!r}: option tolerances[{kind!r}] must be a "
                                 f"number > 0, got {value!r}")


def interval(p: float, cov: float,
             messages: list[str]) -> tuple[float, tuple[float, float], float]:
    """An estimate, its 95 % normal-approximation interval and c.o.v., clipped to [0, 1] (an
    importance sampling mean can exceed 1; a message says so).

    Parameters
    ----------
    p : float
        The estimate.
    cov : float
        Its coefficient of variation (ignored when ``p`` is 0: then it is ``inf``).
    messages : list of str
        The messages of the answer (a clipped estimate adds one).
    """
    cov = float(cov) if p > 0 else math.inf
    half = float(standard_normal.ppf(0.975)) * p * cov if p > 0 else 0.0
    if p > 1:
        messages.append(f"the weighted estimate {p:.4g} exceeds 1; p is reported as 1 and its "
                        "interval clipped to [0, 1]")
    return min(p, 1.0), (min(max(0.0, p - half), 1.0), min(1.0, p + half)), cov


def _estimate(res: Any, messages: list[str]) -> tuple[float, tuple[float, float], float]:
    """:func:`interval` of an OpenTURNS simulation result."""
    p = float(res.getProbabilityEstimate())
    return interval(p, float(res.getCoefficientOfVariation()) if p > 0 else math.inf, messages)


def _scipy_parameters(dist: Any) -> dict[str, float]:
    """Shape, ``loc`` and ``scale`` of a frozen scipy.stats distribution by name."""
    shapes = dist.dist.shapes.split(", ") if dist.dist.shapes else []
    values = {"loc": 0.0, "scale": 1.0}
    values.update(zip([*shapes, "loc", "scale"], map(float, dist.args), strict=False))
    values.update({k: float(v) for k, v in dist.kwds.items()})
    return values


def _marginal(name: str, dist: Any) -> ot.Distribution:
    """The OpenTURNS marginal equal to a frozen scipy.stats distribution."""
    kind = dist.dist.name
    a = _scipy_parameters(dist)
    loc, scale = a["loc"], a["scale"]
    if kind == "norm":
        return ot.Normal(loc, scale)
    if kind == "lognorm":  # log X - loc ~ N(ln scale, s)
        return ot.LogNormal(math.log(scale), a["s"], loc)
    if kind == "uniform":
        return ot.Uniform(loc, loc + scale)
    if kind == "truncnorm":
        low, high = loc + a["a"] * scale, loc + a["b"] * scale
        if math.isfinite(low) and math.isfinite(high):
            return ot.TruncatedNormal(loc, scale, low, high)
        # a half-infinite ot.TruncatedNormal has a NaN standard deviation
        bounds = ot.Interval([low], [high], [math.isfinite(low)], [math.isfinite(high)])
        return ot.TruncatedDistribution(ot.Normal(loc, scale), bounds)
    raise CapabilityError(
        f"parameter {name!r} has a scipy.stats {kind!r} marginal; the OpenTURNS back-ends "
        "translate only norm, lognorm, uniform and truncnorm"
    )


def joint_distribution(space: Any) -> ot.JointDistribution:
    """The random parameters of a ParameterSpace as an OpenTURNS joint distribution."""
    rand = [p for p in space.parameters if p.is_random]
    marginals = [_marginal(p.name, p.distribution) for p in rand]
    R = space.correlation
    copula = (ot.IndependentCopula(len(rand)) if R is None
              else ot.NormalCopula(ot.CorrelationMatrix(np.asarray(R).tolist())))
    joint = ot.JointDistribution(marginals, copula)
    joint.setDescription(list(space.random_names))
    return joint


class SystemFunction:
    """The series-system value of a problem as a function of its random parameters.

    Deterministic parameters are inserted at their positions; every call goes through the
    problem's counter and is timed.  With ``record`` the values are kept (for the empirical
    CDF).

    Parameters
    ----------
    problem : ReliabilityProblem
        The (counted) problem.
    backend : str
        Name of the back-end, for messages.
    record : bool
        Keep every value returned.
    component : int, optional
        The component whose value this is; ``None`` for the system value ``min_j g_j``.

    Attributes
    ----------
    finite : bool
        Give OpenTURNS finite values only, for the searches and Hessians whose linear algebra
        an infinite one would poison: ``g = -inf`` and ``+inf`` become finite values of the
        same sign (:meth:`finite_values`), a NaN is a :class:`ModelError`; off for sampling,
        which counts ``g = -inf`` as a failure like any other.
    clipped : int
        How many points got such a stand-in value.
    """

    def __init__(self, problem: ReliabilityProblem, backend: str = "openturns", *,
                 record: bool = False, component: int | None = None) -> None:
        self.problem = problem
        self.backend = backend
        self.component = component
        self.index = [i for i, p in enumerate(problem.space.parameters) if p.is_random]
        self.base = problem.space.means
        self.values: list[np.ndarray] | None = [] if record else None
        self.error: BaseException | None = None
        self.seconds = 0.0
        self.points = 0
        self.start: np.ndarray | None = None  # physical starting point of a search
        self.joint: ot.Distribution | None = None
        self.finite = False
        self.clipped = 0
        self.scale: float | None = None  # C of finite_values, worked out at its first use

    def full(self, xr: Any) -> np.ndarray:
        """Physical vectors (N, n_parameters) from values (N, n_random) of the random ones.

        Parameters
        ----------
        xr : array_like, shape (N, n_random)
            Values of the random parameters.
        """
        xr = np.atleast_2d(np.asarray(xr, dtype=float))
        x = np.tile(self.base, (xr.shape[0], 1))
        x[:, self.index] = xr
        return x

    def __call__(self, xr: Any) -> np.ndarray:
        # counted by the problem: one batched system value (min over series components), or
        # one component's
        t0 = time.perf_counter()
        try:
            x = self.full(xr)
            g = self._values(x)
            if self.finite and not np.isfinite(g).all():  # before OpenTURNS' LAPACK
                g = self.finite_values(x, g)
        except Exception as exc:  # OpenTURNS turns it into a RuntimeError; guard() restores it
            self.error = exc
            raise
        finally:
            self.seconds += time.perf_counter() - t0
        self.points += len(g)
        if self.values is not None:
            self.values.append(g)
        return g

    def _values(self, x: np.ndarray) -> np.ndarray:
        """The (counted) values at physical points ``x``: the system's or the component's."""
        if self.component is None:
            return self.problem.system_g_x(x)
        return self.problem.g_u(self.problem.space.to_standard(x),
                                components=[self.component])[:, 0]

    def finite_values(self, x: np.ndarray, g: np.ndarray) -> np.ndarray:
        """``g`` with ``-inf`` and ``+inf`` replaced by ``-C (1 + |u|^2 / 2)`` and
        ``+C (1 + |u|^2 / 2)``, ``u`` the standard point; a NaN is a :class:`ModelError`.

        The sign is kept, so the failure set ``g <= 0``, its nearest point (the design point)
        and its probability are unchanged.  ``C`` is :data:`CLIP_SCALE` times ``|g|`` at the mean
        (one counted evaluation, at the first stand-in value; 1 where that is 0 or not
        finite).  The stand-in grows with ``|u|`` rather than being flat, so that a gradient
        search that stepped into such a region (an unstable loop far in the tails) has a
        slope that leads it back towards the mean instead of a zero gradient that stops it.

        Parameters
        ----------
        x : ndarray, shape (N, n_parameters)
            The physical points.
        g : ndarray, shape (N,)
            Their values.
        """
        if np.isnan(g).any():
            bad = x[np.isnan(g)][0]
            raise ModelError(
                f"{self.backend}: the limit state is NaN at x = {np.round(bad, 6).tolist()}; "
                "OpenTURNS cannot work with such values")
        if self.scale is None:
            g0 = float(self._values(self.base[None, :])[0])
            self.points += 1
            self.scale = CLIP_SCALE * abs(g0) if math.isfinite(g0) and g0 != 0 else 1.0
        out = np.array(g, dtype=float)
        inf = np.isinf(out)
        with np.errstate(invalid="ignore", over="ignore"):
            u = self.problem.space.to_standard(x[inf])
            r2 = np.nan_to_num(np.einsum("ij,ij->i", u, u), nan=0.0, posinf=0.0)
            size = np.minimum(self.scale * (1.0 + 0.5 * r2), 1e300)
        out[inf] = np.sign(out[inf]) * size
        self.clipped += int(inf.sum())
        return out

    def clipping_message(self) -> str | None:
        """What :meth:`finite_values` did, in words; ``None`` where it did nothing."""
        if not self.clipped:
            return None
        c = f"{self.scale:.3g}"
        return (f"OpenTURNS was given g = -C (1 + |u|^2 / 2), C = {c}, in place of g = -inf "
                f"(and +C (1 + |u|^2 / 2) in place of +inf) at {self.clipped} point"
                f"{'s' if self.clipped != 1 else ''} where the limit state is infinite (for a "
                "controlled structure, an unstable or not finite closed loop far in the tails, "
                "where the RMS response is infinite); the failure set is unchanged")

    def cost_per_point(self) -> float | None:
        """Measured seconds per evaluated point, ``None`` before the first call."""
        return self.seconds / self.points if self.points else None

    def event(self, gradient_step: float = 1e-5, hessian_step: float = 1e-3) -> ot.ThresholdEvent:
        """The failure event ``g <= 0``; difference steps are in standard deviations.

        Parameters
        ----------
        gradient_step, hessian_step : float
            Central-difference steps of the gradient and the Hessian.
        """
        with self.guard("building the OpenTURNS model of the problem"):
            f = ot.PythonFunction(len(self.index), 1, func=lambda x: [float(self([x])[0])],
                                  func_sample=lambda X: self(np.asarray(X))[:, None])
            std, ev = self.problem.space.stds[self.index], f.getEvaluation()
            f.setGradient(ot.CenteredFiniteDifferenceGradient(ot.Point(gradient_step * std),
                                                              ev))
            f.setHessian(ot.CenteredFiniteDifferenceHessian(ot.Point(hessian_step * std), ev))
            self.joint = joint_distribution(self.problem.space)
            return ot.ThresholdEvent(
                ot.CompositeRandomVector(f, ot.RandomVector(self.joint)), ot.LessOrEqual(), 0.0)

    def run(self, algo: Any, what: str) -> None:
        """Run an OpenTURNS algorithm under :meth:`guard`.

        Parameters
        ----------
        algo : OpenTURNS algorithm
            Anything with ``run()``.
        what : str
            The algorithm, for messages (``"OpenTURNS FORM with the Cobyla solver"``).
        """
        with self.guard(what), quiet_warnings():
            algo.run()

    @contextlib.contextmanager
    def guard(self, what: str,
              tolerated: Callable[[BaseException], bool] | None = None) -> Iterator[None]:
        """Translate an exception from inside OpenTURNS.

        An error the limit state raised comes out as it was; an exception ``tolerated`` accepts
        is swallowed; any other becomes an :class:`AnalysisError` naming the back-end, ``what``
        and the likely cause.

        Parameters
        ----------
        what : str
            What was being done.
        tolerated : callable, optional
            ``tolerated(exc)`` is true for an expected interruption (a time budget).
        """
        self.error = None
        try:
            yield
        except RobustrelError:
            raise
        except FOREIGN_ERRORS as exc:
            if self.error is not None:  # the limit state's own, wrapped by OpenTURNS
                raise self.error from None
            if tolerated is not None and tolerated(exc):
                return
            text = " ".join(str(exc).split())
            raise AnalysisError(f"{self.backend}: {what} failed: {text}; likely cause: "
                                f"{self.likely_cause(text)}") from exc

    def likely_cause(self, text: str) -> str:
        """The likely cause of an OpenTURNS failure, read from its message and the problem.

        Parameters
        ----------
        text : str
            The OpenTURNS message.
        """
        if "gradient of the level function is zero" in text:
            return self._zero_gradient(stopped_at(text))
        if re.search(r"definite positive|positive definite|CorrelationMatrix", text, re.I):
            return ("the correlation matrix of the random parameters is not positive definite "
                    "(or not a correlation matrix) in the form OpenTURNS needs")
        if re.search(r"\bnan\b|\binf\b", text, re.I):
            return "a value that is not finite reached OpenTURNS' arithmetic"
        return ("not recognised from the message; robustrel's own back-ends ('form', 'sorm', "
                "'mcs', 'is') may answer where OpenTURNS stopped")

    def _zero_gradient(self, u: np.ndarray | None) -> str:
        """Why the gradient is zero at the standard point ``u`` of OpenTURNS."""
        tail = ("a gradient-based search has no direction to follow there; sample the problem "
                "('openturns-mcs', 'mcs', 'is'), or try the Cobyla solver or robustrel's 'form'")
        if u is None or self.joint is None or len(u) != len(self.index):
            return f"the limit state is flat where the search stood; {tail}"
        x = self.full(np.array(self.joint.getInverseIsoProbabilisticTransformation()(u)))
        start = self.base[self.index] if self.start is None else self.start
        u0 = np.array(self.joint.getIsoProbabilisticTransformation()(start))
        # OpenTURNS prints the point to 6 significant digits
        if np.linalg.norm(u - u0) <= 1e-5 * max(1.0, float(np.linalg.norm(u0))):
            where = "the mean" if self.start is None else "the starting point"
            return (f"the gradient is zero at {where} (the limit state does not depend on the "
                    f"random parameters there: it is constant around that point); {tail}")
        ok, why = self.problem.is_physical(self.problem.space.to_standard(x))
        if not ok[0]:
            return (f"the search stepped outside the physical domain ({', '.join(why)}), where "
                    "robustrel does not evaluate the limit state and counts the point as a "
                    "failure with g = 0, so the gradient there is zero: the search of the scalar "
                    "min_j g_j from the mean was drawn to the domain's boundary, not to a design "
                    "point; give that parameter a truncated or lognormal marginal, or use "
                    "robustrel's 'form'")
        return (f"the limit state is flat around the point the search reached (|u| = "
                f"{float(np.linalg.norm(u)):.3g}); {tail}")


def stopped_at(text: str) -> np.ndarray | None:
    """The point in an OpenTURNS message (``... values=[0.1,-2]``), if there is one.

    Parameters
    ----------
    text : str
        The message.
    """
    found = re.findall(r"values=\[([^\]]*)\]", text)
    if not found:
        return None
    try:
        return np.array([float(v) for v in found[-1].split(",")])
    except ValueError:
        return None
