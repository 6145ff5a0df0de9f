"""An RMS limit state's failure set holds the loop's instability set, and the answers say so.

Every unstable sample exceeds any RMS target, so ``P(RMS > b) >= P(instability)`` for the same
loop; at a target far beyond the nominal RMS the two are nearly equal.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from scipy.stats import norm

import robustrel
from robustrel.paper import spencer1994 as sp
from robustrel.reliability.nesting import check_nesting


@pytest.fixture(scope="module")
def kalman():
    loop = sp.sdof_loop("kalman")
    space = sp.sdof_space()
    stability = robustrel.Stability(loop)
    return space, loop, stability, robustrel.analyze(
        robustrel.ReliabilityProblem(space, stability), "sorm")


@pytest.mark.parametrize("method", ["form", "sorm"])
@pytest.mark.parametrize("target", [0.1, 1.0])
def test_rms_answer_holds_the_instability_probability(kalman, method, target):
    space, loop, stability, _ = kalman
    inner = robustrel.analyze(robustrel.ReliabilityProblem(space, stability), method)
    rms = robustrel.RMSResponse(loop, "x", target)
    outer = robustrel.analyze(robustrel.ReliabilityProblem(space, rms), method)
    assert outer.status == "converged"
    assert outer.failure_probability >= inner.failure_probability
    # far beyond the nominal RMS (0.013) the RMS failure set is the instability set
    assert outer.failure_probability <= 1.05 * inner.failure_probability
    assert any(d.label.startswith("unstable") for d in outer.design_points)


def test_rms_components_are_the_target_then_every_mode(kalman):
    space, loop, _, _ = kalman
    problem = robustrel.ReliabilityProblem(space, robustrel.RMSResponse(loop, "x", 0.018))
    labels = problem.component_labels
    assert labels[0].startswith("RMS x")
    assert len(labels) > 1 and all(lab.startswith("unstable mode") for lab in labels[1:])
    assert problem.nested_components == tuple(range(1, len(labels)))


def test_importance_sampling_interval_holds_the_instability_probability(kalman):
    space, loop, stability, _ = kalman
    rms = robustrel.RMSResponse(loop, "x", 1.0)
    res = robustrel.analyze(robustrel.ReliabilityProblem(space, rms), "is", seed=5)
    inner = robustrel.analyze(robustrel.ReliabilityProblem(space, stability), "is", seed=5)
    # the same seed draws the same points round the same design points: every unstable one
    # fails the RMS limit state too
    assert res.failure_probability >= inner.failure_probability
    assert res.ci[1] >= inner.failure_probability


def test_a_pair_whose_probabilities_do_not_nest_is_flagged(kalman):
    space, loop, stability, stab = kalman
    rms = robustrel.RMSResponse(loop, "x", 1.0)
    outer = robustrel.analyze(robustrel.ReliabilityProblem(space, rms), "sorm")
    (ok,) = check_nesting([("rms", rms, outer), ("stability", stability, stab)])
    assert ok.holds and ok.backend == "sorm"
    p_low = 0.5 * stab.failure_probability
    low = dataclasses.replace(outer, failure_probability=p_low, beta=float(-norm.ppf(p_low)),
                              log_probability=math.log(p_low))
    (bad,) = check_nesting([("rms", rms, low), ("stability", stability, stab)])
    assert not bad.holds
    assert "error of the analysis" in bad.message
    other_loop = robustrel.Stability(sp.sdof_loop("lqr"))
    assert check_nesting([("rms", rms, low), ("stability", other_loop, stab)]) == []


def test_run_checks_that_each_rms_answer_holds_its_loops_instability(capsys):
    from pathlib import Path

    from robustrel.cli import main

    example = Path(__file__).resolve().parents[1] / "examples" / "spencer1994_sdof.toml"
    assert main(["run", str(example), "--backends", "form"]) == 0
    out = capsys.readouterr().out
    # two RMS limit states for each of three controllers, each against its loop's stability
    assert "nesting: 6 of 6 pairs hold P(RMS > target) >= P(instability)" in out
    assert "ERROR (ours)" not in out
