"""Isolated plugins and command-line discipline.

A broken plugin costs only itself; a back-end that hangs, crashes or returns garbage costs only
its own row of ``compare``; every CLI error is one line with a non-zero status, found before
anything is computed; every file is written atomically; an interrupt keeps the finished rows.
"""

from __future__ import annotations

import importlib.metadata
import json
import math
import multiprocessing
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import robustrel
from robustrel.cli import main
from robustrel.compare import ComparisonRow, compare
from robustrel.paper import spencer1994 as sp
from robustrel.plugin import Backend, Capabilities, ReliabilityResult, hookimpl
from robustrel.reliability import registry as reg
from robustrel.reliability.records import jsonable
from robustrel.reports.atomic_files import atomic_open, atomic_write_text

CASE = ["spencer1994-sdof", "--controller", "lqr", "--limit-state", "rms_control"]


# ------------------------------------------------------------------------- test back-ends
class Quick(Backend):
    """Answers p = 0.1 at once (no evaluation)."""

    name = "quick_test"
    method = "MCS"
    capabilities = Capabilities()

    def __init__(self, *, n: int = 1) -> None:
        if not isinstance(n, int) or n < 1:
            raise ValueError(f"n must be a positive integer, got {n!r}")
        self.n = n

    def _analyze(self, problem, rng):
        return ReliabilityResult(method=self.method, backend="", status="converged",
                                 failure_probability=0.1, beta=1.2815515655446004)


class Sleepy(Quick):
    """Sleeps forever."""

    name = "sleepy_test"

    def _analyze(self, problem, rng):
        time.sleep(3600)


class Killed(Quick):
    """Its worker dies by SIGKILL."""

    name = "killed_test"

    def _analyze(self, problem, rng):
        os.kill(os.getpid(), signal.SIGKILL)


class Exits(Quick):
    """Its worker exits with status 3 without answering."""

    name = "exits_test"

    def _analyze(self, problem, rng):
        os._exit(3)


class Nothing(Quick):
    """Returns None."""

    name = "nothing_test"

    def _analyze(self, problem, rng):
        return None


class Raises(Quick):
    """Raises a bare ZeroDivisionError."""

    name = "raises_test"

    def _analyze(self, problem, rng):
        raise ZeroDivisionError("deliberately broken")


class Unsendable(Quick):
    """Returns a result whose diagnostics are not JSON."""

    name = "unsendable_test"

    def _analyze(self, problem, rng):
        return ReliabilityResult(method=self.method, backend="", status="converged",
                                 failure_probability=0.1, beta=1.2815515655446004,
                                 diagnostics={"obj": object()})


class Interrupter(Quick):
    """Sends SIGINT to the process that runs the comparison, then hangs."""

    name = "interrupter_test"

    def _analyze(self, problem, rng):
        time.sleep(0.3)
        os.kill(os.getppid(), signal.SIGINT)
        time.sleep(3600)


class TinyMonteCarlo(Backend):
    """Crude Monte Carlo of 2000 points: no design point."""

    name = "tinymc_test"
    method = "MCS"
    capabilities = Capabilities(series_systems=True)
    sample_check = 0  # a crude sample itself: no check sample, as for 'mcs'

    def __init__(self) -> None:
        pass

    def _analyze(self, problem, rng):
        g = problem.system_g_u(rng.standard_normal((2000, problem.n_random)))
        p = float(np.clip(np.mean(g <= 0), 1e-4, 1 - 1e-4))
        return ReliabilityResult(method=self.method, backend="", status="not_converged",
                                 failure_probability=p, beta=float(-robustrel.plugin.
                                                                   standard_normal.ppf(p)))


TEST_BACKENDS = (Quick, Sleepy, Killed, Exits, Nothing, Raises, Unsendable, Interrupter,
                 TinyMonteCarlo)


class _TestPlugin:
    @hookimpl
    def robustrel_register_backends(self, registry):
        for cls in TEST_BACKENDS:
            registry.add(cls)


@pytest.fixture
def test_backends():
    """The back-ends above, registered at run time; the registry is rebuilt afterwards."""
    reg.reset()
    reg.register_plugin(_TestPlugin(), name="cli_discipline_tests")
    yield reg.get_registry()
    reg.reset()


