"""The same seed gives the same JSON, bit for bit once timings (every key ending in ``_s``) are
removed, whether the machine is idle or loaded, and whatever the number of threads
(``ROBUSTREL_THREADS``).

Each case runs ``robustrel run`` on the active-mass-driver example three times (idle; loaded,
beside a CPU-bound process; on one thread) with one of its limit states, to keep the three runs
short: SORM on the roof drift (an RMS limit state, with its instability components searched as
a nested series system), its check sample capped at 5,000 points (the cap, like the rest of the
check, is in points); in-house importance sampling on stability with its default options.  A
quick test checks that, under a clock that says anything, nothing but the timings of a
sampling answer changes."""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

import robustrel

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "amd_building.toml"
#: The limit state each back-end's case runs.
LIMIT_STATE = {"sorm": "roof_drift", "is": "stability"}


def _without_timings(value):
    """The record with every timing (a key ending in ``_s``, but the budget option
    ``max_time_s``, which is an input) removed."""
    if isinstance(value, dict):
        return {k: _without_timings(v) for k, v in value.items()
                if not (k.endswith("_s") and k != "max_time_s")}
    if isinstance(value, list):
        return [_without_timings(v) for v in value]
    return value


def _only(limit_state: str, to: Path) -> Path:
    """The example with only ``limit_state`` (its other ``[limit_states.*]`` tables dropped,
    line by line), written to ``to``."""
    kept, table = [], ""
    for line in EXAMPLE.read_text().splitlines(keepends=True):
        if line.startswith("["):
            table = line.strip().strip("[]").strip()
        if not (table.startswith("limit_states.") and table != f"limit_states.{limit_state}"):
            kept.append(line)
    to.write_text("".join(kept))
    assert list(tomllib.loads(to.read_text())["limit_states"]) == [limit_state]
    return to


def _start(out: Path, threads: str | None, backend: str, problem: Path) -> subprocess.Popen:
    env = dict(os.environ)
    env.pop("ROBUSTREL_THREADS", None)
    if threads is not None:
        env["ROBUSTREL_THREADS"] = threads
    return subprocess.Popen(
        [sys.executable, "-m", "robustrel", "run", str(problem), "--json", str(out),
         "--seed", "11", "--backends", backend,
         *(["--option", "sorm.sample_check=5000"] if backend == "sorm" else [])],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _records(proc: subprocess.Popen, out: Path) -> object:
    _, err = proc.communicate(timeout=1800)
    assert proc.returncode == 0, err.decode()[-2000:]
    return _without_timings(json.loads(out.read_text()))


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["sorm", "is"])
def test_a_seeded_run_is_the_same_idle_loaded_and_on_one_thread(tmp_path, backend):
    problem = _only(LIMIT_STATE[backend], tmp_path / "problem.toml")
    idle = _records(_start(tmp_path / "idle.json", None, backend, problem),
                    tmp_path / "idle.json")
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:  # two runs side by side, and a CPU-bound process beside them
        loaded = _start(tmp_path / "loaded.json", None, backend, problem)
        one_thread = _start(tmp_path / "one.json", "1", backend, problem)
        loaded_records = _records(loaded, tmp_path / "loaded.json")
        one_thread_records = _records(one_thread, tmp_path / "one.json")
    finally:
        burner.kill()
        burner.wait()
    assert loaded_records == idle
    assert one_thread_records == idle


def _curved() -> robustrel.ReliabilityProblem:
    """A curved limit state, cheap to evaluate."""
    space = robustrel.ParameterSpace({"r": robustrel.normal(0, 1), "s": robustrel.normal(0, 1)})
    return robustrel.ReliabilityProblem(space, robustrel.FunctionLimitState(
        lambda r, s: 2.5 - r - 0.3 * s**2, ["r", "s"]))


@pytest.mark.parametrize("method", ["is", "mcs"])
def test_only_the_timings_of_a_sampling_answer_follow_the_clock(monkeypatch, method):
    """What the slow test removes from a record is all that a clock changes in it: an answer
    under a clock that ticks 30 s at every reading is the same once its timings are gone."""
    options = {"max_samples": 20_000} if method == "mcs" else {}
    quick = robustrel.analyze(_curved(), method, seed=4, **options).to_dict()
    ticks = itertools.count()
    monkeypatch.setattr(time, "perf_counter", lambda: 30.0 * next(ticks))
    slow = robustrel.analyze(_curved(), method, seed=4, **options).to_dict()
    assert slow != quick  # (the timings differ)
    assert _without_timings(slow) == _without_timings(quick)
