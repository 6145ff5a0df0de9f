"""The consensus of a comparison is built from evidence: the intersection of the intervals of
the sampling answers that passed their checks.  Verdicts against it, the cases where there is
nothing to judge against (``unchecked``), the nesting of RMS and instability answers, and how
the reports show all of it (terminal, Markdown, JSON, HTML)."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pytest
from scipy import stats

import robustrel as rr
from robustrel.compare import (
    AGREEMENT_CLASSES,
    BETA_TOLERANCE,
    ComparisonRow,
    agreement_class,
    compare,
    consensus,
    judge,
    nesting_checks,
)
from robustrel.paper import spencer1994 as sp
from robustrel.plugin import get_registry
from robustrel.reports.comparison import format_rows, write_json, write_markdown
from robustrel.reports.html import ReportCase, build_context, write_html_report

CASE = {"controller": "c", "limit_state": "g"}


def _result(backend: str, method: str, p: float, status: str = "converged",
            ci: tuple[float, float] | None = None, **diagnostics) -> rr.ReliabilityResult:
    """An answer as a back-end would return it (the verdicts are what is tested)."""
    beta = math.inf if p <= 0 else float(-stats.norm.ppf(p))
    return rr.ReliabilityResult(method=method, backend=backend, status=status,
                                failure_probability=p, beta=beta, ci=ci,
                                diagnostics=diagnostics)


def _beta_p(beta: float) -> float:
    return float(stats.norm.sf(beta))


def _linear(threshold: float) -> rr.ReliabilityProblem:
    """g = threshold - x with x standard normal: P(failure) = Phi(-threshold) exactly."""
    space = rr.ParameterSpace({"x": rr.normal(0.0, 1.0)})
    return rr.ReliabilityProblem(space, rr.FunctionLimitState(lambda x: threshold - x, ["x"]))


def _by(rows):
    return {r.backend: r for r in rows}


# ------------------------------------------------------------------- verdicts of real runs
def test_zero_failures_get_one_verdict_whichever_back_end_counted_them():
    pytest.importorskip("openturns")
    reg = get_registry()
    exact = stats.norm.sf(5.0)  # 2.87e-7: 2000 crude samples see no failure
    rows = compare(_linear(5.0), [
        reg.create("form"), reg.create("is"),
        reg.create("mcs", max_samples=2000, batch_size=2000),
        reg.create("openturns-mcs", max_samples=2000, block_size=1000)], case=CASE, seed=3)
    by = _by(rows)
    lo, hi = by["is"].ci_low, by["is"].ci_high
    assert lo <= exact <= hi  # the evidence holds the exact answer
    # the form answer is exact, so it lies in the consensus; IS, the only converged sampling
    # answer, has nothing but its own interval to be judged by
    assert by["form"].agreement == "agrees"
    assert by["is"].agreement == "unchecked" and "its own interval" in by["is"].message
    for name in ("mcs", "openturns-mcs"):
        assert by[name].status == "not_converged" and by[name].probability == 0.0
    assert by["mcs"].agreement == by["openturns-mcs"].agreement == "consistent but underpowered"
    # both judged on the Clopper-Pearson interval of 0 in n: [0, 1 - 0.025^(1/n)]
    n = by["mcs"].result.diagnostics["n_samples"]
    upper = 1 - 0.025 ** (1 / n)
    for name in ("mcs", "openturns-mcs"):
        assert f"[0, {upper:.3g}]" in by[name].message, by[name].message


def test_one_back_end_or_one_method_family_is_never_agreement():
    reg = get_registry()
    alone = compare(_linear(2.0), [reg.create("is")], case=CASE)
    assert [r.agreement for r in alone] == ["unchecked"]
    assert not alone[0].agrees
    no_interval = compare(_linear(2.0), ["form", "sorm"], case=CASE)
    assert [r.agreement for r in no_interval] == ["unchecked", "unchecked"]
    assert all("no sampling answer passed its checks" in r.message for r in no_interval)


def test_two_crude_samples_check_form_but_not_each_other():
    pytest.importorskip("openturns")
    reg = get_registry()
    exact = stats.norm.sf(1.0)
    rows = compare(_linear(1.0), [
        reg.create("form"), reg.create("mcs", max_samples=100_000, batch_size=20_000),
        reg.create("openturns-mcs", max_samples=100_000, block_size=5000)], case=CASE)
    by = _by(rows)
    full = consensus({r.backend: r.result for r in rows})
    assert full.interval[0] <= exact <= full.interval[1]
    assert by["mcs"].status == by["openturns-mcs"].status == "converged"
    assert by["form"].agreement == "agrees"
    for name in ("mcs", "openturns-mcs"):
        assert by[name].agreement == "unchecked"
        assert "own method family" in by[name].message


# ------------------------------------------------------------------- verdicts by the rule
def test_sampling_answers_that_disagree_leave_every_verdict_unchecked():
    results = {
        "sorm": _result("sorm", "SORM", 1.5e-4),
        "is": _result("is", "IS", 1.5e-4, ci=(1.2e-4, 1.8e-4)),
        "mcs": _result("mcs", "MCS", 5e-4, ci=(4.6e-4, 5.4e-4)),
    }
    rows = judge(list(results), results, case=CASE)
    assert [r.agreement for r in rows] == ["unchecked"] * 3
    assert all("disagree among themselves" in r.message for r in rows)
    text = format_rows(rows, width=120)
    assert "crude Monte Carlo (mcs) samples the whole failure domain" in text


def test_an_approximation_agrees_within_the_stated_tolerance_in_beta():
    interval = (1e-4, 2e-4)
    top = float(-stats.norm.ppf(interval[0]))  # the interval's largest index
    evidence = {"is": _result("is", "IS", 1.5e-4, ci=interval)}
    inside = _result("sorm", "SORM", _beta_p(top * (1 + 0.9 * BETA_TOLERANCE)))
    outside = _result("form", "FORM", _beta_p(top * (1 + 1.5 * BETA_TOLERANCE)))
    assert agreement_class(inside, evidence)[0] == "agrees"
    kind, why = agreement_class(outside, evidence)
    assert kind == "disagrees" and "lies outside the consensus" in why and "curvature" in why
    # the same number from an answer that failed its own checks is not agreement
    untrusted = dataclasses.replace(inside, status="not_converged")
    kind, why = agreement_class(untrusted, evidence)
    assert kind == "disagrees" and "not counted as agreeing" in why


def test_a_sampled_answer_is_judged_by_the_overlap_of_its_interval():
    evidence = {"is": _result("is", "IS", 1.5e-4, ci=(1e-4, 2e-4))}
    short = _result("mcs", "MCS", 3e-4, "not_converged", ci=(5e-5, 9e-4),
                    n_samples=10_000, n_failures=3)
    kind, why = agreement_class(short, evidence)
    assert kind == "consistent but underpowered" and "more samples would tell" in why
    far = _result("mcs", "MCS", 2e-3, "not_converged", ci=(1.2e-3, 3e-3),
                  n_samples=10_000, n_failures=20)
    assert agreement_class(far, evidence)[0] == "disagrees"
    sure = _result("mcs", "MCS", 1.7e-4, ci=(1.6e-4, 1.8e-4), n_samples=10_000_000,
                   n_failures=1700)
    kind, why = agreement_class(sure, evidence)
    assert kind == "agrees" and "overlaps the consensus" in why
    # against nothing, or against itself, it is unchecked
    assert agreement_class(sure, None)[0] == "unchecked"
    assert agreement_class(sure, sure)[0] == "unchecked"


def test_unchecked_is_a_class_and_a_row_of_it_does_not_agree():
    assert "unchecked" in AGREEMENT_CLASSES
    row = ComparisonRow(case=CASE, backend="sorm", method="SORM", status="converged",
                        probability=1e-3, beta=3.09, ci_low=None, ci_high=None,
                        n_evaluations=10, wall_s=0.1, agrees=False, message="why",
                        agreement="unchecked")
    assert row.to_dict()["agreement"] == "unchecked" and not row.agrees


# ------------------------------------------------------------------- nesting
@pytest.fixture(scope="module")
def lqr_answers():
    """FORM's answers to lqr stability and RMS displacement, each problem built on its own."""
    problems = {("lqr", ls): sp.sdof_problem("lqr", ls)
                for ls in ("stability", "rms_displacement")}
    rows = []
    for (c, ls), problem in problems.items():
        rows += compare(problem, ["form"], case={"controller": c, "limit_state": ls})
    return problems, rows


