"""docs/plugins.md is executable: its worked back-end registers, runs and passes the suite;
a deliberately broken copy fails it with the failing check named."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import robustrel
from robustrel.paper import spencer1994 as sp
from robustrel.reliability.registry import get_registry
from robustrel.testing import check_backend

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "plugins.md"


@pytest.fixture(scope="module")
def guide_namespace():
    blocks = re.findall(r"```python\n(.*?)```", GUIDE.read_text(), flags=re.S)
    assert len(blocks) >= 5
    ns: dict = {}
    for block in blocks:
        if block.lstrip().startswith("# in my_package"):
            continue  # the packaging snippet defines a module-level hook for a real package
        if "@parametrize_with_checks" in block:
            exec(compile(block, str(GUIDE), "exec"), ns)  # defines the pytest test function
            continue
        exec(compile(block, str(GUIDE), "exec"), ns)
    yield ns
    reg = get_registry()
    if "directional" in reg.names():
        reg.remove("directional")


def test_worked_backend_registers_and_answers(guide_namespace):
    assert "directional" in robustrel.backends()
    result = guide_namespace["result"]
    assert result.backend == "directional" and result.n_evaluations > 0
    # its interval, no wider than half the answer, holds the paper's (Table 6, LQR)
    paper = sp.reference()["sdof"]["table6_rms_control"]["lqr"]["p"]
    lo, hi = result.ci
    assert lo <= paper <= hi and hi - lo <= 0.5 * paper, (result.ci, paper)


def test_worked_backend_passes_the_suite(guide_namespace):
    cls = guide_namespace["DirectionalSampling"]
    report = check_backend(cls(n_directions=2000))
    assert all(v == "passed" or v.startswith("skipped") for v in report.values()), report
    assert report["reference_rare_event"] == "passed"


def test_broken_copy_fails_naming_the_check(guide_namespace):
    cls = guide_namespace["DirectionalSampling"]

    class Broken(cls):
        name = "directional-broken"

        def _analyze(self, problem, rng):
            import dataclasses

            from scipy import stats
            good = super()._analyze(problem, rng)
            p = min(3 * good.failure_probability, 0.9)
            lo, hi = good.ci
            return dataclasses.replace(good, failure_probability=p,
                                       beta=float(-stats.norm.ppf(p)), ci=(3 * lo, 3 * hi))

    report = check_backend(Broken(n_directions=2000))
    failed = {k: v for k, v in report.items() if v.startswith("failed")}
    assert "reference_linear" in failed and "reference_linear" in failed["reference_linear"]
