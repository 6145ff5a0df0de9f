"""The command line as a new user first tries it: ``--version``; ``run`` taking ``--seed`` and
``--option`` as ``compare`` does (one definition, the values reaching every back-end and recorded
in the results); ``--markdown`` making its folder as ``--html`` does (the README's first
``compare`` command on a fresh clone); every option's value checked at once, whatever other
options are given, before anything is computed."""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from problem_texts import SDOF_LQR

from robustrel.cli import main
from robustrel.cli.commands import _parser
from robustrel.reliability import backend as _backend

ROOT = Path(__file__).resolve().parent.parent

#: The paper's SDOF structure under its LQR gains, one limit state (p about 0.13), FORM and a
#: short crude Monte Carlo; the file's seed is 3.
RUN_FILE = """\
title = "first-use"
seed = 3
""" + SDOF_LQR + """
[limit_states.rms_control]
kind = "rms_control"
threshold = 0.055

[backends.form]
sample_check = 0

[backends.mcs]
max_samples = 3000
batch_size = 500
target_cov = 0.001
stop_early = false
"""

COMPARE = ["compare", "spencer1994-sdof", "--controller", "lqr", "--limit-state", "stability",
           "--backends", "form"]


@pytest.fixture
def run_file(tmp_path: Path) -> Path:
    path = tmp_path / "run.toml"
    path.write_text(RUN_FILE)
    return path


@pytest.fixture
def analyses(monkeypatch):
    """Records every analysis (back-end name) and lets it run."""
    calls: list[str] = []
    real = _backend.Backend.analyze

    def spy(self, problem, *, seed=None):
        calls.append(self.name)
        return real(self, problem, seed=seed)

    monkeypatch.setattr(_backend.Backend, "analyze", spy)
    return calls


def _error_line(capsys) -> str:
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert out == "" and len(lines) == 1 and lines[0].startswith("robustrel: error: "), err
    return lines[0]


# ------------------------------------------------------------------------------- 1. --version
def test_version_prints_the_installed_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"robustrel {importlib.metadata.version('robustrel')}"
    assert main(["--help"]) == 0
    assert "--version" in capsys.readouterr().out


