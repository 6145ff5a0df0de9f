"""Executors, chunked sampling and checkpoints: the same answer on any executor, in any order
of finishing, after a worker dies, and after a kill and a resume."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import robustrel
from robustrel.errors import ModelError
from robustrel.execution.checkpoints import Checkpoint
from robustrel.execution.chunks import chunk_seed
from robustrel.execution.executors import Executor, ProcessExecutor, SerialExecutor

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
from chunked_problems import linear_problem  # noqa: E402
from problem_texts import SDOF_LQR, SDOF_STABILITY_AND_RMS_CONTROL  # noqa: E402

#: A budget of 20 chunks of 1,000 points (p = 6.2e-3 needs more: every chunk is used) and a
#: looser target for IS, which stops early.
MCS = {"max_samples": 20_000, "batch_size": 1_000, "stop_early": False}
IS = {"max_samples": 4_000, "batch_size": 250, "target_cov": 0.05}


#: What depends on the executor: the chunks finished past the stop, which workers computed
#: while the last chunk needed was running, are counted as evaluations.
SPECULATIVE = ("n_evaluations", "n_discarded_chunks")


def _without_timings(result: robustrel.ReliabilityResult, drop: tuple[str, ...] = ()) -> dict:
    """The result's JSON without its timings (every key ending in ``_s``) and ``drop``."""
    def strip(v):
        if isinstance(v, dict):
            return {k: strip(x) for k, x in v.items() if not k.endswith("_s") and k not in drop}
        if isinstance(v, list):
            return [strip(x) for x in v]
        return v
    return strip(json.loads(result.to_json()))


class ShuffledExecutor(Executor):
    """Every task here, its values given back in a shuffled order."""

    name = "shuffled"
    workers = 4
    in_process = True

    def map_unordered(self, task, shared, items):
        done = [(i, task(shared, item)) for i, item in enumerate(items)]
        random.Random(7).shuffle(done)
        yield from done


def test_a_chunk_seed_is_the_child_spawn_gives():
    root = np.random.SeedSequence(2024)
    children = np.random.SeedSequence(2024).spawn(5)
    for i in (0, 3, 4):
        assert np.array_equal(chunk_seed(root, i).generate_state(4),
                              children[i].generate_state(4))


@pytest.mark.parametrize("method, options", [("mcs", MCS), ("is", IS)])
def test_the_order_chunks_finish_in_changes_nothing(method, options):
    problem = linear_problem()
    serial = robustrel.analyze(problem, method, seed=4, **options)
    shuffled = robustrel.analyze(problem, method, seed=4, executor=ShuffledExecutor(),
                                 **options)
    assert _without_timings(serial, SPECULATIVE) == _without_timings(shuffled, SPECULATIVE)
    chunk = options["batch_size"]  # (this executor computed every chunk before giving any)
    assert shuffled.n_evaluations >= (serial.n_evaluations
                                      + chunk * shuffled.diagnostics["n_discarded_chunks"])
    assert serial.failure_probability == pytest.approx(6.21e-3, rel=0.3)


@pytest.mark.parametrize("method, options", [("mcs", MCS), ("is", IS)])
def test_local_processes_give_the_serial_answer(method, options):
    problem = linear_problem()
    serial = robustrel.analyze(problem, method, seed=9, **options)
    forked = robustrel.analyze(problem, method, seed=9, executor=ProcessExecutor(2), **options)
    assert _without_timings(serial, SPECULATIVE) == _without_timings(forked, SPECULATIVE)
    chunk = options["batch_size"]  # the workers' evaluations are counted, none lost
    assert forked.n_evaluations == (serial.n_evaluations
                                    + chunk * forked.diagnostics["n_discarded_chunks"])


def test_a_local_worker_that_dies_costs_only_its_chunk(tmp_path):
    marker = tmp_path / "killed"
    serial = robustrel.analyze(linear_problem(), "mcs", seed=2, **MCS)
    hurt = robustrel.analyze(linear_problem(kill_marker=str(marker)), "mcs", seed=2,
                             executor=ProcessExecutor(2), **MCS)
    assert marker.exists()  # a worker did die
    assert hurt.failure_probability == serial.failure_probability
    assert hurt.diagnostics["n_chunks"] == serial.diagnostics["n_chunks"]


