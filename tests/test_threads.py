"""Analyses of one problem side by side in threads give what they give one after the other."""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import robustrel as rr
from robustrel.paper import spencer1994 as sp

pytestmark = pytest.mark.filterwarnings("ignore:The balance properties of Sobol:UserWarning")


def _same(a: rr.ReliabilityResult, b: rr.ReliabilityResult) -> None:
    assert a.status == b.status
    assert a.beta == pytest.approx(b.beta, rel=1e-12)
    assert a.failure_probability == pytest.approx(b.failure_probability, rel=1e-12)
    assert a.n_evaluations == b.n_evaluations
    assert len(a.design_points) == len(b.design_points)
    for p, q in zip(a.design_points, b.design_points, strict=True):
        np.testing.assert_allclose(p.u, q.u, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize(("controller", "limit_state", "method"),
                         [("kalman", "stability", "sorm"), ("phase", "rms_displacement", "sorm"),
                          ("lqr", "rms_control", "is")])
def test_two_analyses_of_one_problem_at_once_in_two_threads(controller, limit_state, method):
    problem = sp.sdof_problem(controller, limit_state)
    options = {"target_cov": 0.2, "max_samples": 4000} if method == "is" else {}
    one_after_the_other = [rr.analyze(problem, method, seed=3, **options) for _ in range(2)]
    _same(*one_after_the_other)
    start = threading.Barrier(2)

    def run(_: int) -> rr.ReliabilityResult:
        start.wait()  # both analyses begin together
        return rr.analyze(problem, method, seed=3, **options)

    with ThreadPoolExecutor(max_workers=2) as pool:
        side_by_side = list(pool.map(run, range(2)))
    for result in side_by_side:
        _same(result, one_after_the_other[0])
    # the problem's own counter was never touched by the analyses
    assert problem.n_evaluations == 0
