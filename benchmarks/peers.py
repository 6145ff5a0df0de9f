"""robustrel against OpenTURNS on the nine SDOF cases of Spencer et al. (1994), Tables 4-6.

Every analysis goes through a :class:`robustrel.ReliabilityProblem` built afresh for the run
(``robustrel.paper.spencer1994.sdof_problem``), so both tools are charged by the same
counter for every limit-state point they ask for, and no run inherits another's warm start.
``robustrel.analyze(problem, name, seed=0)`` is timed around the call; each analysis is run
``--repeat`` times (7), each time on a fresh problem, and the shortest wall time is kept (as
``timeit`` does: on a shared machine a single run can take three times as long, and slow
spells last seconds), after checking that every repeat gave the same answer and count.
``--malloc-top-pad MB`` asks glibc
(``mallopt(M_TOP_PAD)``) to keep that much free memory at the top of the heap, for both tools
alike: robustrel's many small NumPy temporaries otherwise make the heap shrink and grow again,
and the page faults make its wall times vary by up to 3x from run to run (OpenTURNS' hardly
move); off by default, so that the default numbers are what a user's process sees.

Printed: one row per case with evaluations and wall time of every method of both tools, then a
summary with the median evaluations of FORM+SORM per tool, the wall-time ratio robustrel SORM /
OpenTURNS SORM summed over the nine cases, and how many answers are *right*, i.e. within 1 % of
the paper's SORM reliability index (Tables 4-6).

Last, importance sampling (``robustrel.analyze(problem, "is", seed=0, target_cov=0.1)``) on the
three-story state-feedback building's stability (p ~ 1.7e-11), with its evaluations counted
design-point search included.

Run ``python benchmarks/peers.py [--json FILE]``; OpenTURNS is skipped when not installed.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from machine_info import machine  # benchmarks/machine_info.py, next to this script
from scipy import stats

import robustrel
from robustrel.errors import AnalysisError
from robustrel.paper import spencer1994 as sp

#: (tool, back-end) pairs; the method is the part after the tool prefix.
ROBUSTREL_METHODS = ("form", "sorm", "is")
OPENTURNS_METHODS = ("openturns-form", "openturns-sorm", "openturns-is", "openturns-subset")
#: Tables of the paper holding each limit state's SORM reliability index.
TABLES = {"stability": "table4_stability", "rms_displacement": "table5_rms_displacement",
          "rms_control": "table6_rms_control"}
#: Relative tolerance on beta for an answer to count as right.
RIGHT_TOLERANCE = 0.01


def set_top_pad(megabytes: float) -> None:
    """``mallopt(M_TOP_PAD, megabytes)`` through glibc (a no-op elsewhere, with a note)."""
    try:
        libc = ctypes.CDLL("libc.so.6")
        ok = libc.mallopt(-2, int(megabytes * 1024 * 1024))  # M_TOP_PAD = -2
    except OSError:
        ok = 0
    print(f"malloc top pad {megabytes:g} MB: {'set' if ok else 'not available here'}")


def have_openturns() -> bool:
    """Whether OpenTURNS and robustrel's OpenTURNS back-ends are available."""
    try:
        import openturns  # noqa: F401
    except ImportError:
        return False
    return "openturns-form" in robustrel.backends()


def paper_beta(case: str) -> float:
    """The paper's SORM reliability index of ``case`` ("limit_state/controller")."""
    limit_state, controller = case.split("/")
    return float(sp.reference()["sdof"][TABLES[limit_state]][controller]["beta"])


