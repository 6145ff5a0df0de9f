"""``robustrel run FILE``: one table per limit state, JSON written atomically,
the file's back-ends replaced with --backends, every input error before anything is computed,
an interrupt keeps the finished rows; progress bars on a terminal's standard error only."""

from __future__ import annotations

import fcntl
import json
import os
import struct
import subprocess
import sys
import termios
import threading
from pathlib import Path

import pytest
from problem_texts import SDOF_LQR, SDOF_STABILITY_AND_RMS_CONTROL

import robustrel as rr
from robustrel.cli import main
from robustrel.paper import spencer1994 as sp
from robustrel.plugin import progress
from robustrel.reliability import backend as _backend

ROOT = Path(__file__).resolve().parent.parent

#: The paper's SDOF structure under its LQR gains: two limit states, FORM and a short crude
#: Monte Carlo (ten batches, so that its own bar moves).
RUN_FILE = """\
title = "run-test"
""" + SDOF_LQR + SDOF_STABILITY_AND_RMS_CONTROL + """
[backends.form]
sample_check = 0

[backends.mcs]
max_samples = 6000
batch_size = 600
target_cov = 0.001
stop_early = false
"""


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


def test_run_prints_one_table_per_limit_state_and_writes_json(run_file, tmp_path, capsys):
    out = tmp_path / "out.json"
    assert main(["run", str(run_file), "--json", str(out)]) == 0
    std = capsys.readouterr()
    assert std.err == ""  # not a terminal: no bar
    text = std.out
    assert text.index("== stability ==") < text.index("== rms_control ==")
    header = [ln for ln in text.splitlines() if ln.startswith("controller")]
    assert len(header) == 2
    assert header[0].split() == ["controller", "backend", "p", "beta", "95%", "interval",
                                 "status", "evaluations", "time_s"]
    assert "4 analyses in" in text and f"wrote {out}" in text
    rows = json.loads(out.read_text())
    assert [(r["limit_state"], r["backend"]) for r in rows] == [
        ("stability", "form"), ("stability", "mcs"), ("rms_control", "form"),
        ("rms_control", "mcs")]
    ref = rr.analyze(sp.sdof_problem("lqr", "stability"), "form", seed=0, sample_check=0)
    assert rows[0]["beta"] == ref.beta and rows[0]["status"] == "converged"
    result = rr.ReliabilityResult.from_dict(rows[0]["result"])
    assert result.beta == ref.beta and result.n_evaluations == rows[0]["n_evaluations"]
    assert rows[1]["result"]["diagnostics"]["n_samples"] == 6000
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temporary


def test_backends_replace_the_files(run_file, capsys, analyses):
    assert main(["run", str(run_file), "--backends", "form"]) == 0
    assert analyses == ["form", "form"]
    analyses.clear()
    assert main(["run", str(run_file), "--backends", "sorm"]) == 0  # its defaults
    assert analyses == ["sorm", "sorm"]
    assert "sorm" in capsys.readouterr().out