def test_the_serial_executor_is_the_default():
    assert isinstance(robustrel.make_executor(), SerialExecutor)
    with pytest.raises(ModelError, match="unknown executor 'threads'"):
        robustrel.make_executor("threads")
    with pytest.raises(ModelError, match="workers must be a whole number"):
        robustrel.make_executor("processes", workers=0)


# ---------------------------------------------------------------------------- Dask
@pytest.fixture(scope="module")
def dask_executor():
    pytest.importorskip("distributed")
    executor = robustrel.make_executor("dask", workers=2)
    yield executor
    executor.close()


@pytest.mark.parametrize("method, options", [("mcs", MCS), ("is", IS)])
def test_two_local_dask_workers_give_the_serial_answer(dask_executor, method, options):
    problem = linear_problem()
    serial = robustrel.analyze(problem, method, seed=11, **options)
    dask = robustrel.analyze(problem, method, seed=11, executor=dask_executor, **options)
    assert dask_executor.workers == 2
    assert _without_timings(serial, SPECULATIVE) == _without_timings(dask, SPECULATIVE)
    assert dask.n_evaluations == (serial.n_evaluations
                                  + options["batch_size"] * dask.diagnostics["n_discarded_chunks"])


def test_a_dask_worker_killed_mid_run_changes_nothing(dask_executor, tmp_path):
    marker = tmp_path / "killed"
    serial = robustrel.analyze(linear_problem(), "mcs", seed=5, **MCS)
    hurt = robustrel.analyze(linear_problem(kill_marker=str(marker)), "mcs", seed=5,
                             executor=dask_executor, **MCS)
    assert marker.exists()  # a worker died in its first chunk; Dask ran that chunk again
    assert _without_timings(hurt) == _without_timings(serial)  # (MCS here uses every chunk)


# ---------------------------------------------------------------------------- checkpoints
RESUMABLE = """
import json, sys
sys.path.insert(0, {tests!r})
import robustrel
from chunked_problems import linear_problem
r = robustrel.analyze(linear_problem(pause_s=0.05, log={log!r}), "mcs", seed=3,
                      checkpoint={checkpoint!r}, max_samples=20_000, batch_size=500,
                      stop_early=False)
open({out!r}, "w").write(r.to_json())
"""


def _chunk_lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()[1:] if line.strip()]


def test_a_killed_run_resumes_from_its_checkpoint_and_computes_no_chunk_twice(tmp_path):
    ckpt, out = tmp_path / "run.ckpt", tmp_path / "result.json"
    first_log, second_log = tmp_path / "first.log", tmp_path / "second.log"
    script = tmp_path / "run.py"
    env = {**os.environ, "ROBUSTREL_PROGRESS": "0"}

    def run(log: Path) -> subprocess.Popen:
        script.write_text(RESUMABLE.format(tests=str(HERE), log=str(log), checkpoint=str(ckpt),
                                           out=str(out)))
        return subprocess.Popen([sys.executable, str(script)], env=env)

    proc = run(first_log)
    deadline = time.monotonic() + 120
    while (not ckpt.exists() or len(_chunk_lines(ckpt)) < 6) and time.monotonic() < deadline:
        assert proc.poll() is None, "the run ended before it was killed"
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    written = {line["index"] for line in _chunk_lines(ckpt)}
    assert 6 <= len(written) < 40 and not out.exists()
    assert run(second_log).wait(timeout=300) == 0
    resumed = json.loads(out.read_text())

    lines = _chunk_lines(ckpt)
    indices = [line["index"] for line in lines]
    assert sorted(indices) == list(range(40))  # every chunk written once: none computed twice
    def chunk_calls(log: Path) -> list[str]:  # (not the fingerprint's and the checks' points)
        return [line for line in log.read_text().splitlines() if line.startswith("500 ")]

    first_points = set(chunk_calls(first_log))  # one line per chunk begun
    second_points = chunk_calls(second_log)
    assert len(second_points) == 40 - len(written)  # the resumed run computed only the rest
    unfinished = len(first_points) - len(written)  # begun before the kill, never written
    assert len(first_points.intersection(second_points)) == unfinished

    whole = robustrel.analyze(linear_problem(), "mcs", seed=3, max_samples=20_000,
                              batch_size=500, stop_early=False)
    expected = _without_timings(whole)
    got = _without_timings(robustrel.ReliabilityResult.from_json(out.read_text()))
    assert got == expected  # the uninterrupted run's answer, its bookkeeping and CDF included
    assert resumed["failure_probability"] == whole.failure_probability