def run_one(limit_state: str, controller: str, backend: str, seed: int,
            options: dict[str, Any] | None = None) -> dict[str, Any]:
    """One analysis of one case with one back-end, on a fresh counted problem.

    Parameters
    ----------
    limit_state, controller : str
        The SDOF case.
    backend : str
        Registered back-end name.
    seed : int
        Seed handed to ``robustrel.analyze``.
    options : dict, optional
        Options of the back-end.

    Returns
    -------
    dict
        The record: case, tool, method, beta (the answer: for design-point methods the
        series over every design point found), beta_design_point (the most probable design
        point's own index, the quantity the paper tabulates; None for sampling methods),
        n_evaluations, wall_s, status.
    """
    problem = sp.sdof_problem(controller, limit_state)
    tool = "openturns" if backend.startswith("openturns-") else "robustrel"
    method = backend.removeprefix("openturns-")
    t0 = time.perf_counter()
    point = None
    try:
        result = robustrel.analyze(problem, backend, seed=seed, **(options or {}))
    except AnalysisError as exc:  # no answer; keep what was spent
        wall = time.perf_counter() - t0
        part = exc.result
        beta = float(part.beta) if part is not None and np.isfinite(part.beta) else None
        n = int(part.method_evaluations) if part is not None else problem.n_evaluations
        status = f"failed: {str(exc)[:80]}"
    else:
        wall = time.perf_counter() - t0
        beta = float(result.beta) if np.isfinite(result.beta) else None
        # the method's own evaluations: both tools get the same checks (their count is apart,
        # in diagnostics["checks"])
        n, status = int(result.method_evaluations), result.status
        if result.design_points and method in ("form", "sorm"):
            # most probable first; its own probability (SORM or FORM)
            point = float(-stats.norm.ppf(result.design_points[0].probability))
    return {"case": f"{limit_state}/{controller}", "tool": tool, "method": method,
            "beta": beta, "beta_design_point": point, "n_evaluations": n,
            "wall_s": round(wall, 4), "status": status}


def rare_event(seed: int, target_cov: float = 0.1) -> dict[str, Any]:
    """Importance sampling on a p ~ 1e-11 event.

    The event is the instability of the three-story building under the state-feedback LQG
    controller (gamma = 200); Table 8 gives the series probability 1.635e-11.

    Parameters
    ----------
    seed : int
        Seed handed to ``robustrel.analyze``.
    target_cov : float
        Coefficient of variation at which sampling stops.

    Returns
    -------
    dict
        Probability, its CoV, evaluations (design-point search included, as counted), wall time.
    """
    problem = sp.threedof_problem("state_feedback_g200", "stability")
    t0 = time.perf_counter()
    res = robustrel.analyze(problem, "is", seed=seed, target_cov=target_cov)
    wall = time.perf_counter() - t0
    d = res.diagnostics
    return {"case": "3dof stability/state_feedback_g200", "tool": "robustrel", "method": "is",
            "target_cov": target_cov, "failure_probability": float(res.failure_probability),
            "beta": float(res.beta), "cov": float(d.get("cov", float("nan"))),
            "n_evaluations": int(res.method_evaluations),
            "design_point_evaluations": int(d.get("design_point_evaluations", 0)),
            "n_samples": int(d.get("n_samples", 0)), "wall_s": round(wall, 4),
            "status": res.status,
            "paper_series_p": float(sp.reference()["three_dof"]["table8_stability"]
                                    ["state_feedback_g200"]["series"]["p"])}


def is_right(record: dict[str, Any]) -> bool:
    """Whether a record lies within 1 % of the paper's SORM beta.

    The paper tabulates one design point per case (PROBAN's most probable one), so a
    design-point method is judged on its most probable point's own index; a sampling method
    on its answer.  Where a design-point method finds further points, its series answer
    (``beta``) is the better estimate of the truth and may differ from the paper's value.
    """
    beta = record.get("beta_design_point")
    if beta is None:
        beta = record["beta"]
    ref = paper_beta(record["case"])
    return beta is not None and abs(beta - ref) <= RIGHT_TOLERANCE * abs(ref)


