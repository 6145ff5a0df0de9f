"""Every input of ``run``, ``compare`` and ``reproduce`` is checked before the first analysis:
each back-end is built with its ``--option`` values (an unknown back-end, an unknown option,
a value it refuses), each output path; a wrong one is one line, exit status 2, no analysis run
(counted: every back-end's ``_analyze`` records its calls in a file, which a forked worker
writes too) and no file written.  The exit status is documented (``--help`` and the CLI
reference) and is what the commands return."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from problem_texts import SDOF_LQR

from robustrel.cli import main
from robustrel.reliability import registry as reg

ROOT = Path(__file__).resolve().parent.parent
CASE = ["spencer1994-sdof", "--controller", "lqr", "--limit-state", "rms_control"]

RUN_FILE = """\
title = "options-checked"
""" + SDOF_LQR + """
[limit_states.rms_control]
kind = "rms_control"
threshold = 0.055

[backends.form]
sample_check = 0

[backends.sorm]
sample_check = 0
"""


@pytest.fixture
def run_file(tmp_path: Path) -> Path:
    path = tmp_path / "p.toml"
    path.write_text(RUN_FILE)
    return path


@pytest.fixture
def analyses(monkeypatch, tmp_path):
    """Every call of any registered back-end's ``_analyze``, in this process or in a forked
    worker: a list of the back-ends' names, read from the file the calls append to."""
    log = tmp_path / "analyses.log"
    log.write_text("")
    registry = reg.get_registry()
    for name in registry.names():
        cls = registry.get(name)
        real = cls.__dict__.get("_analyze")
        if real is None:  # inherited: the parent's spy counts it
            continue

        def spy(self, problem, rng, _real=real):
            with open(log, "a") as fh:
                fh.write(f"{self.name}\n")
            return _real(self, problem, rng)

        monkeypatch.setattr(cls, "_analyze", spy)
    return lambda: log.read_text().split()


def _one_error(capsys) -> str:
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert out == "", out
    assert len(lines) == 1 and lines[0].startswith("robustrel: error: "), err
    assert "Traceback" not in err
    return lines[0]


def _refused(argv, tmp_path, capsys, analyses, words):
    outputs = ["--json", str(tmp_path / "out.json"), "--html", str(tmp_path / "page")]
    assert main([*argv, *outputs]) == 2
    line = _one_error(capsys)
    assert words in line, line
    assert analyses() == []  # nothing analysed
    assert not (tmp_path / "out.json").exists() and not (tmp_path / "page").exists()
    return line


@pytest.mark.parametrize("option, words", [
    ("sorm.formula=bogus", "back-end 'sorm' rejects its options (formula='bogus'): unknown "
                           "SORM formula 'bogus'"),
    ("form.no_such_key=1", "back-end 'form' rejects its options (no_such_key=1)"),
    ("mcs.max_samples=-5", "back-end 'mcs' rejects its options (max_samples=-5)"),
    ("frm.max_iterations=5", "--option names back-end 'frm', which is not in this run"),
])
def test_compare_refuses_a_bad_option_before_any_analysis(option, words, tmp_path, capsys,
                                                          analyses):
    _refused(["compare", *CASE, "--backends", "form,sorm,mcs", "--option", option], tmp_path,
             capsys, analyses, words)


def test_compare_with_every_backend_builds_them_all_first(tmp_path, capsys, analyses):
    """No --backends: every registered back-end, each built before the first is run."""
    _refused(["compare", *CASE, "--option", "sorm.formula=bogus"], tmp_path, capsys, analyses,
             "unknown SORM formula 'bogus'")


def test_an_unknown_backend_is_refused_before_any_analysis(tmp_path, capsys, analyses,
                                                           run_file):
    for argv in (["compare", *CASE, "--backends", "form,nope"],
                 ["run", str(run_file), "--backends", "form,nope"],
                 ["compare", str(run_file), "--backends", "sorm,nope"]):
        _refused(argv, tmp_path, capsys, analyses, "unknown method 'nope'")
    assert main(["reproduce", "spencer1994-sdof", "--method", "nope",
                 "--json", str(tmp_path / "r.json")]) == 2
    assert "unknown method 'nope'" in _one_error(capsys)
    assert analyses() == [] and not (tmp_path / "r.json").exists()


