"""Two controlled buildings of our own against an independent crude Monte Carlo (issue 23).

1. A three-story building with TWO active tendons (floors 1 and 2) and ONE random delay
   shared by both channels (``rr.Delay("tau")``, Pade order 3), a fixed LQR gain designed at
   the means, 12 random variables (masses, story stiffnesses, dashpots, tendon stiffnesses,
   the delay).  The RMS roof displacement exceeds its target with a probability of about
   3e-3, a third of it from unstable samples: the mode that the delay destabilises (14.5 Hz)
   hardly shows in the roof displacement, so the RMS limit state jumps at the stability
   boundary instead of rising to it, and a search of the RMS surface from the mean never sees
   that branch.  OpenTURNS' FORM and SORM must be right (within 25 % of the crude interval)
   or say ``not_converged``; the in-house SORM and importance sampling must be right, and
   every in-house method must give ``P(RMS) >= P(instability)``.
2. A three-story building with an active brace in story 1, LQR at the means, a delay around
   5 ms and lognormal stiffnesses; the first-story drift exceeds its target with a
   probability of about 4e-3, a few percent of it from unstable samples.  SORM and
   importance sampling (target c.o.v. 0.02) must agree with 10^6 crude samples, and
   OpenTURNS must answer its stability question (not raise) when a search fails.

The reference probabilities come from ``tests/own_buildings.py``: numpy samples of the same
marginals, the public ``ClosedLoop.matrices``, numpy eigenvalues and the modal Lyapunov
solution (checked against SciPy's), exact binomial 99 % intervals.  Nothing expected is
taken from robustrel's own answers.
"""

from __future__ import annotations

import numpy as np
import own_buildings as ob
import pytest

import robustrel as rr

#: OpenTURNS' FORM and SORM (and the in-house FORM): a converged answer must lie within this
#: factor of the crude 99 % interval (FORM's linearisation: the in-house SORM changes the FORM
#: answer by about 6 % here, so 25 % is generous for a FORM answer that has every branch).
FORM_TOLERANCE = 0.25
#: The in-house SORM on structure 1: within 10 % of the crude interval.  Three design points
#: (the RMS surface, two unstable modes), the RMS limit state jumping at the stability boundary,
#: curvature corrections of +-13 % at the modes' points: the fitted paraboloids are right to
#: second order, and 10 % bounds what the third-order part of such surfaces leaves.
SORM_TOLERANCE_1 = 0.10
#: The in-house SORM on structure 2: within 5 % of the crude interval.  Smooth surfaces
#: (lognormal stiffnesses, the drift rising steadily towards the stability boundary), the
#: asymptotic formulas (Breitung, Hohenbichler, Tvedt, the exact paraboloid) agreeing to 1.5 %
#: and SORM changing FORM by 14 %: the part of the surfaces beyond second order is then of the
#: order of the formulas' spread, and 5 % leaves it a factor of three.
SORM_TOLERANCE_2 = 0.05
#: Crude samples of structure 1, fewer than 10^6 because the probability allows it: P ~ 3e-3
#: gives about 560 failures and a 99 % interval of about +-11 %, narrow enough for the 10 % and
#: 25 % tolerances below (OpenTURNS' miss is 40 %); 10^6 would cost minutes more per worker.
N_CRUDE_1 = 200_000
#: Crude samples of structure 2 (P ~ 4e-3: about 3900 failures, 99 % interval about +-4 %).
N_CRUDE_2 = 1_000_000
SEED = 20240623


def within(p: float, interval: tuple[float, float], tolerance: float) -> bool:
    lo, hi = interval
    return lo / (1.0 + tolerance) <= p <= hi * (1.0 + tolerance)


def overlap(a: tuple[float, float], b: tuple[float, float]) -> bool:
    return a[0] <= b[1] and b[0] <= a[1]


def figures(result: rr.ReliabilityResult) -> str:
    return (f"{result.backend}: p={result.failure_probability:.4g} status={result.status} "
            f"ci={result.ci} evaluations={result.n_evaluations}; messages: "
            f"{' | '.join(m[:200] for m in result.messages)}")


class Analyses:
    """Each (problem, method) analysed once per module, with a fixed seed."""

    def __init__(self, problems: dict[str, rr.ReliabilityProblem]) -> None:
        self.problems = problems
        self._done: dict[tuple, rr.ReliabilityResult] = {}

    def __call__(self, which: str, method: str, **options) -> rr.ReliabilityResult:
        key = (which, method, tuple(sorted(options.items())))
        if key not in self._done:
            self._done[key] = rr.analyze(self.problems[which], method, seed=SEED, **options)
        return self._done[key]