@pytest.fixture(scope="module")
def problem():
    return sp.sdof_problem("lqr", "rms_control")


# ------------------------------------------------------------------------- broken plugins
BROKEN_MODULES = {
    "rr_import_raises": ("raise RuntimeError('boom at import')", "RuntimeError: boom at import"),
    "rr_syntax_error": ("def (:", "SyntaxError"),
    "rr_exits": ("import sys\nsys.exit('no thanks')", "SystemExit: no thanks"),
    "rr_hook_raises": (textwrap.dedent("""
        from robustrel.plugin import Backend, hookimpl

        class Half(Backend):
            name = "half_registered"
            def _analyze(self, problem, rng):
                raise AssertionError

        @hookimpl
        def robustrel_register_backends(registry):
            registry.add(Half)
            raise ValueError("hook exploded")
        """), "ValueError: hook exploded"),
}


@pytest.fixture
def broken_plugins(monkeypatch, tmp_path):
    """The real entry points plus one per module of BROKEN_MODULES."""
    for module, (source, _) in BROKEN_MODULES.items():
        (tmp_path / f"{module}.py").write_text(source)
    monkeypatch.syspath_prepend(str(tmp_path))
    real = importlib.metadata.entry_points
    fakes = [importlib.metadata.EntryPoint(name=m, value=m, group=reg.ENTRY_POINT_GROUP)
             for m in BROKEN_MODULES]

    def entry_points(**kw):
        eps = list(real(**kw))
        return eps + fakes if kw.get("group") == reg.ENTRY_POINT_GROUP else eps

    monkeypatch.setattr(importlib.metadata, "entry_points", entry_points)
    reg.reset()
    yield reg.get_registry()
    reg.reset()
    for module in BROKEN_MODULES:
        sys.modules.pop(module, None)


def test_broken_plugins_are_listed_and_the_others_work(broken_plugins, capsys):
    broken = broken_plugins.broken()
    for module, (_, error) in BROKEN_MODULES.items():
        assert error in broken[module], (module, broken)
        assert broken_plugins.skipped()[module].startswith("broken: ")
    assert "half_registered" not in broken_plugins.names()  # its hook failed: nothing kept
    assert {"form", "sorm", "mcs"} <= set(broken_plugins.names())
    res = robustrel.analyze(sp.sdof_problem("lqr", "rms_control"), "form")
    assert res.status == "converged"
    with pytest.raises(robustrel.BackendNotFoundError, match="hook exploded"):
        broken_plugins.get("half_registered")
    assert main(["backends"]) == 0
    out = capsys.readouterr().out
    assert "(broken plugin rr_import_raises: RuntimeError: boom at import)" in out
    assert "(broken plugin rr_hook_raises: ValueError: hook exploded)" in out
    assert "form" in out


# ------------------------------------------------------------------------- compare isolation
def test_a_backend_that_sleeps_forever_costs_its_timeout_and_only_its_row(problem):
    timeout = 2.0
    rows = compare(problem, [Quick(), Sleepy(), Quick(n=2)], timeout_s=timeout)
    assert [r.backend for r in rows] == ["quick_test", "sleepy_test", "quick_test"]
    assert [r.status for r in rows] == ["converged", "error", "converged"]
    assert f"timed out after {timeout:g} s" in rows[1].message
    assert rows[0].probability == rows[2].probability == 0.1
    # the row was waited for (a lower bound only: how long the kill takes depends on the load)
    assert rows[1].wall_s >= timeout
    assert not multiprocessing.active_children()  # the worker was killed and reaped


@pytest.mark.parametrize("cls, message", [
    (Killed, "worker died with signal 9 (SIGKILL)"),
    (Exits, "worker exited with code 3"),
    (Nothing, "nothing_test"),
    (Raises, "deliberately broken"),
    (Unsendable, "cannot be sent back as JSON"),
])
def test_a_crash_or_a_bad_result_costs_only_its_own_row(problem, cls, message):
    rows = compare(problem, [Quick(), cls(), robustrel.plugin.get_registry().create("form")],
                   timeout_s=60)
    by = {r.backend: r for r in rows}
    assert list(by) == ["quick_test", cls.name, "form"]
    bad = by[cls.name]
    assert bad.status == "error" and not bad.agrees and bad.probability is None
    assert message in bad.message and cls.name in bad.message
    assert by["quick_test"].status == by["form"].status == "converged"
    assert by["form"].result.n_evaluations > 0  # the result came back whole from its worker