def test_version_from_a_subprocess():
    """(Its few seconds are ``import robustrel``'s: scipy.signal and python-control.)"""
    done = subprocess.run([sys.executable, "-m", "robustrel", "--version"], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    assert done.stdout.strip() == f"robustrel {importlib.metadata.version('robustrel')}"


# ------------------------------------------------------------------ 2. run --seed and --option
def _subcommand(name: str) -> argparse.ArgumentParser:
    (sub,) = [a for a in _parser()._actions if isinstance(a, argparse._SubParsersAction)]
    return sub.choices[name]


def _action(command: str, option: str) -> argparse.Action:
    (action,) = [a for a in _subcommand(command)._actions if option in a.option_strings]
    return action


@pytest.mark.parametrize("option", ["--seed", "--option"])
def test_run_and_compare_share_one_definition(option):
    run, compare = _action("run", option), _action("compare", option)
    assert run.metavar == compare.metavar and run.nargs == compare.nargs
    assert type(run) is type(compare)
    assert run.type.__qualname__ == compare.type.__qualname__

    def without_default(text: str) -> str:
        return re.sub(r"\(default: [^)]*\)", "", text)

    assert without_default(run.help) == without_default(compare.help)


@pytest.mark.parametrize("extra", [["--seed", "-1"], ["--seed", "1.5"], ["--seed", "x"],
                                   ["--option", "mcs.max_samples"], ["--option", "=1"],
                                   ["--option", "mcs.=1"]])
def test_run_refuses_a_bad_seed_or_option_as_compare_does(run_file, capsys, analyses, extra):
    assert main(["run", str(run_file), *extra]) == 2
    from_run = _error_line(capsys)
    assert main([*COMPARE, *extra]) == 2
    from_compare = _error_line(capsys)
    assert from_run.replace("robustrel run", "") == from_compare.replace("robustrel compare", "")
    assert extra[0] in from_run and "e.g." in from_run
    assert analyses == []


def test_run_seed_and_options_reach_every_backend_and_are_recorded(run_file, tmp_path, capsys):
    out = tmp_path / "out.json"
    assert main(["run", str(run_file), "--seed", "7", "--option", "mcs.max_samples=2000",
                 "--option", "form.max_iterations=50", "--json", str(out)]) == 0
    assert "2 analyses in" in capsys.readouterr().out
    rows = {r["backend"]: r["result"] for r in json.loads(out.read_text())}
    assert sorted(rows) == ["form", "mcs"]
    assert {name: r["seed"] for name, r in rows.items()} == {"form": 7, "mcs": 7}
    assert rows["mcs"]["options"]["max_samples"] == 2000
    assert rows["mcs"]["options"]["batch_size"] == 500  # the file's, kept
    assert rows["mcs"]["diagnostics"]["n_samples"] == 2000
    assert rows["form"]["options"]["max_iterations"] == 50
    assert rows["form"]["options"]["sample_check"] == 0  # the file's, kept


def test_run_seed_changes_the_sample_and_defaults_to_the_files(run_file, tmp_path, capsys):
    answers = {}
    for seed in (None, "3", "8"):
        out = tmp_path / f"{seed}.json"
        extra = [] if seed is None else ["--seed", seed]
        assert main(["run", str(run_file), "--backends", "mcs", *extra, "--json", str(out)]) == 0
        (row,) = json.loads(out.read_text())
        answers[seed] = (row["result"]["seed"], row["probability"])
    capsys.readouterr()
    assert answers[None] == answers["3"] and answers[None][0] == 3  # the file's seed
    assert answers["8"][0] == 8 and answers["8"][1] != answers["3"][1]


def test_run_option_errors_are_compares(run_file, capsys, analyses):
    assert main(["run", str(run_file), "--option", "frm.max_iterations=5"]) == 2
    assert ("--option names back-end 'frm', which is not in this run (back-ends in the run: "
            "form, mcs)") in _error_line(capsys)
    assert main(["run", str(run_file), "--backends", "form", "--option", "mcs.max_samples=9"]
                ) == 2
    assert "not in this run (back-ends in the run: form)" in _error_line(capsys)
    assert main(["run", str(run_file), "--option", "mcs.max_samples=-5"]) == 2
    assert "back-end 'mcs' rejects its options (max_samples=-5)" in _error_line(capsys)
    assert main([*COMPARE, "--option", "form.bogus=1"]) == 2
    from_compare = _error_line(capsys)
    assert main(["run", str(run_file), "--option", "form.bogus=1"]) == 2
    assert _error_line(capsys) == from_compare
    assert analyses == []


# ----------------------------------------------------------- 3. --markdown makes its folder
def _readme_markdown_command() -> list[str]:
    text = (ROOT / "README.md").read_text()
    (line,) = [ln for ln in text.splitlines()
               if ln.startswith("robustrel compare") and "--markdown" in ln]
    return shlex.split(line)[1:]


def test_the_readmes_first_compare_command_works_on_a_fresh_clone(tmp_path, monkeypatch, capsys):
    argv = _readme_markdown_command()
    target = Path(argv[argv.index("--markdown") + 1])
    assert not target.is_absolute() and target.parent != Path(".")
    monkeypatch.chdir(tmp_path)  # no report folder yet
    assert main([*argv, "--backends", "form"]) == 0  # (one quick back-end)
    assert (tmp_path / target).is_file()
    assert f"wrote {target}" in capsys.readouterr().out


def test_markdown_json_and_html_folders_are_checked_alike(tmp_path, capsys, analyses):
    (tmp_path / "file.txt").write_text("a file")
    missing = tmp_path / "missing" / "sub"
    for extra in (["--html", str(missing)], ["--markdown", str(missing / "r.md")],
                  ["--json", str(missing / "out.json")]):
        assert main([*COMPARE, *extra]) == 2
        assert f"directory {tmp_path / 'missing'} does not exist" in _error_line(capsys)
    for extra in (["--html", str(tmp_path / "file.txt")],
                  ["--markdown", str(tmp_path / "file.txt" / "r.md")]):
        assert main([*COMPARE, *extra]) == 2
        assert "not a directory" in _error_line(capsys)
    assert main([*COMPARE, "--markdown", "report/"]) == 2
    assert "--markdown report/: names a folder; give a file's name, e.g. --markdown " \
           "report/report.md" in _error_line(capsys)
    assert analyses == []


# ------------------------------------------------- 4. every value checked at once, always
def _bad_values(run_file: Path, tmp: Path) -> list[tuple[list[str], str]]:
    run = ["run", str(run_file)]
    html = ["--html", str(tmp / "page")]
    return [
        ([*run, "--html-samples", "1"], "--html-samples must be an integer of at least 2"),
        ([*run, *html, "--html-samples", "1"], "--html-samples must be an integer of at least 2"),
        ([*run, "--html-samples", "many"], "got 'many'; e.g. --html-samples 2000"),
        ([*COMPARE, "--html-samples", "0"], "--html-samples must be an integer of at least 2"),
        ([*COMPARE, *html, "--html-samples", "-3"], "--html-samples"),
        ([*COMPARE, "--timeout", "0"], "--timeout must be a positive number of seconds"),
        ([*COMPARE, "--timeout", "soon"], "--timeout must be a positive number of seconds"),
        ([*COMPARE, "--seed", "-1"], "--seed must be a non-negative integer"),
        ([*COMPARE[:-2], "--backends", ""], "--backends lists no back-end"),
        ([*run, "--backends", ","], "--backends lists no back-end"),
        ([*run, "--html-samples", "300", "--backends", ","], "--backends lists"),  # no warning
        ([*run, "--json", str(tmp)], "--json"),
        ([*run, "--json", "out/"], "--json out/: names a folder"),
        (["backends", "--json", "lists/"], "--json lists/: names a folder"),
        (["reproduce", "spencer1994-sdof", "--json", "records/"], "--json records/: names"),
        (["reproduce", "spencer1994-sdof", "--method", "frm"], "unknown method 'frm'"),
    ]


def test_every_bad_value_fails_at_once_whatever_else_is_given(run_file, tmp_path, capsys,
                                                              analyses):
    for argv, words in _bad_values(run_file, tmp_path):
        assert main(argv) == 2, argv
        line = _error_line(capsys)
        assert words in line, (argv, line)
    assert analyses == []  # refused, not computed
    assert not (tmp_path / "page").exists()


def test_html_samples_without_html_is_a_warning(run_file, capsys):
    assert main(["run", str(run_file), "--backends", "form", "--html-samples", "500"]) == 0
    out, err = capsys.readouterr()
    assert "1 analysis in" in out
    assert err.strip() == ("robustrel: warning: --html-samples 500 does nothing without --html "
                           "DIR (it sizes the HTML report's figures); add --html DIR or leave "
                           "it out")


def test_figures_without_matplotlib_fail_before_computing(tmp_path, capsys, monkeypatch,
                                                          analyses):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # as if the extra were missing
    assert main(["reproduce", "spencer1994-sdof", "--figures", str(tmp_path / "fig")]) == 2
    assert "--figures needs matplotlib: install the extra with python -m pip install " \
           "'robustrel[plot]'" in _error_line(capsys)
    assert analyses == []


def test_markdown_without_matplotlib_says_so_before_computing(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    assert main([*COMPARE, "--markdown", str(tmp_path / "md" / "r.md")]) == 0
    err = capsys.readouterr().err
    assert err.index("robustrel: warning: --markdown writes the tables without their figures") \
        < err.index("comparing")
    assert [p.name for p in (tmp_path / "md").iterdir()] == ["r.md"]


def test_json_makes_its_folder_as_html_does(tmp_path, capsys):
    target = tmp_path / "new" / "backends.json"
    assert main(["backends", "--json", str(target)]) == 0
    assert target.is_file() and "form" in target.read_text()