# --------------------------------------------------------------------------------------------
# Structure 1: two tendons, one shared delay
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def loop1() -> rr.ClosedLoop:
    return ob.two_actuator_loop()


@pytest.fixture(scope="module")
def analyses1(loop1) -> Analyses:
    rms, stability = ob.problems(loop1, ob.TWO_ACTUATOR_MARGINALS, {}, ob.TWO_ACTUATOR_OUTPUT,
                                 ob.TWO_ACTUATOR_TARGET)
    return Analyses({"rms": rms, "stability": stability})


@pytest.fixture(scope="module")
def crude1(loop1) -> ob.CrudeReference:
    return ob.crude_reference(loop1, ob.TWO_ACTUATOR_MARGINALS, {}, ob.TWO_ACTUATOR_OUTPUT,
                              ob.TWO_ACTUATOR_TARGET, N_CRUDE_1, seed=SEED)


def test_two_actuators_share_one_delay(loop1):
    """One delay parameter for both channels: two identical Pade blocks of the same tau."""
    assert loop1.parameter_names.count("tau") == 1
    assert loop1.structure.n_inputs == 2
    assert loop1.n_states == 6 + 2 * 3  # 3 floors, two third-order Pade blocks, static gain
    p = ob.means(ob.TWO_ACTUATOR_MARGINALS)
    A = loop1.matrices(p).A
    np.testing.assert_array_equal(A[6:9, 6:9], A[9:12, 9:12])
    assert not A[6:9, 9:12].any() and not A[9:12, 6:9].any()
    # the Pade block scales as 1 / tau
    A2 = loop1.matrices({**p, "tau": 2 * p["tau"]}).A
    np.testing.assert_allclose(A2[9:12, 9:12], A[9:12, 9:12] / 2, rtol=1e-12)
    assert np.linalg.eigvals(A).real.max() < 0  # LQR at the means, stable with the delay


def test_reference_modal_variance_equals_scipy_lyapunov(loop1):
    """The reference's modal RMS against SciPy's Bartels-Stewart solve, and robustrel's RMS
    (2 pi S convention) against both, at 50 samples."""
    rng = np.random.default_rng(1)
    p = ob.sample(ob.TWO_ACTUATOR_MARGINALS, 50, rng)
    cl = loop1.matrices(p, outputs=["x3", "u2"])
    for row, name in enumerate(["x3", "u2"]):
        var, re_max = ob.modal_variance(cl.A, cl.E, cl.C[:, row, :])
        assert (re_max < 0).all()
        np.testing.assert_allclose(var, ob.lyapunov_variance(cl.A, cl.E, cl.C[:, row, :]),
                                   rtol=1e-9)
        np.testing.assert_allclose(rr.rms(loop1, p, [name])[:, 0], np.sqrt(var), rtol=1e-9)


@pytest.mark.slow
def test_two_actuator_reference_has_an_instability_branch(crude1):
    """The structure is what it is meant to be: P(RMS > target) in 1e-3..1e-2, a noticeable
    share of it from unstable samples."""
    assert 1e-3 <= crude1.p_rms <= 1e-2
    assert 0.03 <= crude1.unstable_share <= 0.6
    assert crude1.ci_unstable[1] < crude1.ci_rms[0]
    assert crude1.max_check_error < 1e-8


@pytest.mark.slow
@pytest.mark.parametrize("method", ["openturns-form", "openturns-sorm", "form"])
def test_first_order_answers_are_right_or_not_converged(analyses1, crude1, method):
    """Never ``converged`` and wrong: a converged answer within 25 % of the crude interval."""
    pytest.importorskip("openturns")
    result = analyses1("rms", method)
    assert result.status in ("converged", "not_converged"), figures(result)
    if result.status == "converged":
        assert within(result.failure_probability, crude1.ci_rms, FORM_TOLERANCE), (
            f"{figures(result)}; crude {crude1.describe()}")


@pytest.mark.slow
def test_in_house_sorm_is_right(analyses1, crude1):
    result = analyses1("rms", "sorm")
    assert result.status == "converged", figures(result)
    assert within(result.failure_probability, crude1.ci_rms, SORM_TOLERANCE_1), (
        f"{figures(result)}; crude {crude1.describe()}")


@pytest.mark.slow
def test_in_house_importance_sampling_is_right(analyses1, crude1):
    result = analyses1("rms", "is", target_cov=0.03, max_samples=200_000, confidence=0.99)
    assert result.status == "converged", figures(result)
    assert overlap(result.ci, crude1.ci_rms), f"{figures(result)}; crude {crude1.describe()}"