def test_a_checkpoint_of_another_run_is_refused_and_names_the_difference(tmp_path):
    ckpt = tmp_path / "c.ckpt"
    problem = linear_problem()
    robustrel.analyze(problem, "mcs", seed=1, checkpoint=ckpt, **MCS)
    again = robustrel.analyze(problem, "mcs", seed=1, checkpoint=ckpt, **MCS)  # all restored
    assert again.failure_probability == robustrel.analyze(problem, "mcs", seed=1,
                                                          **MCS).failure_probability
    with pytest.raises(ModelError, match=r"belongs to another run \(seed: the file's 1, this "
                                         r"run's 2\)"):
        robustrel.analyze(problem, "mcs", seed=2, checkpoint=ckpt, **MCS)
    other = robustrel.ReliabilityProblem(
        problem.space, robustrel.FunctionLimitState(lambda x, y: 2.0 - x + 0.0 * y, ["x", "y"]),
        name="linear")
    with pytest.raises(ModelError, match="problem: the file's"):
        robustrel.analyze(other, "mcs", seed=1, checkpoint=ckpt, **MCS)
    head, *rest = ckpt.read_text().splitlines()
    header = json.loads(head)
    header["identity"]["version"] = "0.0.1"
    ckpt.write_text("\n".join([json.dumps(header), *rest]) + "\n")
    with pytest.raises(ModelError, match=r"version: the file's '0\.0\.1'"):
        robustrel.analyze(problem, "mcs", seed=1, checkpoint=ckpt, **MCS)
    with pytest.raises(ModelError, match="a checkpoint needs a seed"):
        robustrel.analyze(problem, "mcs", checkpoint=tmp_path / "d.ckpt", **MCS)


def test_a_torn_last_line_is_dropped_and_a_damaged_file_refused(tmp_path):
    ckpt = tmp_path / "c.ckpt"
    problem = linear_problem()
    whole = robustrel.analyze(problem, "mcs", seed=1, checkpoint=ckpt, **MCS)
    text = ckpt.read_text()
    ckpt.write_text(text[: len(text) - 40])  # the last chunk's line cut short
    assert robustrel.analyze(problem, "mcs", seed=1, checkpoint=ckpt,
                             **MCS).failure_probability == whole.failure_probability
    lines = ckpt.read_text().splitlines()
    ckpt.write_text("\n".join([lines[0], "{not json", *lines[1:]]) + "\n")
    with pytest.raises(ModelError, match="line 2, is not a chunk"):
        robustrel.analyze(problem, "mcs", seed=1, checkpoint=ckpt, **MCS)
    (tmp_path / "x.ckpt").write_text("hello\n")
    with pytest.raises(ModelError, match="is not a robustrel checkpoint"):
        Checkpoint(tmp_path / "x.ckpt", {"seed": 1})


# ---------------------------------------------------------------------------- sweeps
SWEEP_FILE = """\
title = "sweep-test"
""" + SDOF_LQR + SDOF_STABILITY_AND_RMS_CONTROL + """
[backends.form]

[backends.is]

[backends.mcs]
max_samples = 6000
batch_size = 600
"""


