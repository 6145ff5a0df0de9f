"""Every published number outside its stated tolerance carries a reason (robustrel.paper.gaps),
and the tolerances themselves, on hand-built records."""

from __future__ import annotations

import json
import re

import pytest
from scipy import stats

from robustrel.paper import gaps as gaps
from robustrel.paper.reproduction import Record, format_records, reproduce


@pytest.fixture(scope="module")
def sdof():
    return reproduce("spencer1994-sdof")


@pytest.fixture(scope="module")
def threedof():
    return reproduce("spencer1994-3dof")


def _check_reasons(records):
    outside = [r for r in records if not r.extra["within_tolerance"]]
    for r in records:
        assert isinstance(r.extra["within_tolerance"], bool)
        assert r.extra["tolerance"], r
        if r.extra["within_tolerance"]:
            assert "gap_reason" not in r.extra, r
            continue
        reason = r.extra["gap_reason"]
        assert reason.strip(), r
        assert not reason.startswith(gaps.GENERIC_REASON_PREFIX), (
            f"no known reason for table {r.table} {r.controller} {r.quantity}: {reason}")
    return outside


def test_sdof_gaps_all_have_a_known_reason(sdof):
    outside = _check_reasons(sdof)
    # only Table 6's Kalman importance factors, read as a misprint
    assert {(r.table, r.controller, r.quantity) for r in outside} == {
        ("6", "kalman", "importance_tau"), ("6", "kalman", "importance_m")}
    assert all("misprint" in r.extra["gap_reason"] for r in outside)


@pytest.mark.slow
def test_threedof_gaps_all_have_a_known_reason(threedof):
    outside = _check_reasons(threedof)
    tables = {r.table for r in outside}
    assert {"8", "9", "10", "text"} <= tables
    by_key = {(r.table, r.controller, r.extra.get("design_point"), r.quantity): r
              for r in outside}
    series = by_key[("8", "accel_feedback_g200", "series", "p")]
    assert "three design points" in series.extra["gap_reason"]
    # with the sensor noise counted, Table 10's state-feedback row is the paper's, and Table 9's
    # index; the probability printed beside that index is not its own
    assert not any(r.table == "10" and r.controller == "state_feedback_g200" for r in outside)
    assert ("9", "state_feedback_g200", None, "beta") not in by_key
    assert "misprint" in by_key[("9", "state_feedback_g200", None, "p")].extra["gap_reason"]
    # the small gaps quote the nominal-RMS change the beta record carries
    t10 = by_key[("10", "accel_feedback_g5000", None, "beta")]
    assert f"{t10.extra['rms_change_for_paper_beta_percent']:+.1f} %" in t10.extra["gap_reason"]


@pytest.mark.slow
def test_the_terminal_table_marks_and_explains_each_gap(threedof):
    text = format_records(threedof)
    assert "Stated tolerances:" in text
    for r in threedof:
        if not r.extra["within_tolerance"]:
            assert r.extra["gap_reason"].split()[0] in text
    marked = [line for line in text.splitlines() if line.rstrip().endswith("]")
              and line.rstrip()[-3] == "["]
    assert len(marked) == sum(not r.extra["within_tolerance"] for r in threedof)
    notes = [line for line in text.splitlines() if line.startswith("  [") or
             line.startswith("      ")]
    assert notes and max(map(len, notes)) <= 100
    # Tables 9 and 10 hold their loops' instability (Table 8), series against series
    nesting = re.findall(r"Nesting, P\(this table\) >= P\(instability, Table (\d+)\), series "
                         r"systems: .*?: (holds|BROKEN)", " ".join(text.split()))
    assert nesting == [("8", "holds"), ("8", "holds")], nesting


def test_the_nesting_line_reads_the_series_probability_wherever_a_table_keeps_it():
    """Table 9 keeps its series probability on the beta row, Table 8 in a series row, Table 5 on
    the p row; a cell below its loop's instability is an error of ours, whatever the paper."""
    def cell(table, quantity, computed, **extra):
        return Record(table, "c", quantity, paper=computed, computed=computed, extra=extra)

    stability = [cell("8", "p", 0.010, design_point=1),
                 cell("8", "p", 0.013, design_point="series", importance_sampling_p=0.014)]
    holds = format_records([*stability, cell("9", "p", 0.0104),
                            cell("9", "beta", 2.3, system_p=0.0135, n_design_points=4,
                                 system_beta=2.21)])
    assert "c: 0.0135 >= 0.013: holds" in " ".join(holds.split())
    broken = format_records([*stability, cell("9", "p", 0.0104),
                             cell("9", "beta", 2.3, system_p=0.0123, n_design_points=1,
                                  system_beta=2.25)])
    assert "c: 0.0123 < 0.013: BROKEN for c: an error of ours" in " ".join(broken.split())
    sdof = format_records([cell("4", "p", 3.6e-4, system_p=3.6e-4),
                           cell("5", "p", 0.14, system_p=0.1413)])
    assert "Table 4), series systems: c: 0.1413 >= 3.6000e-04: holds" in " ".join(sdof.split())


