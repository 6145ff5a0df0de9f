"""Polynomial chaos expansion back-end on chaospy (``"chaospy-pce"``).

The surrogate is a Hermite chaos of the system limit-state value ``min_j g_j`` in robustrel's
standard normal space ``u``: every marginal and the Gaussian copula are handled by
``problem.space``, so the expansion is always built on independent standard normals.  The
coefficients come from least squares on a seeded Latin hypercube (point collocation,
``scheme="regression"``) or from a tensor Gauss-Hermite rule (pseudo-spectral projection,
``scheme="quadrature"``).  The surrogate is then checked on an independent seeded Monte Carlo
sample of the true limit state and sampled to give the failure probability and the distribution
function of the limit-state value.

A PCE is a global, mean-square fit: it is good at the bulk of a distribution and poor in its
tails.  The back-end therefore refuses to call a probability ``converged`` when the validation
sample cannot confirm it: fewer than 10 true failures (or safes) among the validation points, a
misclassification rate above half the probability, a paired bound on the surrogate's error in
the probability above 10 % of it, or a surrogate no better than the mean.  Each failed check is
a message; a validation RMSE above 0.1 standard deviations of g is flagged without changing the
status.  ``ci`` covers only the surrogate sampling error and is reported only for a trusted
surrogate (the interval is always in ``diagnostics["surrogate_sampling_ci"]``).

An exception raised inside chaospy (or numpoly, its polynomial library) while building the
expansion or the rule, sampling, fitting or evaluating becomes an :class:`AnalysisError` naming
the step and the likely cause, with the original chained; robustrel's own errors (a
:class:`ModelError` of the limit state) come out as they were.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from typing import Any, ClassVar

import chaospy
import numpy as np

from robustrel.plugin import (
    AnalysisError,
    Backend,
    Capabilities,
    ModelError,
    ReliabilityProblem,
    ReliabilityResult,
    RobustrelError,
    beta_from_probability,
    clopper_pearson,
    hookimpl,
)

__all__ = ["ChaospyPCE"]

SCHEMES = ("regression", "quadrature")
#: The rarer outcome (failure or safety) must occur at least this often in the validation sample.
MIN_VALIDATION_EVENTS = 10
#: Largest accepted ratio of the validation misclassification rate to the probability.
MAX_MISCLASSIFICATION_RATIO = 0.5
#: Largest accepted bound on the surrogate's relative error in the probability, estimated on the
#: validation sample as ``(|false failures - false safes| + 2 sqrt(misclassified)) / n / p``.
MAX_RELATIVE_BIAS = 0.1
#: Largest accepted validation RMSE relative to the standard deviation of the true g.
MAX_NRMSE = 0.1
#: Largest tensor quadrature rule the back-end agrees to evaluate.
MAX_QUADRATURE_POINTS = 10**6
#: Points of the CDF grid.
CDF_POINTS = 2000
#: Samples x expansion terms evaluated at once (bounds the memory of surrogate sampling).
CHUNK_ENTRIES = 4 * 10**6


#: Exceptions from inside chaospy that become an AnalysisError (robustrel's own pass through).
FOREIGN_ERRORS = (RuntimeError, TypeError, ValueError, ArithmeticError, LookupError,
                  AssertionError, np.linalg.LinAlgError)


@contextlib.contextmanager
def _inside_chaospy(what: str) -> Iterator[None]:
    """Translate an exception raised inside chaospy into an AnalysisError naming ``what``."""
    try:
        yield
    except RobustrelError:
        raise
    except FOREIGN_ERRORS as exc:
        raise AnalysisError(f"chaospy-pce: chaospy's {what} failed: {type(exc).__name__}: "
                            f"{exc}; likely cause: {_likely_cause(exc)}") from exc


def _likely_cause(exc: BaseException) -> str:
    """The likely cause of a chaospy failure, from the kind of exception."""
    if isinstance(exc, UnicodeError | OverflowError):
        return ("the order is too high for numpoly, the polynomial library under chaospy, "
                "whose exponents overflow; use a lower order")
    if isinstance(exc, np.linalg.LinAlgError):
        return ("the least-squares or quadrature system is singular or does not converge: "
                "training values that are huge or badly scaled, or too few distinct training "
                "points for the terms; rescale the limit state or raise n_training")
    return ("not recognised from the exception; robustrel's 'mcs', 'form' or 'sorm' may answer "
            "where the surrogate cannot be built")


def _count(value: Any, name: str, minimum: int) -> int:
    """``value`` as an int >= ``minimum`` (integral floats such as 1e6 are accepted)."""
    if isinstance(value, bool) or not isinstance(value, int | float) or value != int(value):
        raise ModelError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ModelError(f"{name} must be >= {minimum}, got {value!r}")
    return int(value)


def _first_order_sobol(expansion: Any, coefficients: np.ndarray) -> np.ndarray:
    """First-order Sobol indices from the coefficients of an orthonormal expansion.

    Equal to ``chaospy.Sens_m`` of the fitted polynomial, without its numerical conditional
    expectations (which take tens of seconds at order 6 in four dimensions).
    """
    involved = np.array([np.asarray(p.exponents).max(axis=0) > 0 for p in expansion])
    c2 = np.asarray(coefficients, dtype=float) ** 2
    n_dims = involved.sum(axis=1)
    variance = c2[n_dims > 0].sum()
    if variance <= 1e-24 * max(1.0, c2[0]):  # a constant: no variance to apportion
        return np.zeros(involved.shape[1])
    only = n_dims == 1
    return np.array([c2[only & involved[:, d]].sum() for d in range(involved.shape[1])]) / variance


class ChaospyPCE(Backend):
    """Polynomial chaos surrogate of the system limit state, validated and then sampled.

    Parameters
    ----------
    order : int
        Total degree of the Hermite expansion (``>= 1``); it has ``C(q + order, q)`` terms in
        ``q`` random dimensions.
    scheme : {"regression", "quadrature"}
        ``"regression"``: least squares on a seeded Latin hypercube of ``n_training`` points
        (point collocation).  ``"quadrature"``: pseudo-spectral projection on the tensor
        Gauss-Hermite rule of ``order + 1`` points per dimension, ``(order + 1) ** q`` points in
        all (refused above 10**6).
    n_training : int, optional
        Regression points; by default twice the number of expansion terms, and never fewer than
        the number of terms.  Ignored by the quadrature scheme.
    n_validation : int
        Independent Monte Carlo points on which the surrogate is compared with the true limit
        state (RMSE, normalised RMSE, sign disagreement).  They also fix the smallest probability
        the back-end calls converged: about ``10 / n_validation``.
    n_surrogate_samples : int
        Samples of the surrogate behind the probability and the CDF (evaluated in chunks).
    """

    name = "chaospy-pce"
    method = "PCE"
    capabilities = Capabilities(design_point=False, importance_factors=False, rare_events=False,
                                cdf=True, correlated_inputs=True, series_systems=True)
    option_bounds: ClassVar[dict[str, tuple[float, float]]] = {
        "order": (1, math.inf), "n_training": (1, math.inf), "n_validation": (1, math.inf),
        "n_surrogate_samples": (1, math.inf)}

    def __init__(self, *, order: int = 3, scheme: str = "regression",
                 n_training: int | None = None, n_validation: int = 1000,
                 n_surrogate_samples: int = 10**6) -> None:
        self.order = order
        self.scheme = scheme
        self.n_training = n_training
        self.n_validation = n_validation
        self.n_surrogate_samples = n_surrogate_samples

    # ------------------------------------------------------------------ fitting
    def validate_options(self) -> None:
        """Check the options' types and ranges (:meth:`Backend.validate_options`, at
        construction) and the scheme's name."""
        super().validate_options()
        if not (isinstance(self.scheme, str) and self.scheme in SCHEMES):
            raise ModelError(f"back-end {self.name!r}: option scheme={self.scheme!r} is an "
                             f"unknown PCE scheme; use one of {SCHEMES}")

    def _fit(self, problem: ReliabilityProblem, rng: np.random.Generator, dist: Any,
             expansion: Any, messages: list[str],
             diag: dict[str, Any]) -> tuple[Any, np.ndarray]:
        """Evaluate the true limit state at the training points and fit the expansion."""
        q, n_terms, order = problem.n_random, len(expansion), int(self.order)
        if self.scheme == "quadrature":
            n_points = (order + 1) ** q
            if n_points > MAX_QUADRATURE_POINTS:
                raise ModelError(
                    f"the tensor Gauss-Hermite rule of order {order} needs {order + 1}^{q} = "
                    f"{n_points:.3g} points in {q} dimensions; use scheme='regression' or a "
                    "lower order")
            if self.n_training is not None:
                messages.append("n_training is ignored by the quadrature scheme")
            with _inside_chaospy(f"generate_quadrature (the Gauss-Hermite rule of {order + 1} "
                                 f"points in {q} dimensions)"):
                nodes, weights = chaospy.generate_quadrature(order, dist, rule="gaussian")
            messages.append(f"quadrature: the Gauss-Hermite rule of {order + 1} points per "
                            f"dimension costs {order + 1}^{q} = {nodes.shape[1]} limit-state "
                            f"evaluations in {q} dimensions (it grows exponentially with q)")
            y = self._train_values(problem, nodes)
            with _inside_chaospy(f"fit_quadrature ({n_terms} terms on {nodes.shape[1]} nodes)"):
                approx, coef = chaospy.fit_quadrature(expansion, nodes, weights, y, retall=1)
            diag["training"] = {"rule": "gauss-hermite tensor", "points": int(nodes.shape[1])}
            return approx, np.asarray(coef, dtype=float)
        n_train = (2 * n_terms if self.n_training is None
                   else _count(self.n_training, "n_training", 1))
        if n_train < n_terms:
            raise ModelError(
                f"n_training = {n_train} is below the {n_terms} terms of the order-{order} "
                f"expansion in {q} dimensions; least squares would be underdetermined (use at "
                f"least {n_terms}, better {2 * n_terms})")
        seed = int(rng.integers(0, 2**31 - 1))
        with _inside_chaospy(f"Latin hypercube sampling of {n_train} training points"):
            nodes = np.reshape(dist.sample(n_train, rule="latin_hypercube", seed=seed),
                               (q, n_train))
        y = self._train_values(problem, nodes)
        with _inside_chaospy(f"fit_regression (least squares of {n_terms} terms on {n_train} "
                             "points)"):
            approx, coef, psi = chaospy.fit_regression(expansion, nodes, y, retall=2)
        coef = np.asarray(coef, dtype=float)
        diag["training"] = {"rule": "latin_hypercube", "points": n_train, "seed": seed,
                            "loo_nrmse": _loo_nrmse(np.asarray(psi, dtype=float), y, coef)}
        return approx, coef

    @staticmethod
    def _train_values(problem: ReliabilityProblem, nodes: np.ndarray) -> np.ndarray:
        y = np.asarray(problem.system_g_u(nodes.T), dtype=float)
        bad = int(np.count_nonzero(~np.isfinite(y)))
        if bad:
            res = ReliabilityResult(method=ChaospyPCE.method, backend=ChaospyPCE.name,
                                    status="failed", failure_probability=float("nan"),
                                    beta=float("nan"),
                                    messages=(f"{bad} training values are not finite",))
            raise AnalysisError(
                f"the limit state is not finite at {bad} of {len(y)} training points; a "
                "polynomial cannot fit it (check the physical domain of the parameters)",
                result=res)
        return y

    # ------------------------------------------------------------------ sampling
    def _sample(self, approx: Any, q: int, n_terms: int,
                rng: np.random.Generator) -> tuple[int, int, dict[str, np.ndarray]]:
        """Sample the surrogate; returns (n, failures, cdf on a grid of g)."""
        n = _count(self.n_surrogate_samples, "n_surrogate_samples", 1)
        chunk = max(1000, CHUNK_ENTRIES // n_terms)
        failures, done = 0, 0
        grid: np.ndarray | None = None
        counts = np.zeros(CDF_POINTS + 1, dtype=np.int64)
        while done < n:
            m = min(chunk, n - done)
            g = _evaluate(approx, rng.standard_normal((m, q)))
            if grid is None:
                lo, hi = float(g.min()), float(g.max())
                pad = 0.05 * (hi - lo) if hi > lo else max(abs(lo), 1.0) * 1e-3
                grid = np.linspace(lo - pad, hi + pad, CDF_POINTS)
            failures += int(np.count_nonzero(g <= 0))
            counts += np.bincount(np.searchsorted(grid, g, side="left"),
                                  minlength=CDF_POINTS + 1)
            done += m
        assert grid is not None
        cdf = {"g": grid, "probability": np.cumsum(counts[:CDF_POINTS]) / n}
        return n, failures, cdf

    # ------------------------------------------------------------------ analysis
    def _analyze(self, problem: ReliabilityProblem, rng: np.random.Generator) -> ReliabilityResult:
        self.validate_options()  # again: an option may have been changed since construction
        q = problem.n_random
        with _inside_chaospy(f"generate_expansion (the order-{int(self.order)} Hermite "
                             f"expansion in {q} dimension{'s' if q > 1 else ''})"):
            dist = chaospy.Iid(chaospy.Normal(0, 1), q)
            expansion = chaospy.generate_expansion(int(self.order), dist, normed=True)
        n_terms = len(expansion)
        messages: list[str] = []
        diag: dict[str, Any] = {"scheme": self.scheme, "order": int(self.order),
                                "n_terms": n_terms, "n_random": q}
        approx, coef = self._fit(problem, rng, dist, expansion, messages, diag)
        n_train = problem.n_evaluations

        # validation on an independent sample of the true limit state
        n_val = _count(self.n_validation, "n_validation", 1)
        u_val = rng.standard_normal((n_val, q))
        g_true = np.asarray(problem.system_g_u(u_val), dtype=float)
        g_hat = _evaluate(approx, u_val)
        val = _validation(g_true, g_hat)
        diag["validation"] = val

        n, failures, cdf = self._sample(approx, q, n_terms, rng)
        p = failures / n
        ci = clopper_pearson(failures, n)
        with _inside_chaospy("reading the expansion's exponents (first-order Sobol indices)"):
            sobol = _first_order_sobol(expansion, coef)
        diag.update({
            "n_training": n_train, "n_validation": n_val,
            "surrogate_samples": n, "surrogate_failures": failures,
            "pce_mean": float(coef[0]), "pce_std": float(np.sqrt(np.sum(coef[1:] ** 2))),
            "sobol_first_order": dict(zip(problem.space.random_names, sobol.tolist(),
                                          strict=True)),
        })
        diag["surrogate_sampling_ci"] = list(ci)
        trusted = _trust(p, val, n_val, failures, n, messages)
        if trusted:
            messages.append(
                f"ci is the 95 % Clopper-Pearson interval of the surrogate sampling error only "
                f"({n} surrogate samples); it leaves out the approximation error of the "
                "surrogate, which the validation diagnostics bound")
        else:
            messages.append(
                "no ci is reported: the interval of the surrogate sampling error "
                f"[{ci[0]:.3g}, {ci[1]:.3g}] (diagnostics['surrogate_sampling_ci']) would claim a "
                "precision the untrusted surrogate does not have")
        messages.append("the CDF is that of the surrogate; its tails carry the same caveats")
        return ReliabilityResult(
            method=self.method, backend=self.name,
            status="converged" if trusted else "not_converged",
            failure_probability=p, beta=beta_from_probability(p), ci=ci if trusted else None,
            messages=tuple(messages), diagnostics=diag, cdf=cdf)


def _evaluate(approx: Any, u: np.ndarray) -> np.ndarray:
    """The fitted polynomial at points u (N, q), as an (N,) array (also when it is constant)."""
    with _inside_chaospy(f"evaluation of the fitted polynomial at {len(u)} points"):
        return np.broadcast_to(np.asarray(approx(*u.T), dtype=float), (len(u),)).copy()


def _loo_nrmse(psi: np.ndarray, y: np.ndarray, coef: np.ndarray) -> float:
    """Leave-one-out RMSE of a least-squares fit relative to std(y), from the hat matrix."""
    Q, _ = np.linalg.qr(psi)
    h = np.sum(Q ** 2, axis=1)
    sd = float(np.std(y))
    if np.any(h >= 1 - 1e-10) or sd == 0:
        return float("inf") if sd > 0 else 0.0
    e = (y - psi @ coef) / (1 - h)
    return float(np.sqrt(np.mean(e ** 2)) / sd)


def _validation(g_true: np.ndarray, g_hat: np.ndarray) -> dict[str, Any]:
    """Errors of the surrogate at the validation points."""
    finite = np.isfinite(g_true)
    err = g_hat[finite] - g_true[finite]
    rmse = float(np.sqrt(np.mean(err ** 2))) if err.size else float("nan")
    sd = float(np.std(g_true[finite])) if err.size else float("nan")
    fails, fails_hat = g_true <= 0, g_hat <= 0
    false_fail = int(np.count_nonzero(fails_hat & ~fails))
    false_safe = int(np.count_nonzero(fails & ~fails_hat))
    n = len(g_true)
    return {"points": n, "rmse": rmse,
            "nrmse": rmse / sd if sd > 0 else (0.0 if rmse <= 1e-12 else float("inf")),
            "misclassified": false_fail + false_safe, "false_failures": false_fail,
            "false_safes": false_safe, "classification_error": (false_fail + false_safe) / n,
            "true_failures": int(np.count_nonzero(fails)),
            "p_monte_carlo": int(np.count_nonzero(fails)) / n,
            "p_surrogate": int(np.count_nonzero(fails_hat)) / n,
            # paired estimate of the surrogate's bias in p, with a two-sigma margin
            "bias_bound": (abs(false_fail - false_safe)
                           + 2 * math.sqrt(false_fail + false_safe)) / n}


def _trust(p: float, val: dict[str, Any], n_val: int, failures: int, n: int,
           messages: list[str]) -> bool:
    """Apply the honesty checks; append a message for every one that fails."""
    ok = True
    rare = min(p, 1.0 - p)
    events = min(val["true_failures"], n_val - val["true_failures"])
    resolution = MIN_VALIDATION_EVENTS / n_val
    if rare < resolution or events < MIN_VALIDATION_EVENTS:
        ok = False
        messages.append(
            f"probability {p:.3g} is below what the validation sample resolves "
            f"({resolution:.3g}: {val['true_failures']} true failures in {n_val} points, "
            f"{MIN_VALIDATION_EVENTS} needed); the surrogate tail cannot be trusted, use a "
            "rare-event method (FORM/SORM, importance sampling) or more validation points")
    if rare > 0:  # otherwise the resolution check has failed already
        ratio = val["classification_error"] / rare
        if ratio > MAX_MISCLASSIFICATION_RATIO:
            ok = False
            messages.append(
                f"the surrogate misclassifies {val['classification_error']:.3g} of the "
                f"validation points, {ratio:.3g} times the probability {p:.3g} (at most "
                f"{MAX_MISCLASSIFICATION_RATIO:g} accepted); the probability cannot be trusted")
        relative_bias = val["bias_bound"] / rare
        if relative_bias > MAX_RELATIVE_BIAS:
            ok = False
            messages.append(
                f"the validation sample bounds the surrogate's error in the probability only to "
                f"{relative_bias:.3g} of it ({val['false_failures']} false failures and "
                f"{val['false_safes']} false safes in {n_val} points; at most "
                f"{MAX_RELATIVE_BIAS:g} accepted); the probability cannot be trusted: raise the "
                "order, n_training or n_validation")
    if not val["nrmse"] < 1.0:
        ok = False
        messages.append(
            f"the surrogate fails validation: its RMSE is {val['nrmse']:.3g} standard "
            "deviations of g, no better than the mean; nothing it gives can be trusted")
    elif val["nrmse"] > MAX_NRMSE:
        messages.append(
            f"large validation error: RMSE is {val['nrmse']:.3g} standard deviations of g (at "
            f"most {MAX_NRMSE:g} expected of a good fit); the CDF, moments and Sobol indices "
            "are unreliable, and the probability rests on the classification check alone; "
            "raise the order or n_training")
    if min(failures, n - failures) < MIN_VALIDATION_EVENTS:
        ok = False
        messages.append(f"{failures} of {n} surrogate samples fail; the surrogate sampling "
                        "cannot resolve the probability")
    return ok


@hookimpl
def robustrel_register_backends(registry: Any) -> None:
    """Register the chaospy polynomial chaos back-end."""
    registry.add(ChaospyPCE)