def test_in_process_compare_turns_none_into_a_named_error_row(problem):
    rows = compare(problem, [Nothing(), Quick()])
    assert rows[0].status == "error" and "nothing_test" in rows[0].message
    assert rows[1].status == "converged"


def test_nan_is_written_as_nan_like_results_do():
    row = ComparisonRow(case={}, backend="x", method="MCS", status="failed",
                        probability=math.nan, beta=-math.inf, ci_low=math.nan, ci_high=None,
                        n_evaluations=0, wall_s=0.0, agrees=False, message="")
    d = row.to_dict()
    assert d["probability"] == "nan" == jsonable(math.nan)
    assert d["beta"] == "-inf" and d["ci_low"] == "nan" and d["ci_high"] is None
    json.dumps(d, allow_nan=False)


# ------------------------------------------------------------------------- atomic files
def test_an_interrupted_write_leaves_the_old_file(tmp_path):
    target = tmp_path / "out.json"
    target.write_text("old")
    with pytest.raises(KeyboardInterrupt), atomic_open(target) as fh:
        fh.write("half of the new")
        raise KeyboardInterrupt
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]  # no temporary file left
    atomic_write_text(target, "new")
    assert target.read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


# ------------------------------------------------------------------------- hostile CLI input
def _hostile_cases():
    """(id, argv with {tmp} for the test's folder, message on stderr)."""
    return [
        ("json-in-missing-dirs", ["compare", *CASE, "--backends", "form",
                                  "--json", "{tmp}/missing/sub/out.json"],
         "--json {tmp}/missing/sub/out.json (its folder {tmp}/missing/sub): directory "
         "{tmp}/missing does not exist"),
        ("markdown-in-missing-dirs", ["compare", *CASE, "--backends", "form",
                                      "--markdown", "{tmp}/missing/sub/r.md"],
         "--markdown {tmp}/missing/sub/r.md (its folder {tmp}/missing/sub): directory "
         "{tmp}/missing does not exist"),
        ("json-in-unwritable-dir", ["compare", *CASE, "--backends", "form",
                                    "--json", "/sys/robustrel-out.json"],
         "directory /sys is not writable"),
        ("json-is-a-directory", ["compare", *CASE, "--backends", "form", "--json", "{tmp}"],
         "--json {tmp}: is a directory"),
        ("backends-json-missing-dirs", ["backends", "--json", "{tmp}/no/sub/b.json"],
         "directory {tmp}/no does not exist"),
        ("reproduce-json-is-a-directory", ["reproduce", "spencer1994-sdof", "--json", "{tmp}"],
         "--json {tmp}: is a directory"),
        ("reproduce-figures-is-a-file", ["reproduce", "spencer1994-sdof", "--figures",
                                         "{tmp}/file.txt"],
         "--figures {tmp}/file.txt: not a directory"),
        ("misspelt-option-backend", ["compare", *CASE, "--backends", "form,sorm",
                                     "--option", "frm.max_iterations=5"],
         "--option names back-end 'frm', which is not in this run (back-ends in the run: "
         "form, sorm)"),
        ("option-value-refused-before-any-analysis", ["compare", *CASE, "--backends", "form,sorm",
                                                      "--option", "sorm.formula=bogus"],
         "back-end 'sorm' rejects its options (formula='bogus'): unknown SORM formula 'bogus'"),
        ("bad-option-value", ["compare", *CASE, "--backends", "quick_test",
                              "--option", "quick_test.n=-1"],
         "back-end 'quick_test' rejects its options (n=-1): n must be a positive integer"),
        ("option-type-error", ["compare", *CASE, "--backends", "form",
                               "--option", "form.bogus=1"],
         "back-end 'form' rejects its options (bogus=1):"),
        ("option-syntax", ["compare", *CASE, "--option", "mcs.max_samples"],
         "--option 'mcs.max_samples' must look like BACKEND.OPTION=VALUE"),
        ("unknown-backend", ["compare", *CASE, "--backends", "form,nope"],
         "unknown method 'nope'; registered back-ends:"),
        ("bad-timeout", ["compare", *CASE, "--backends", "form", "--timeout", "0"],
         "--timeout must be a positive number of seconds, got 0"),
        ("unknown-argument", ["compare", *CASE, "--bogus"],
         "unrecognized arguments: --bogus"),
        ("reproduce-3dof-without-design-points", ["reproduce", "spencer1994-3dof",
                                                  "--method", "mcs"],
         "back-end 'mcs' finds none: use --method sorm or form"),
        ("reproduce-unknown-method", ["reproduce", "spencer1994-sdof", "--method", "frm"],
         "unknown method 'frm'"),
    ]


