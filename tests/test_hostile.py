"""A catalogue of hostile inputs and faults: robustrel gives no quiet wrong answer.

robustrel is attacked here as a new user would attack it, through the public API only
(``import robustrel``, :mod:`robustrel.plugin`, :func:`robustrel.cli.commands.main`,
:mod:`robustrel.paper.spencer1994`, :func:`robustrel.compare.compare`).  Each case is one
parametrised test id: ``(what is hostile, run, check)``.  ``run()`` builds and analyses;
``check(outcome)`` receives what ``run`` returned or the exception it raised and asserts one of

- a right answer, to a stated tolerance, against an exact value computed here;
- a status other than ``converged`` with the reason in the messages;
- a named robustrel error whose one-line message contains the key words.

A case that shows a bug (a quiet wrong answer, a traceback instead of a named error, a hang, a
message that does not name the bad input) stays here as ``xfail(strict=True)`` with the bug in
its reason, so that fixing the bug turns it into an ordinary test.  The groups: (a) model
construction, (b) problems, (c) options and calls, (d) result records and back-end faults,
(e) answers on hostile problems, (f) plugins and the registry, (g) the command line.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import time
from collections.abc import Callable
from typing import Any

import control
import numpy as np
import pytest
from fake_clock import COST, fake_clock, priced_problem
from scipy import integrate, special, stats

import robustrel as rr
from robustrel import (
    AnalysisError,
    BackendNotFoundError,
    CapabilityError,
    ClosedLoop,
    Delay,
    Domain,
    FunctionLimitState,
    LTIController,
    ModelError,
    ParameterSpace,
    ReliabilityProblem,
    ReliabilityResult,
    ResultError,
    RMSControl,
    RMSResponse,
    RobustrelError,
    ShearBuilding,
    Stability,
    StaticGain,
    analyze,
    deterministic,
    lognormal,
    normal,
    positive,
    truncated_normal,
    uniform,
)
from robustrel.cli import main
from robustrel.compare import compare
from robustrel.paper import spencer1994 as sp
from robustrel.plugin import (
    Backend,
    Capabilities,
    DesignPoint,
    get_registry,
    hookimpl,
    register_plugin,
)

PHI3 = float(special.ndtr(-3.0))


def bug(reason: str) -> Any:
    """The mark of a case that shows a bug."""
    return pytest.mark.xfail(strict=True, reason=f"bug: {reason}")


def case(what: str, run: Callable[[], Any], check: Callable[[Any], None], id: str,
         marks: Any = ()) -> Any:
    """One catalogue entry."""
    return pytest.param(what, run, check, id=id, marks=marks)


def outcome(run: Callable[[], Any]) -> Any:
    """What ``run`` returns, or the exception it raises."""
    try:
        return run()
    except Exception as exc:
        return exc


# ------------------------------------------------------------------------------ checkers
def raises(cls: type, *fragments: str) -> Callable[[Any], None]:
    """The outcome is a ``cls`` with a one-line message containing every fragment."""
    def check(out: Any) -> None:
        assert isinstance(out, cls), f"expected {cls.__name__}, got {out!r}"
        msg = str(out)
        assert msg and "\n" not in msg, msg
        for f in fragments:
            assert f in msg, (f, msg)
    return check


def _text(r: ReliabilityResult) -> str:
    return " | ".join(r.messages)


def result(check: Callable[[ReliabilityResult], None]) -> Callable[[Any], None]:
    """The outcome is a ReliabilityResult that passes ``check``."""
    def run_check(out: Any) -> None:
        assert isinstance(out, ReliabilityResult), f"expected a result, got {out!r}"
        check(out)
    return run_check


def right(exact: float | Callable[[], float], rtol: float, *, status: str = "converged",
          log: bool = False) -> Callable[[Any], None]:
    """Converged (or ``status``) and within ``rtol`` of the exact value (of log p if ``log``)."""
    def check(r: ReliabilityResult) -> None:
        e = exact() if callable(exact) else exact
        assert r.status == status, (r.status, r.messages)
        got = r.log_probability if log else r.failure_probability
        assert abs(got - e) <= rtol * abs(e), (got, e)
    return result(check)


def flagged(*fragments: str, p: tuple[float, float] | None = None) -> Callable[[Any], None]:
    """Not converged, with every fragment in the messages (and p in ``p`` if given)."""
    def check(r: ReliabilityResult) -> None:
        assert r.status != "converged", (r.status, r.failure_probability)
        text = _text(r)
        for f in fragments:
            assert f in text, (f, text)
        if p is not None:
            assert p[0] <= r.failure_probability <= p[1], r.failure_probability
    return result(check)


def right_or_flagged(exact: float | Callable[[], float], rtol: float,
                     *fragments: str) -> Callable[[Any], None]:
    """Within ``rtol`` of the exact value if converged; otherwise flagged with the fragments."""
    def check(r: ReliabilityResult) -> None:
        e = exact() if callable(exact) else exact
        if r.status == "converged":
            assert abs(r.failure_probability - e) <= rtol * e, (r.failure_probability, e)
        else:
            text = _text(r)
            assert r.messages and all(f in text for f in fragments), text
    return result(check)


def within_interval(exact: float, sds: float = 4.0) -> Callable[[Any], None]:
    """A sampled answer whose interval, widened to ``sds`` standard errors, holds the truth."""
    def check(r: ReliabilityResult) -> None:
        assert r.status == "converged" and r.ci is not None, (r.status, r.messages)
        half = (r.ci[1] - r.ci[0]) / 2 / 1.96 * sds
        assert abs(r.failure_probability - exact) <= half, (r.failure_probability, exact, r.ci)
    return result(check)


def cli_error(*fragments: str) -> Callable[[Any], None]:
    """Exit status 2, one line on standard error with the fragments, nothing on standard out."""
    def check(out: Any) -> None:
        code, stdout, stderr = out
        assert code == 2, (code, stdout, stderr)
        lines = stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("robustrel: error: "), stderr
        for f in fragments:
            assert f in lines[0], (f, lines[0])
        assert "Traceback" not in stderr and "comparing" not in stderr
    return check


# ------------------------------------------------------------------------------ helpers
def N() -> Any:  # noqa: N802 - the standard normal, as in the literature
    return normal(0.0, 1.0)


def space(**dists: Any) -> ParameterSpace:
    return ParameterSpace(dists)


def problem(fn: Callable[..., Any], names: list[str], dists: list[Any] | None = None,
            **kw: Any) -> ReliabilityProblem:
    """A black-box function of named parameters (standard normals by default)."""
    dists = dists if dists is not None else [N() for _ in names]
    return ReliabilityProblem(ParameterSpace(dict(zip(names, dists, strict=True))),
                              FunctionLimitState(fn, names, **kw))


def run(prob: Callable[[], ReliabilityProblem], method: str, seed: int | None = 0,
        **options: Any) -> Callable[[], Any]:
    return lambda: analyze(prob(), method, seed=seed, **options)


def linear() -> ReliabilityProblem:
    """g = 3 - a with b unused by the failure (p = Phi(-3))."""
    return problem(lambda a, b: 3.0 - a + 0.0 * b, ["a", "b"])


def _lqr_gain() -> list[float]:
    g = sp.reference()["sdof"]["table2_controllers"]["lqr"]
    return [g["k_x"], g["k_v"]]


def unstable_at_mean() -> ReliabilityProblem:
    """The SDOF structure under the LQR gains with the sign flipped: unstable at the mean."""
    loop = ClosedLoop(ShearBuilding(1), StaticGain(_lqr_gain(), ("x", "v"), feedback="positive"),
                      Delay("tau"))
    return ReliabilityProblem(sp.sdof_space(), Stability(loop))


def nonphysical_tail() -> ReliabilityProblem:
    """The SDOF stability problem with a delay of c.o.v. 1: 16 % of the samples have tau <= 0."""
    return sp.sdof_problem("lqr", "stability", space=sp.sdof_space(tau=(0.02, 0.02)))


def scaled_sdof(limit_state: str, s: float) -> ReliabilityProblem:
    """The SDOF problem with masses, damping and stiffnesses in units ``s`` times smaller:
    mathematically the same problem (every eigenvalue and RMS is unchanged)."""
    table = sp.SDOF_TABLE1
    over = {k: (table[k][0] * s, table[k][1] * s) for k in ("m", "c", "k", "k_c")}
    return sp.sdof_problem("lqr", limit_state, space=sp.sdof_space(**over))


def mean_values(prob: ReliabilityProblem) -> dict[str, float]:
    return prob.nominal


def cli(*argv: str) -> Callable[[], tuple[int, str, str]]:
    def go() -> tuple[int, str, str]:
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(list(argv))
        return code, out.getvalue(), err.getvalue()
    return go


SDOF_STABILITY = ["compare", "spencer1994-sdof", "--controller", "lqr",
                  "--limit-state", "stability"]


# =========================================================================== (a) construction
LQR = sp.sdof_controller("lqr")
LOOP = sp.sdof_loop("lqr")
SISO = control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]])

MODEL = [
    case("correlation matrix with eigenvalue < 0",
         lambda: ParameterSpace({"a": N(), "b": N(), "c": N()},
                                [[1, .9, .9], [.9, 1, -.9], [.9, -.9, 1]]),
         raises(ModelError, "not positive definite"), "correlation-not-positive-definite"),
    case("correlation with r12 != r21",
         lambda: ParameterSpace({"a": N(), "b": N()}, [[1, .5], [.4, 1]]),
         raises(ModelError, "symmetric"), "correlation-not-symmetric"),
    case("correlation with NaN entries",
         lambda: ParameterSpace({"a": N(), "b": N()}, [[1, np.nan], [np.nan, 1]]),
         raises(ModelError, "symmetric with a unit diagonal"), "correlation-nan"),
    case("perfect correlation (singular matrix)",
         lambda: ParameterSpace({"a": N(), "b": N()}, [[1, 1], [1, 1]]),
         raises(ModelError, "not positive definite"), "correlation-singular"),
    case("correlation rows for a deterministic parameter",
         lambda: ParameterSpace({"a": N(), "b": deterministic(1.0)}, np.eye(2)),
         raises(ModelError, "(2, 2)", "(1, 1)", "('a',)"), "correlation-over-deterministic"),
    case("correlation given as a word",
         lambda: ParameterSpace({"a": N(), "b": N()}, "identity"),
         raises(ModelError, "correlation"), "correlation-as-text"),
    case("Pearson correlation -0.95 of two skewed lognormals (unreachable)",
         lambda: ParameterSpace.nataf({"a": lognormal(1, 2), "b": lognormal(1, 2)},
                                      [[1, -0.95], [-0.95, 1]]),
         raises(ModelError, "-0.95", "'a'", "'b'", "cannot be reached"),
         "nataf-unreachable-correlation"),
    case("parameter name with a space",
         lambda: rr.Parameter("my mass", normal(1, 0.1)),
         raises(ModelError, "'my mass'", "identifier"), "parameter-name-not-identifier"),
    case("a discrete distribution (Poisson)",
         lambda: rr.Parameter("n", stats.poisson(3)),
         raises(ModelError, "'n'", "continuous distribution"), "parameter-discrete"),
    case("an unfrozen scipy distribution (stats.norm)",
         lambda: rr.Parameter("a", stats.norm),
         raises(ModelError, "'a'", "frozen"), "parameter-unfrozen"),
    case("Cauchy marginal: no mean, no variance",
         lambda: rr.Parameter("a", stats.cauchy()),
         raises(ModelError, "'a'", "mean nan"), "parameter-cauchy"),
    case("Student t with 1.5 degrees of freedom: infinite variance",
         lambda: rr.Parameter("a", stats.t(1.5)),
         raises(ModelError, "'a'", "std inf"), "parameter-infinite-variance"),
    case("an empty ParameterSpace", lambda: ParameterSpace({}),
         raises(ModelError, "at least one parameter"), "space-empty"),
    case("every parameter deterministic", lambda: ParameterSpace({"a": deterministic(1.0)}),
         raises(ModelError, "nothing is random"), "space-all-deterministic"),
    case("normal with an infinite std", lambda: normal(0, np.inf, name="m"),
         raises(ModelError, "'m'", "inf"), "normal-infinite-std"),
    case("normal with its std as text", lambda: normal(0, "1", name="m"),
         raises(ModelError, "'m'"), "normal-std-as-text"),
    case("normal with a NaN mean", lambda: rr.Parameter("a", normal(np.nan, 1)),
         raises(ModelError, "'a'", "mean nan"), "normal-nan-mean"),
    case("lognormal with mean 0", lambda: lognormal(0, 1, name="k"),
         raises(ModelError, "'k'", "> 0"), "lognormal-zero-mean"),
    case("uniform with low > high", lambda: uniform(1, 0, name="u"),
         raises(ModelError, "'u'", "[1, 0]"), "uniform-reversed"),
    case("uniform on [0, inf]", lambda: uniform(0, np.inf, name="u"),
         raises(ModelError, "'u'", "finite"), "uniform-unbounded"),
    case("truncated normal on an empty interval", lambda: truncated_normal(0, 1, 2, 1, name="t"),
         raises(ModelError, "'t'", "[2, 1]"), "truncated-normal-empty"),
    case("truncated normal 1000 std out (moments underflow)",
         lambda: rr.Parameter("t", truncated_normal(0, 1, 1e3, 1e3 + 1, name="t")),
         raises(ModelError, "'t'", "std nan"), "truncated-normal-beyond-float-range"),
    case("deterministic(NaN)", lambda: deterministic(np.nan),
         raises(ModelError, "finite", "nan"), "deterministic-nan"),
    case("ShearBuilding(0)", lambda: ShearBuilding(0),
         raises(ModelError, "n_stories", "0"), "building-zero-stories"),
    case("ShearBuilding(2.5)", lambda: ShearBuilding(2.5),
         raises(ModelError, "n_stories", "2.5"), "building-fractional-stories"),
    case("actuator on floor 4 of a 3-story building",
         lambda: ShearBuilding(3, actuator_floor=4),
         raises(ModelError, "actuator_floor", "1..3", "4"), "building-actuator-above-roof"),
    case("n_stories as a word", lambda: ShearBuilding("three"),
         raises(ModelError, "n_stories", "'three'"), "building-stories-as-text"),
    case("actuator_floor=1.5 (between floors)", lambda: ShearBuilding(3, actuator_floor=1.5),
         raises(ModelError, "actuator_floor", "1.5"), "building-fractional-actuator-floor"),
    case("StaticGain with a NaN gain", lambda: StaticGain([np.nan, 1.0], ("x", "v")),
         raises(ModelError, "non-finite"), "gain-nan"),
    case("StaticGain with no sensors", lambda: StaticGain([], ()),
         raises(ModelError, "sensors", "non-empty"), "gain-no-sensors"),
    case("StaticGain with a gain that is a word", lambda: StaticGain("big", ("x",)),
         raises(ModelError, "gain"), "gain-as-text"),
    case("discrete-time controller",
         lambda: LTIController(control.ss([[0.5]], [[1]], [[1]], [[0]], 0.1), ("x",)),
         raises(ModelError, "continuous-time"), "controller-discrete-time"),
    case("controller with 2 inputs for 1 sensor",
         lambda: LTIController(control.ss([[-1]], [[1, 1]], [[1]], [[0, 0]]), ("x",)),
         raises(ModelError, "2 inputs", "1 sensors"), "controller-inputs-mismatch"),
    case("controller with 2 outputs on a 1-actuator building",
         lambda: ClosedLoop(ShearBuilding(1),
                            LTIController(control.ss([[-1]], [[1]], [[1], [1]], [[0], [0]]),
                                          ("x",)), Delay()),
         raises(ModelError, "2 outputs", "1 actuator"), "controller-outputs-mismatch"),
    case("controller given as a list", lambda: LTIController([[1.0]], ("x",)),
         raises(ModelError, "control.StateSpace", "list"), "controller-not-a-system"),
    case("controller whose matrix holds NaN",
         lambda: ReliabilityProblem(sp.sdof_space(), Stability(ClosedLoop(
             ShearBuilding(1), LTIController(control.ss([[np.nan]], [[1]], [[1]], [[0]]),
                                             ("x",)), Delay()))),
         raises(ModelError, "non-finite entries at the mean"), "controller-nan-matrix"),
    case("feedback='neg'", lambda: LTIController(SISO, ("x",), feedback="neg"),
         raises(ModelError, "'neg'"), "controller-feedback-misspelt"),
    case("a sensor the building does not have",
         lambda: ClosedLoop(ShearBuilding(1), StaticGain([1.0], ("x9",)), Delay()),
         raises(ModelError, "'x9'", "x1"), "unknown-sensor"),
    case("the top-floor sensor of a 3-story building on the SDOF structure",
         lambda: ClosedLoop(ShearBuilding(1), StaticGain([1.0], ("x3",)), Delay()),
         raises(ModelError, "'x3'"), "sensor-of-another-building"),
    case("ClosedLoop given the name of a structure",
         lambda: ClosedLoop("building", LQR, Delay()),
         raises(ModelError, "structure"), "loop-structure-as-text"),
    case("ClosedLoop given the delay as a number of seconds",
         lambda: ClosedLoop(ShearBuilding(1), LQR, 0.02),
         raises(ModelError, "delay"), "loop-delay-as-number"),
    case("Stability of a string", lambda: Stability("loop"),
         raises(ModelError, "ClosedLoop", "str"), "stability-not-a-loop"),
    case("cluster_tolerance 1.5", lambda: Stability(LOOP, cluster_tolerance=1.5),
         raises(ModelError, "cluster_tolerance", "1.5"), "stability-cluster-tolerance"),
    case("warm_starts 0", lambda: Stability(LOOP, warm_starts=0),
         raises(ModelError, "warm_starts", "0"), "stability-warm-starts"),
    case("RMS target NaN", lambda: RMSResponse(LOOP, "x", np.nan),
         raises(ModelError, "threshold", "nan"), "rms-threshold-nan"),
    case("RMS control target 0", lambda: RMSControl(LOOP, 0.0),
         raises(ModelError, "threshold", "0"), "rms-threshold-zero"),
    case("RMS target as text", lambda: RMSResponse(LOOP, "x", "0.018"),
         raises(ModelError, "threshold"), "rms-threshold-as-text"),
    case("RMS of a response that does not exist", lambda: RMSResponse(LOOP, "displacement", 1),
         raises(ModelError, "'displacement'", "'x'"), "rms-unknown-response"),
    case("negative spectral density",
         lambda: ReliabilityProblem(sp.sdof_space(),
                                    RMSResponse(LOOP, "x", 0.018, spectral_density=-1.0)),
         raises(ModelError, "spectral_density", "positive semi-definite"),
         "spectral-density-negative"),
    case("NaN spectral density",
         lambda: ReliabilityProblem(sp.sdof_space(),
                                    RMSResponse(LOOP, "x", 0.018, spectral_density=np.nan)),
         raises(ModelError, "spectral_density", "finite"), "spectral-density-nan"),
    case("2 x 2 spectral density for one ground acceleration",
         lambda: ReliabilityProblem(sp.sdof_space(),
                                    RMSResponse(LOOP, "x", 0.018, spectral_density=np.eye(2))),
         raises(ModelError, "(2, 2)", "(1, 1)"), "spectral-density-shape"),
    case("complex spectral density",
         lambda: ReliabilityProblem(sp.sdof_space(),
                                    RMSResponse(LOOP, "x", 0.018, spectral_density=1j)),
         raises(ModelError, "spectral_density"), "spectral-density-complex"),
    case("rms() of an unknown output",
         lambda: rr.rms(LOOP, mean_values(sp.sdof_problem("lqr", "stability")), ["q"]),
         raises(ModelError, "'q'"), "rms-function-unknown-output"),
    case("Domain with lower > upper",
         lambda: Domain(lower=1.0, upper=0.0, what="gap"),
         raises(ModelError, "lower bound", "1.0"), "domain-reversed"),
    case("a domain for a parameter the function does not take",
         lambda: FunctionLimitState(lambda a: a, ["a"], domains={"z": positive("mass")}),
         raises(ModelError, "domains['z']"), "domain-unknown-parameter"),
]


@pytest.mark.parametrize("what, run, check", MODEL)
def test_model_construction(what, run, check):
    check(outcome(run))


# =========================================================================== (b) problems
def _scalar_only(a: float, b: float) -> float:
    if a > 3.0:  # an `if` on a whole array fails: this function takes one sample at a time
        return 3.0 - a
    return 3.0 - a + 0.0 * b


def _boom_in_tail(a: Any, b: Any) -> Any:
    if np.any(a > 2.5):
        raise RuntimeError("boom")
    return 3.0 - a


PROBLEMS = [
    case("ClosedLoop(delay=None) while tau is random",
         lambda: ReliabilityProblem(sp.sdof_space(), Stability(ClosedLoop(ShearBuilding(1), LQR,
                                                                           None))),
         raises(ModelError, "['tau']", "read by nothing", "Delay"), "unread-delay-parameter"),
    case("a random parameter the function does not take",
         lambda: ReliabilityProblem(space(a=N(), b=N()), FunctionLimitState(lambda a: a, ["a"])),
         raises(ModelError, "['b']", "read by nothing"), "unread-random-parameter"),
    case("a building problem without c, k, k_c, alpha, tau",
         lambda: ReliabilityProblem(ParameterSpace({"m": normal(16.69, 1.669)}), Stability(LOOP)),
         raises(ModelError, "['c', 'k', 'k_c', 'alpha', 'tau']", "lacks"),
         "missing-building-parameters"),
    case("space given as a dict", lambda: ReliabilityProblem({"a": N()}, linear().limit_state),
         raises(ModelError, "ParameterSpace", "dict"), "space-is-a-dict"),
    case("limit state given as a plain function",
         lambda: ReliabilityProblem(space(a=N()), lambda a: a),
         raises(ModelError, "LimitState", "function"), "limit-state-is-a-function"),
    case("limit-state fn is a number", lambda: FunctionLimitState(3, ["a"]),
         raises(ModelError, "callable", "int"), "fn-not-callable"),
    case("parameters given as one string", lambda: FunctionLimitState(lambda a: a, "a"),
         raises(ModelError, "non-empty sequence"), "parameters-as-string"),
    case("g returns complex values", run(lambda: problem(lambda a: a + 1j, ["a"]), "form"),
         raises(ModelError, "'g'", "complex"), "g-complex"),
    case("g returns complex values with zero imaginary part",
         run(lambda: problem(lambda a: (3 - a).astype(complex), ["a"]), "mcs", max_samples=2000),
         raises(ModelError, "'g'", "complex"), "g-complex-real-valued"),
    case("g returns NaN everywhere", run(lambda: problem(lambda a: a * np.nan, ["a"]), "form"),
         raises(ModelError, "'g'", "NaN"), "g-nan"),
    case("g returns NaN only in the tail (a > 1)",
         run(lambda: problem(lambda a: np.where(a > 1, np.nan, 3 - a), ["a"]), "mcs",
             max_samples=2000),
         raises(ModelError, "'g'", "NaN"), "g-nan-in-tail"),
    case("g = a * inf: 0 * inf = NaN at the mean",
         run(lambda: problem(lambda a: a * np.inf, ["a"]), "form"),
         raises(ModelError, "NaN"), "g-inf-times-zero"),
    case("g = +inf everywhere (never fails)",
         run(lambda: problem(lambda a: np.full_like(a, np.inf), ["a"]), "form"),
         raises(AnalysisError, "no design point was found"), "g-plus-inf"),
    case("g = -inf in the failure region, FORM",
         run(lambda: problem(lambda a: np.where(a > 2, -np.inf, 3 - a), ["a"]), "form"),
         raises(AnalysisError, "no converged design point", "non-finite gradient"),
         "g-minus-inf-form"),
    case("g = -inf in the failure region, crude MC (p = Phi(-2))",
         run(lambda: problem(lambda a: np.where(a > 2, -np.inf, 3 - a), ["a"]), "mcs",
             max_samples=20_000, batch_size=20_000, target_cov=0.2),
         within_interval(float(special.ndtr(-2.0))), "g-minus-inf-mcs"),
    case("g returns 3 values whatever the batch size",
         run(lambda: problem(lambda a: np.ones(3), ["a"]), "mcs", max_samples=2000),
         raises(ModelError, "shape (3, 1)", "2000 samples"), "g-wrong-length"),
    case("g returns its values as one row (1, N)",
         run(lambda: problem(lambda a: np.ones((1, len(a))), ["a"]), "form"),
         raises(ModelError, "shape (1,"), "g-transposed"),
    case("g returns more columns than labels",
         run(lambda: problem(lambda a: np.c_[a, a, a], ["a"], labels=["x", "y"]), "form"),
         raises(ModelError, "expected", ", 2)"), "g-more-columns-than-labels"),
    case("g returns a string", run(lambda: problem(lambda a: "x", ["a"]), "form"),
         raises(ModelError, "'g'", "real numbers"), "g-string"),
    case("g returns None", run(lambda: problem(lambda a: None, ["a"]), "form"),
         raises(ModelError, "'g'", "object"), "g-none"),
    case("g divides by zero", run(lambda: problem(lambda a: 1 / 0, ["a"]), "form"),
         raises(ModelError, "ZeroDivisionError", "the first {'a': 0.0}"), "g-raises"),
    case("g raises only in the tail (crude MC)",
         run(lambda: problem(_boom_in_tail, ["a", "b"]), "mcs", max_samples=2000),
         raises(ModelError, "RuntimeError: boom", "2000 point(s)"), "g-raises-in-tail"),
    case("a scalar-only function run vectorised",
         run(lambda: problem(_scalar_only, ["a", "b"]), "form"),
         raises(ModelError, "vectorized=False"), "g-scalar-only-vectorised"),
    case("the same function with vectorized=False (p = Phi(-3))",
         run(lambda: problem(_scalar_only, ["a", "b"], vectorized=False), "form",
             sample_check=100),
         right(PHI3, 1e-6), "g-scalar-only-unvectorised"),
    case("fn whose argument names differ from the parameters",
         run(lambda: problem(lambda b: b, ["a"]), "form"),
         raises(ModelError, "unexpected keyword argument 'a'"), "g-wrong-argument-names"),
    case("g returns a bool (a < 2): FORM sees a flat function",
         run(lambda: problem(lambda a: a < 2, ["a"]), "form"),
         raises(AnalysisError, "zero gradient"), "g-bool-form"),
    case("g returns a bool (a < 2): crude MC counts False as failure (p = Phi(-2))",
         run(lambda: problem(lambda a: a < 2, ["a"]), "mcs", max_samples=20_000,
             batch_size=20_000, target_cov=0.2),
         within_interval(float(special.ndtr(-2.0))), "g-bool-mcs"),
    case("analyze() of a string", lambda: analyze("problem", "form"),
         raises(ModelError, "ReliabilityProblem", "str"), "analyze-not-a-problem"),
]


@pytest.mark.parametrize("what, run, check", PROBLEMS)
def test_problem_definition(what, run, check):
    check(outcome(run))


# =========================================================================== (c) options
def _slow_scalar(a: float, b: float) -> float:
    time.sleep(0.001)
    return 3.0 - a + 0.0 * b


def on_the_fake_clock(method: str, budget: float) -> Callable[[], Any]:
    """``method`` with a time budget on g = 3 - x, one point a call, each point costing
    ``COST`` seconds of the fake clock the sampling back-ends then read (fake_clock.py)."""
    def go() -> Any:
        with fake_clock() as clock:
            return outcome(run(lambda: priced_problem(clock, 3.0), method, max_time_s=budget))
    return go


def stopped_at(budget: float, *fragments: str) -> Callable[[Any], None]:
    """Flagged with the fragments, and stopped by the clock within one point of its budget
    (the design-point search of importance sampling included)."""
    def check(r: ReliabilityResult) -> None:
        flagged(*fragments)(r)
        search = r.diagnostics["design_point_evaluations"] if r.method == "IS" else 0
        spent = COST * search + r.diagnostics["sampling_s"]
        assert budget <= spent < budget + COST, (spent, budget)
    return result(check)


def blocks_fit(budget: float, *fragments: str) -> Callable[[Any], None]:
    """Flagged with the fragments, the blocks sized to the clock: at 1 ms a point or more, a
    quarter of the budget (OpenTURNS looks at its own clock between blocks only)."""
    def check(r: ReliabilityResult) -> None:
        flagged(*fragments)(r)
        assert r.diagnostics["block_size"] <= 0.25 * budget / 1e-3, r.diagnostics
    return result(check)


def _no_correlation_backend() -> Backend:
    class Uncorrelated(Backend):
        name = "uncorrelated_test"
        method = "T"
        capabilities = Capabilities(correlated_inputs=False)

        def __init__(self) -> None:
            pass

        def _analyze(self, problem: Any, rng: Any) -> Any:
            raise AssertionError("never reached")

    return Uncorrelated()


def _correlated() -> ReliabilityProblem:
    return ReliabilityProblem(ParameterSpace({"a": N(), "b": N()}, [[1, .5], [.5, 1]]),
                              FunctionLimitState(lambda a, b: 5 - a - b, ["a", "b"]))


def create(name: str, **options: Any) -> Callable[[], Any]:
    return lambda: get_registry().create(name, **options)


OPTIONS = [
    case("form max_iterations='many'", create("form", max_iterations="many"),
         raises(ModelError, "'form'", "max_iterations='many'", "int"), "form-iterations-text"),
    case("form window=-1", create("form", window=-1),
         raises(ModelError, "window=-1", "[0, inf]"), "form-window-negative"),
    case("form sample_check=-1", create("form", sample_check=-1),
         raises(ModelError, "sample_check=-1"), "form-sample-check-negative"),
    case("form max_iterations=True", create("form", max_iterations=True),
         raises(ModelError, "max_iterations=True"), "form-iterations-bool"),
    case("form tol_residual=NaN", create("form", tol_residual=np.nan),
         raises(ModelError, "tol_residual=nan"), "form-tolerance-nan"),
    case("form multiple_points='some'", create("form", multiple_points="some"),
         raises(ModelError, "multiple_points", "'some'"), "form-multiple-points-unknown"),
    case("form pilot='yes'", create("form", pilot="yes"),
         raises(ModelError, "pilot='yes'", "bool"), "form-pilot-text"),
    case("form with an option it does not have", create("form", bogus=1),
         raises(TypeError, "bogus"), "form-unknown-option"),
    case("sorm window='wide'", create("sorm", window="wide"),
         raises(ModelError, "'sorm'", "window='wide'"), "sorm-window-text"),
    case("sorm formula='magic' (checked when analysing)", run(linear, "sorm", formula="magic"),
         raises(ModelError, "'magic'", "paraboloid"), "sorm-formula-unknown"),
    case("mcs max_samples=1e6 (a float)", create("mcs", max_samples=1e6),
         raises(ModelError, "max_samples=1000000.0", "int"), "mcs-samples-float"),
    case("mcs max_time_s='10'", create("mcs", max_time_s="10"),
         raises(ModelError, "max_time_s='10'"), "mcs-time-text"),
    case("mcs max_time_s=0 (checked when analysing)", run(linear, "mcs", max_time_s=0),
         raises(ModelError, "max_time_s", "0"), "mcs-time-zero"),
    case("mcs max_samples=-5 at construction", create("mcs", max_samples=-5),
         raises(ModelError, "max_samples", "-5"), "mcs-samples-negative-at-construction"),
    case("mcs confidence=1.5", run(linear, "mcs", confidence=1.5, max_samples=20_000),
         raises(ModelError, "confidence=1.5", "'mcs'"), "mcs-confidence-out-of-range"),
    case("is window=-1", run(linear, "is", window=-1),
         raises(ModelError, "window"), "is-window-negative"),
    case("is defensive=1.5 (checked when analysing)", run(linear, "is", defensive=1.5),
         raises(ModelError, "defensive", "1.5"), "is-defensive-out-of-range"),
    case("is with a design-point method that has no design points",
         run(linear, "is", design_point_method="mcs"),
         raises(CapabilityError, "'mcs'", "design_point"), "is-design-points-from-mcs"),
    case("chaospy-pce order=-1 at construction", create("chaospy-pce", order=-1),
         raises(ModelError, "order", "-1"), "pce-order-negative-at-construction"),
    case("chaospy-pce order='three'", create("chaospy-pce", order="three"),
         raises(ModelError, "order='three'"), "pce-order-text"),
    case("openturns-form max_iterations=-1", run(linear, "openturns-form", max_iterations=-1),
         raises(ModelError, "max_iterations"), "openturns-form-iterations-negative"),
    case("openturns-form solver='Magic'", run(linear, "openturns-form", solver="Magic"),
         raises(ModelError, "'Magic'", "AbdoRackwitz"), "openturns-form-solver-unknown"),
    case("seed='abc'", run(linear, "mcs", seed="abc", max_samples=1000),
         raises(ModelError, "seed", "'abc'"), "seed-text"),
    case("seed=-1", run(linear, "mcs", seed=-1, max_samples=1000),
         raises(ModelError, "seed", "-1"), "seed-negative"),
    case("seed=True", run(linear, "mcs", seed=True, max_samples=1000),
         raises(ModelError, "seed", "True"), "seed-bool"),
    case("seed=1.5", run(linear, "mcs", seed=1.5, max_samples=1000),
         raises(ModelError, "seed", "1.5"), "seed-float"),
    case("seed as numpy.int64 (accepted, p = Phi(-3))",
         run(linear, "mcs", seed=np.int64(7), max_samples=200_000, batch_size=200_000,
             target_cov=0.1),
         lambda r: (within_interval(PHI3)(r), r.seed == 7 or pytest.fail(repr(r.seed))),
         "seed-numpy-integer"),
    case("method 'FORM' in capitals", run(linear, "FORM"),
         raises(BackendNotFoundError, "'FORM'", "form"), "method-capitals"),
    case("method None", run(linear, None),
         raises(BackendNotFoundError, "None", "sorm"), "method-none"),
    case("require a design point of crude MC", lambda: analyze(linear(), "mcs",
                                                              require=["design_point"]),
         raises(CapabilityError, "'mcs'", "'design_point'"), "require-missing-capability"),
    case("require an unknown capability", lambda: analyze(linear(), "mcs", require=["magic"]),
         raises(CapabilityError, "'magic'", "design_point"), "require-unknown-capability"),
    case("require given as one string", lambda: analyze(linear(), "mcs",
                                                       require="design_point"),
         raises(CapabilityError, "cannot provide 'design_point'"), "require-as-string"),
    case("correlated inputs to a back-end without correlated_inputs",
         lambda: _no_correlation_backend().analyze(_correlated()),
         raises(CapabilityError, "'uncorrelated_test'", "correlated inputs"),
         "correlated-inputs-unsupported"),
    case("mcs max_time_s=0.25 on a slow unvectorised function",
         on_the_fake_clock("mcs", 0.25),
         stopped_at(0.25, "time budget of 0.25 s ran out"), "mcs-time-budget"),
    case("openturns-mcs max_time_s=0.3 on a slow unvectorised function",
         run(lambda: problem(_slow_scalar, ["a", "b"], vectorized=False), "openturns-mcs",
             max_time_s=0.3),
         blocks_fit(0.3, "time budget of 0.3 s ran out"), "openturns-mcs-time-budget"),
    case("is max_time_s=0.5 on a slow unvectorised function (design-point search included)",
         on_the_fake_clock("is", 0.5),
         stopped_at(0.5, "time budget of 0.5 s ran out", "the design-point search took"),
         "is-time-budget"),
]


@pytest.mark.parametrize("what, run, check", OPTIONS)
def test_options_and_calls(what, run, check):
    check(outcome(run))


# =========================================================================== (d) results
def record(**kw: Any) -> ReliabilityResult:
    d = {"method": "T", "backend": "", "status": "converged", "failure_probability": 0.1,
         "beta": float(-special.ndtri(0.1))}
    d.update(kw)
    return ReliabilityResult(**d)


def from_json(**changes: Any) -> Callable[[], Any]:
    def go() -> Any:
        d = json.loads(record().to_json())
        d.update(changes)
        return ReliabilityResult.from_json(json.dumps(d))
    return go


def fake(answer: Callable[[ReliabilityProblem], Any], *, caps: Capabilities | None = None,
         sample_check: int = 1000, init: bool = True,
         prob: Callable[[], ReliabilityProblem] = linear) -> Callable[[], Any]:
    """A third-party back-end answering ``answer(problem)``, analysed on ``prob()``."""
    def go() -> Any:
        body: dict[str, Any] = {
            "name": "fake_test", "method": "T", "capabilities": caps or Capabilities(),
            "sample_check": sample_check, "_analyze": lambda self, p, rng: answer(p)}
        if init:
            body["__init__"] = lambda self: None
        return type("Fake", (Backend,), body)().analyze(prob(), seed=0)
    return go


def point(u: list[float]) -> DesignPoint:
    v = np.array(u, dtype=float)
    b = float(np.linalg.norm(v))
    return DesignPoint(u=v, x=v, alpha=v / b, beta=b, importance={"a": 1.0, "b": 0.0})


def answer(p: float, **kw: Any) -> Callable[[ReliabilityProblem], ReliabilityResult]:
    beta = float(-special.ndtri(p))
    return lambda prob: record(failure_probability=p, beta=beta, **kw)


def _raise(exc: Exception) -> Callable[[Any], Any]:
    def go(_: Any) -> Any:
        raise exc
    return go


def two_components() -> ReliabilityProblem:
    return problem(lambda a, b: np.c_[3 - a, 3 - b], ["a", "b"], labels=["A", "B"])


RESULTS = [
    case("a record with p = 1.5", lambda: record(failure_probability=1.5, beta=-1.0),
         raises(ResultError, "1.5", "[0, 1]"), "record-p-above-one"),
    case("a record with p = -0.1", lambda: record(failure_probability=-0.1, beta=1.28),
         raises(ResultError, "-0.1"), "record-p-negative"),
    case("a converged record with NaN", lambda: record(failure_probability=np.nan, beta=np.nan),
         raises(ResultError, "NaN", "'failed'"), "record-nan-converged"),
    case("a failed record with NaN (allowed)",
         lambda: record(failure_probability=np.nan, beta=np.nan, status="failed"),
         lambda r: (isinstance(r, ReliabilityResult) and math.isnan(r.log_probability))
         or pytest.fail(repr(r)), "record-nan-failed"),
    case("a record with p = 0.3 and beta = 5", lambda: record(failure_probability=0.3, beta=5.0),
         raises(ResultError, "beta = 5.0", "p = 0.3", "-Phi^-1(p)"), "record-beta-inconsistent"),
    case("a record with -3 evaluations", lambda: record(n_evaluations=-3),
         raises(ResultError, "-3"), "record-negative-evaluations"),
    case("an interval that misses p", lambda: record(ci=(0.2, 0.3)),
         raises(ResultError, "(0.2, 0.3)", "p = 0.1"), "record-interval-misses-p"),
    case("an interval reaching above 1", lambda: record(ci=(0.05, 1.2)),
         raises(ResultError, "1.2"), "record-interval-above-one"),
    case("a log probability above 0", lambda: record(failure_probability=0.0, beta=40,
                                                     log_probability=5.0),
         raises(ResultError, "log probability 5.0"), "record-log-p-positive"),
    case("beta 40 with p = 0: log p from beta",
         lambda: record(failure_probability=0.0, beta=40.0),
         result(lambda r: np.testing.assert_allclose(r.log_probability,
                                                     special.log_ndtr(-40.0), rtol=1e-12)),
         "record-log-p-from-beta"),
    case("from_json of p = 2.0", from_json(failure_probability=2.0),
         raises(ResultError, "2.0"), "from-json-p-2"),
    case("from_json of 'nan' with status converged", from_json(failure_probability="nan"),
         raises(ResultError, "NaN"), "from-json-nan"),
    case("from_json of beta = 5 for p = 0.1", from_json(beta=5.0),
         raises(ResultError, "inconsistent"), "from-json-beta-mismatch"),
    case("from_json of an interval missing p", from_json(ci=[0.5, 0.6]),
         raises(ResultError, "(0.5, 0.6)"), "from-json-interval"),
    case("from_json of status 'weird'", from_json(status="weird"),
         raises(ResultError, "'weird'"), "from-json-unknown-status"),
    case("from_json of a JSON list", lambda: ReliabilityResult.from_json("[1, 2]"),
         raises(ResultError, "list"), "from-json-list"),
    case("from_json without the answer's fields",
         lambda: ReliabilityResult.from_json('{"method": "x"}'),
         raises(TypeError, "failure_probability", "beta"), "from-json-missing-fields"),
    case("a back-end returning None", fake(lambda p: None),
         raises(AnalysisError, "'fake_test'", "NoneType"), "backend-returns-none"),
    case("a back-end returning a float", fake(lambda p: 0.1),
         raises(AnalysisError, "'fake_test'", "float"), "backend-returns-float"),
    case("a back-end returning p = 1.5", fake(lambda p: record(failure_probability=1.5,
                                                                 beta=-1.0)),
         raises(AnalysisError, "'fake_test'", "invalid result", "1.5"), "backend-p-1.5"),
    case("a back-end returning NaN as converged",
         fake(lambda p: record(failure_probability=np.nan, beta=np.nan)),
         raises(AnalysisError, "'fake_test'", "NaN"), "backend-nan-converged"),
    case("a back-end returning p = 0.3 with beta = 5",
         fake(lambda p: record(failure_probability=0.3, beta=5.0)),
         raises(AnalysisError, "'fake_test'", "inconsistent"), "backend-beta-inconsistent"),
    case("a back-end returning status 'done'", fake(lambda p: record(status="done")),
         raises(AnalysisError, "'fake_test'", "status 'done'"), "backend-unknown-status"),
    case("a back-end raising RuntimeError", fake(_raise(RuntimeError("boom"))),
         raises(AnalysisError, "'fake_test'", "RuntimeError: boom", "fault of the back-end"),
         "backend-raises"),
    case("a back-end answering 0.3 where p = Phi(-3)", fake(answer(0.3)),
         flagged("check sample", "overstates the failure domain"), "backend-p-far-too-high"),
    case("a back-end answering 1e-9 where p = Phi(-3)", fake(answer(1e-9)),
         flagged("check sample", "misses part of the failure domain"), "backend-p-far-too-low"),
    case("a design point off the surface (u = (1, 0) for g = 3 - a)",
         fake(lambda p: record(failure_probability=float(special.ndtr(-1.0)), beta=1.0,
                               design_points=(point([1.0, 0.0]),))),
         flagged("not on the limit-state surface"), "backend-point-off-surface"),
    case("a design point not aligned with the gradient (u = (3, 2))",
         fake(lambda p: record(failure_probability=float(special.ndtr(-np.hypot(3, 2))),
                               beta=float(np.hypot(3, 2)), design_points=(point([3.0, 2.0]),))),
         flagged("differ by 33.7 degrees"), "backend-point-misaligned"),
    case("a right answer with its design point passes",
         fake(lambda p: record(failure_probability=PHI3, beta=3.0,
                               design_points=(point([3.0, 0.0]),))),
         right(PHI3, 1e-12), "backend-right-answer"),
    case("a back-end without series_systems given two components",
         fake(answer(PHI3), prob=two_components, sample_check=0),
         result(lambda r: (r.status == "converged" and "min_j g_j over its 2 components"
                           in _text(r)) or pytest.fail(_text(r))), "backend-scalar-min-noted"),
    case("a back-end class without __init__ (no options)", fake(answer(0.1), init=False),
         result(lambda r: None), "backend-without-init"),
    case("a back-end returning a wrong p with a narrow interval",
         fake(lambda p: record(failure_probability=1e-9, beta=float(-special.ndtri(1e-9)),
                               ci=(0.0, 2e-9))),
         flagged("check sample", "misses part of the failure domain"),
         "backend-wrong-p-with-interval"),
]


@pytest.mark.parametrize("what, run, check", RESULTS)
def test_results_and_backend_faults(what, run, check):
    check(outcome(run))


# =========================================================================== (e) answers
def far_tail(beta: float) -> Callable[[], ReliabilityProblem]:
    return lambda: problem(lambda a, b: beta - (a + b) / np.sqrt(2.0), ["a", "b"])


def paraboloid(k: float) -> Callable[[], ReliabilityProblem]:
    return lambda: problem(lambda a, b: 3.0 - a + k * b * b, ["a", "b"])


def paraboloid_exact(k: float) -> float:
    return integrate.quad(lambda z: stats.norm.pdf(z) * special.ndtr(-(3.0 + k * z * z)),
                          -12, 12, epsabs=1e-14)[0]


def four_branches() -> ReliabilityProblem:
    return problem(lambda a, b: np.minimum(np.minimum(3 - a, 3 + a), np.minimum(3 - b, 3 + b)),
                   ["a", "b"])


FOUR_BRANCHES = 1.0 - (1.0 - 2.0 * PHI3) ** 2


def circle(shift: float) -> Callable[[], ReliabilityProblem]:
    """Failure outside a circle of radius 3 around (shift / 2, 0), mean inside it."""
    return lambda: problem(lambda a, b: 9.0 - a * a - b * b + shift * a, ["a", "b"])


def circle_exact(shift: float) -> float:
    c = (shift / 2.0) ** 2
    return float(stats.ncx2(2, c).sf(9.0 + c)) if c else float(stats.chi2(2).sf(9.0))


def many(n: int) -> ReliabilityProblem:
    names = [f"x{i}" for i in range(n)]
    return problem(lambda **kw: 3.0 * np.sqrt(n) - sum(kw.values()), names)


def _sdof_unscaled(limit_state: str, method: str) -> Callable[[], float]:
    return lambda: analyze(sp.sdof_problem("lqr", limit_state), method).failure_probability


def unstable_pole_at_mean() -> float:
    """Largest real part of the poles of :func:`unstable_at_mean`'s loop at the mean values, by
    python-control: the SDOF plant (x and v measured), the third-order Pade delay before it
    and the LQR gains fed back with the sign flipped (``u = +(k_x x + k_v v)``)."""
    table = sp.reference()["sdof"]["table1_parameters"]
    m, c, k, tau, k_c, alpha = (table[n]["mean"] for n in ("m", "c", "k", "tau", "k_c", "alpha"))
    plant = control.ss([[0.0, 1.0], [-k / m, -c / m]],
                       [[0.0], [-4.0 * k_c * np.cos(np.deg2rad(alpha)) / m]],
                       np.eye(2), np.zeros((2, 1)))
    delay = control.ss(control.tf(*control.pade(tau, 3)))
    gains = control.ss([], [], [], [_lqr_gain()])
    return float(np.max(control.poles(control.feedback(plant * delay, gains, sign=1)).real))


def unstable(*extra: str) -> Callable[[Any], None]:
    return flagged("already fails at the mean values", "the loop is unstable there",
                   f"Re lambda = {unstable_pole_at_mean():.4g}", *extra, p=(0.99, 1.0))


def nonphysical(method: str) -> Any:
    def check(r: ReliabilityResult) -> None:
        flagged("outside the physical domain", f"tau: {special.ndtr(-1.0):.3g}",  # P(tau <= 0)
                "give tau a truncated normal or lognormal marginal")(r)
        out = r.diagnostics["checks"]["answer"]["outside_domain"]
        np.testing.assert_allclose(out["probability"], special.ndtr(-1.0), rtol=1e-9)
        assert 0.3 <= r.failure_probability <= 0.6
    return case(f"{method}: delay of c.o.v. 1, 16 % of samples have tau <= 0",
                run(nonphysical_tail, method, **({"max_samples": 20_000}
                                                 if method == "mcs" else {})),
                check, f"nonphysical-tail-{method}")


def far(method: str, marks: Any = ()) -> Any:
    def check(r: ReliabilityResult) -> None:
        assert r.status == "converged", r.messages
        assert math.isfinite(r.beta) and abs(r.beta - 40.0) < 1e-3 * 40, r.beta
        np.testing.assert_allclose(r.log_probability, special.log_ndtr(-40.0), rtol=1e-3)
    return case(f"{method}: exact beta = 40, p = 3.7e-350 below the float range",
                run(far_tail(40.0), method), result(check), f"far-tail-beta-40-{method}", marks)


def _domain_problem() -> ReliabilityProblem:
    # g = 2 - k fails for k > 2 (p = Phi(-1)); k <= 0 lies outside and counts as failure
    return ReliabilityProblem(
        ParameterSpace({"k": normal(1.0, 1.0)}),
        FunctionLimitState(lambda k: 2.0 - k, ["k"], domains={"k": positive("stiffness")}))


ANSWERS = [
    case("form: positive feedback, the loop is unstable at the mean",
         run(unstable_at_mean, "form"), unstable(), "unstable-at-mean-form"),
    case("sorm: positive feedback, the loop is unstable at the mean",
         run(unstable_at_mean, "sorm"), unstable(), "unstable-at-mean-sorm"),
    case("mcs: positive feedback (every sample unstable)",
         run(unstable_at_mean, "mcs", max_samples=20_000),
         result(lambda r: (r.failure_probability >= 0.999 and "already fails at the mean"
                           in _text(r)) or pytest.fail(repr(r))), "unstable-at-mean-mcs"),
    case("is (seed 2): positive feedback (p ~ 1)", run(unstable_at_mean, "is", seed=2),
         result(lambda r: (r.failure_probability >= 0.9 or r.status != "converged")
                or pytest.fail(repr(r))), "unstable-at-mean-is"),
    nonphysical("form"),
    nonphysical("sorm"),
    nonphysical("mcs"),
    nonphysical("is"),
    far("form"),
    far("sorm"),
    far("is"),
    case("is: exact beta = 30 (p = 4.9e-198)", run(far_tail(30.0), "is"),
         right(float(special.log_ndtr(-30.0)), 1e-3, log=True), "far-tail-beta-30-is"),
    case("form: g = 1 everywhere (flat, never fails)",
         run(lambda: problem(lambda a, b: 1.0 + 0.0 * a, ["a", "b"]), "form"),
         raises(AnalysisError, "no design point was found", "zero gradient"), "flat-form"),
    case("mcs: g = 1 everywhere (p = 0, none of 20000 fail)",
         run(lambda: problem(lambda a, b: 1.0 + 0.0 * a, ["a", "b"]), "mcs",
             max_samples=20_000),
         flagged("0 failures in 20000 samples", p=(0.0, 0.0)), "flat-mcs"),
    case("mcs: g = -1 everywhere (always fails, p = 1)",
         run(lambda: problem(lambda a, b: -1.0 + 0.0 * a, ["a", "b"]), "mcs",
             max_samples=20_000),
         result(lambda r: (r.failure_probability == 1.0 and r.status == "converged"
                           and "already fails at the mean" in _text(r)) or pytest.fail(
                               repr(r))), "always-fails-mcs"),
    case("form: g = -1 everywhere (always fails)",
         run(lambda: problem(lambda a, b: -1.0 + 0.0 * a, ["a", "b"]), "form"),
         raises(AnalysisError, "no design point was found"), "always-fails-form"),
    case("form: the mean lies on the surface (g = a, p = 0.5)",
         run(lambda: problem(lambda a, b: a + 0.0 * b, ["a", "b"]), "form"),
         result(lambda r: (abs(r.failure_probability - 0.5) < 1e-9 and "already fails at "
                           "the mean values (g = 0)" in _text(r)) or pytest.fail(repr(r))),
         "mean-on-surface-form"),
    case("form: paraboloid g = 3 - a + b^2 / 2 (curvature halves p)",
         run(paraboloid(0.5), "form"),
         flagged("curvature would change this first-order answer by -50%", "use SORM"),
         "paraboloid-form"),
    case("sorm: paraboloid g = 3 - a + b^2 / 2", run(paraboloid(0.5), "sorm"),
         right(lambda: paraboloid_exact(0.5), 1e-6), "paraboloid-sorm"),
    case("is: paraboloid g = 3 - a + b^2 / 2", run(paraboloid(0.5), "is"),
         within_interval(paraboloid_exact(0.5)), "paraboloid-is"),
    case("sorm: concave paraboloid g = 3 - a - b^2 / 10", run(paraboloid(-0.1), "sorm"),
         right(lambda: paraboloid_exact(-0.1), 1e-6), "concave-paraboloid-sorm"),
    case("form: mirror regions |a| >= 3 (p = 2 Phi(-3))",
         run(lambda: problem(lambda a, b: 3 - np.abs(a) + 0.0 * b, ["a", "b"]), "form"),
         right(2 * PHI3, 1e-6), "mirror-regions-form"),
    case("sorm: four symmetric branches as one min()", run(four_branches, "sorm"),
         right(FOUR_BRANCHES, 0.01), "four-branches-sorm"),
    case("is: four symmetric branches as one min()", run(four_branches, "is"),
         within_interval(FOUR_BRANCHES), "four-branches-is"),
    case("form: parameters of scale 1e-12 (r - s)",
         run(lambda: problem(lambda r, s: r - s, ["r", "s"],
                             [normal(5e-12, 1e-12), normal(2e-12, 1e-12)]), "form"),
         right(float(special.ndtr(-3 / np.sqrt(2))), 1e-6), "scale-1e-12-linear"),
    case("form: parameters of scale 1e12 (r - s)",
         run(lambda: problem(lambda r, s: r - s, ["r", "s"],
                             [normal(5e12, 1e12), normal(2e12, 1e12)]), "form"),
         right(float(special.ndtr(-3 / np.sqrt(2))), 1e-6), "scale-1e12-linear"),
    case("form: SDOF stability in units 1e12 times larger (the same problem)",
         run(lambda: scaled_sdof("stability", 1e12), "form"),
         right(_sdof_unscaled("stability", "form"), 1e-6), "sdof-scale-1e12-stability"),
    case("form: SDOF stability in units 1e-12 (wrong gradients, caught by the check)",
         run(lambda: scaled_sdof("stability", 1e-12), "form"),
         right_or_flagged(_sdof_unscaled("stability", "form"), 0.05, "check sample"),
         "sdof-scale-1e-12-stability"),
    case("sorm: SDOF RMS displacement in units 1e-12 (the same problem)",
         run(lambda: scaled_sdof("rms_displacement", 1e-12), "sorm"),
         right_or_flagged(_sdof_unscaled("rms_displacement", "sorm"), 0.05),
         "sdof-scale-1e-12-rms-sorm"),
    case("sorm: 300 random parameters, linear g (p = Phi(-3))", run(lambda: many(300), "sorm"),
         right(PHI3, 1e-5), "300-random-parameters-sorm", pytest.mark.slow),
    # Lanczos' Hessian products by central differences cost 2 q + 1 = 301 points each, some
    # 30-45 of them by ARPACK's version; the whole Hessian by differences cost 46,416
    case("form: 150 random parameters, the cost of the saddle check",
         run(lambda: many(150), "form"),
         result(lambda r: (r.method_evaluations < 20_000) or pytest.fail(
             f"{r.method_evaluations} evaluations")), "150-random-parameters-form-cost"),
    case("form: correlated inputs rho = 0.5, g = 5 - a - b", run(_correlated, "form"),
         right(float(special.ndtr(-5 / np.sqrt(3))), 1e-6), "correlated-form"),
    case("sorm: correlation 0.999999 (nearly singular)",
         run(lambda: ReliabilityProblem(
             ParameterSpace({"a": N(), "b": N()}, [[1, .999999], [.999999, 1]]),
             FunctionLimitState(lambda a, b: 3 - (a + b) / 2, ["a", "b"])), "sorm"),
         right(float(special.ndtr(-3 / np.sqrt((2 + 2 * .999999) / 4))), 1e-6),
         "correlation-nearly-singular-sorm"),
    case("form: lognormal marginal of c.o.v. 10, g = 100 - x",
         run(lambda: problem(lambda x, y: 100 - x + 0 * y, ["x", "y"],
                             [lognormal(1, 10), N()]), "form"),
         right(float(lognormal(1, 10).sf(100)), 1e-6), "lognormal-heavy-tail-form"),
    case("form: uniform marginal, g = 0.99 - x (p = 0.01)",
         run(lambda: problem(lambda x, y: 0.99 - x + 0 * y, ["x", "y"], [uniform(0, 1), N()]),
             "form"),
         right(0.01, 1e-4), "uniform-form"),
    case("form: truncated normal on [50, 60] std, g = 50.5 - t (p = 1.2e-11)",
         run(lambda: problem(lambda t, y: 50.5 - t + 0 * y, ["t", "y"],
                             [truncated_normal(0, 1, 50, 60), N()]), "form"),
         right(float(np.exp(special.log_ndtr(-50.5) - special.log_ndtr(-50.0))), 1e-6),
         "truncated-normal-deep-tail-form"),
    case("sorm: two labelled components (exact union)", run(two_components, "sorm"),
         right(1 - (1 - PHI3) ** 2, 1e-6), "two-components-sorm"),
    case("form: a labelled component that fails at the mean",
         run(lambda: problem(lambda a, b: np.c_[3 - a, -1 + 0 * b], ["a", "b"],
                             labels=["A", "B"]), "form"),
         flagged("component 1 (B) already fails at the mean", "< 0.5"),
         "component-fails-at-mean-form"),
    case("sorm: a small island of failure at (2.5, 0), radius 0.35",
         run(lambda: problem(lambda a, b: 0.5 - np.exp(-((a - 2.5) ** 2 + b ** 2) / 0.18),
                             ["a", "b"]), "sorm"),
         flagged("check sample"), "island-sorm"),
    case("form: g with noise of 1e-4 (finite differences meaningless)",
         run(lambda: problem(lambda a, b: 3 - a + 1e-4 * np.random.default_rng(
             0).standard_normal(np.shape(a)), ["a", "b"]), "form"),
         raises(AnalysisError, "no converged design point"), "noisy-g-form"),
    case("form: g = (3 - a) * 1e200 (values near the float range)",
         run(lambda: problem(lambda a, b: (3 - a + 0 * b) * 1e200, ["a", "b"]), "form"),
         # the squares of a gradient of 1e205 overflow inside the search: flagged, with the
         # reason, not a misleading "zero gradient" (the norm at the mean is scaled)
         right_or_flagged(PHI3, 1e-6, "non-finite gradient"), "g-scale-1e200-form"),
    case("sorm: failure outside an off-centre circle, g = 9 - a^2 - b^2 + 0.3 a",
         run(circle(0.3), "sorm"), right_or_flagged(circle_exact(0.3), 0.25),
         "off-centre-circle-sorm"),
    case("form: the circle g = 9 - a^2 - b^2 with multiple_points='off'",
         run(circle(0.0), "form", multiple_points="off"),
         right_or_flagged(circle_exact(0.0), 0.25, "SORM"), "circle-form-no-screen"),
    # the search ends by its own rules, within a budget of evaluations; the deadline (some
    # hundred times what it takes) only keeps a hang from stopping the suite
    case("form: the circle g = 9 - a^2 - b^2 (17 design points) ends its search",
         lambda: compare(circle(0.0)(), [get_registry().create("form")], timeout_s=120.0)[0],
         lambda row: (row.status != "error" and row.n_evaluations < 20_000)
         or pytest.fail(f"{row.status}: {row.n_evaluations} evaluations, {row.message}"),
         "circle-form-hangs", (pytest.mark.slow)),
    case("mcs: domain k > 0 on k ~ N(1, 1); samples outside count as failures",
         run(_domain_problem, "mcs", max_samples=20_000),
         flagged("outside the physical domain", "give k a truncated normal", p=(0.3, 0.34)),
         "domain-rule-mcs"),
    case("openturns-form: gradient zero at the mean (g = 9 - a^2 - b^2)",
         run(circle(0.0), "openturns-form"),
         raises(AnalysisError, "openturns-form", "gradient is zero at the mean", "Cobyla"),
         "openturns-form-zero-gradient"),
    case("openturns-form: two components, answered as their union",
         run(two_components, "openturns-form"),
         right(1 - (1 - PHI3) ** 2, 1e-6),
         "openturns-form-two-components"),
]


@pytest.mark.parametrize("what, run, check", ANSWERS)
def test_answers(what, run, check):
    check(outcome(run))


# =========================================================================== (f) registry
class _NoName(Backend):
    method = "T"

    def __init__(self) -> None:
        pass

    def _analyze(self, problem: Any, rng: Any) -> Any:
        return None


class _Upper(_NoName):
    name = "MyBackend"


class _Duplicate(_NoName):
    name = "form"


class _Typed(_NoName):
    name = "typed_test"

    def __init__(self, *, n: int = 3, mode: str = "a") -> None:
        self.n = n
        self.mode = mode


class _Forwarding(_Typed):
    name = "forwarding_test"

    def __init__(self, *, extra: int = 1, **options: Any) -> None:
        super().__init__(**options)
        self.extra = extra


def _half_registering_plugin() -> list[str]:
    """A plugin whose hook registers one back-end and then raises; the names afterwards."""
    class Half(_NoName):
        name = "half_test"

    class Plugin:
        @hookimpl
        def robustrel_register_backends(self, registry: Any) -> None:
            registry.add(Half)
            raise RuntimeError("second half failed")

    reg = get_registry()
    try:
        with contextlib.suppress(RuntimeError, RobustrelError):
            register_plugin(Plugin(), name=f"half-{time.perf_counter_ns()}")
        return reg.names()
    finally:
        if "half_test" in reg.names():
            reg.remove("half_test")


def _raising_plugin() -> Any:
    class Plugin:
        @hookimpl
        def robustrel_register_backends(self, registry: Any) -> None:
            raise RuntimeError("plugin exploded")

    register_plugin(Plugin(), name=f"exploding-{time.perf_counter_ns()}")


REGISTRY = [
    case("a back-end class without a name", lambda: get_registry().add(_NoName),
         raises(ModelError, "_NoName", "lower-case name", "''"), "backend-without-name"),
    case("a back-end named in capitals", lambda: get_registry().add(_Upper),
         raises(ModelError, "'MyBackend'"), "backend-name-capitals"),
    case("a back-end named like a built-in one", lambda: get_registry().add(_Duplicate),
         raises(ModelError, "'form'", "already registered", "FORMBackend"),
         "backend-duplicate-name"),
    case("registering an instance instead of the class", lambda: get_registry().add(_Upper()),
         raises(ModelError, "not a subclass"), "backend-instance"),
    case("registering int", lambda: get_registry().add(int),
         raises(ModelError, "not a subclass of robustrel.Backend"), "backend-not-a-class"),
    case("a back-end without _analyze", lambda: type("X", (Backend,), {"name": "x_test"})(),
         raises(TypeError, "_analyze"), "backend-without-analyze"),
    case("a third-party option of the wrong type", lambda: _Typed(n="3"),
         raises(ModelError, "'typed_test'", "n='3'", "int"), "backend-option-type"),
    case("a third-party str option given a number", lambda: _Typed(mode=3),
         raises(ModelError, "mode=3", "str"), "backend-option-str"),
    case("a plugin hook that raises (run-time registration)", _raising_plugin,
         raises(RobustrelError, "plugin exploded"), "plugin-hook-raises"),
    case("a plugin hook that registers a back-end and then raises", _half_registering_plugin,
         lambda names: ("half_test" not in names) or pytest.fail(str(names)),
         "plugin-hook-half-registered"),
    case("a back-end forwarding **options to its parent", lambda: repr(_Forwarding(n="x")),
         raises(ModelError, "n='x'"), "backend-forwarding-options"),
]


@pytest.mark.parametrize("what, run, check", REGISTRY)
def test_registry(what, run, check):
    check(outcome(run))


# =========================================================================== (g) the CLI
def cli_rows_computed(code_ok: int = 0) -> Callable[[Any], None]:
    """Exit 2 with one line, or the run's row computed (no error row)."""
    def check(out: Any) -> None:
        code, stdout, stderr = out
        if code == 2:
            cli_error()(out)
            return
        assert code == code_ok and " error " not in stdout, (code, stdout, stderr)
    return check