def _broken(rows):
    """The RMS answer made smaller than the instability answer: a nesting error."""
    stab = next(r for r in rows if r.case["limit_state"] == "stability")
    p = stab.probability / 10
    wrong = dataclasses.replace(stab.result, failure_probability=p,
                                beta=float(-stats.norm.ppf(p)), log_probability=math.log(p))
    return [r if r.case["limit_state"] == "stability" else dataclasses.replace(
        r, result=wrong, probability=p, beta=wrong.beta) for r in rows]


def test_rms_answers_hold_the_instability_answers(lqr_answers):
    problems, rows = lqr_answers
    cases = [(c, ls, problems[(c, ls)], [r for r in rows if r.case["limit_state"] == ls])
             for c, ls in problems]
    checks = nesting_checks(cases)
    assert len(checks) == 1
    (check,) = checks
    assert check.outer == "lqr / rms_displacement" and check.inner == "lqr / stability"
    assert check.holds and check.outer_probability >= check.inner_probability
    wrong = _broken(rows)
    broken = nesting_checks([(c, ls, p, [r for r in wrong if r.case["limit_state"] == ls])
                             for c, ls, p, _ in cases])
    assert [c.holds for c in broken] == [False]


def test_a_broken_nesting_is_shown_as_an_error_of_ours_in_every_report(lqr_answers, tmp_path):
    problems, rows = lqr_answers
    rows = _broken(rows)
    text = format_rows(rows, width=120, problems=problems)
    assert "ERROR (ours): nesting broken" in text
    assert "ERROR" not in format_rows(rows, width=120)  # without the problems: not checked
    write_markdown(rows, tmp_path / "r.md", problems=problems)
    assert "> **Error of ours:** nesting broken" in (tmp_path / "r.md").read_text()
    write_json(rows, tmp_path / "r.json", problems=problems)
    records = json.loads((tmp_path / "r.json").read_text())
    assert all(rec["nesting"] and rec["nesting"][0]["holds"] is False for rec in records)
    cases = [ReportCase(c, ls, problems[(c, ls)],
                        tuple(r for r in rows if r.case["limit_state"] == ls))
             for c, ls in problems]
    page = write_html_report(tmp_path, title="nesting", command="x", space=sp.sdof_space(),
                             loops={"lqr": problems[("lqr", "stability")].limit_state.loop},
                             cases=cases, n_samples=50).read_text()
    assert page.count('class="error-ours') == 2  # at the top, and in the RMS section
    assert "Error of ours, nesting broken:" in page