@pytest.mark.slow
@pytest.mark.parametrize("method, options, tolerance", [
    ("sorm", {}, SORM_TOLERANCE_1),
    ("is", {"target_cov": 0.03, "max_samples": 200_000, "confidence": 0.99}, None),
])
def test_in_house_instability_probability_is_right(analyses1, crude1, method, options,
                                                   tolerance):
    result = analyses1("stability", method, **options)
    assert result.status == "converged", figures(result)
    if tolerance is None:
        assert overlap(result.ci, crude1.ci_unstable), (
            f"{figures(result)}; crude {crude1.describe()}")
    else:
        assert within(result.failure_probability, crude1.ci_unstable, tolerance), (
            f"{figures(result)}; crude {crude1.describe()}")


@pytest.mark.slow
@pytest.mark.parametrize("method, options", [
    ("form", {}), ("sorm", {}),
    ("is", {"target_cov": 0.03, "max_samples": 200_000, "confidence": 0.99}),
])
def test_rms_failure_is_at_least_as_likely_as_instability(analyses1, method, options):
    """Every unstable sample exceeds any RMS target: P(RMS > target) >= P(instability)."""
    rms = analyses1("rms", method, **options)
    unstable = analyses1("stability", method, **options)
    assert rms.failure_probability >= unstable.failure_probability, (
        f"{figures(rms)}; {figures(unstable)}")


# --------------------------------------------------------------------------------------------
# Structure 2: active brace in story 1
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def loop2() -> rr.ClosedLoop:
    return ob.braced_loop()


@pytest.fixture(scope="module")
def analyses2(loop2) -> Analyses:
    rms, stability = ob.problems(loop2, ob.BRACED_MARGINALS, ob.BRACED_FIXED, ob.BRACED_OUTPUT,
                                 ob.BRACED_TARGET)
    return Analyses({"rms": rms, "stability": stability})


@pytest.fixture(scope="module")
def crude2(loop2) -> ob.CrudeReference:
    return ob.crude_reference(loop2, ob.BRACED_MARGINALS, ob.BRACED_FIXED, ob.BRACED_OUTPUT,
                              ob.BRACED_TARGET, N_CRUDE_2, seed=SEED + 1, batch=25_000)


def test_braced_building_is_stable_at_the_means_and_braced(loop2):
    p = {**ob.means(ob.BRACED_MARGINALS), **ob.BRACED_FIXED}
    assert loop2.structure.n_inputs == 1 and loop2.n_states == 6 + 3
    cl = loop2.matrices(p)
    assert np.linalg.eigvals(cl.A).real.max() < 0
    # the brace adds k_b cos^2(30 deg) to story 1
    K = loop2.structure.second_order({k: np.array([v]) for k, v in p.items()})[2]
    assert K[0, 0, 0] == pytest.approx(p["k1"] + p["k2"] + p["k_b"] * np.cos(np.pi / 6) ** 2)


@pytest.mark.slow
def test_braced_sorm_and_importance_sampling_agree_with_a_million_crude_samples(analyses2,
                                                                                crude2):
    """One test for the one reference: 10^6 crude samples cost minutes, and a second xdist
    worker would draw them again for a second test."""
    assert 1e-3 <= crude2.p_rms <= 1e-2, crude2.describe()
    assert 0.01 <= crude2.unstable_share <= 0.10, crude2.describe()  # a few percent
    assert crude2.max_check_error < 1e-8, crude2.describe()
    sorm = analyses2("rms", "sorm")
    is_ = analyses2("rms", "is", target_cov=0.02, max_samples=400_000, confidence=0.99)
    wrong = []
    if sorm.status != "converged" or not within(sorm.failure_probability, crude2.ci_rms,
                                                SORM_TOLERANCE_2):
        wrong.append(f"SORM not within {SORM_TOLERANCE_2:.0%}: {figures(sorm)}")
    if is_.status != "converged" or not overlap(is_.ci, crude2.ci_rms):
        wrong.append(f"IS interval apart: {figures(is_)}")
    assert not wrong, f"{'; '.join(wrong)}; crude {crude2.describe()}"


@pytest.mark.slow
@pytest.mark.parametrize("method", ["openturns-form", "openturns-sorm"])
def test_braced_openturns_instability_answers_even_when_a_search_fails(analyses2, method):
    """A mode's search that runs out of the physical domain is named and left out, and the
    answer is ``not_converged``: it is no reason to raise."""
    pytest.importorskip("openturns")
    try:
        result = analyses2("stability", method)
    except rr.AnalysisError as exc:
        pytest.fail(f"{method} on the braced building's stability raised instead of "
                    f"answering: {exc}")
    assert result.status in ("converged", "not_converged"), figures(result)
    assert 0.0 < result.failure_probability < 1e-2, figures(result)
