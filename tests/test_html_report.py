"""The HTML report in a real browser (Debian's headless Chromium): every figure drawn, the tables
holding the numbers of the JSON output, no console error, user text shown as text; and the
agreement classes and the reproduction's reasons as the page shows them."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from browser import browser_fixture, figure_problems, figures_loaded

import robustrel as rr
from robustrel.cli import main
from robustrel.compare import compare
from robustrel.paper import spencer1994 as sp
from robustrel.reports.html import ReportCase, report_filename, write_html_report

browser = browser_fixture()  # one Chromium for the module

ROOT = Path(__file__).resolve().parents[1]

#: The answers tables of a page, as the reader sees them.
ANSWERS_JS = """
return Array.from(document.querySelectorAll('table.comparison')).map(t => ({
  controller: t.dataset.controller, limit_state: t.dataset.limitState,
  rows: Array.from(t.querySelectorAll('tbody tr')).map(r => ({
    backend: r.dataset.backend,
    probability: r.querySelector('.probability').innerText,
    beta: r.querySelector('.beta').innerText,
    evaluations: r.querySelector('.evaluations').innerText,
    agreement: r.querySelector('.agreement').innerText,
    reason: r.querySelector('.reason').innerText}))}));
"""


def _shown(text: str) -> float:
    return {"∞": math.inf, "-∞": -math.inf}.get(text) or float(text)


def _check_page(page, n_figures: int) -> None:
    """Every figure drew something, and the console is clean."""
    assert page.console_errors() == []
    assert figure_problems(page) == []
    figures = [f for f in figures_loaded(page) if f["kind"] == "svg"]
    assert len(figures) >= n_figures
    assert all(f["width"] > 100 and f["height"] > 100 and f["drawn"] > 10 for f in figures)


def _check_numbers(tables: list[dict], records: list[dict]) -> None:
    """Each JSON record's probability, beta and evaluations, as its table row shows them."""
    shown = {(t["controller"], t["limit_state"], r["backend"]): r
             for t in tables for r in t["rows"]}
    assert len(shown) == len(records)
    for rec in records:
        row = shown[(rec["controller"], rec["limit_state"], rec["backend"])]
        for key in ("probability", "beta"):
            assert _shown(row[key]) == pytest.approx(float(rec[key]), rel=6e-4), (rec, key)
        assert int(row["evaluations"]) == rec["n_evaluations"]


def test_a_comparison_page_in_the_browser_holds_its_json_and_never_calls_consistent_disagreeing(
        browser, tmp_path, capsys):
    # 3000 crude samples: on the rare failures (lqr stability, p = 3.6e-4, for one) they do not
    # converge, and their interval overlaps the consensus, importance sampling's interval.
    # FORM's and SORM's check samples are capped at 2000 points: the page, not their power, is
    # what this test holds
    out, js = tmp_path / "html", tmp_path / "rows.json"
    code = main(["compare", "spencer1994-sdof", "--controller", "all", "--limit-state", "all",
                 "--backends", "form,sorm,is,mcs", "--option", "mcs.max_samples=3000",
                 "--option", "mcs.batch_size=3000", "--option", "form.sample_check=2000",
                 "--option", "sorm.sample_check=2000", "--json", str(js), "--html", str(out),
                 "--html-samples", "400"])
    assert code == 0
    page_path = out / report_filename("compare spencer1994-sdof")
    assert f"wrote {page_path}" in capsys.readouterr().out
    records = json.loads(js.read_text())
    assert len(records) == 36
    page = browser.open(page_path)
    _check_page(page, n_figures=9 + 3)  # a distribution per case, a pole cloud per controller
    tables = page.run_js(ANSWERS_JS)
    _check_numbers(tables, records)
    shown = {(t["controller"], t["limit_state"], r["backend"]): r
             for t in tables for r in t["rows"]}
    overlapping = 0
    for rec in records:
        row = shown[(rec["controller"], rec["limit_state"], rec["backend"])]
        assert row["agreement"] == rec["agreement"]
        if rec["ci_low"] is None:
            continue
        # the consensus a sampled answer is judged by: the other converged sampled intervals
        others = [(r["ci_low"], r["ci_high"]) for r in records
                  if (r["controller"], r["limit_state"]) == (rec["controller"], rec["limit_state"])
                  and r["backend"] != rec["backend"] and r["ci_low"] is not None
                  and r["status"] == "converged"]
        if not others:  # nothing but its own interval: never a verdict
            assert row["agreement"] == "unchecked", rec
            continue
        lo, hi = max(o[0] for o in others), min(o[1] for o in others)
        if rec["ci_low"] <= hi and lo <= rec["ci_high"]:
            overlapping += 1
            assert row["agreement"] in ("agrees", "consistent but underpowered"), rec
    assert overlapping >= 3
    row = shown[("lqr", "stability", "mcs")]
    assert row["agreement"] == "consistent but underpowered"
    assert "overlaps the consensus" in row["reason"]
    assert page.count("figure.pole-cloud svg") == 3
    assert page.count("p.consensus") == 9


