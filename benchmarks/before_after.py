"""Wall times of the user-visible commands, for an older source tree and this one, in one run.

A change that claims to cost nothing is checked here: the older tree (a checkout of the commit
before the change, given as ``--baseline DIR``) and the current one run the same commands, in
turn, ``--repeat`` times each, in fresh interpreters, and the shortest wall time of each is
kept (a slow spell of this shared machine then falls on both alike).  The older tree is
imported through a directory of links that maps ``robustrel`` to its ``framework/`` and
``robustrel.plugins`` to its ``plugins/``, ahead of the installed package; the installed entry
points name the same plugin modules in both trees.

The commands: ``robustrel reproduce spencer1994-sdof`` and ``spencer1994-3dof``, ``robustrel
compare spencer1994-sdof --controller kalman --limit-state stability``, and
``benchmarks/peers.py`` (with its robustrel wall time, summed over the nine SDOF cases, read
from its JSON).  With ``--records`` the reliability indices of the two reproductions are
compared as well (largest difference of any beta, and the evaluation counts).

Printed: one row per command with both wall times and their ratio (current / baseline).

Run ``python benchmarks/before_after.py --baseline DIR [--repeat 3] [--records]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
CURRENT = HERE.parent

COMMANDS: dict[str, list[str]] = {
    "reproduce spencer1994-sdof": ["reproduce", "spencer1994-sdof"],
    "reproduce spencer1994-3dof": ["reproduce", "spencer1994-3dof"],
    "compare sdof kalman stability": ["compare", "spencer1994-sdof", "--controller", "kalman",
                                      "--limit-state", "stability"],
}


def shadow(tree: Path, folder: Path) -> Path:
    """A directory in which ``robustrel`` is ``tree/framework`` and ``robustrel.plugins`` is
    ``tree/plugins`` (links), to put first on ``PYTHONPATH``."""
    pkg = folder / "robustrel"
    pkg.mkdir(parents=True)
    for entry in (tree / "framework").iterdir():
        if entry.name != "__pycache__":
            (pkg / entry.name).symlink_to(entry)
    (pkg / "plugins").symlink_to(tree / "plugins")
    return folder


def cli_module(tree: Path) -> str:
    """The module of the command line in ``tree``."""
    if (tree / "framework" / "_cli.py").exists():
        return "robustrel._cli"
    return "robustrel.cli.commands" if (tree / "framework" / "cli").is_dir() else "robustrel.cli"


def run(tree: Path, path: Path | None, args: list[str], *, script: Path | None = None,
        cwd: Path) -> tuple[float, str]:
    """Wall time and standard output of one command of ``tree`` (``path`` first on the path)."""
    env = dict(os.environ)
    if path is not None:
        env["PYTHONPATH"] = str(path)
    if script is not None:
        cmd = [sys.executable, str(script), *args]
    else:
        cmd = [sys.executable, "-c",
               f"import sys; from {cli_module(tree)} import main; sys.exit(main(sys.argv[1:]))",
               *args]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed in {tree}:\n{out.stderr[-3000:]}")
    return wall, out.stdout


def peers_robustrel_seconds(report: Path) -> float:
    """robustrel's wall time summed over the SDOF cases (SORM and FORM) in a peers.py JSON."""
    data = json.loads(report.read_text())
    rows = data["records"] if isinstance(data, dict) and "records" in data else data
    total = 0.0
    for r in rows:
        if r.get("tool") == "robustrel" and str(r.get("method", "")).lower() in ("form", "sorm"):
            total += float(r.get("wall_s", 0.0))
    return total