@pytest.mark.parametrize("args, words", [
    (["--backends", "form,nope"], "unknown method 'nope'"),
    (["--option", "form.bogus=1"], "back-end 'form' rejects its options (bogus=1)"),
    (["--option", "mcs.batch_size=-3"], "back-end 'mcs' rejects its options (batch_size=-3)"),
    (["--backends", " , "], "--backends lists no back-end"),
    (["--json", "/no/such/folder/out.json"], "--json /no/such/folder/out.json"),
])
def test_input_errors_are_one_line_before_anything_is_computed(run_file, capsys, analyses,
                                                               args, words):
    assert main(["run", str(run_file), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("robustrel: error: ") and words in err[0]
    assert analyses == []


def test_a_missing_file_is_a_wrong_input_one_line_and_exit_2(tmp_path, capsys):
    assert main(["run", str(tmp_path / "absent.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "absent.toml" in err[0] and "cannot read the problem file" in err[0]


def test_an_interrupt_keeps_the_finished_rows(run_file, tmp_path, capsys, monkeypatch):
    out = tmp_path / "out.json"
    out.write_text('"old"')
    real = _backend.Backend.analyze
    calls = []

    def interrupted(self, problem, *, seed=None):
        calls.append(self.name)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(self, problem, seed=seed)

    monkeypatch.setattr(_backend.Backend, "analyze", interrupted)
    assert main(["run", str(run_file), "--json", str(out)]) == 130
    std = capsys.readouterr()
    assert std.err.strip().splitlines() == [
        "robustrel: error: interrupted: 1 of 4 analyses finished; what finished is printed and "
        "written"]
    assert std.out.splitlines()[0] == "interrupted: 1 of 4 analyses"  # the top of the output
    rows = json.loads(out.read_text())
    assert [r["backend"] for r in rows] == ["form"]
    assert rows[0]["interrupted"] == "interrupted: 1 of 4 analyses"
    assert next(iter(rows[0])) == "interrupted" and "incomplete" not in rows[0]


def test_a_failing_analysis_costs_only_its_row(run_file, capsys, monkeypatch):
    real = _backend.Backend.analyze

    def failing(self, problem, *, seed=None):
        if self.name == "mcs":
            raise rr.AnalysisError("the sampler broke")
        return real(self, problem, seed=seed)

    monkeypatch.setattr(_backend.Backend, "analyze", failing)
    assert main(["run", str(run_file)]) == 1  # some analysis failed
    out, err = capsys.readouterr()
    assert out.count("note: lqr/mcs: the sampler broke") == 2
    assert "error" in out
    assert err.strip().splitlines() == ["robustrel: error: 2 of 4 analyses failed; the rows say "
                                        "why"]


def test_the_progress_hook_is_silent_off_a_terminal(capsys):
    with progress(10, "test") as bar:
        assert not bar.shown
        bar.update(3)
        bar.describe("still")
    assert capsys.readouterr().err == ""


# ------------------------------------------------------------------- terminals and pipes
def _command(path: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "robustrel", "run", str(path), *extra]


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "ROBUSTREL_PROGRESS"}
    env.update(extra)
    return env


def _in_a_terminal(cmd: list[str], env: dict[str, str], timeout: float) -> tuple[str, str, int]:
    """Run ``cmd`` with its standard error on a pseudo-terminal and its output on a pipe."""
    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 120, 0, 0))
    chunks: list[bytes] = []

    def read() -> None:
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:  # the terminal closed
                return
            if not data:
                return
            chunks.append(data)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=slave, env=env, cwd=ROOT)
    os.close(slave)
    out, _ = proc.communicate(timeout=timeout)
    reader.join(timeout=10)
    os.close(master)
    return out.decode(), b"".join(chunks).decode(errors="replace"), proc.returncode


@pytest.mark.slow  # a command-line subprocess
def test_progress_shows_in_a_terminal_and_results_go_to_the_output(run_file):
    out, terminal, code = _in_a_terminal(_command(run_file), _env(), timeout=300)
    assert code == 0, terminal
    assert "robustrel run" in terminal and "analysis" in terminal  # the steps' bar
    assert "mcs" in terminal and "sample" in terminal  # crude Monte Carlo's own bar
    assert "\r" not in out and "robustrel run" not in out
    assert out.startswith("== stability ==")
    quiet, terminal, code = _in_a_terminal(_command(run_file), _env(ROBUSTREL_PROGRESS="0"),
                                           timeout=300)
    assert code == 0 and terminal == "" and quiet.startswith("== stability ==")


@pytest.mark.slow  # a command-line subprocess
def test_in_a_pipe_only_the_results_are_printed(run_file):
    proc = subprocess.run(_command(run_file), capture_output=True, text=True, env=_env(),
                          cwd=ROOT, timeout=300)
    assert proc.returncode == 0
    assert proc.stderr == ""
    assert proc.stdout.startswith("== stability ==") and "\r" not in proc.stdout


@pytest.mark.slow  # the 10-story building's importance sampling, about two minutes
def test_the_amd_example_shows_its_progress_in_a_terminal():
    out, terminal, code = _in_a_terminal(
        _command(ROOT / "examples" / "amd_building.toml", "--backends", "is"), _env(),
        timeout=1200)
    assert code == 0, terminal
    for step in ("stability / lqg / is", "roof_drift / lqg / is", "stroke / lqg / is"):
        assert step in terminal
    assert "is:" in terminal and "sample" in terminal  # importance sampling's own bar
    assert out.startswith("== stability ==") and "\r" not in out
    assert out.count("converged") == 3


@pytest.mark.slow  # a command-line subprocess
def test_forms_searches_show_their_progress_in_a_terminal():
    out, terminal, code = _in_a_terminal(
        _command(ROOT / "examples" / "frame_rotations.toml", "--backends", "form"), _env(),
        timeout=300)
    assert code == 0, terminal
    assert "FORM: component searches" in terminal and "FORM: axis probes" in terminal
    assert "evaluations" in terminal and "strategy" in terminal
    assert out.startswith("== stability ==") and "FORM:" not in out
