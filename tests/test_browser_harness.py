"""The browser harness (tests/browser.py) on small pages made here: it sees a good page as
good, and sees an uncaught exception, a broken image and an empty figure for what they are."""

from __future__ import annotations

import struct
import textwrap
from pathlib import Path

import pytest
from browser import (
    browser_fixture,
    figure_problems,
    figures_loaded,
    open_page,
    require_browser,
)

browser = browser_fixture()  # one Chromium for the module

GOOD_SVG = """<svg xmlns="http://www.w3.org/2000/svg" width="320" height="200"
     viewBox="0 0 320 200">
  <defs><clipPath id="c"><rect x="0" y="0" width="320" height="200"/></clipPath></defs>
  <path d="M10 190 L100 50 L200 120 L310 10" stroke="navy" fill="none"/>
  <path d="M10 190 L310 190" stroke="black"/>
  <path d="M10 190 L10 10" stroke="black"/>
  <text x="150" y="198">x</text>
</svg>"""


def _page(tmp_path: Path, name: str, body: str) -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(f"""\
        <!DOCTYPE html>
        <html lang="en"><head><meta charset="utf-8"><title>{name}</title>
        <link rel="icon" href="data:,"></head>
        <body>{body}</body></html>
        """), encoding="utf-8")
    return path


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    return struct.unpack(">II", data[16:24])


def test_a_good_page_has_no_console_errors_and_its_figure_drew(browser, tmp_path):
    body = f"""<h1>Report</h1>
        <figure id="fig-cdf">{GOOD_SVG}<figcaption>CDF of the RMS response</figcaption></figure>
        <table><tr><th>method</th><th>p</th></tr><tr><td>FORM</td><td>1.2e-3</td></tr></table>
        <div style="height: 2000px">tall</div>"""
    page = browser.open(_page(tmp_path, "good.html", body))
    assert page.console_errors() == []
    figures = figures_loaded(page)
    assert [f["kind"] for f in figures] == ["svg"]
    (svg,) = figures
    assert svg["figure"] == "fig-cdf"
    assert svg["width"] == 320 and svg["height"] == 200
    assert svg["drawn"] == 4  # three paths and a text; the clipPath's rect is not drawn
    assert figure_problems(page) == []
    assert page.texts("td") == ["FORM", "1.2e-3"]
    assert page.text("h1") == "Report"
    assert page.run_js("return document.querySelectorAll('tr').length") == 2
    shot = page.screenshot(tmp_path / "good.png")
    width, height = _png_size(shot)
    assert width == 1280 and height > 2000  # the whole page, not only the 900 px window


def test_an_uncaught_exception_is_a_console_error(browser, tmp_path):
    page = browser.open(_page(tmp_path, "throws.html",
                              '<p>x</p><script>throw new Error("boom")</script>'))
    errors = page.console_errors()
    assert len(errors) == 1 and "boom" in errors[0]["message"], errors
    assert errors[0]["source"] == "javascript"
    assert page.failed_loads() == []


def test_a_broken_image_is_a_failed_load_and_a_figure_problem(browser, tmp_path):
    page = browser.open(_page(tmp_path, "broken.html",
                              '<figure><img src="missing.png" alt="gone"></figure>'))
    failed = page.failed_loads()
    assert len(failed) == 1 and "missing.png" in failed[0]["message"], failed
    (img,) = figures_loaded(page)
    assert img["kind"] == "img" and img["complete"] and img["naturalWidth"] == 0
    assert figure_problems(page) == ["img #0 '': 'missing.png' did not load"]


def test_a_loaded_image_has_its_natural_width(browser, tmp_path):
    svg = tmp_path / "dot.svg"
    svg.write_text('<svg xmlns="http://www.w3.org/2000/svg" width="7" height="5">'
                   '<rect width="7" height="5"/></svg>')
    page = browser.open(_page(tmp_path, "img.html", '<figure><img src="dot.svg"></figure>'))
    assert page.console_errors() == []
    (img,) = figures_loaded(page)
    assert img["complete"] and img["naturalWidth"] == 7


def test_an_empty_or_zero_sized_svg_is_a_figure_problem(browser, tmp_path):
    body = ('<figure id="empty"><svg width="100" height="100"><defs><rect width="9" height="9"/>'
            '</defs></svg></figure><figure id="zero"><svg width="0" height="0"><path d="M0 0"/>'
            '</svg></figure>')
    page = browser.open(_page(tmp_path, "empty.html", body))
    assert [(f["figure"], f["drawn"]) for f in figures_loaded(page)] == [("empty", 0),
                                                                          ("zero", 1)]
    assert len(figure_problems(page)) == 2


def test_escaped_markup_reads_back_as_text_and_makes_no_element(browser, tmp_path):
    page = browser.open(_page(tmp_path, "escaped.html",
                              '<p id="esc">&lt;b&gt;x&lt;/b&gt;</p>'))
    assert page.text("#esc") == "<b>x</b>"
    assert page.count("b") == 0
    assert page.console_errors() == []


def test_each_page_has_its_own_console(browser, tmp_path):
    browser.open(_page(tmp_path, "first.html", "<script>throw new Error('first')</script>"))
    page = browser.open(_page(tmp_path, "second.html", "<p>fine</p>"))
    assert page.console_errors() == []


def test_open_page_gives_a_page_in_a_browser_of_its_own(tmp_path):
    with open_page(_page(tmp_path, "alone.html", "<p>alone</p>")) as page:
        assert page.text("p") == "alone"


def test_a_missing_browser_skips_outside_ci_and_fails_under_ci(monkeypatch):
    monkeypatch.setattr("browser.browser_available", lambda: "no chromium here")
    monkeypatch.setenv("CI", "false")
    with pytest.raises(pytest.skip.Exception, match="no chromium here"):
        require_browser()
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match=r"CI=true .*no chromium here"):
        require_browser()
