"""Conformance suite for back-ends: reference cases with exact answers and invariant checks.

Any back-end, built in or third party, can be checked with::

    from robustrel.testing import parametrize_with_checks

    @parametrize_with_checks([MyBackend(n_samples=10_000)])
    def test_conformance(backend, check):
        check(backend)

or outside pytest with :func:`check_backend`.  Checks use only robustrel's public API.  A
back-end opts out of a check with data, ``{check_name: reason}``, passed as ``opt_outs``; a check
that does not apply to a back-end's declared capabilities is skipped by the check itself.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import integrate, stats

from robustrel.errors import CapabilityError, RobustrelError
from robustrel.limit_states.limit_state import FunctionLimitState
from robustrel.reliability.backend import Backend
from robustrel.reliability.problem import ReliabilityProblem
from robustrel.reliability.registry import get_registry
from robustrel.reliability.results import ReliabilityResult
from robustrel.uncertainty.distributions import lognormal, normal
from robustrel.uncertainty.parameter_space import ParameterSpace

__all__ = [
    "CHECKS",
    "REFERENCE_CASES",
    "CheckSkipped",
    "ReferenceCase",
    "check_backend",
    "parametrize_with_checks",
]


class CheckSkipped(Exception):  # noqa: N818 - it is a signal, not an error
    """A check does not apply to this back-end (raised by the check, turned into a pytest skip)."""


@dataclass(frozen=True)
class ReferenceCase:
    """A reliability problem with an exact answer.

    Attributes
    ----------
    name : str
        Short name (the check is ``reference_<name>``).
    build : callable
        Makes the problem.
    probability : float
        Its exact failure probability.
    requires : tuple of str
        Capabilities a back-end needs for the case.
    form_exact : bool
        Whether FORM is exact there (a half-space in u-space).
    """

    name: str
    build: Callable[[], ReliabilityProblem]
    probability: float
    requires: tuple[str, ...] = ()
    #: FORM is exact only where the failure domain is a half-space in u-space.
    form_exact: bool = True

    @property
    def beta(self) -> float:
        """Exact reliability index."""
        return float(-stats.norm.ppf(self.probability))


def _linear() -> ReliabilityProblem:
    space = ParameterSpace({"r": normal(10.0, 1.5), "s": normal(6.4, 1.0)})
    return ReliabilityProblem(space, FunctionLimitState(lambda r, s: r - s, ["r", "s"]))


def _lognormal() -> ReliabilityProblem:
    # R <= S  <=>  ln R <= ln S: the failure set is a half-space in u although g is not linear
    space = ParameterSpace({"r": lognormal(10.0, 2.0), "s": lognormal(5.0, 1.0)})
    return ReliabilityProblem(space, FunctionLimitState(lambda r, s: r - s, ["r", "s"]))


def _lognormal_p() -> float:
    def moments(m: float, s: float) -> tuple[float, float]:
        v = math.log1p((s / m) ** 2)
        return math.log(m) - v / 2, v

    mr, vr = moments(10.0, 2.0)
    ms, vs = moments(5.0, 1.0)
    return float(stats.norm.sf((mr - ms) / math.sqrt(vr + vs)))


_KAPPA, _BETA0 = 0.15, 2.0


def _paraboloid() -> ReliabilityProblem:
    space = ParameterSpace({"u1": normal(0.0, 1.0), "u2": normal(0.0, 1.0)})
    return ReliabilityProblem(space, FunctionLimitState(
        lambda u1, u2: _BETA0 - u2 + 0.5 * _KAPPA * u1 ** 2, ["u1", "u2"], name="paraboloid"))


def _paraboloid_p() -> float:
    f = lambda t: stats.norm.pdf(t) * stats.norm.sf(_BETA0 + 0.5 * _KAPPA * t * t)  # noqa: E731
    return float(integrate.quad(f, -np.inf, np.inf, epsabs=0, epsrel=1e-12)[0])


def _series() -> ReliabilityProblem:
    space = ParameterSpace({"u1": normal(0.0, 1.0), "u2": normal(0.0, 1.0)})
    return ReliabilityProblem(space, FunctionLimitState(
        lambda u1, u2: np.column_stack([2.5 - u1, 2.7 - u2]), ["u1", "u2"],
        labels=("u1 > 2.5", "u2 > 2.7"), name="series"))


def _rare() -> ReliabilityProblem:
    space = ParameterSpace({"r": normal(20.0, 2.0), "s": normal(8.0, 1.0)})
    return ReliabilityProblem(space, FunctionLimitState(lambda r, s: r - s, ["r", "s"]))


_p1, _p2 = stats.norm.sf(2.5), stats.norm.sf(2.7)

#: The reference cases, each with its exact failure probability.
REFERENCE_CASES: tuple[ReferenceCase, ...] = (
    ReferenceCase("linear", _linear, float(stats.norm.sf(3.6 / math.sqrt(3.25)))),
    ReferenceCase("lognormal", _lognormal, _lognormal_p()),
    ReferenceCase("paraboloid", _paraboloid, _paraboloid_p(), form_exact=False),
    ReferenceCase("series", _series, float(1 - (1 - _p1) * (1 - _p2)),
                  requires=("series_systems",)),
    ReferenceCase("rare_event", _rare, float(stats.norm.sf(12.0 / math.sqrt(5.0))),
                  requires=("rare_events",)),
)


def _fresh(backend: Backend) -> Backend:
    """A new instance with the same options (constructors only store options)."""
    return type(backend)(**backend.get_options())


#: The seed of the reference checks, and of the second try a sampled answer outside its
#: interval gets: a 95 % interval misses the exact value of a right answer one time in twenty,
#: a second independent miss one time in four hundred, while a biased back-end misses both.
FIRST_SEED, SECOND_SEED = 12345, 54321


def _run(backend: Backend, problem: ReliabilityProblem, seed: int = FIRST_SEED
         ) -> ReliabilityResult:
    return _fresh(backend).analyze(problem, seed=seed)


def _accurate(backend: Backend, case: ReferenceCase, res: ReliabilityResult) -> str | None:
    """Why the result is not accurate enough for its kind of method, or None."""
    p, beta = case.probability, case.beta
    if res.ci is not None:
        lo, hi = res.ci
        if lo <= p <= hi or abs(res.failure_probability - p) <= 0.1 * p:
            return None
        return (f"exact p = {p:.4g} lies outside the interval [{lo:.4g}, {hi:.4g}] and is more "
                f"than 10 % from the estimate {res.failure_probability:.4g}")
    tol = 0.01 if (case.form_exact or res.method != "FORM") else 0.05
    if abs(res.beta - beta) <= tol * abs(beta):
        return None
    return f"beta = {res.beta:.5g} differs from the exact {beta:.5g} by more than {tol:.0%}"


def _reference_check(case: ReferenceCase) -> Callable[[Backend], None]:
    def check(backend: Backend) -> None:
        for need in case.requires:
            if not getattr(backend.capabilities, need):
                raise CheckSkipped(f"{backend.name} does not declare {need!r}")
        res = _run(backend, case.build())
        if res.status == "failed":
            raise AssertionError(f"reference_{case.name}: status failed: {res.messages}")
        if res.status != "converged" and res.ci is None and not backend.capabilities.rare_events:
            return  # an honest 'cannot be trusted' is acceptable for a non-rare-event method
        why = _accurate(backend, case, res)
        if why and res.ci is not None:  # a sampled answer: once more, with a second seed
            again = _run(backend, case.build(), seed=SECOND_SEED)
            if again.status != "failed" and _accurate(backend, case, again) is None:
                return
            why += f"; with a second seed as well ({again.failure_probability:.4g})"
        if why:
            raise AssertionError(f"reference_{case.name} ({backend.name}): {why}")

    check.__name__ = f"check_reference_{case.name}"
    return check


def check_result_is_frozen(backend: Backend) -> None:
    """The result is a frozen record with read-only arrays and a JSON round trip."""
    res = _run(backend, _linear())
    try:
        res.beta = 0.0  # type: ignore[misc]
    except dataclasses.FrozenInstanceError:
        pass
    else:
        raise AssertionError("check_result_is_frozen: a ReliabilityResult attribute was writable")
    for dp in res.design_points:
        if dp.u.flags.writeable:
            raise AssertionError("check_result_is_frozen: design-point arrays are writable")
    back = ReliabilityResult.from_json(res.to_json())
    if back.failure_probability != res.failure_probability or back.backend != res.backend:
        raise AssertionError("check_result_is_frozen: the JSON round trip changed the result")


def check_probability_matches_beta(backend: Backend) -> None:
    """``failure_probability == Phi(-beta)`` wherever both are finite."""
    res = _run(backend, _linear())
    if not (math.isfinite(res.beta) and 0 < res.failure_probability < 1):
        return
    if not math.isclose(stats.norm.sf(res.beta), res.failure_probability, rel_tol=1e-6):
        raise AssertionError(f"check_probability_matches_beta: Phi(-{res.beta}) = "
                             f"{stats.norm.sf(res.beta):.6g} != p = {res.failure_probability:.6g}")


def check_same_seed_same_answer(backend: Backend) -> None:
    """Two analyses with the same seed give the same probability."""
    a, b = _run(backend, _linear(), seed=7), _run(backend, _linear(), seed=7)
    if a.failure_probability != b.failure_probability:
        raise AssertionError(f"check_same_seed_same_answer: {a.failure_probability!r} vs "
                             f"{b.failure_probability!r} with seed 7")


def check_evaluations_counted(backend: Backend) -> None:
    """``n_evaluations`` equals the number of points at which the limit state was evaluated."""
    seen = [0]

    def g(r: np.ndarray, s: np.ndarray) -> np.ndarray:
        seen[0] += len(r)
        return r - s

    space = ParameterSpace({"r": normal(10.0, 1.5), "s": normal(6.4, 1.0)})
    res = _run(backend, ReliabilityProblem(space, FunctionLimitState(g, ["r", "s"])))
    if res.n_evaluations != seen[0] or seen[0] == 0:
        raise AssertionError(f"check_evaluations_counted: the result reports {res.n_evaluations} "
                             f"evaluations but the limit state was evaluated at {seen[0]} points")


def check_unknown_option_is_type_error(backend: Backend) -> None:
    """An unknown constructor option raises TypeError."""
    try:
        type(backend)(no_such_option=1)
    except TypeError:
        return
    raise AssertionError("check_unknown_option_is_type_error: no TypeError for no_such_option=1")


def check_bookkeeping(backend: Backend) -> None:
    """Method, back-end name, options, wall time and status are recorded."""
    res = _run(backend, _linear())
    if res.backend != backend.name or not res.method or res.elapsed_s <= 0:
        raise AssertionError(f"check_bookkeeping: backend={res.backend!r}, method={res.method!r}, "
                             f"elapsed_s={res.elapsed_s!r}")
    if dict(res.options) != {k: v for k, v in backend.get_options().items()}:
        raise AssertionError("check_bookkeeping: the recorded options differ from the back-end's")


def check_declared_capabilities(backend: Backend) -> None:
    """Design points and importance factors are present if and only if declared usable."""
    res = _run(backend, _linear())
    caps = backend.capabilities
    if caps.design_point and not res.design_points:
        raise AssertionError("check_declared_capabilities: declares design_point but returned none")
    if caps.importance_factors and not math.isclose(sum(res.importance.values()), 1.0,
                                                    rel_tol=1e-6):
        raise AssertionError("check_declared_capabilities: importance factors do not sum to 1")
    if caps.cdf and not len(res.cdf.get("g", ())):
        raise AssertionError("check_declared_capabilities: declares cdf but returned none")
    if not caps.correlated_inputs:
        space = ParameterSpace({"r": normal(10.0, 1.5), "s": normal(6.4, 1.0)},
                               correlation=[[1.0, 0.3], [0.3, 1.0]])
        problem = ReliabilityProblem(space, FunctionLimitState(lambda r, s: r - s, ["r", "s"]))
        try:
            _fresh(backend).analyze(problem)
        except CapabilityError:
            return
        raise AssertionError("check_declared_capabilities: correlated inputs were accepted by a "
                             "back-end that does not declare them")


#: Every check, by name.
CHECKS: dict[str, Callable[[Backend], None]] = {
    f.__name__.removeprefix("check_"): f for f in (
        check_result_is_frozen, check_probability_matches_beta, check_same_seed_same_answer,
        check_evaluations_counted, check_unknown_option_is_type_error, check_bookkeeping,
        check_declared_capabilities, *(_reference_check(c) for c in REFERENCE_CASES))
}


def _instances(backends: Iterable[Backend | type[Backend] | str]) -> list[Backend]:
    out = []
    for b in backends:
        if isinstance(b, str):
            b = get_registry().create(b)
        elif isinstance(b, type):
            b = b()
        if not isinstance(b, Backend):
            raise RobustrelError(f"{b!r} is not a robustrel Backend")
        out.append(b)
    return out


def check_backend(backend: Backend | type[Backend] | str,
                  opt_outs: Mapping[str, str] | None = None) -> dict[str, str]:
    """Run every check; returns ``{check: "passed" | "skipped: ..." | "failed: ..."}``.

    Parameters
    ----------
    backend : Backend, its class or a registered name
        The back-end checked.
    opt_outs : mapping check name -> reason, optional
        Checks it opts out of.
    """
    (b,) = _instances([backend])
    out = {}
    for name, check in CHECKS.items():
        if opt_outs and name in opt_outs:
            out[name] = f"skipped: {opt_outs[name]}"
            continue
        try:
            check(b)
        except CheckSkipped as exc:
            out[name] = f"skipped: {exc}"
        except AssertionError as exc:
            out[name] = f"failed: {exc}"
        else:
            out[name] = "passed"
    return out


def parametrize_with_checks(backends: Iterable[Backend | type[Backend] | str],
                            opt_outs: Mapping[str, Mapping[str, str]] | None = None) -> Any:
    """A ``pytest.mark.parametrize`` over (back-end, check), one test item per pair.

    Parameters
    ----------
    backends : back-end instances, classes or registered names
    opt_outs : mapping back-end name -> {check name: reason}
        Checks a back-end opts out of; they are reported as skipped with the reason.
    """
    import pytest

    items, ids = [], []
    for b in _instances(backends):
        skip = dict((opt_outs or {}).get(b.name, {}))
        for name, check in CHECKS.items():
            wrapped = _as_pytest(check, skip.get(name))
            items.append((b, wrapped))
            ids.append(f"{b.name}-{name}")
    return pytest.mark.parametrize(("backend", "check"), items, ids=ids)


def _as_pytest(check: Callable[[Backend], None], opt_out: str | None) -> Callable[[Backend], None]:
    def run(backend: Backend) -> None:
        import pytest

        if opt_out:
            pytest.skip(f"opted out: {opt_out}")
        try:
            check(backend)
        except CheckSkipped as exc:
            pytest.skip(str(exc))

    run.__name__ = check.__name__
    return run