# ------------------------------------------------------------------- the HTML page
def test_design_points_come_from_an_agreeing_converged_answer_never_a_failed_one():
    problem = sp.sdof_problem("phase", "stability")
    reg = get_registry()
    rows = compare(problem, [reg.create("sorm"), reg.create("is")],
                   case={"controller": "phase", "limit_state": "stability"})
    sorm = rows[0]
    assert sorm.agreement == "agrees"
    bad = dataclasses.replace(sorm.result, backend="openturns-sorm", status="not_converged")
    failed = dataclasses.replace(sorm, backend="openturns-sorm", status="not_converged",
                                 result=bad, agreement="disagrees", agrees=False)
    context = build_context(title="dp", command="x", space=problem.space,
                            loops={"phase": problem.limit_state.loop},
                            cases=[ReportCase("phase", "stability", problem,
                                              (failed, *rows))], n_samples=50)
    section = context["controllers"][0]["limit_states"][0]
    assert section["design_point_source"].startswith("back-end sorm, SORM, which agrees")
    only_bad = build_context(title="dp", command="x", space=problem.space,
                             loops={"phase": problem.limit_state.loop},
                             cases=[ReportCase("phase", "stability", problem, (failed,))],
                             n_samples=50)["controllers"][0]["limit_states"][0]
    assert only_bad["design_points"]["points"] == []
    assert "openturns-sorm are not shown" in only_bad["design_point_missing"]


def test_infinite_and_textual_numbers_do_not_fail_the_page(tmp_path):
    problem = sp.sdof_problem("phase", "stability")
    row = compare(problem, ["form"], case={"controller": "phase", "limit_state": "s|t"})[0]
    dp = row.result.design_points[0]
    odd = dataclasses.replace(dp, beta=math.inf, importance={**dp.importance, "m": math.inf})
    result = dataclasses.replace(row.result, design_points=(odd,))
    row = dataclasses.replace(row, result=result, beta=math.inf, wall_s="1.5",
                              probability="0.00012", backend='<i>"x"</i>')
    page = write_html_report(tmp_path, title="odd", command="x", space=problem.space,
                             loops={"phase": problem.limit_state.loop},
                             cases=[ReportCase("phase", "s|t", problem, (row,))],
                             n_samples=50).read_text()
    assert '<td class="num beta">∞</td>' in page and "beta = ∞" in page
    assert '<td class="num">∞</td>' in page  # the importance factor of m
    assert '<td class="num probability">1.200e-04</td>' in page  # read as the number
    assert "<i>" not in page and '<td>&lt;i&gt;&#34;x&#34;&lt;/i&gt;</td>' in page  # escaped