@pytest.mark.parametrize("command", ["run", "compare"])
def test_a_problem_files_backends_and_options_are_checked_alike(command, run_file, tmp_path,
                                                                capsys, analyses):
    extra = [] if command == "run" else ["--backends", "form,sorm"]
    _refused([command, str(run_file), *extra, "--option", "sorm.formula=bogus"], tmp_path,
             capsys, analyses, "unknown SORM formula 'bogus'")
    _refused([command, str(run_file), *extra, "--option", "form.bogus=1"], tmp_path, capsys,
             analyses, "back-end 'form' rejects its options (bogus=1)")


def test_an_output_path_is_checked_before_any_analysis(tmp_path, capsys, analyses, run_file):
    (tmp_path / "file.txt").write_text("a file")
    bad = [(["--json", str(tmp_path / "no" / "such" / "out.json")], "does not exist"),
           (["--markdown", str(tmp_path / "file.txt" / "r.md")], "not a directory"),
           (["--html", str(tmp_path / "file.txt")], "not a directory")]
    for extra, words in bad:
        for argv in (["compare", *CASE, "--backends", "form"], ["run", str(run_file)]):
            if extra[0] == "--markdown" and argv[0] == "run":
                continue
            assert main([*argv, *extra]) == 2
            assert words in _one_error(capsys)
    assert main(["reproduce", "spencer1994-sdof", "--figures", str(tmp_path / "file.txt")]) == 2
    assert "not a directory" in _one_error(capsys)
    assert analyses() == []


def test_a_correct_command_does_analyse(tmp_path, capsys, analyses, run_file):
    """(The spy counts: the same command, with good options, runs its analyses.)"""
    assert main(["compare", *CASE, "--backends", "form,sorm", "--timeout", "120",
                 "--option", "sorm.formula=breitung"]) == 0
    assert sorted(set(analyses())) == ["form", "sorm"]
    capsys.readouterr()


# --------------------------------------------------------------------------- exit status
def _help(argv) -> str:
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main([*argv, "--help"]) == 0
    return out.getvalue()


EXIT_LINES = [r"0\s+every analysis answered", r"1\s+an analysis failed",
              r"2\s+a wrong input", r"130\s+interrupted \(Ctrl-C\)"]


@pytest.mark.parametrize("argv", [[], ["run"], ["compare"], ["reproduce"]])
def test_help_states_the_exit_status(argv):
    text = _help(argv)
    assert "exit status:" in text
    for pattern in EXIT_LINES:
        assert re.search(pattern, text), (argv, pattern)


def test_the_cli_reference_states_the_exit_status():
    text = (ROOT / "docs" / "reference" / "cli.md").read_text()
    section = text.split("## Exit status", 1)[1].split("\n## ", 1)[0]
    for code, words in (("0", "every analysis answered"), ("1", "an analysis failed"),
                        ("2", "wrong input"), ("130", "Ctrl-C")):
        assert re.search(rf"\| `{code}` \|[^\n]*{words}", section), code


@pytest.fixture
def raising_backend():
    from robustrel.plugin import Backend, Capabilities, hookimpl

    class Raises(Backend):
        name = "raises_exit_test"
        method = "FORM"
        capabilities = Capabilities()

        def __init__(self) -> None:
            pass

        def _analyze(self, problem, rng):
            raise ZeroDivisionError("deliberately broken")

    class Plugin:
        @hookimpl
        def robustrel_register_backends(self, registry):
            registry.add(Raises)

    reg.reset()
    reg.register_plugin(Plugin(), name="exit_status_tests")
    yield
    reg.reset()


def test_exit_status_is_1_when_an_analysis_failed_and_0_when_all_answered(
        tmp_path, capsys, raising_backend, run_file):
    out = tmp_path / "out.json"
    assert main(["compare", *CASE, "--backends", "form,raises_exit_test", "--timeout", "60",
                 "--json", str(out)]) == 1
    std = capsys.readouterr()
    assert std.err.strip().splitlines()[-1] == ("robustrel: error: 1 of 2 analyses failed; "
                                                "the rows say why")
    rows = json.loads(out.read_text())
    assert [r["status"] for r in rows] == ["converged", "error"]
    assert "deliberately broken" in rows[1]["message"]
    assert main(["compare", *CASE, "--backends", "form"]) == 0
    assert main(["run", str(run_file), "--backends", "raises_exit_test"]) == 1
    assert "ZeroDivisionError: deliberately broken" in capsys.readouterr().out
    assert main(["run", str(run_file), "--backends", "form"]) == 0