@pytest.mark.parametrize("argv, message", [c[1:] for c in _hostile_cases()],
                         ids=[c[0] for c in _hostile_cases()])
def test_hostile_cli_input_is_one_line_before_any_computing(argv, message, tmp_path, capsys,
                                                             test_backends):
    (tmp_path / "file.txt").write_text("a file, not a folder")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("robustrel: error: "), err
    assert message.replace("{tmp}", str(tmp_path)) in lines[0]
    assert "comparing" not in err and out == ""  # nothing was computed
    assert "Traceback" not in err


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_json_in_a_read_only_dir_is_refused(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert main(["compare", *CASE, "--backends", "form", "--json", str(ro / "o.json")]) == 2
    finally:
        ro.chmod(0o700)
    assert f"directory {ro} is not writable" in capsys.readouterr().err


def test_reproduce_with_a_method_without_design_points(tmp_path, capsys, test_backends):
    out = tmp_path / "r.json"
    assert main(["reproduce", "spencer1994-sdof", "--method", "tinymc_test",
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "'tinymc_test' reports no design point" in text
    records = json.loads(out.read_text())
    for table in ("4", "5", "6"):
        mine = [r for r in records if r["table"] == table]
        assert {r["quantity"] for r in mine} == {"beta", "p"}  # no importance rows
        assert len(mine) == 2 * len(sp.SDOF_CONTROLLERS)
        assert all(0 < r["computed"] for r in mine if r["quantity"] == "p")


def test_sigint_during_compare_writes_the_finished_rows_and_exits_130(tmp_path, capsys,
                                                                      test_backends):
    out = tmp_path / "out.json"
    out.write_text('"old"')
    page = tmp_path / "page"
    code = main(["compare", *CASE, "--backends", "form,interrupter_test,sorm",
                 "--json", str(out), "--timeout", "3600", "--html", str(page),
                 "--html-samples", "20"])
    assert code == 130
    std = capsys.readouterr()
    err = std.err
    assert ("robustrel: error: interrupted: 1 of 3 analyses finished; what finished is printed "
            "and written") in err
    assert len(err.strip().splitlines()) == 2  # the 'comparing' line and the error
    assert std.out.splitlines()[0] == "interrupted: 1 of 3 analyses"
    rows = json.loads(out.read_text())
    assert [r["backend"] for r in rows] == ["form", "interrupter_test"]
    assert rows[0]["status"] == "converged"
    assert rows[1]["status"] == "error" and "interrupted" in rows[1]["message"]
    assert {r["interrupted"] for r in rows} == {"interrupted: 1 of 3 analyses"}
    (html,) = page.glob("*.html")  # the page says so too
    assert "interrupted: 1 of 3 analyses" in html.read_text()
    assert f"wrote {html}" in std.out
    assert not multiprocessing.active_children()


@pytest.mark.slow  # a command-line subprocess interrupted while Monte Carlo runs
def test_kill_int_during_cli_compare_leaves_old_or_complete_json(tmp_path):
    out = tmp_path / "out.json"
    out.write_text('"old"')
    cmd = [sys.executable, "-m", "robustrel", "compare", *CASE, "--backends", "form,mcs",
           "--option", "mcs.max_samples=100000000", "--option", "mcs.target_cov=0.0005",
           "--json", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stderr.readline()  # "comparing ...": the back-ends are running
    assert "comparing" in line, line
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    data = json.loads(out.read_text())  # the old file or a complete new one
    if data != "old":
        assert [r["backend"] for r in data] in (["form"], ["form", "mcs"])
        assert data[-1]["status"] == "error" and "interrupted" in data[-1]["message"]
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]