def test_names_are_escaped_in_markdown(tmp_path):
    name = "a|b`c\nd"
    row = ComparisonRow(case={"controller": "x|y", "limit_state": "g\nh"}, backend=name,
                        method="SORM", status="converged", probability=1e-3, beta=3.09,
                        ci_low=None, ci_high=None, n_evaluations=10, wall_s=0.1, agrees=False,
                        message="m|n", agreement="unchecked")
    write_markdown([row], tmp_path / "r.md")
    lines = (tmp_path / "r.md").read_text().splitlines()
    table = [ln for ln in lines if ln.startswith("| ") and "a\\|b" in ln]
    assert len(table) == 1  # one line: the newline did not break the row
    assert len(re.findall(r"(?<!\\)\|", table[0])) == 11  # 10 columns, pipes escaped
    assert "a\\|b\\`c d" in table[0] and "m\\|n" in table[0]
    assert "## x\\|y / g h" in lines


def test_an_interrupted_run_says_so_at_the_top_of_its_page(tmp_path):
    problem = sp.sdof_problem("lqr", "stability")
    rows = compare(problem, ["form"], case={"controller": "lqr", "limit_state": "stability"})
    common = {"title": "cut", "command": "x", "space": problem.space,
              "loops": {"lqr": problem.limit_state.loop}, "n_samples": 50,
              "cases": [ReportCase("lqr", "stability", problem, tuple(rows))]}
    page = write_html_report(tmp_path, **common, interrupted=(3, 7)).read_text()
    body = page.split("<body>", 1)[1]
    assert body.index("interrupted: 3 of 7 analyses") < body.index("<h1>")
    assert "interrupted:" not in write_html_report(tmp_path, **common).read_text()
    with pytest.raises(rr.RobustrelError, match="interrupted"):
        write_html_report(tmp_path, **common, interrupted=(8, 7))


def _tick_values(page: str, figure: str) -> list[float]:
    svg = page[page.index(f'class="{figure}"'):]
    svg = svg[:svg.index("</figure>")]
    return [float(t.replace("\u2212", "-"))
            for t in re.findall(r"<text[^>]*>([\u2212-]?\d+(?:\.\d+)?)</text>", svg)]


def test_the_pole_cloud_shows_the_mode_that_goes_unstable(tmp_path):
    # a lightly damped mode at 10 rad/s sits nearest the axis; the mode at 146 rad/s goes
    # unstable when its damping c2 ~ N(5, 1) turns negative (p = Phi(-5), no sample does)
    structure = rr.LinearStructure(
        rr.Affine(m=np.eye(2)), rr.Affine(k=np.diag([100.0, 146.0 ** 2])),
        actuators=[[1.0], [0.0]],
        damping=rr.Affine(constant=np.diag([0.05, 0.0]), c2=np.diag([0.0, 1.0])))
    space = rr.ParameterSpace({"c2": rr.normal(5.0, 1.0), "m": rr.deterministic(1.0),
                               "k": rr.deterministic(1.0)})
    loop = rr.ClosedLoop(structure, rr.StaticGain([[0.0]], sensors=("x1",)))
    problem = rr.ReliabilityProblem(space, rr.Stability(loop))
    rows = compare(problem, ["form"], case={"controller": "c", "limit_state": "stability"})
    assert rows[0].probability == pytest.approx(stats.norm.sf(5.0), rel=1e-6)
    page = write_html_report(tmp_path, title="hf", command="x", space=space, loops={"c": loop},
                             cases=[ReportCase("c", "stability", problem, tuple(rows))],
                             n_samples=200).read_text()
    ticks = _tick_values(page, "pole-cloud")
    assert max(ticks) >= 100 and min(ticks) <= -100  # the view reaches +/-146j
    assert "frequency (Hz)" in page and "Im lambda (rad/s)" in page


def test_rms_axes_carry_the_response_unit(tmp_path):
    problem = sp.sdof_problem("lqr", "rms_displacement")  # k in lbf/in: x in inches
    rows = compare(problem, ["form"], case={"controller": "lqr", "limit_state": "rms"})
    page = write_html_report(tmp_path, title="u", command="x", space=problem.space,
                             loops={"lqr": problem.limit_state.loop},
                             cases=[ReportCase("lqr", "rms", problem, tuple(rows))],
                             n_samples=50).read_text()
    assert "RMS x (in)" in page
