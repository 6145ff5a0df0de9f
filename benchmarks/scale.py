"""What a user waits for at scale, measured in one run (issue "At scale").

Keys of ``--json FILE``:

- ``dask_speedup``: crude Monte Carlo of the 10-story active-mass-driver building
  (``robustrel.examples.amd_building``, stability, a fixed budget of chunks) on a local Dask
  cluster of 2 workers against one of 1 worker; with the serial in-process wall beside it.
- ``compare_wall_s``: ``robustrel compare spencer1994-sdof --controller kalman --limit-state
  stability`` with every back-end, ``{"serial": s, "parallel": s}`` (parallel: ``--workers 2``,
  a local Dask cluster, its start included).
- ``form_100_story_wall_s``: FORM on the stability of the 100-story building of
  ``benchmarks/throughput.py`` with default options.
- ``reproduce_wall_s``: ``robustrel reproduce spencer1994-sdof`` and ``spencer1994-3dof``,
  each in a subprocess, their sum (and each).
- ``import_s``: ``python -c "import robustrel"``, the median of 5 subprocesses.

Run ``python benchmarks/scale.py [--json FILE] [--skip KEY ...]`` on a quiet machine.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import robustrel as rr
from robustrel.examples import amd_building

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from throughput import building_loop, building_space, critical_gain  # noqa: E402

#: Crude MCS budget of the Dask measurement: 24 chunks of 2,000 points, all used (a fixed
#: budget: no early stop).
MCS = {"max_samples": 48_000, "batch_size": 2_000, "target_cov": 1e-6, "stop_early": False}


def _wall(fn: Any) -> tuple[float, Any]:
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def dask_speedup() -> dict[str, Any]:
    """Crude MCS of the 10-story building on 1 and on 2 local Dask workers."""
    problem = amd_building.problem("stability")
    serial_s, serial = _wall(lambda: rr.analyze(problem, "mcs", seed=1, **MCS))
    walls: dict[int, float] = {}
    for workers in (1, 2):
        executor = rr.make_executor("dask", workers=workers)
        try:
            rr.analyze(problem, "mcs", seed=1, executor=executor, max_samples=4_000,
                       batch_size=2_000)  # warm: the workers import robustrel
            walls[workers], res = _wall(lambda ex=executor: rr.analyze(
                problem, "mcs", seed=1, executor=ex, **MCS))
        finally:
            executor.close()
        assert res.failure_probability == serial.failure_probability
    return {"dask_speedup": walls[1] / walls[2], "dask_wall_s": walls,
            "serial_in_process_s": serial_s, "p": serial.failure_probability}


def compare_wall() -> dict[str, Any]:
    """The SDOF Kalman stability comparison with every back-end, in a subprocess."""
    cmd = [sys.executable, "-m", "robustrel", "compare", "spencer1994-sdof", "--controller",
           "kalman", "--limit-state", "stability"]
    walls = {}
    for mode, extra in (("serial", []), ("parallel", ["--workers", "2"])):
        walls[mode], proc = _wall(lambda c=cmd + extra: subprocess.run(c, capture_output=True,
                                                                        text=True))
        if proc.returncode not in (0, 1):
            raise RuntimeError(proc.stderr[-2000:])
    return {"compare_wall_s": walls}


def form_100_story() -> dict[str, Any]:
    """FORM, default options, on the stability of the 100-story building."""
    space = building_space(100, all_random=False)
    loop = building_loop(100, 0.5 * critical_gain(100, space))
    problem = rr.ReliabilityProblem(space, rr.Stability(loop), name="building-100")
    wall, res = _wall(lambda: rr.analyze(problem, "form"))
    return {"form_100_story_wall_s": wall, "form_100_story": {
        "status": res.status, "beta": res.beta, "n_evaluations": res.n_evaluations,
        "check_evaluations": res.diagnostics.get("checks", {}).get("evaluations")}}


def reproduce_wall() -> dict[str, Any]:
    """Both reproductions, each in a subprocess."""
    each = {}
    for example in ("spencer1994-sdof", "spencer1994-3dof"):
        cmd = [sys.executable, "-m", "robustrel", "reproduce", example]
        each[example], proc = _wall(lambda c=cmd: subprocess.run(c, capture_output=True,
                                                                  text=True))
        if proc.returncode != 0:
            raise RuntimeError(proc.stderr[-2000:])
    return {"reproduce_wall_s": sum(each.values()), "reproduce_each_s": each}


def import_time() -> dict[str, Any]:
    """``import robustrel`` in a fresh interpreter, the median of 5."""
    walls = [_wall(lambda: subprocess.run([sys.executable, "-c", "import robustrel"],
                                          check=True))[0] for _ in range(5)]
    return {"import_s": statistics.median(walls), "import_each_s": walls}


MEASURES = {"dask_speedup": dask_speedup, "compare_wall_s": compare_wall,
            "form_100_story_wall_s": form_100_story, "reproduce_wall_s": reproduce_wall,
            "import_s": import_time}
#: The issue's targets: (key, bound, "above" or "below").
TARGETS = {"dask_speedup": (1.7, "above"), "compare_wall_s": (15.0, "below"),
           "form_100_story_wall_s": (30.0, "below"),
           "reproduce_wall_s": (10.0, "below"), "import_s": (0.8, "below")}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    parser.add_argument("--skip", nargs="*", default=[], choices=list(MEASURES))
    args = parser.parse_args(argv)
    out: dict[str, Any] = {}
    for key, measure in MEASURES.items():
        if key in args.skip:
            continue
        out.update(measure())
        value = out[key]
        shown = value if not isinstance(value, dict) else value["parallel"]
        bound = TARGETS.get(key)
        verdict = ""
        if bound:
            met = shown >= bound[0] if bound[1] == "above" else shown <= bound[0]
            verdict = f"(target {bound[1]} {bound[0]:g}: {'met' if met else 'MISSED'})"
        print(f"{key}: {shown:.3g} {verdict}", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2, default=str) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