def test_the_json_records_carry_the_verdict(sdof):
    d = json.loads(json.dumps([r.to_dict() for r in sdof]))
    assert all("within_tolerance" in x and "tolerance" in x for x in d)
    assert sum("gap_reason" in x for x in d) == sum(not x["within_tolerance"] for x in d)


def _rec(quantity, paper, computed, **kw):
    return Record(kw.pop("table", "9"), kw.pop("controller", "nobody"), quantity, paper,
                  computed, extra=kw)


def test_beta_within_half_a_percent():
    assert gaps.within_tolerance(_rec("beta", 3.0, 3.0 * 1.004))
    assert not gaps.within_tolerance(_rec("beta", 3.0, 3.0 * 1.006))
    assert gaps.within_tolerance(_rec("beta", 3.0, 3.0 * 0.996))
    assert not gaps.within_tolerance(_rec("beta", 3.0, float("nan")))
    assert "0.5 %" in gaps.tolerance_text(_rec("beta", 3.0, 3.0))


def test_probability_through_its_generalised_index():
    p = stats.norm.sf(6.724)
    # 3 % off in p is 0.06 % in the index: within
    assert gaps.within_tolerance(_rec("p", p, 1.03 * p))
    assert gaps.within_tolerance(_rec("p", p, stats.norm.sf(6.724 * 1.004)))
    assert not gaps.within_tolerance(_rec("p", p, stats.norm.sf(6.724 * 1.006)))
    assert not gaps.within_tolerance(_rec("p_instability_tau_1ms_kept", 8.6e-34, 0.49))
    assert "-Phi^-1(p)" in gaps.tolerance_text(_rec("p", p, p))


def test_importance_within_two_points_and_others_within_one_percent():
    assert gaps.within_tolerance(_rec("importance_m", 49, 50.9))
    assert not gaps.within_tolerance(_rec("importance_m", 49, 51.1))
    assert gaps.within_tolerance(_rec("sigma_x", 1.564e-2, 1.564e-2 * 1.009, table="3"))
    assert not gaps.within_tolerance(_rec("sigma_x", 1.564e-2, 1.564e-2 * 1.011, table="3"))
    assert "points" in gaps.tolerance_text(_rec("importance_m", 1, 1))
    assert "1 %" in gaps.tolerance_text(_rec("J", 1, 1))


def test_a_gap_no_rule_covers_says_it_is_not_explained():
    r = _rec("beta", 3.0, 4.0, table="99")
    assert gaps.known_reason(r) is None
    reason = gaps.gap_reason(r)
    assert reason.startswith(gaps.GENERIC_REASON_PREFIX) and "table 99" in reason


def test_a_large_compensator_gap_is_not_passed_off_as_small():
    r = _rec("beta", 2.0, 2.5, controller="state_feedback_g200",
             rms_change_for_paper_beta_percent=-8.0, pattern_cosine=0.99)
    assert gaps.gap_reason(r).startswith("Not explained")
    r = _rec("beta", 2.0, 2.02, controller="state_feedback_g200",
             rms_change_for_paper_beta_percent=-1.0, pattern_cosine=0.99)
    assert "-1.0 %" in gaps.gap_reason(r)


def test_the_reasons_for_sorm_are_not_given_to_another_methods_gaps():
    records = reproduce("spencer1994-sdof", method="form")
    outside = [r for r in records if not r.extra["within_tolerance"]]
    assert outside  # FORM leaves out the curvature the paper's SORM indices have
    for r in outside:
        if r.table == "3":
            continue  # the nominal RMS involves no analysis
        assert "'form'" in r.extra["gap_reason"] and "do not apply" in r.extra["gap_reason"]
        assert "second design point" not in r.extra["gap_reason"]