CLI = [
    case("compare --timeout nan", cli(*SDOF_STABILITY, "--backends", "form", "--timeout", "nan"),
         cli_error("--timeout", "nan"), "cli-timeout-nan"),
    case("compare --timeout inf (no deadline)",
         cli(*SDOF_STABILITY, "--backends", "form", "--timeout", "inf"),
         cli_rows_computed(), "cli-timeout-inf"),
    case("compare --option mcs.max_samples=-5",
         cli(*SDOF_STABILITY, "--backends", "mcs", "--option", "mcs.max_samples=-5"),
         cli_error("max_samples"), "cli-option-negative-budget"),
    case("compare --seed -1", cli(*SDOF_STABILITY, "--backends", "form", "--seed", "-1"),
         cli_error("seed"), "cli-seed-negative"),
    case("compare --option form.max_iterations=null",
         cli(*SDOF_STABILITY, "--backends", "form", "--option", "form.max_iterations=null"),
         cli_error("'form'", "max_iterations=None", "int"), "cli-option-null"),
    case("compare --option form.sample_check=1.5",
         cli(*SDOF_STABILITY, "--backends", "form", "--option", "form.sample_check=1.5"),
         cli_error("sample_check=1.5"), "cli-option-float-count"),
    case("compare --backends ','", cli(*SDOF_STABILITY, "--backends", ","),
         cli_error("--backends lists no back-end"), "cli-backends-empty"),
    case("reproduce of an example that does not exist", cli("reproduce", "spencer1994-4dof"),
         cli_error("invalid choice", "'spencer1994-4dof'"), "cli-unknown-example"),
    case("no command at all", cli(), cli_error("required", "command"), "cli-no-command"),
]


@pytest.mark.parametrize("what, run, check", CLI)
def test_cli(what, run, check):
    check(outcome(run))


def test_the_catalogue_is_large_enough():
    groups = [MODEL, PROBLEMS, OPTIONS, RESULTS, ANSWERS, REGISTRY, CLI]
    ids = [p.id for g in groups for p in g]
    assert len(ids) == len(set(ids)) >= 70
