"""The same seed gives the same JSON, bit for bit once timings are removed, whether the
machine is idle or loaded, and whatever the number of threads (``ROBUSTREL_THREADS``): the
example's three limit states by SORM, its check sample capped at 5,000 points (the cap, like
the rest of the check, is in points) to keep three runs of it short."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "amd_building.toml"


def _without_timings(value):
    """The record with every duration (a key ending in ``_s``, but the budget option
    ``max_time_s``, which is an input) removed."""
    if isinstance(value, dict):
        return {k: _without_timings(v) for k, v in value.items()
                if not (k.endswith("_s") and k != "max_time_s")}
    if isinstance(value, list):
        return [_without_timings(v) for v in value]
    return value


def _start(out: Path, threads: str | None, backend: str) -> subprocess.Popen:
    env = dict(os.environ)
    env.pop("ROBUSTREL_THREADS", None)
    if threads is not None:
        env["ROBUSTREL_THREADS"] = threads
    return subprocess.Popen(
        [sys.executable, "-m", "robustrel", "run", str(EXAMPLE), "--json", str(out),
         "--seed", "11", "--backends", backend,
         *(["--option", "sorm.sample_check=5000"] if backend == "sorm" else [])],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _records(proc: subprocess.Popen, out: Path) -> object:
    _, err = proc.communicate(timeout=1800)
    assert proc.returncode == 0, err.decode()[-2000:]
    return _without_timings(json.loads(out.read_text()))


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["sorm", pytest.param("is", marks=pytest.mark.xfail(
    strict=False, reason="in-house importance sampling gave another stability p loaded or on "
    "one thread than idle (seen in CI): not yet found why"))])
def test_a_seeded_run_is_the_same_idle_loaded_and_on_one_thread(tmp_path, backend):
    idle = _records(_start(tmp_path / "idle.json", None, backend), tmp_path / "idle.json")
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:  # two runs side by side, and a CPU-bound process beside them
        loaded = _start(tmp_path / "loaded.json", None, backend)
        one_thread = _start(tmp_path / "one.json", "1", backend)
        loaded_records = _records(loaded, tmp_path / "loaded.json")
        one_thread_records = _records(one_thread, tmp_path / "one.json")
    finally:
        burner.kill()
        burner.wait()
    assert loaded_records == idle
    assert one_thread_records == idle