def summarize(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Median FORM+SORM evaluations per tool, the summed SORM wall-time ratio, right answers.

    Parameters
    ----------
    records : sequence of dict
        The records of :func:`run_one`.

    Returns
    -------
    dict
        ``median_form_sorm_evaluations`` per tool (the median over the 18 FORM and SORM runs
        of each tool), ``median_sorm_evaluations`` (over the 9 SORM runs, each a FORM search
        followed by the curvatures), ``sorm_wall_ratio`` (robustrel SORM / OpenTURNS SORM,
        wall times summed over the cases; None without OpenTURNS), ``form_sorm_wall_ratio``
        (the same for FORM plus SORM), and ``right`` per tool and method (answers within 1 %
        of the paper).
    """
    tools = sorted({r["tool"] for r in records})
    out: dict[str, Any] = {"median_form_sorm_evaluations": {}, "median_sorm_evaluations": {},
                           "right": {}}
    for tool in tools:
        for key, methods in (("median_form_sorm_evaluations", ("form", "sorm")),
                             ("median_sorm_evaluations", ("sorm",))):
            n = [r["n_evaluations"] for r in records
                 if r["tool"] == tool and r["method"] in methods]
            out[key][tool] = float(statistics.median(n)) if n else None
        for method in dict.fromkeys(r["method"] for r in records if r["tool"] == tool):
            mine = [r for r in records if r["tool"] == tool and r["method"] == method]
            out["right"][f"{tool} {method}"] = f"{sum(map(is_right, mine))}/{len(mine)}"

    def wall(tool: str, methods: Sequence[str]) -> float:
        return sum(r["wall_s"] for r in records if r["tool"] == tool and r["method"] in methods)

    if "openturns" in tools:
        out["sorm_wall_ratio"] = wall("robustrel", ["sorm"]) / wall("openturns", ["sorm"])
        out["form_sorm_wall_ratio"] = (wall("robustrel", ["form", "sorm"])
                                       / wall("openturns", ["form", "sorm"]))
    else:
        out["sorm_wall_ratio"] = out["form_sorm_wall_ratio"] = None
    return out


def format_tables(records: Sequence[dict[str, Any]], summary: dict[str, Any]) -> str:
    """Plain-text tables: beta (with * when right), evaluations and wall time side by side."""
    cases = list(dict.fromkeys(r["case"] for r in records))
    columns = list(dict.fromkeys((r["tool"], r["method"]) for r in records))
    by = {(r["case"], r["tool"], r["method"]): r for r in records}
    heads = [("rr" if t == "robustrel" else "ot") + " " + m for t, m in columns]
    lines = []
    for title, cell in (
        ("beta, the answer (series over the design points found)", lambda r: (
            "-" if r["beta"] is None else f"{r['beta']:.3f} ")),
        ("beta compared with the paper: the most probable design point's own (design-point "
         "methods), the answer (sampling); * = within 1 %", lambda r: (
             "-" if (r.get("beta_design_point") or r["beta"]) is None else
             f"{(r.get('beta_design_point') or r['beta']):.3f}"
             f"{'*' if is_right(r) else ' '}")),
        ("limit-state evaluations", lambda r: f"{r['n_evaluations']}"),
        ("wall time (s)", lambda r: f"{r['wall_s']:.3f}"),
    ):
        lines.append(title)
        extra = ["paper"] if title.startswith("beta") else []
        lines.append(f"{'case':<26}" + "".join(f"{h:>13}" for h in extra + heads))
        for case in cases:
            row = [f"{paper_beta(case):.3f} "] if extra else []
            row += [cell(by[(case, t, m)]) if (case, t, m) in by else "n/a" for t, m in columns]
            lines.append(f"{case:<26}" + "".join(f"{c:>13}" for c in row))
        lines.append("")
    bad = [r for r in records if r["status"] != "converged"]
    if bad:
        lines.append("not converged:")
        lines += [f"  {r['case']:<24} {r['tool']:<10} {r['method']:<7} {r['status']}" for r in bad]
        lines.append("")
    lines.append("summary")
    for tool, med in summary["median_form_sorm_evaluations"].items():
        lines.append(f"  median evaluations, {tool:<10}: {med:g} over the FORM and SORM runs, "
                     f"{summary['median_sorm_evaluations'][tool]:g} over the SORM runs")
    if summary["sorm_wall_ratio"] is not None:
        lines.append(f"  wall time robustrel SORM / OpenTURNS SORM (sum of {len(cases)} cases): "
                     f"{summary['sorm_wall_ratio']:.2f}")
        lines.append(f"  wall time robustrel FORM+SORM / OpenTURNS FORM+SORM (sum):       "
                     f"{summary['form_sorm_wall_ratio']:.2f}")
    else:
        lines.append("  OpenTURNS not run: no wall-time ratio")
    lines.append("  right (the paper's quantity within 1 % of its SORM beta): "
                 + ", ".join(f"{k} {v}" for k, v in summary["right"].items()))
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
    parser.add_argument("--json", metavar="FILE", help="write the records and summary here")
    parser.add_argument("--seed", type=int, default=0, help="seed of every analysis (0)")
    parser.add_argument("--no-openturns", action="store_true", help="skip OpenTURNS")
    parser.add_argument("--robustrel-options", type=json.loads, default={}, metavar="JSON",
                        help="options of robustrel's form and sorm back-ends, e.g. "
                        "'{\"n_probes\": 0}' (their defaults unless given)")
    parser.add_argument("--no-rare-event", action="store_true",
                        help="skip importance sampling on the p ~ 1e-11 three-story case")
    parser.add_argument("--malloc-top-pad", type=float, default=0.0, metavar="MB",
                        help="glibc M_TOP_PAD for this process, both tools alike (off)")
    parser.add_argument("--repeat", type=int, default=7,
                        help="runs of each analysis, shortest wall time kept (7)")
    parser.add_argument("--cases", nargs="*", metavar="LS/CONTROLLER",
                        help="subset of cases, e.g. stability/kalman (all nine by default)")
    args = parser.parse_args(argv)
    if args.malloc_top_pad > 0:
        set_top_pad(args.malloc_top_pad)

    backends = list(ROBUSTREL_METHODS)
    if args.no_openturns:
        print("OpenTURNS skipped (--no-openturns)")
    elif have_openturns():
        backends += OPENTURNS_METHODS
    else:
        print("OpenTURNS is not installed: robustrel only (pip install openturns)")
    cases = [(ls, c) for ls in sp.SDOF_LIMIT_STATES for c in sp.SDOF_CONTROLLERS]
    if args.cases:
        wanted = set(args.cases)
        cases = [(ls, c) for ls, c in cases if f"{ls}/{c}" in wanted]
    for backend in ("form", "openturns-form") if len(backends) > 3 else ("form",):
        run_one("stability", "lqr", backend, args.seed)  # warm-up: imports, first calls
    records = []
    t0 = time.perf_counter()
    for ls, c in cases:
        # the repeats go round the tools (tool after tool, then again), so that a slow
        # spell of the machine, which can last seconds on a shared virtual one, falls on
        # every tool's runs alike instead of on all the runs of one of them
        runs_of: dict[str, list[dict[str, Any]]] = {b: [] for b in backends}
        for _ in range(max(1, args.repeat)):
            for backend in backends:
                opts = args.robustrel_options if backend in ("form", "sorm") else None
                runs_of[backend].append(run_one(ls, c, backend, args.seed, opts))
        for backend in backends:
            runs = runs_of[backend]
            rec = min(runs, key=lambda r: r["wall_s"])
            same = {(r["beta"], r["n_evaluations"], r["status"]) for r in runs}
            if len(same) > 1:
                raise SystemExit(f"{ls}/{c} {backend}: repeats differ: {sorted(map(str, same))}")
            rec["wall_s_repeats"] = [r["wall_s"] for r in runs]
            records.append(rec)
            print(f"  {rec['case']:<24} {rec['tool']:<10} {rec['method']:<7} "
                  f"beta={rec['beta'] if rec['beta'] is None else round(rec['beta'], 4)!s:<8} "
                  f"n={rec['n_evaluations']:<7} {rec['wall_s']:.3f}s {rec['status'][:40]}",
                  file=sys.stderr, flush=True)
    total = time.perf_counter() - t0
    summary = summarize(records)
    print(format_tables(records, summary))
    rare = None
    if not args.no_rare_event:
        rare = rare_event(args.seed)
        print(f"\nrare event: {rare['case']}, robustrel IS, target CoV {rare['target_cov']:g}: "
              f"p = {rare['failure_probability']:.4g} (paper {rare['paper_series_p']:.4g}), "
              f"CoV {rare['cov']:.3f}, {rare['n_evaluations']} evaluations "
              f"({rare['design_point_evaluations']} design-point search + "
              f"{rare['n_samples']} samples), {rare['wall_s']:.2f} s, {rare['status']}")
        total = time.perf_counter() - t0
    print(f"\ntotal benchmark time {total:.1f} s")
    if args.json:
        doc = {"benchmark": "peers", "machine": machine(), "seed": args.seed,
               "repeat": args.repeat, "malloc_top_pad_mb": args.malloc_top_pad,
               "robustrel_options": args.robustrel_options, "right_tolerance": RIGHT_TOLERANCE,
               "records": records, "summary": summary, "rare_event_is": rare,
               "total_s": round(total, 2)}
        Path(args.json).write_text(json.dumps(doc, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