def _run_json(tmp_path: Path, name: str, *extra: str) -> list[dict]:
    from robustrel.cli import main

    path = tmp_path / "sweep.toml"
    path.write_text(SWEEP_FILE)
    out = tmp_path / name
    assert main(["run", str(path), "--json", str(out), *extra]) == 0
    def strip(v):
        if isinstance(v, dict):
            return {k: strip(x) for k, x in v.items() if not k.endswith("_s")}
        if isinstance(v, list):
            return [strip(x) for x in v]
        return v
    return strip(json.loads(out.read_text()))


@pytest.mark.parametrize("extra", [("--workers", "2"), ("--executor", "processes",
                                                        "--workers", "2")])
def test_run_on_two_workers_writes_the_serial_json(tmp_path, extra):
    if "processes" not in extra:
        pytest.importorskip("distributed")
    serial = _run_json(tmp_path, "serial.json")
    parallel = _run_json(tmp_path, "parallel.json", *extra)
    assert [(r["controller"], r["limit_state"], r["backend"]) for r in parallel] == [
        (r["controller"], r["limit_state"], r["backend"]) for r in serial]  # the file's order
    assert parallel == serial
    assert len(serial) == 6 and all(r["status"] == "converged" or r["backend"] == "mcs"
                                    for r in serial)


def test_run_resumes_from_its_checkpoint_and_refuses_another_seed(tmp_path, capsys):
    from robustrel.cli import main

    ckpt = tmp_path / "run.ckpt"
    first = _run_json(tmp_path, "first.json", "--checkpoint", str(ckpt))
    lines = len(ckpt.read_text().splitlines())
    again = _run_json(tmp_path, "again.json", "--checkpoint", str(ckpt))
    assert again == first and len(ckpt.read_text().splitlines()) == lines  # nothing recomputed
    assert main(["run", str(tmp_path / "sweep.toml"), "--seed", "3", "--checkpoint",
                 str(ckpt)]) != 0
    assert "seed: the file's 0, this run's 3" in capsys.readouterr().err
    analyses = [json.loads(line) for line in ckpt.read_text().splitlines()[1:]]
    assert sum(a["section"].startswith("analysis/") for a in analyses) == 6
    parallel = _run_json(tmp_path, "parallel.json", "--workers", "2", "--executor", "processes",
                         "--checkpoint", str(ckpt))
    assert parallel == first and len(ckpt.read_text().splitlines()) == lines  # all restored
    fresh = tmp_path / "fresh.ckpt"
    assert _run_json(tmp_path, "p2.json", "--workers", "2", "--executor", "processes",
                     "--checkpoint", str(fresh)) == first  # a parallel run records its analyses
    assert _run_json(tmp_path, "p3.json", "--checkpoint", str(fresh)) == first


class _Hangs(robustrel.plugin.Backend):
    """Never answers (until its deadline kills it)."""

    name = "hangs_test"
    method = "MCS"
    capabilities = robustrel.plugin.Capabilities()

    def _analyze(self, problem, rng):
        time.sleep(3600)


def test_compare_as_tasks_gives_the_serial_rows_and_a_hung_task_costs_only_its_row():
    from robustrel.compare import compare, compare_cases
    from robustrel.plugin import get_registry

    problems = {("a", "linear"): linear_problem(), ("b", "linear"): linear_problem()}
    names = ("form", "mcs")
    made = [get_registry().create(n) for n in names]
    serial = {key: compare(p, [get_registry().create(n) for n in names], seed=0,
                           case={"case": key[0]}) for key, p in problems.items()}
    tasks = list(compare_cases(problems, [*made, _Hangs()], executor=ProcessExecutor(2),
                               cases={k: {"case": k[0]} for k in problems}, seed=0,
                               timeout_s=5.0))
    assert [key for key, _ in tasks] == list(problems)  # the cases in their order

    def plain(row):
        return {k: v for k, v in row.to_dict().items() if k != "wall_s"}

    for key, rows in tasks:
        assert [r.backend for r in rows] == [*names, "hangs_test"]
        assert [plain(r) for r in rows[:2]] == [plain(r) for r in serial[key]]
        assert rows[2].status == "error" and "hangs_test" in rows[2].message