def compare_records(base: Path, mine: Path) -> dict[str, Any]:
    """Largest beta difference and the evaluation counts of two ``reproduce --json`` files."""
    a, b = json.loads(base.read_text()), json.loads(mine.read_text())
    worst, counts = 0.0, []
    for ra, rb in zip(a, b, strict=True):
        if ra["quantity"] != rb["quantity"] or ra["controller"] != rb["controller"]:
            raise SystemExit(f"the reproductions list different records: {ra} / {rb}")
        if ra["quantity"].startswith("beta"):
            worst = max(worst, abs(ra["computed"] - rb["computed"]))
            if "n_evaluations" in ra:
                counts.append((ra["table"], ra["controller"], ra["n_evaluations"],
                               rb.get("n_evaluations")))
    return {"largest_beta_difference": worst, "counts": counts}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline", required=True, type=Path, help="older source tree")
    parser.add_argument("--current", type=Path,
                        help="newer source tree (default: this one, as installed); give a "
                        "copy to keep working on this one while the benchmark runs")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each command (3)")
    parser.add_argument("--skip", nargs="*", default=[], help="commands to leave out")
    parser.add_argument("--records", action="store_true",
                        help="also compare the betas of both reproductions")
    parser.add_argument("--json", type=Path, help="write the table here")
    args = parser.parse_args()
    base_tree = args.baseline.resolve()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        base_path = shadow(base_tree, tmp / "shadow")
        current = (CURRENT, None)
        if args.current is not None:
            current = (args.current.resolve(), shadow(args.current.resolve(), tmp / "shadow2"))
        trees = {"baseline": (base_tree, base_path), "current": current}
        jobs: dict[str, tuple[list[str], str | None]] = {
            k: (v, None) for k, v in COMMANDS.items() if k not in args.skip}
        if "peers" not in args.skip:
            jobs["benchmarks/peers.py"] = (["--repeat", "3"], "peers")
        times: dict[str, dict[str, list[float]]] = {k: {"baseline": [], "current": []}
                                                    for k in jobs}
        extra: dict[str, dict[str, list[float]]] = {"peers robustrel s": {"baseline": [],
                                                                          "current": []}}
        for _ in range(args.repeat):
            for name, (cli_args, kind) in jobs.items():
                for label, (tree, path) in trees.items():
                    if kind == "peers":
                        out = tmp / f"peers-{label}.json"
                        wall, _ = run(tree, path, [*cli_args, "--json", str(out)],
                                      script=tree / "benchmarks" / "peers.py", cwd=tmp)
                        extra["peers robustrel s"][label].append(peers_robustrel_seconds(out))
                    else:
                        wall, _ = run(tree, path, cli_args, cwd=tmp)
                    times[name][label].append(wall)
                    print(f"  {label:<8} {name:<32} {wall:8.2f} s", file=sys.stderr)
        rows = []
        for name, t in {**times, **{k: v for k, v in extra.items() if v["baseline"]}}.items():
            b, c = min(t["baseline"]), min(t["current"])
            rows.append({"command": name, "baseline_s": b, "current_s": c, "ratio": c / b,
                         "baseline_median_s": statistics.median(t["baseline"]),
                         "current_median_s": statistics.median(t["current"])})
        print(f"{'command':<34} {'baseline s':>10} {'current s':>10} {'ratio':>7}")
        for r in rows:
            print(f"{r['command']:<34} {r['baseline_s']:10.2f} {r['current_s']:10.2f} "
                  f"{r['ratio']:7.3f}")
        records = None
        if args.records:
            files = {}
            for label, (tree, path) in trees.items():
                files[label] = tmp / f"sdof-{label}.json"
                run(tree, path, ["reproduce", "spencer1994-sdof", "--json", str(files[label])],
                    cwd=tmp)
                files[label + "3"] = tmp / f"3dof-{label}.json"
                run(tree, path, ["reproduce", "spencer1994-3dof", "--json",
                                 str(files[label + "3"])], cwd=tmp)
            records = {"sdof": compare_records(files["baseline"], files["current"]),
                       "3dof": compare_records(files["baseline3"], files["current3"])}
            for example, r in records.items():
                print(f"\n{example}: largest |beta difference| {r['largest_beta_difference']:.2e}")
                for table, controller, n_base, n_cur in r["counts"]:
                    print(f"  table {table} {controller:<24} evaluations {n_base} -> {n_cur}")
        if args.json:
            args.json.write_text(json.dumps({"rows": rows, "records": records}, indent=1))


if __name__ == "__main__":
    main()