def test_text_a_user_gives_is_shown_as_text(browser, tmp_path):
    loop = sp.sdof_loop("lqr")
    space = rr.ParameterSpace([
        rr.Parameter("m", rr.normal(16.69, 1.669)), rr.Parameter("c", rr.normal(9.02, 0.902)),
        rr.Parameter("k", rr.normal(7934.0, 793.4), unit="<i>lb/in</i>"),
        rr.Parameter("tau", rr.normal(0.02, 0.002)), rr.Parameter("k_c", rr.deterministic(2124.0)),
        rr.Parameter("alpha", rr.deterministic(36.0))])
    drift = '<b onmouseover="alert(1)">drift</b> & $x$'
    controller = "<script>alert('lqr')</script>"
    problem = rr.ReliabilityProblem(space, rr.RMSResponse(loop, "x", 0.018))
    rows = compare(problem, ["form"], case={"controller": controller, "limit_state": drift})
    path = write_html_report(tmp_path, title="<img src=x onerror=alert(2)> markup", command="x",
                             space=space, loops={controller: loop},
                             cases=[ReportCase(controller, drift, problem, tuple(rows))],
                             n_samples=200)
    page = browser.open(path)
    _check_page(page, n_figures=2)
    for tag in ("b", "i", "img"):  # none made by the user's text (the template's own <b> aside)
        assert page.run_js(f"return Array.from(document.querySelectorAll('{tag}'))"
                           ".filter(e => e.textContent.includes('drift') || "
                           "e.textContent.includes('lb/in') || e.tagName === 'IMG').length") == 0
    assert page.count("script") == 0
    assert drift in page.text("section.limit-state h3")
    assert "<i>lb/in</i>" in page.texts("table.parameters td")
    assert controller in page.text("section.controller h2")
    assert "<img src=x onerror=alert(2)> markup" in page.text("h1")
    svg_text = page.run_js("return Array.from(document.querySelectorAll('figure svg text'))"
                           ".map(t => t.textContent).join(' ')")
    assert "<b onmouseover=" in svg_text  # drawn by matplotlib as text (the title), not mathtext
    assert "$x$" in svg_text


def test_a_parameter_name_cannot_carry_markup():
    # the page shows parameter names, which must be Python identifiers: markup is refused first
    with pytest.raises(rr.ModelError, match="identifier"):
        rr.ParameterSpace({"<b>k</b>": rr.normal(1.0, 0.1)})


@pytest.mark.slow
def test_the_active_mass_driver_report_in_the_browser(browser, tmp_path):
    out, js = tmp_path / "html", tmp_path / "run.json"
    assert main(["run", str(ROOT / "examples" / "amd_building.toml"), "--backends", "form",
                 "--json", str(js), "--html", str(out), "--html-samples", "1000"]) == 0
    records = json.loads(js.read_text())
    page = browser.open(next(out.glob("*.html")))
    # 3 distributions, 1 pole cloud, and the importance bars of the answers whose design points
    # are shown: converged ones only (roof_drift's FORM answer is not: its check sample finds
    # more failures than it says, and the page says its points are left out)
    shown = sum(r["status"] == "converged" for r in records)
    _check_page(page, n_figures=4 + shown)
    missing = page.texts("section.limit-state p.meta")
    assert sum("are not shown" in t for t in missing) == len(records) - shown
    _check_numbers(page.run_js(ANSWERS_JS), records)
    names = page.texts("table.parameters td.name")
    assert names[:3] == ["m1", "m2", "m3"] and "tau" in names
    poles = page.texts("table.poles td")
    assert poles and all(float(p.split()[0]) < 0 for p in poles[::3])  # stable at the mean
    page.screenshot(tmp_path / "amd.png")


@pytest.mark.slow
def test_reproduce_3dof_page_gives_a_reason_for_every_gap(browser, tmp_path):
    out, js = tmp_path / "html", tmp_path / "records.json"
    assert main(["reproduce", "spencer1994-3dof", "--json", str(js), "--html", str(out)]) == 0
    records = json.loads(js.read_text())
    page = browser.open(next(out.glob("*.html")))
    _check_page(page, n_figures=3)  # Figs. 7-9
    rows = page.run_js("""
        const why = id => { const e = document.getElementById(id);
                            return e ? e.querySelector('.text').innerText : null; };
        return Array.from(document.querySelectorAll('table.reproduction tbody tr')).map(r => {
          const a = r.querySelector('.reason a');
          return {gap: r.classList.contains('gap'), paper: r.querySelector('.paper').innerText,
                  ours: r.querySelector('.ours').innerText,
                  reason: a ? why(a.getAttribute('href').slice(1)) : ''}; });""")
    assert len(rows) == len(records)
    for rec, row in zip(records, rows, strict=True):
        assert row["gap"] == (not rec["within_tolerance"])
        assert (row["reason"] != "") == row["gap"]
        assert row["reason"] == rec.get("gap_reason", "")  # the reason its mark points to
        assert float(row["paper"]) == pytest.approx(rec["paper"], rel=6e-4)
        assert float(row["ours"]) == pytest.approx(rec["computed"], rel=6e-4, abs=1e-12)
    assert sum(r["gap"] for r in rows) > 0
    assert page.count("table.gaps tbody tr") == sum(r["gap"] for r in rows)


