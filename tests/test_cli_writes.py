"""What the command line writes is what was computed, and nothing else is touched.

A result from a worker process keeps its types; the JSON is written after each analysis, so
a report that fails to draw loses nothing; ``compare FILE.toml`` writes the comparison report
of a problem file; an output never replaces the input; a write through a symbolic link goes
to its target and keeps its mode; two studies never share a page; a closed standard output
and Ctrl-C end the command with one line at most, after the files are written; names on the
terminal are escaped.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from problem_texts import SDOF_LQR

import robustrel as rr
from robustrel.cli import main
from robustrel.compare import compare
from robustrel.paper import spencer1994 as sp
from robustrel.plugin import Backend, Capabilities, DesignPoint, ReliabilityResult, hookimpl
from robustrel.reliability import backend as _backend
from robustrel.reliability import registry as reg

ROOT = Path(__file__).resolve().parent.parent
CASE = ["spencer1994-sdof", "--controller", "lqr", "--limit-state", "rms_control"]

RUN_FILE = """\
title = "writes"
""" + SDOF_LQR + """
[limit_states.rms_control]
kind = "rms_control"
threshold = 0.055

[backends.form]
sample_check = 0

[backends.mcs]
max_samples = 4000
batch_size = 1000
target_cov = 0.001
stop_early = false
"""


@pytest.fixture
def run_file(tmp_path: Path) -> Path:
    path = tmp_path / "p.toml"
    path.write_text(RUN_FILE)
    return path


def _error_lines(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.startswith("robustrel: error: ")]


# ------------------------------------------------------------ a worker's result keeps its types
class InfiniteImportance(Backend):
    """Answers p = 0.1 with a design point whose importance factors are all infinite."""

    name = "infinite_importance_test"
    method = "FORM"
    capabilities = Capabilities()

    def __init__(self) -> None:
        pass

    def _analyze(self, problem, rng):
        n = problem.n_random
        names = problem.space.random_names
        point = DesignPoint(u=np.ones(n), x=np.asarray(problem.space.means, float)[:n],
                            alpha=np.ones(n) / math.sqrt(n), beta=1.2815515655446004,
                            importance=dict.fromkeys(names, math.inf))
        return ReliabilityResult(method=self.method, backend="", status="converged",
                                 failure_probability=0.1, beta=1.2815515655446004,
                                 design_points=(point,),
                                 importance=dict.fromkeys(names, math.inf),
                                 diagnostics={"label": "inf", "pair": (1, 2)})


class _Plugin:
    @hookimpl
    def robustrel_register_backends(self, registry):
        registry.add(InfiniteImportance)


@pytest.fixture
def infinite_backend():
    reg.reset()
    reg.register_plugin(_Plugin(), name="cli_writes_tests")
    yield
    reg.reset()


def test_a_result_from_a_worker_keeps_its_types():
    problem = sp.sdof_problem("lqr", "stability")
    (isolated,) = compare(problem, [InfiniteImportance()], timeout_s=60)
    (local,) = compare(problem, [InfiniteImportance()])
    got, want = isolated.result, local.result
    (point,) = got.design_points
    assert all(type(v) is float and math.isinf(v) for v in point.importance.values())
    assert all(type(v) is float and math.isinf(v) for v in got.importance.values())
    assert got.diagnostics["label"] == "inf" and got.diagnostics["pair"] == (1, 2)
    assert not point.u.flags.writeable  # as frozen as the result made in this process
    with pytest.raises(TypeError):
        got.importance["m"] = 0.0  # type: ignore[index]
    mine, theirs = got.to_dict(), want.to_dict()
    assert mine.pop("elapsed_s") > 0 and theirs.pop("elapsed_s") > 0  # two runs' wall times
    assert mine == theirs  # every other field, as the JSON records show them


def test_an_infinite_importance_from_a_worker_reaches_the_html_report(tmp_path, capsys,
                                                                      infinite_backend):
    page_dir = tmp_path / "page"
    code = main(["compare", *CASE, "--backends", "infinite_importance_test", "--timeout", "60",
                 "--html", str(page_dir), "--html-samples", "20"])
    out, err = capsys.readouterr()
    assert _error_lines(err) == [] and code == 0, err
    (page,) = page_dir.glob("*.html")
    assert f"wrote {page}" in out and "infinite_importance_test" in page.read_text()


# ------------------------------------------------------ the JSON first, after each analysis
def test_the_json_holds_every_finished_analysis_before_the_next_starts(run_file, tmp_path,
                                                                      monkeypatch, capsys):
    out = tmp_path / "out.json"
    real = _backend.Backend.analyze
    seen: list[list[str]] = []

    def watching(self, problem, *, seed=None):
        seen.append([r["backend"] for r in json.loads(out.read_text())] if out.exists()
                    else [])
        return real(self, problem, seed=seed)

    monkeypatch.setattr(_backend.Backend, "analyze", watching)
    assert main(["run", str(run_file), "--json", str(out)]) == 0
    capsys.readouterr()
    assert seen == [[], ["form"]]  # the second analysis started with the first on disk
    rows = json.loads(out.read_text())
    assert [r["backend"] for r in rows] == ["form", "mcs"]
    assert all("incomplete" not in r and "interrupted" not in r for r in rows)


def test_compare_writes_each_analysis_as_it_finishes(tmp_path, capsys):
    """The back-ends run in forked workers (--timeout): each one, as it starts, finds the
    analyses before it in the file."""
    out, seen = tmp_path / "out.json", tmp_path / "seen.txt"

    class Watching(InfiniteImportance):
        name = "watching_test"

        def _analyze(self, problem, rng):
            found = [r["backend"] for r in json.loads(out.read_text())] if out.exists() else []
            with open(seen, "a") as fh:
                fh.write(",".join(found) + "\n")
            return super()._analyze(problem, rng)

    class Plugin:
        @hookimpl
        def robustrel_register_backends(self, registry):
            registry.add(Watching)

    reg.reset()
    reg.register_plugin(Plugin(), name="watching_tests")
    try:
        assert main(["compare", "spencer1994-sdof", "--controller", "lqr", "--backends",
                     "form,watching_test", "--timeout", "60", "--option",
                     "form.sample_check=0", "--json", str(out)]) == 0
    finally:
        reg.reset()
    capsys.readouterr()
    # three limit states; each start sees the rows before it (form's row of its own case)
    assert seen.read_text().splitlines() == [
        "form", "form,watching_test,form", "form,watching_test,form,watching_test,form"]
    rows = json.loads(out.read_text())
    assert len(rows) == 6 and all("incomplete" not in r for r in rows)


def test_a_report_that_fails_to_draw_loses_nothing(tmp_path, capsys, monkeypatch, run_file):
    from robustrel.reports import html

    def broken(*args, **kwargs):
        raise RuntimeError("the page broke on purpose")

    monkeypatch.setattr(html, "write_html_report", broken)
    out, md = tmp_path / "out.json", tmp_path / "md" / "r.md"
    code = main(["compare", *CASE, "--backends", "form,sorm", "--option", "form.sample_check=0",
                 "--option", "sorm.sample_check=0", "--json", str(out), "--markdown", str(md),
                 "--html", str(tmp_path / "page")])
    std = capsys.readouterr()
    assert code == 1
    (line,) = _error_lines(std.err)
    assert line.startswith(f"robustrel: error: --html {tmp_path / 'page'}: not written: "
                           "RuntimeError: the page broke on purpose; every analysis is in "
                           f"{out}")
    rows = json.loads(out.read_text())  # complete: both analyses, no 'incomplete' mark
    assert [r["backend"] for r in rows] == ["form", "sorm"]
    assert all(r["status"] == "converged" and "incomplete" not in r for r in rows)
    assert md.is_file() and f"wrote {md}" in std.out  # the other report is written
    assert "== lqr / rms_control ==" in std.out  # and the table printed
    assert not list((tmp_path / "page").glob("*.html"))
    assert main(["run", str(run_file), "--json", str(tmp_path / "run.json"),
                 "--html", str(tmp_path / "page")]) == 1
    assert len(_error_lines(capsys.readouterr().err)) == 1
    assert len(json.loads((tmp_path / "run.json").read_text())) == 2


# ---------------------------------------------------------------- the run table, whole
def test_the_run_table_shows_each_sampling_interval_and_wraps_notes_whole(
        run_file, capsys, monkeypatch, tmp_path):
    monkeypatch.setenv("COLUMNS", "80")
    long = ("the sampler stopped: " + "p lies in [1.234e-03, 5.678e-03] at 95 % confidence; "
            * 4 + "see the diagnostics")
    real = _backend.Backend.analyze

    def failing(self, problem, *, seed=None):
        if self.name == "form":
            raise rr.AnalysisError(long)
        return real(self, problem, seed=seed)

    monkeypatch.setattr(_backend.Backend, "analyze", failing)
    out = tmp_path / "out.json"
    assert main(["run", str(run_file), "--json", str(out)]) == 1
    text = capsys.readouterr().out
    lines = text.splitlines()
    header = next(ln for ln in lines if ln.startswith("controller"))
    assert "95% interval" in header
    (mcs,) = [ln for ln in lines if ln.startswith("lqr") and " mcs " in ln]
    (row,) = json.loads(out.read_text())[1:]
    low, high = row["result"]["ci"]
    shown = mcs[mcs.index("["):mcs.index("]") + 1]
    lo_shown, hi_shown = (float(v) for v in shown.strip("[]").split(","))
    assert lo_shown == pytest.approx(low, rel=1e-3) and hi_shown == pytest.approx(high, rel=1e-3)
    assert lo_shown <= row["probability"] <= hi_shown
    start = next(i for i, ln in enumerate(lines) if ln.startswith("note: lqr/form: "))
    note = [lines[start], *itertools.takewhile(lambda ln: ln.startswith("    "),
                                               lines[start + 1:])]
    assert " ".join(ln.strip() for ln in note) == f"note: lqr/form: {long}"  # whole
    assert all(len(ln) <= 80 for ln in note)  # wrapped at the width


# ---------------------------------------------------------------- never over an input
def test_an_output_never_replaces_the_input(run_file, tmp_path, capsys):
    before = run_file.read_text()
    link = tmp_path / "link.json"
    link.symlink_to(run_file)
    for argv in (["run", str(run_file), "--json", str(run_file)],
                 ["run", str(run_file), "--json", str(link)],
                 ["run", str(run_file), "--json", str(tmp_path / "." / "p.toml")],
                 ["compare", str(run_file), "--backends", "form", "--json", str(run_file)],
                 ["compare", *CASE, "--backends", "form", "--json", str(tmp_path / "a.json"),
                  "--markdown", str(tmp_path / "a.json")]):
        assert main(argv) == 2, argv
        (line,) = _error_lines(capsys.readouterr().err)
        assert "is the input file" in line or "are one file" in line, line
    assert run_file.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.json", "p.toml"]


def test_a_write_through_a_link_goes_to_its_target_and_keeps_its_mode(run_file, tmp_path,
                                                                      capsys):
    target = tmp_path / "results" / "target.json"
    target.parent.mkdir()
    target.write_text('"old"')
    target.chmod(0o600)
    link = tmp_path / "out.json"
    link.symlink_to(target)
    assert main(["run", str(run_file), "--backends", "form", "--json", str(link)]) == 0
    capsys.readouterr()
    assert link.is_symlink() and link.resolve() == target.resolve()
    assert [r["backend"] for r in json.loads(target.read_text())] == ["form"]
    assert (target.stat().st_mode & 0o777) == 0o600
    assert sorted(p.name for p in target.parent.iterdir()) == ["target.json"]  # no temporary


# ------------------------------------------------------------------ one page per study
def _file_titled(tmp_path: Path, name: str, title: str) -> Path:
    path = tmp_path / name
    path.write_text(RUN_FILE.replace('title = "writes"', f'title = "{title}"'))
    return path


def test_two_studies_never_share_a_page(tmp_path, capsys):
    pages = tmp_path / "pages"
    for name, title in (("a.toml", "Étude"), ("b.toml", "Ètude"), ("c.toml", "two-story")):
        path = _file_titled(tmp_path, name, title)
        assert main(["run", str(path), "--backends", "form", "--html", str(pages),
                     "--html-samples", "20"]) == 0
    capsys.readouterr()
    names = sorted(p.name for p in pages.iterdir())
    assert len(names) == 3 and "run-two-story.html" in names  # a plain title keeps its name
    texts = {n: (pages / n).read_text() for n in names}
    assert sum("Étude" in t for t in texts.values()) == 1
    assert sum("Ètude" in t for t in texts.values()) == 1


def test_a_long_title_never_fails_the_page_after_the_analyses(tmp_path, capsys, monkeypatch):
    """300 characters: either the page is named (by a hash) and written, or the command
    refuses it before the first analysis."""
    calls = []
    real = _backend.Backend.analyze

    def counting(self, problem, *, seed=None):
        calls.append(self.name)
        return real(self, problem, seed=seed)

    monkeypatch.setattr(_backend.Backend, "analyze", counting)
    path = _file_titled(tmp_path, "long.toml", "x" * 300)
    code = main(["run", str(path), "--backends", "form", "--html", str(tmp_path / "pages"),
                 "--html-samples", "20"])
    err = capsys.readouterr().err
    if code == 2:
        (line,) = _error_lines(err)
        assert "too long" in line and calls == []
    else:
        assert code == 0 and calls == ["form"]
        (page,) = (tmp_path / "pages").glob("*.html")
        assert len(page.name.encode()) <= 255


# ------------------------------------------------------------- the terminal, names escaped
def test_names_on_the_terminal_are_escaped(tmp_path, capsys):
    evil = "lqr\n\x1b[31mFORGED"
    text = RUN_FILE.replace("[controllers.lqr]", '[controllers."lqr\\n\\u001b[31mFORGED"]')
    path = tmp_path / "evil.toml"
    path.write_text(text)
    code = main(["run", str(path), "--backends", "form"])
    out, err = capsys.readouterr()
    assert "\x1b" not in out + err and not any(ln.startswith("\x1b") for ln in out.splitlines())
    if code == 0:  # the name is accepted: it shows escaped, on its row
        assert "lqr\\n\\x1b[31mFORGED" in out and "\nFORGED" not in out
    else:  # refused at input, on one line
        assert code == 2 and len(err.strip().splitlines()) >= 1
    assert main(["compare", *CASE, "--backends", f"form,{evil}"]) == 2
    out, err = capsys.readouterr()
    assert "\x1b" not in err and len(err.strip().splitlines()) == 1


# ------------------------------------------------------------ pipes and Ctrl-C, subprocesses
def _command(*argv: str) -> list[str]:
    return [sys.executable, "-m", "robustrel", *argv]


@pytest.mark.slow  # a command-line subprocess
def test_a_closed_standard_output_loses_no_file_and_shows_no_traceback(run_file, tmp_path):
    out = tmp_path / "out.json"
    proc = subprocess.Popen(_command("run", str(run_file), "--json", str(out)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT)
    proc.stdout.close()  # the reader is gone before anything is printed (| head -0)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err.decode()
    assert b"Traceback" not in err and b"BrokenPipe" not in err
    assert [r["backend"] for r in json.loads(out.read_text())] == ["form", "mcs"]


@pytest.mark.slow  # command-line subprocesses
@pytest.mark.parametrize("after_s", [0.3, 1.5])
def test_ctrl_c_while_starting_is_one_line_and_130(after_s):
    """Interrupted during the imports (0.3 s) or during the parser and the registry."""
    proc = subprocess.Popen(_command("backends"), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, cwd=ROOT, text=True)
    time.sleep(after_s)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:  # it had finished before the signal came
        return
    assert "Traceback" not in err, err
    assert proc.returncode == 130 and err.strip().splitlines() == [
        "robustrel: error: interrupted"], (proc.returncode, err)


@pytest.mark.slow  # a command-line subprocess
def test_compare_a_problem_file_writes_the_comparison_report(tmp_path):
    """The 10-story building's stability with a short crude Monte Carlo: the same report as a
    built-in example's (terminal table, JSON, Markdown, HTML)."""
    example = ROOT / "examples" / "amd_building.toml"
    out, md, page = tmp_path / "c.json", tmp_path / "md" / "r.md", tmp_path / "page"
    done = subprocess.run(_command(
        "compare", str(example), "--limit-state", "stability", "--backends", "mcs",
        "--option", "mcs.max_samples=1000", "--option", "mcs.batch_size=500", "--json", str(out),
        "--markdown", str(md), "--html", str(page), "--html-samples", "20"),
        capture_output=True, text=True, cwd=ROOT, timeout=900,
        env={**os.environ, "ROBUSTREL_PROGRESS": "0"})
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("== lqg / stability ==")
    (row,) = json.loads(out.read_text())
    assert (row["controller"], row["limit_state"], row["backend"]) == ("lqg", "stability", "mcs")
    pf = rr.load_problem_file(example)
    ref = rr.analyze(pf.problem("lqg", "stability"), "mcs", seed=pf.seed, max_samples=1000,
                     batch_size=500)
    assert row["probability"] == ref.failure_probability
    assert md.is_file() and "lqg / stability" in md.read_text()
    html_page = page / "compare-amd-building.html"
    assert html_page.is_file() and "amd-building" in html_page.read_text()
    assert f"wrote {html_page}" in done.stdout


def test_compare_a_small_problem_file_with_form_sorm_and_mcs(run_file, tmp_path, capsys):
    page = tmp_path / "page"
    assert main(["compare", str(run_file), "--backends", "form,sorm,mcs", "--option",
                 "sorm.sample_check=0", "--html", str(page), "--html-samples", "20",
                 "--json", str(tmp_path / "c.json")]) == 0
    out = capsys.readouterr().out
    assert out.startswith("== lqr / rms_control ==")
    rows = json.loads((tmp_path / "c.json").read_text())
    assert [r["backend"] for r in rows] == ["form", "sorm", "mcs"]
    assert 4000 <= rows[2]["n_evaluations"] <= 4001  # the file's budget (4000 samples), kept
    assert (page / "compare-writes.html").is_file()
