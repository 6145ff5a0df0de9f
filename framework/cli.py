"""The ``robustrel`` command line: reproduce the paper, compare back-ends, list them.

``main(argv)`` runs it from Python as the console script does.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence

from .errors import RobustrelError

__all__ = ["main"]


def _reproduce(args: argparse.Namespace) -> int:
    from .reproduction import format_records, reproduce

    t0 = time.perf_counter()
    records = reproduce(args.example, method=args.method)
    elapsed = time.perf_counter() - t0
    print(f"robustrel reproduce {args.example}: the paper's value, ours and the difference")
    print(format_records(records))
    print(f"\n{len(records)} numbers in {elapsed:.1f} s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump([r.to_dict() for r in records], fh, indent=1)
        print(f"wrote {args.json}")
    if args.figures:
        from .reproduction import figures

        for f in figures(args.example, args.figures):
            print(f"wrote {f}")
    return 0


def _backends(args: argparse.Namespace) -> int:
    from .registry import get_registry

    reg = get_registry()
    infos = [i.to_dict() for i in reg.info()]
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(infos, fh, indent=1)
        print(f"wrote {args.json}")
    print(f"{'name':<18} {'method':<10} {'plugin':<14} {'version':<9} capabilities")
    for i in infos:
        print(f"{i['name']:<18} {i['method']:<10} {i['plugin']:<14} {i['version']:<9} "
              f"{', '.join(i['capabilities'])}")
    for name, why in reg.skipped().items():
        print(f"(skipped plugin {name}: {why})")
    return 0


#: Budgets for a comparison run on the command line (a user can change them with --option).
COMPARE_OPTIONS: dict[str, dict[str, object]] = {
    "mcs": {"max_samples": 200_000, "batch_size": 50_000},
    "is": {"target_cov": 0.03, "max_samples": 50_000},
    "openturns-is": {"target_cov": 0.05, "max_samples": 40_000},
    "openturns-subset": {"block_size": 2000},  # 20,000 points per level
}


def _parse_options(items: Sequence[str]) -> dict[str, dict[str, object]]:
    out: dict[str, dict[str, object]] = {}
    for item in items:
        try:
            key, value = item.split("=", 1)
            backend, option = key.split(".", 1)
        except ValueError:
            raise SystemExit(f"robustrel: error: --option {item!r} must look like "
                             "BACKEND.OPTION=VALUE") from None
        try:
            parsed: object = json.loads(value)
        except json.JSONDecodeError:
            parsed = value
        out.setdefault(backend, {})[option] = parsed
    return out


def _compare(args: argparse.Namespace) -> int:
    from .compare import compare
    from .examples import spencer1994 as sp
    from .registry import get_registry
    from .report import format_rows, write_json, write_markdown

    controllers = sp.SDOF_CONTROLLERS if args.controller == "all" else (args.controller,)
    states = sp.SDOF_LIMIT_STATES if args.limit_state == "all" else (args.limit_state,)
    reg = get_registry()
    names = args.backends.split(",") if args.backends else reg.names()
    options = {k: dict(v) for k, v in COMPARE_OPTIONS.items()}
    for k, v in _parse_options(args.option).items():
        options.setdefault(k, {}).update(v)
    rows = []
    for c in controllers:
        for ls in states:
            backends = []
            for n in names:
                try:
                    backends.append(reg.create(n, **options.get(n, {})))
                except TypeError as exc:
                    raise SystemExit(f"robustrel: error: back-end {n!r}: {exc}") from None
            print(f"comparing {len(backends)} back-ends on {args.example} {c} / {ls} ...",
                  file=sys.stderr)
            rows += compare(sp.sdof_problem(c, ls), backends,
                            case={"controller": c, "limit_state": ls}, seed=args.seed)
    print(format_rows(rows))
    if args.json:
        write_json(rows, args.json)
        print(f"wrote {args.json}")
    if args.markdown:
        files = write_markdown(rows, args.markdown, title=f"robustrel compare {args.example}")
        print(f"wrote {', '.join(str(f) for f in files)}")
    return 0


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="robustrel", description=(
        "Reliability-based robustness of controlled structures (Spencer et al. 1994)."))
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("reproduce", help="recompute a paper example next to the published values")
    r.add_argument("example", choices=["spencer1994-sdof", "spencer1994-3dof"])
    r.add_argument("--json", metavar="FILE", help="write one JSON record per number")
    r.add_argument("--method", default="sorm", help="back-end for the tables (default: sorm)")
    r.add_argument("--figures", metavar="DIR", help="also write the paper's Monte Carlo figures")
    r.set_defaults(func=_reproduce)
    c = sub.add_parser("compare", help="answer one problem with every back-end, side by side")
    c.add_argument("example", choices=["spencer1994-sdof"])
    c.add_argument("--controller", default="all", choices=["all", "lqr", "phase", "kalman"])
    c.add_argument("--limit-state", default="all",
                   choices=["all", "stability", "rms_displacement", "rms_control"])
    c.add_argument("--backends", help="comma-separated back-end names (default: all registered)")
    c.add_argument("--option", action="append", default=[], metavar="BACKEND.OPTION=VALUE",
                   help="back-end option, e.g. mcs.max_samples=1000000 (repeatable)")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--json", metavar="FILE", help="write one JSON record per (case, back-end)")
    c.add_argument("--markdown", metavar="FILE", help="write a Markdown report with PNG figures")
    c.set_defaults(func=_compare)
    b = sub.add_parser("backends", help="list registered back-ends")
    b.add_argument("--json", metavar="FILE", help="write the list as JSON")
    b.set_defaults(func=_backends)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``robustrel`` console script.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (``sys.argv[1:]`` by default).

    Returns
    -------
    int
        The exit status: 0, or 2 after an error of robustrel's (its message on standard error).
    """
    args = _parser().parse_args(argv)
    try:
        return int(args.func(args))
    except RobustrelError as exc:
        print(f"robustrel: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
