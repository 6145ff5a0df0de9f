"""Limit-state throughput: batched evaluation against bare eigenvalues and a per-sample loop.

Part 1, kernels.  On the SDOF loops of Spencer et al. (1994) (Kalman filter: 10 closed-loop
states; LQR: 5) and for ``N`` physical parameter vectors drawn from Table 1 (seeded), three
rates are measured in this process:

* ``batched_per_s``: ``problem.system_g_x`` on the whole batch (the series-system value:
  ``-max Re lambda`` for ``stability``, through :meth:`Stability.max_real_part`; the logarithmic
  RMS margin for ``rms_response`` on ``x`` and ``rms_control``, through the modal H2 formula),
  closed-loop assembly included;
* ``bare_eigvals_per_s``: ``np.linalg.eigvals`` on the same stacked closed-loop matrices,
  assembled before the clock starts: the physical limit of any eigenvalue-based kernel;
* ``loop_per_s``: the same ``problem.system_g_x`` called once per sample in a Python loop, timed
  on a subsample and scaled;
* ``batched_single_thread_per_s``: ``batched_per_s`` with ``ROBUSTREL_THREADS=1`` (the batched
  kernels run their blocks on every CPU by default; ``threads`` records how many).

Part 2, scaling.  ``ShearBuilding(n)`` for n = 1, 3, 10, 30, 100 stories (m = 5.6, c = 2.6,
k = 5034 per story, the three-story building's first-story values) under velocity feedback of
floor 1, ``StaticGain([[-g]], sensors=("v1",))``, through a third-order Pade delay with
tau ~ N(0.020, 0.002) s; the gain is half the gain that destabilises the loop at the mean, so
every building has the same margin.  Random: every story's m, c, k and tau (10 % CoV, 3n + 1
variables; ``--random first`` keeps only story 1 and tau random).  Measured: batched stability
evaluations per second (N scaled down with the state dimension) and one FORM stability
analysis (``robustrel.analyze(problem, "form", **options)``) with its wall time and evaluation
count, then the least-squares exponent of cost against the number of states (log-log).

Run ``python benchmarks/throughput.py [--n 100000] [--max-stories 100] [--json FILE]``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from machine_info import machine  # benchmarks/machine_info.py, next to this script
from scipy.optimize import brentq

import robustrel as rr
from robustrel.errors import AnalysisError
from robustrel.paper import spencer1994 as sp

#: Benchmark kernel -> SDOF limit state.
KERNELS = {"stability": "stability", "rms_response": "rms_displacement",
           "rms_control": "rms_control"}
#: SDOF controllers measured (closed-loop states: kalman 10, lqr 5).
CONTROLLERS = ("kalman", "lqr")
#: Stories of the scaling section.
STORIES = (1, 3, 10, 30, 100)
#: FORM options of the scaling section: the mode the loop destabilises has the smallest
#: linearised index at the mean for every building (checked in the output: the design point's
#: mode), so two components are searched; probes, saddle check and directional check are off.
FORM_CAPS = {"max_components": 2, "n_probes": 0, "n_directions": 0, "saddle_check": False}
#: Story values of the scaling buildings (inch, lbf, s) and the delay.
STORY = {"m": 5.6, "c": 2.6, "k": 5034.0}
TAU = 0.020
COV = 0.10


def best_time(fn: Callable[[], Any], repeat: int) -> float:
    """Smallest wall time (s) of ``repeat`` calls of ``fn`` (timeit's convention)."""
    best = np.inf
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


# ---------------------------------------------------------------------- part 1: kernels
def measure_kernel(controller: str, kernel: str, n: int, loop_n: int, repeat: int,
                   seed: int) -> dict[str, Any]:
    """Batched, bare-eigvals and per-sample-loop rates of one kernel on one SDOF loop.

    Parameters
    ----------
    controller : str
        SDOF controller (``kalman`` or ``lqr``).
    kernel : str
        ``stability``, ``rms_response`` or ``rms_control``.
    n : int
        Batch size.
    loop_n : int
        Samples evaluated one at a time (the loop rate is scaled from them).
    repeat : int
        Repetitions of each batched timing (the best is kept).
    seed : int
        Seed of the parameter sample.

    Returns
    -------
    dict
        kernel, n_states, n_samples, batched_per_s, loop_per_s, bare_eigvals_per_s,
        ratio_to_bare, ratio_to_loop.
    """
    problem = sp.sdof_problem(controller, KERNELS[kernel])
    _, x = problem.space.sample(n, np.random.default_rng(seed))
    batched = best_time(lambda: problem.system_g_x(x), repeat)
    with single_thread():
        batched_1 = best_time(lambda: problem.system_g_x(x), repeat)
    A = problem.limit_state.loop.assemble(problem.space.as_mapping(x)).A  # before the clock
    bare = best_time(lambda: np.linalg.eigvals(A), repeat)
    sub = x[: min(loop_n, n)]
    for row in sub[:10]:  # warm-up
        problem.system_g_x(row[None, :])
    t0 = time.perf_counter()
    one = np.array([problem.system_g_x(row[None, :])[0] for row in sub])
    looped = time.perf_counter() - t0
    ref = problem.system_g_x(sub)
    if not np.allclose(one, ref, rtol=1e-8, atol=1e-12, equal_nan=True):
        raise RuntimeError(f"{kernel}/{controller}: loop and batch disagree")
    rec = {"kernel": kernel, "n_states": int(A.shape[1]), "n_samples": int(n),
           "batched_per_s": n / batched, "loop_per_s": len(sub) / looped,
           "bare_eigvals_per_s": n / bare, "threads": kernel_threads(),
           "batched_single_thread_per_s": n / batched_1}
    rec["ratio_to_bare"] = rec["batched_per_s"] / rec["bare_eigvals_per_s"]
    rec["ratio_to_loop"] = rec["batched_per_s"] / rec["loop_per_s"]
    rec["single_thread_ratio_to_bare"] = (rec["batched_single_thread_per_s"]
                                          / rec["bare_eigvals_per_s"])
    rec["single_thread_ratio_to_loop"] = (rec["batched_single_thread_per_s"]
                                          / rec["loop_per_s"])
    return rec


def kernel_threads() -> int:
    """The threads robustrel's batched kernels run on: ``ROBUSTREL_THREADS``, else the CPUs."""
    return int(os.environ.get("ROBUSTREL_THREADS") or os.cpu_count() or 1)


@contextlib.contextmanager
def single_thread() -> Iterator[None]:
    """Run robustrel's batched kernels on one thread (``ROBUSTREL_THREADS=1``) inside."""
    old = os.environ.get("ROBUSTREL_THREADS")
    os.environ["ROBUSTREL_THREADS"] = "1"
    try:
        yield
    finally:
        if old is None:
            del os.environ["ROBUSTREL_THREADS"]
        else:
            os.environ["ROBUSTREL_THREADS"] = old


def format_kernels(records: Sequence[dict[str, Any]], loop_n: int) -> str:
    """Plain-text table of the kernel records."""
    t = records[0]["threads"] if records else 1
    head = (f"{'kernel':<14}{'states':>7}{'N':>9}{'batch 1t/s':>12}{f'batch {t}t/s':>12}"
            f"{'bare eig/s':>12}{'loop/s':>10}{'1t/bare':>9}{f'{t}t/bare':>9}"
            f"{'1t/loop':>9}{f'{t}t/loop':>9}")
    lines = [f"part 1: samples per second (loop rate from {loop_n} samples one at a time; "
             f"batched on 1 thread and on {t}; bare eigvals is NumPy's, on one thread)", head]
    for r in records:
        lines.append(f"{r['kernel']:<14}{r['n_states']:>7}{r['n_samples']:>9}"
                     f"{r['batched_single_thread_per_s']:>12,.0f}{r['batched_per_s']:>12,.0f}"
                     f"{r['bare_eigvals_per_s']:>12,.0f}{r['loop_per_s']:>10,.0f}"
                     f"{r['single_thread_ratio_to_bare']:>9.2f}{r['ratio_to_bare']:>9.2f}"
                     f"{r['single_thread_ratio_to_loop']:>8.1f}x{r['ratio_to_loop']:>8.1f}x")
    return "\n".join(lines)


# ---------------------------------------------------------------------- part 2: scaling
def building_space(n_stories: int, all_random: bool) -> rr.ParameterSpace:
    """Parameter space of an ``n_stories`` building: 10 % CoV on tau and on every story.

    Only story 1 is random unless ``all_random``; ``k_c`` and ``alpha`` are fixed.
    """
    s = rr.ShearBuilding(n_stories)
    params: dict[str, Any] = {}
    for names, key in ((s.mass_names, "m"), (s.damping_names, "c"), (s.stiffness_names, "k")):
        mu = STORY[key]
        for i, name in enumerate(names):
            random = all_random or i == 0
            params[name] = rr.normal(mu, COV * mu) if random else rr.deterministic(mu)
    params["k_c"] = rr.deterministic(2124.0)
    params["alpha"] = rr.deterministic(36.0)
    params["tau"] = rr.normal(TAU, COV * TAU)
    return rr.ParameterSpace(params)


def building_loop(n_stories: int, gain: float) -> rr.ClosedLoop:
    """Velocity feedback ``u = gain * v1`` (adds damping) through a Pade delay."""
    return rr.ClosedLoop(rr.ShearBuilding(n_stories),
                         rr.StaticGain([[-gain]], sensors=("v1",)), rr.Delay("tau", order=3))


def critical_gain(n_stories: int, space: rr.ParameterSpace) -> float:
    """The velocity-feedback gain that destabilises the loop at the mean parameters."""
    means = {k: np.array([v]) for k, v in zip(space.names, space.means, strict=True)}

    def margin(g: float) -> float:
        return float(rr.Stability(building_loop(n_stories, g)).max_real_part(means)[0])

    return float(brentq(margin, 1e-4, 0.5, xtol=1e-8))


def measure_building(n_stories: int, *, all_random: bool, form_options: dict[str, Any],
                     n_base: int, repeat: int, seed: int) -> dict[str, Any]:
    """Batched stability throughput and one FORM analysis of an ``n_stories`` building.

    Parameters
    ----------
    n_stories : int
    all_random : bool
        Every story random (else story 1 and tau).
    form_options : dict
        Options of the ``form`` back-end.
    n_base : int
        Batch size for the 5-state building; larger ones get ``n_base * (5 / states)**2``
        (at least 200).
    repeat : int
        Repetitions of the batched timing.
    seed : int
        Seed of the parameter sample.

    Returns
    -------
    dict
        The scaling record.
    """
    space = building_space(n_stories, all_random)
    gain = 0.5 * critical_gain(n_stories, space)
    loop = building_loop(n_stories, gain)
    problem = rr.ReliabilityProblem(space, rr.Stability(loop), name=f"building-{n_stories}")
    states = loop.n_states
    n = int(min(n_base, max(200, n_base * (5.0 / states) ** 2)))
    _, x = space.sample(n, np.random.default_rng(seed))
    batched = best_time(lambda: problem.system_g_x(x), repeat)
    A = loop.assemble(space.as_mapping(x)).A
    bare = best_time(lambda: np.linalg.eigvals(A), repeat)
    fresh = rr.ReliabilityProblem(space, rr.Stability(loop), name=f"building-{n_stories}")
    t0 = time.perf_counter()
    try:
        res = rr.analyze(fresh, "form", **form_options)
        status, beta, n_eval = res.status, float(res.beta), int(res.n_evaluations)
        mode = res.design_points[0].label.split(":")[0] if res.design_points else ""
        freq = res.design_points[0].details.get("frequency_hz") if res.design_points else None
    except AnalysisError as exc:
        part = exc.result
        status, beta, mode, freq = f"failed: {str(exc)[:60]}", float("nan"), "", None
        n_eval = int(part.n_evaluations) if part is not None else fresh.n_evaluations
    wall = time.perf_counter() - t0
    return {"stories": n_stories, "n_states": states, "n_random": space.n_random,
            "n_components": problem.n_components, "gain": gain, "n_samples": n,
            "stability_per_s": n / batched, "bare_eigvals_per_s": n / bare,
            "form_wall_s": wall, "form_n_evaluations": n_eval, "form_beta": beta,
            "form_status": status, "form_mode": mode, "form_mode_hz": freq}


def exponent(states: Sequence[float], cost: Sequence[float]) -> float:
    """Least-squares slope of ``log cost`` against ``log states``."""
    if len(states) < 2:
        return float("nan")
    return float(np.polyfit(np.log(states), np.log(cost), 1)[0])


def format_scaling(records: Sequence[dict[str, Any]], fits: dict[str, float],
                   form_options: dict[str, Any]) -> str:
    """Plain-text table of the scaling records and the fitted exponents."""
    lines = [f"part 2: ShearBuilding(n), velocity feedback at half the critical gain; FORM "
             f"options {form_options or 'defaults'}",
             f"{'stories':>7}{'states':>7}{'rand':>5}{'comp':>5}{'N':>7}{'stab/s':>10}"
             f"{'bare/s':>10}{'ratio':>7}{'FORM s':>9}{'evals':>7}{'s/eval':>9}"
             f"{'beta':>8}  status, mode"]
    for r in records:
        per = r["form_wall_s"] / max(r["form_n_evaluations"], 1)
        lines.append(f"{r['stories']:>7}{r['n_states']:>7}{r['n_random']:>5}"
                     f"{r['n_components']:>5}{r['n_samples']:>7}{r['stability_per_s']:>10,.0f}"
                     f"{r['bare_eigvals_per_s']:>10,.0f}"
                     f"{r['stability_per_s'] / r['bare_eigvals_per_s']:>7.2f}"
                     f"{r['form_wall_s']:>9.2f}{r['form_n_evaluations']:>7}{per:>9.4f}"
                     f"{r['form_beta']:>8.4f}  {r['form_status']}, {r['form_mode']}")
    lines.append("fitted cost exponents (log-log least squares against states): "
                 + ", ".join(f"{k} {v:.2f}" for k, v in fits.items()))
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print the tables and optionally write JSON.

    Parameters
    ----------
    argv : sequence of str, optional
        Command-line arguments (``sys.argv[1:]`` by default).

    Returns
    -------
    int
        Exit status.
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=float, default=1e5, help="batch size of part 1 (1e5)")
    parser.add_argument("--loop-n", type=int, default=2000,
                        help="samples of the per-sample loop (2000)")
    parser.add_argument("--repeat", type=int, default=3, help="repetitions, best kept (3)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the samples (0)")
    parser.add_argument("--max-stories", type=int, default=100,
                        help="largest building of part 2 (100); 0 skips part 2")
    parser.add_argument("--scaling-n", type=int, default=20_000,
                        help="batch size of part 2 for the 1-story building (20000)")
    parser.add_argument("--random", choices=("all", "first"), default="all",
                        help="part 2: every story's m, c, k random (all: 3n + 1 variables, "
                        "the default) or story 1's only (first: 4 variables)")
    parser.add_argument("--form-options", type=json.loads, default=dict(FORM_CAPS),
                        metavar="JSON", help=f"options of the form back-end in part 2 "
                        f"(default {json.dumps(FORM_CAPS)}; '{{}}' for the defaults)")
    parser.add_argument("--skip-kernels", action="store_true", help="part 2 only")
    parser.add_argument("--json", metavar="FILE", help="write the records here")
    args = parser.parse_args(argv)
    n = int(args.n)
    info = machine()
    print(f"machine: {info['cpu']}, {info['nproc']} CPUs, numpy {info['numpy']}, "
          f"scipy {info['scipy']}, robustrel {info['robustrel_commit']}, "
          f"env {info['environment'] or '{}'}")
    t_start = time.perf_counter()
    kernels = []
    if not args.skip_kernels:
        for controller in CONTROLLERS:
            for kernel in KERNELS:
                kernels.append(measure_kernel(controller, kernel, n, args.loop_n, args.repeat,
                                              args.seed))
        print(format_kernels(kernels, args.loop_n))
        print()
    scaling = []
    if args.max_stories >= 1:  # warm-up: plugin loading and first calls are not timed
        measure_building(1, all_random=True, form_options=args.form_options, n_base=200,
                         repeat=1, seed=args.seed)
    for stories in (s for s in STORIES if s <= args.max_stories):
        t0 = time.perf_counter()
        scaling.append(measure_building(stories, all_random=args.random == "all",
                                        form_options=args.form_options,
                                        n_base=args.scaling_n, repeat=args.repeat,
                                        seed=args.seed))
        print(f"  {stories} stories done in {time.perf_counter() - t0:.1f} s", flush=True)
    fits = {}
    if scaling:
        st = [r["n_states"] for r in scaling]
        fits = {"FORM wall time": exponent(st, [r["form_wall_s"] for r in scaling]),
                "FORM time per evaluation": exponent(
                    st, [r["form_wall_s"] / max(r["form_n_evaluations"], 1) for r in scaling]),
                "batched time per stability evaluation": exponent(
                    st, [1.0 / r["stability_per_s"] for r in scaling]),
                "bare eigvals time": exponent(st, [1.0 / r["bare_eigvals_per_s"]
                                                   for r in scaling])}
        print(format_scaling(scaling, fits, args.form_options))
    total = time.perf_counter() - t_start
    print(f"\ntotal benchmark time {total:.1f} s")
    if args.json:
        doc = {"benchmark": "throughput", "machine": info, "seed": args.seed,
               "loop_n": args.loop_n, "repeat": args.repeat, "records": kernels,
               "scaling": {"records": scaling, "exponents": fits,
                           "form_options": args.form_options, "random": args.random,
                           "max_stories": args.max_stories},
               "total_s": round(total, 2)}
        Path(args.json).write_text(json.dumps(doc, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