def test_html_refuses_before_computing(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["compare", "spencer1994-sdof", "--html", str(blocker)]) == 2
    assert "--html" in capsys.readouterr().err
    assert main(["run", str(ROOT / "examples" / "spencer1994_sdof.toml"), "--html",
                 str(tmp_path), "--html-samples", "1"]) == 2
    assert "--html-samples" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.html"))


def test_pole_cloud_marks_a_design_point_pole_on_the_imaginary_axis(tmp_path):
    problem = sp.sdof_problem("phase", "stability")
    rows = compare(problem, ["sorm"], case={"controller": "phase", "limit_state": "stability"})
    dp = rows[0].result.design_points[0]
    lam = np.linalg.eigvals(problem.limit_state.loop.assemble(
        {k: np.array([v]) for k, v in dp.coordinates.items()}).A[0])
    assert np.min(np.abs(lam.real)) < 1e-6 * np.max(np.abs(lam))  # the page marks this pole
    path = write_html_report(tmp_path, title="phase", command="x", space=problem.space,
                             loops={"phase": problem.limit_state.loop},
                             cases=[ReportCase("phase", "stability", problem, tuple(rows))],
                             n_samples=100)
    assert "design point #1" in path.read_text()


def test_samples_outside_the_physical_domain_are_left_out_of_the_figures_and_said_so(tmp_path):
    loop = sp.sdof_loop("lqr")
    space = rr.ParameterSpace({"m": rr.uniform(-5.0, 40.0), "c": rr.normal(9.02, 0.902),
                               "k": rr.normal(7934.0, 793.4), "tau": rr.normal(0.02, 0.002),
                               "k_c": rr.deterministic(2124.0), "alpha": rr.deterministic(36.0)})
    problem = rr.ReliabilityProblem(space, rr.Stability(loop))
    rows = compare(problem, ["form"], case={"controller": "lqr", "limit_state": "stability"})
    path = write_html_report(tmp_path, title="wide", command="x", space=space,
                             loops={"lqr": loop},
                             cases=[ReportCase("lqr", "stability", problem, tuple(rows))],
                             n_samples=300)
    text = path.read_text()
    n_out = int(np.count_nonzero(space.sample(300, np.random.default_rng(0))[1][:, 0] <= 0))
    assert n_out > 0
    assert (f"{n_out} of the 300 samples drawn for the figures lie outside the physical domain"
            in text)
    assert not re.search(r"\bnan\b", text.split("<body>")[1], flags=re.IGNORECASE)


def test_each_rms_response_is_shown_under_its_own_excitation(tmp_path):
    loop, space = sp.sdof_loop("kalman"), sp.sdof_space()
    problems = {"drift": rr.ReliabilityProblem(space, rr.RMSResponse(loop, "x", 0.018)),
                "stroke": rr.ReliabilityProblem(space, rr.RMSResponse(loop, "u", 0.11,
                                                                      spectral_density=4.0))}
    cases = [ReportCase("kalman", n, p, tuple(compare(p, ["form"], case={
        "controller": "kalman", "limit_state": n}))) for n, p in problems.items()]
    text = write_html_report(tmp_path, title="densities", command="x", space=space,
                             loops={"kalman": loop}, cases=cases, n_samples=100).read_text()
    u = rr.rms(loop, dict(zip(space.names, space.means, strict=True)), ["u"], 4.0)[0, 0]
    assert f'<td>u</td><td class="num">{u:.4g}</td><td class="num">4</td>' in text
    assert '<td>x = x1</td><td class="num">' in text
    assert "Sensor noise: none" in text


def test_a_run_page_shows_a_partial_answer_with_its_error_as_failed(tmp_path):
    from robustrel.cli.html_pages import run_report
    from robustrel.problem_files.run import RunRow

    pf = rr.load_problem_file(ROOT / "examples" / "spencer1994_sdof.toml")
    (controller, limit_state), problem = next(iter(pf.problems.items()))
    result = rr.analyze(problem, "form")
    rows = [RunRow(controller, limit_state, "form", result,
                   error="AnalysisError: budget of 10 evaluations exhausted", wall_s=1.5)]
    text = run_report(pf, rows, str(tmp_path), command="x", n_samples=100).read_text()
    assert "budget of 10 evaluations exhausted" in text
    assert '<td class="agreement failed">failed</td>' in text
