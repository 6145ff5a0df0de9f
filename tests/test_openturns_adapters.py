"""The OpenTURNS adapters on classic problems with exact answers: each ends right (within the
tolerance stated) or not ``converged``; analyses side by side in threads give, bit for bit,
what each gives alone; every answer but crude Monte Carlo's is checked by the core's sample.

Exact answers: ``g = beta sqrt(n) - sum u_i`` fails with ``Phi(-beta)``; ``g = ln R - ln S``
with lognormal ``R``, ``S`` is a normal variable; the minimum of two linear branches
``min(b1 - u1, b2 - u2)`` fails with ``1 - Phi(b1) Phi(b2)``; the paraboloid
``g = b - u_n + k sum_{i<n} u_i^2`` (Breitung 1984; Tvedt 1990; the test case of every SORM
formula since) fails with ``E[Phi(-(b + k X))]``, ``X`` chi-square with ``n - 1`` degrees of
freedom, integrated here by SciPy's ``quad``; ``g = a - X exp(c Y)``, ``X`` lognormal and
``Y`` normal, fails where ``ln X + c Y`` (a normal variable) exceeds ``ln a``, however ``g`` is
set far inside that region (``-inf`` there, as an unstable closed loop's RMS limit state).
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from scipy import integrate, stats

import robustrel
from robustrel.plugin import get_registry

ot = pytest.importorskip("openturns")

ALL = ("openturns-form", "openturns-sorm", "openturns-is", "openturns-subset", "openturns-mcs")
Z95 = float(stats.norm.ppf(0.975))


def standard(n: int, fn, **kw) -> robustrel.ReliabilityProblem:
    """A problem of ``n`` independent standard normal parameters ``u0 ... u{n-1}``."""
    names = [f"u{i}" for i in range(n)]
    space = robustrel.ParameterSpace({k: robustrel.normal(0.0, 1.0) for k in names})
    return robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(fn, names, **kw))


def linear(n: int = 4, beta: float = 3.0) -> tuple[robustrel.ReliabilityProblem, float]:
    """g = beta sqrt(n) - sum u_i: p = Phi(-beta)."""
    return (standard(n, lambda **u: beta * math.sqrt(n) - sum(u.values())),
            float(stats.norm.sf(beta)))


def lognormal(r=(10.0, 1.5), s=(5.0, 1.0)) -> tuple[robustrel.ReliabilityProblem, float]:
    """g = ln R - ln S, R and S lognormal (mean, std): ln R - ln S is normal."""
    def log_moments(mean: float, std: float) -> tuple[float, float]:
        z2 = math.log1p((std / mean) ** 2)
        return math.log(mean) - z2 / 2, math.sqrt(z2)

    (lr, zr), (ls, zs) = log_moments(*r), log_moments(*s)
    space = robustrel.ParameterSpace({"R": robustrel.lognormal(*r), "S": robustrel.lognormal(*s)})
    problem = robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(
        lambda R, S: np.log(R) - np.log(S), ["R", "S"]))
    return problem, float(stats.norm.sf((lr - ls) / math.hypot(zr, zs)))


def paraboloid(n: int, b: float, k: float) -> tuple[robustrel.ReliabilityProblem, float]:
    """g = b - u_n + k sum_{i<n} u_i^2 and its exact probability."""
    exact = integrate.quad(lambda x: stats.chi2.pdf(x, n - 1) * stats.norm.sf(b + k * x),
                           0.0, np.inf, epsabs=0.0, epsrel=1e-10, limit=200)[0]
    return (standard(n, lambda **u: b - u[f"u{n - 1}"]
                     + k * sum(u[f"u{i}"] ** 2 for i in range(n - 1))), exact)


def infinite_beyond(beta: float = 3.0, reach: float = 6.0, value: float = -np.inf
                    ) -> tuple[robustrel.ReliabilityProblem, float, dict[str, float]]:
    """g = a - X exp(c Y), ``value`` (-inf) where X exp(c Y) lies ``reach`` standard deviations
    out, far inside the failure region: p = Phi(-beta) whatever ``value`` < 0.  From the mean a
    Newton step of this convex function overshoots to |u| = 19, where g = -inf.  Also a
    starting point in that region."""
    s, c = 0.6, 0.8
    sigma, m = math.hypot(s, c), -s * s / 2  # ln X ~ N(m, s): the mean of X is 1
    a, level = math.exp(m + beta * sigma), math.exp(m + reach * sigma)

    def g(X, Y):
        t = X * np.exp(c * Y)
        return np.where(t < level, a - t, value)

    space = robustrel.ParameterSpace({"X": robustrel.lognormal(1.0, math.sqrt(math.expm1(s * s))),
                                      "Y": robustrel.normal(0.0, 1.0)})
    problem = robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(g, ["X", "Y"]))
    return problem, float(stats.norm.sf(beta)), {"X": 2.0 * level, "Y": 1.0}


def two_branches(b1: float, b2: float, *, components: bool):
    """min(b1 - u1, b2 - u2), as one function or as a series system of two components."""
    if components:
        return standard(2, lambda u0, u1: np.stack([b1 - u0, b2 - u1], axis=-1),
                        labels=["first", "second"])
    return standard(2, lambda u0, u1: np.minimum(b1 - u0, b2 - u1))


def right_or_not_converged(res: robustrel.ReliabilityResult, exact: float,
                           tolerance: float) -> None:
    """A converged answer is within ``tolerance`` of ``exact`` (relative)."""
    if res.status == "converged":
        assert abs(res.failure_probability - exact) <= tolerance * exact, (
            res.backend, res.failure_probability, exact, res.messages)
    else:
        assert res.messages, (res.backend, res.status)


# ---------------------------------------------------------------------- 1. importance sampling
IS_CASES = {"linear": linear, "lognormal": lognormal}
IS_SEEDS = range(30)


@pytest.mark.parametrize("case", list(IS_CASES))
def test_importance_sampling_is_right_unbiased_and_its_intervals_hold_the_truth(case):
    """Thirty seeds, the core's check off (it is the adapter that is tested):

    - every run stops at the target c.o.v. of robustrel's own importance sampling (0.1),
      converged, with the truth within four of its standard errors;
    - the 95 % intervals hold the truth in 26 runs of 30 or more (28.5 expected; fewer has a
      chance of 2 %), and the mean of the runs is within 5 % of the truth (some three of its
      standard errors);
    - the runs whose answer has the fewest points are as right as the others.  Stopping a
      sample at its own estimated c.o.v. stops it early where it is high (the estimated c.o.v.
      is smaller where the estimate is larger): such runs, a tenth of them, were 17 % high on
      average, some 35 %, and their intervals missed the truth.  The answer's sample is now
      sized before it is drawn.
    """
    problem, exact = IS_CASES[case]()
    runs = [robustrel.analyze(problem, "openturns-is", seed=s, sample_check=0)
            for s in IS_SEEDS]
    target = get_registry().get("is")().target_cov
    for res in runs:
        assert res.status == "converged", res.messages
        assert res.diagnostics["coefficient_of_variation"] <= target
        se = (res.ci[1] - res.ci[0]) / (2 * Z95)
        assert abs(res.failure_probability - exact) <= 4 * se, (res.seed, res.ci, exact)
    assert sum(r.ci[0] <= exact <= r.ci[1] for r in runs) >= 26
    assert np.mean([r.failure_probability for r in runs]) == pytest.approx(exact, rel=0.05)
    size = np.array([r.diagnostics["estimate_samples"] for r in runs])
    ratio = np.array([r.failure_probability / exact for r in runs])
    fewest = ratio[size <= np.quantile(size, 1 / 3)]
    assert len(fewest) >= 5
    assert fewest.mean() == pytest.approx(1.0, abs=0.08)  # its standard error: about 0.025


@pytest.mark.parametrize("case", list(IS_CASES))
def test_importance_sampling_with_its_checks_is_converged_and_right(case):
    problem, exact = IS_CASES[case]()
    res = robustrel.analyze(problem, "openturns-is", seed=11)
    assert res.status == "converged", res.messages
    se = (res.ci[1] - res.ci[0]) / (2 * Z95)
    assert abs(res.failure_probability - exact) <= 4 * se
    assert res.design_points and res.design_points[0].converged


# ---------------------------------------------------------------------- 2. threads
def _identical(a: robustrel.ReliabilityResult, b: robustrel.ReliabilityResult) -> None:
    assert a.status == b.status
    assert a.failure_probability == b.failure_probability
    assert a.ci == b.ci
    assert a.n_evaluations == b.n_evaluations
    assert a.messages == b.messages
    assert a.diagnostics.get("openturns_seed") == b.diagnostics.get("openturns_seed")
    for p, q in zip(a.design_points, b.design_points, strict=True):
        assert np.array_equal(p.u, q.u)
    if a.cdf:
        assert np.array_equal(a.cdf["g"], b.cdf["g"])


THREAD_OPTIONS = {"openturns-mcs": {"max_samples": 20_000}, "openturns-is": {},
                  "openturns-subset": {}, "openturns-form": {}, "openturns-sorm": {}}


@pytest.mark.parametrize("method", list(THREAD_OPTIONS))
def test_two_analyses_at_once_in_two_threads_are_each_what_it_is_alone(method):
    """OpenTURNS has one random generator for the process: two analyses with different seeds,
    started together in two threads, several times over, each give what they give alone."""
    problem, _ = linear(2, 2.0)
    options = THREAD_OPTIONS[method]
    seeds = (1, 2)
    alone = [robustrel.analyze(problem, method, seed=s, **options) for s in seeds]
    check = ot.ResourceMap.GetAsScalar("Analytical-LimitStateToleranceFactor")
    for _ in range(4):
        start = threading.Barrier(2)

        def run(seed: int, start: threading.Barrier = start) -> robustrel.ReliabilityResult:
            start.wait()
            return robustrel.analyze(problem, method, seed=seed, **options)

        with ThreadPoolExecutor(max_workers=2) as pool:
            side_by_side = list(pool.map(run, seeds))
        for got, want in zip(side_by_side, alone, strict=True):
            _identical(got, want)
    # FORM's process-wide setting, switched off during each search, is restored
    assert ot.ResourceMap.GetAsScalar("Analytical-LimitStateToleranceFactor") == check


INTERRUPTED_AFTER_THREADS = textwrap.dedent("""
    import os, signal, threading, time
    signal.signal(signal.SIGINT, signal.default_int_handler)
    import robustrel
    space = robustrel.ParameterSpace({"a": robustrel.normal(0, 1), "b": robustrel.normal(0, 1)})
    problem = robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(
        lambda a, b: 2.0 - a + 0.0 * b, ["a", "b"]))

    def work(seed):
        for s in range(4):
            robustrel.analyze(problem, "openturns-mcs", seed=seed + s, max_samples=3000,
                              block_size=10)

    threads = [threading.Thread(target=work, args=(10 * i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(30)
    except KeyboardInterrupt:
        print("KeyboardInterrupt")
""")


def test_ctrl_c_after_analyses_in_threads_is_still_a_keyboard_interrupt():
    """OpenTURNS puts a SIGINT handler of its own in place around its calls and the previous
    one back after them; two threads inside OpenTURNS at once could leave its handler in place
    (two runs in three), and a later Ctrl-C aborted the whole process."""
    done = subprocess.run([sys.executable, "-c", INTERRUPTED_AFTER_THREADS],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and done.stdout.strip() == "KeyboardInterrupt", done.stderr


# ---------------------------------------------------------------------- 3. checks
@pytest.mark.parametrize("method", ALL)
def test_every_answer_but_crude_monte_carlos_gets_the_check_sample(method):
    problem, _ = linear(2, 2.0)
    res = robustrel.analyze(problem, method, seed=0)
    cls = get_registry().get(method)
    if method == "openturns-mcs":
        assert cls.sample_check == 0 and "sample" not in res.diagnostics["checks"]
        assert res.ci is not None
        return
    assert res.options["sample_check"] > 0
    assert res.diagnostics["checks"]["sample"]["evaluations"] > 0
    if cls.capabilities.design_point or method == "openturns-is":
        assert res.design_points and res.design_points[0].converged
    if method in ("openturns-is", "openturns-subset"):
        assert res.ci is not None and res.ci[0] <= res.failure_probability <= res.ci[1]


# ---------------------------------------------------------------------- 4. classic problems
@pytest.mark.parametrize("method", ["openturns-form", "openturns-sorm", "openturns-is"])
@pytest.mark.parametrize("b", [1.0, 3.0])
def test_two_linear_branches_as_a_series_system_are_both_answered(method, b):
    """Each component is searched from the mean; FORM's union of two orthogonal half-spaces is
    exact, 1 - Phi(b) Phi(b + 0.1)."""
    exact = 1.0 - stats.norm.cdf(b) * stats.norm.cdf(b + 0.1)
    res = robustrel.analyze(two_branches(b, b + 0.1, components=True), method, seed=4)
    assert sorted(dp.component for dp in res.design_points) == [0, 1]
    assert res.status == "converged", res.messages
    if method == "openturns-is":
        se = (res.ci[1] - res.ci[0]) / (2 * Z95)
        assert abs(res.failure_probability - exact) <= 4 * se
    else:
        assert res.failure_probability == pytest.approx(exact, rel=1e-6)
        assert sum(res.importance.values()) == pytest.approx(1.0)


@pytest.mark.parametrize("method", ["openturns-form", "openturns-sorm", "openturns-is"])
@pytest.mark.parametrize("b", [1.0, 3.0])
def test_one_min_of_two_branches_searched_to_its_corner_is_not_converged(method, b):
    """From the mean of min(b - u1, b - u2) both branches are equal: the search runs to the
    corner (b, b), a kink where the branches meet and a design point of neither."""
    exact = 1.0 - stats.norm.cdf(b) ** 2
    res = robustrel.analyze(two_branches(b, b, components=False), method, seed=4)
    right_or_not_converged(res, exact, 0.1)
    if method != "openturns-is":
        assert res.status != "converged"
        assert any("kink at the design point" in m for m in res.messages), res.messages


@pytest.mark.parametrize("method", ["openturns-form", "openturns-sorm"])
def test_one_min_of_two_branches_with_a_near_second_branch_is_caught_by_the_core(method):
    """min(1 - u1, 1.1 - u2): the search finds the first branch's design point (1, 0), and
    nothing near it shows the second; the answer, 42 % low, is caught by the core's check
    sample only."""
    exact = 1.0 - stats.norm.cdf(1.0) * stats.norm.cdf(1.1)
    res = robustrel.analyze(two_branches(1.0, 1.1, components=False), method)
    assert res.failure_probability == pytest.approx(stats.norm.sf(1.0), rel=1e-3)
    right_or_not_converged(res, exact, 0.1)


_FAR_BRANCH_MISSED = pytest.mark.xfail(
    reason="only the core's check sample can see the second branch of one function, and it "
    "does not reliably at p = 2.3e-3 (42 % low, a factor 1.7: less than the factor 2 its "
    "stated power is for): for the engineer strengthening that check", strict=False)


@pytest.mark.parametrize("method", [pytest.param("openturns-form", marks=_FAR_BRANCH_MISSED),
                                    pytest.param("openturns-sorm", marks=_FAR_BRANCH_MISSED),
                                    "openturns-is"])
def test_one_min_of_two_branches_with_a_far_second_branch(method):
    exact = 1.0 - stats.norm.cdf(3.0) * stats.norm.cdf(3.1)
    res = robustrel.analyze(two_branches(3.0, 3.1, components=False), method, seed=4)
    right_or_not_converged(res, exact, 0.1)


def test_sorm_on_the_ten_dimensional_paraboloid_is_not_converged_where_its_formulas_part():
    """g = 3 - u_10 + 0.1 sum u_i^2: Hohenbichler's formula is 17 % high, Breitung's 37 %,
    Tvedt's 7 % low; they disagree by a factor 1.48, and SORM says so."""
    problem, exact = paraboloid(10, 3.0, 0.1)
    res = robustrel.analyze(problem, "openturns-sorm")
    assert res.approximations["hohenbichler"] == pytest.approx(1.17 * exact, rel=0.01)
    assert res.status == "not_converged"
    assert any(m.startswith("the second-order formulas disagree by a factor 1.4")
               for m in res.messages), res.messages


#: SORM's tolerance where its three formulas agree to within 1.2 (``FORMULA_SPREAD``): over
#: paraboloids of 2 to 50 dimensions the formulas are then within 23 % of the truth.
SORM_TOLERANCE = 0.25


@pytest.mark.parametrize("n, b, k", [(10, 3.0, 0.1), (10, 3.0, 0.05), (10, 3.0, -0.02),
                                     (10, 3.0, 0.25), (10, 2.5, 0.5), (5, 3.0, 0.125),
                                     (3, 2.0, -0.1), (3, 3.0, 0.02)])
@pytest.mark.parametrize("method", ["openturns-form", "openturns-sorm"])
def test_paraboloids_are_answered_right_or_not_converged(method, n, b, k):
    problem, exact = paraboloid(n, b, k)
    res = robustrel.analyze(problem, method)
    right_or_not_converged(res, exact, SORM_TOLERANCE)


def test_sorm_is_converged_and_right_on_a_mildly_curved_paraboloid():
    problem, exact = paraboloid(10, 3.0, 0.05)  # Hohenbichler 7 % high, Tvedt 1.5 % low
    res = robustrel.analyze(problem, "openturns-sorm")
    assert res.status == "converged", res.messages
    assert res.failure_probability == pytest.approx(exact, rel=0.1)


# ---------------------------------------------------------------------- 5. infinite values
@pytest.mark.parametrize("start", [False, True])
@pytest.mark.parametrize("solver", ["AbdoRackwitz", "SQP", "Cobyla"])
@pytest.mark.parametrize("method", ["openturns-form", "openturns-sorm"])
def test_a_limit_state_that_is_minus_infinity_far_in_its_failure_region(method, solver, start):
    """OpenTURNS' searches step into the region where g = -inf (from the mean, or start there):
    they are given a finite value of the same sign instead (the failure set, hence the design
    point and the probability, unchanged), which is counted and said; the answer is right or
    not converged, and never an exception."""
    problem, exact, inside = infinite_beyond()
    options = {"solver": solver, "starting_point": inside if start else None}
    res = robustrel.analyze(problem, method, seed=3, **options)
    right_or_not_converged(res, exact, 1e-3)  # FORM and SORM are exact on a half-space
    clipped = res.diagnostics["clipped_points"]
    said = [m for m in res.messages if m.startswith("OpenTURNS was given g = -C")]
    assert len(said) == (clipped > 0), res.messages
    if start:  # a starting point at g = -inf: the gradient search has a way back
        assert clipped > 0
    if solver == "AbdoRackwitz":  # converged, and its message alone is no reason not to be
        assert clipped > 0 and res.status == "converged", res.messages


def test_a_limit_state_that_is_nan_far_in_its_failure_region_is_a_model_error():
    problem, _, _ = infinite_beyond(value=np.nan)
    with pytest.raises(robustrel.ModelError, match="NaN"):
        robustrel.analyze(problem, "openturns-form")


def test_sampling_counts_minus_infinity_as_a_failure():
    """Crude Monte Carlo sees g = -inf as it is (a failure): its interval holds the truth."""
    problem, exact, _ = infinite_beyond(beta=1.5, reach=2.5)
    res = robustrel.analyze(problem, "openturns-mcs", seed=5, max_samples=20_000)
    assert res.ci[0] <= exact <= res.ci[1], (res.ci, exact)


def test_openturns_own_warnings_stay_off_the_terminal_and_its_log_is_restored(capfd):
    """A search that runs out of iterations is reported in the answer's messages; OpenTURNS'
    own "WRN - AbdoRackwitz ..." line (in terminal colours) does not reach standard error, and
    its log flags are as they were after."""
    import openturns as ot

    space = robustrel.ParameterSpace({"a": robustrel.normal(0, 1), "b": robustrel.normal(0, 1)})
    problem = robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(
        lambda a, b: 3.0 - a - 0.2 * b**2, ["a", "b"]))
    flags = ot.Log.Flags()
    result = robustrel.analyze(problem, "openturns-form", max_iterations=1)
    assert result.status == "not_converged"
    assert any("ran out of its budget of 1 iterations" in m for m in result.messages)
    assert "WRN" not in capfd.readouterr().err
    assert ot.Log.Flags() == flags
