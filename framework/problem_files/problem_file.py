"""Problem files: a controlled structure with random parameters, its controllers, limit states
and back-ends, stated by name in a TOML file (docs/problem-files.md).

:func:`load_problem_file` reads a file in three steps, and nothing is analysed in any of them:

1. the TOML text is parsed (:mod:`tomllib`; a syntax error names its line and column);
2. every table is checked into plain records (numbers, names, expressions checked against the
   whitelist of :mod:`robustrel.problem_files.expressions`), every error collected with its key
   path and line;
3. the robustrel objects are built from the records (parameter space, structure, delay,
   controllers, designs, closed loops, limit states, problems, back-ends with their options),
   what only a built object can tell being recorded against the key it comes from.

Any error in any step raises one :class:`ProblemFileError` listing them all, one per line.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Any

from robustrel.control.closed_loop import ClosedLoop
from robustrel.control.controllers import Controller
from robustrel.control.delay import Delay
from robustrel.problem_files.build import (
    attempt,
    build_backends,
    build_controller,
    build_delay,
    build_limit_state,
    build_problem,
    build_space,
)
from robustrel.problem_files.checks import Checker
from robustrel.problem_files.controls import check_controllers, check_limit_states
from robustrel.problem_files.probes import (
    check_fixed_values,
    expression_sites,
    probe_expressions,
)
from robustrel.problem_files.run import RunRow, iter_run
from robustrel.problem_files.schema import (
    check_backends,
    check_correlation,
    check_delay,
    check_parameters,
)
from robustrel.problem_files.structure import build_structure, check_structure
from robustrel.problem_files.text import Issue, KeyLines, ProblemFileError, read_toml
from robustrel.reliability.backend import Backend
from robustrel.reliability.problem import ReliabilityProblem
from robustrel.structures.structure import Structure
from robustrel.uncertainty.domains import positive
from robustrel.uncertainty.names import printable_problem
from robustrel.uncertainty.parameter_space import ParameterSpace

__all__ = ["TOP_LEVEL_KEYS", "ProblemFile", "ProblemFileError", "load_problem_file",
           "parse_problem_file"]

#: The keys a problem file may have at its top level.
TOP_LEVEL_KEYS = ("title", "description", "seed", "parameters", "correlation", "structure",
                  "delay", "controllers", "limit_states", "backends")
#: The back-ends of a file without a [backends] table.
DEFAULT_BACKENDS: dict[str, dict[str, Any]] = {"sorm": {}}


@dataclass(frozen=True)
class ProblemFile:
    """A checked and built problem file, ready to run.

    Attributes
    ----------
    source : str
        The file's name.
    title : str
        Its title (the file's stem by default).
    space : ParameterSpace
        The random parameters.
    structure : Structure
        The structure with its devices.
    delay : Delay or None
        The loop delay.
    controllers : mapping name -> Controller
        The controllers (recipes designed), in the file's order.
    loops : mapping name -> ClosedLoop
        The closed loop of each controller.
    problems : mapping (controller, limit state) -> ReliabilityProblem
        Every problem to analyse, limit state by limit state.
    backends : mapping name -> Backend
        The back-ends with the file's options, in the file's order.
    seed : int
        The seed of every analysis.
    """

    source: str
    title: str
    space: ParameterSpace
    structure: Structure
    delay: Delay | None
    controllers: Mapping[str, Controller]
    loops: Mapping[str, ClosedLoop]
    problems: Mapping[tuple[str, str], ReliabilityProblem]
    backends: Mapping[str, Backend]
    seed: int = 0
    limit_states: tuple[str, ...] = field(default=())

    def problem(self, controller: str, limit_state: str) -> ReliabilityProblem:
        """The problem of one controller and one limit state.

        Parameters
        ----------
        controller : str
            A controller's name.
        limit_state : str
            A limit state's name.
        """
        try:
            return self.problems[(controller, limit_state)]
        except KeyError:
            cases = ", ".join(f"{c}/{ls}" for c, ls in self.problems)
            raise ProblemFileError([Issue(f"{controller}/{limit_state}", f"no such case; the "
                                          f"file states {cases}")], self.source) from None

    def summary(self) -> str:
        """One line: what the file states."""
        n_b = len(self.backends)
        return (f"{self.source}: ok: {len(self.controllers)} controller(s), "
                f"{len(self.limit_states)} limit state(s), {len(self.problems)} problem(s) "
                f"over {self.space.n_random} random parameter(s), {n_b} back-end(s) "
                f"({', '.join(self.backends)}): {len(self.problems) * n_b} analyses to run")

    def run(self, backends: Sequence[str] | None = None) -> list[RunRow]:
        """Analyse every problem with every back-end (a progress bar in a terminal).

        Parameters
        ----------
        backends : sequence of str, optional
            Back-end names replacing the file's (their options from the file where it has
            them, the defaults otherwise).

        Returns
        -------
        list of RunRow
            One per (controller, limit state, back-end), limit state by limit state.
        """
        chosen = self.backends if backends is None else self.select_backends(backends)
        return list(iter_run(self.problems, chosen, seed=self.seed))

    def select_backends(self, names: Sequence[str]) -> dict[str, Backend]:
        """Back-ends by name: the file's (with its options) or new ones with their defaults.

        Parameters
        ----------
        names : sequence of str
            Registered back-end names.
        """
        from robustrel.reliability.registry import get_registry

        reg = get_registry()
        return {n: self.backends[n] if n in self.backends else reg.create(n) for n in names}


def _seed(ck: Checker, data: dict[str, Any]) -> int:
    v = ck.number(data.get("seed", 0), ("seed",), low=0, integer=True,
                  what="the seed of every analysis")
    return 0 if v is None else int(v)


def _records(ck: Checker, data: dict[str, Any], registry: Any) -> dict[str, Any]:
    """Step 2: every table checked into plain records (None where a table has errors)."""
    ck.table(data, (), allowed=TOP_LEVEL_KEYS,
             required=("parameters", "structure", "controllers", "limit_states"))
    for key in ("title", "description"):
        if key in data:
            ck.string(data[key], (key,))
    if isinstance(data.get("title"), str) and printable_problem(data["title"], "the title"):
        ck.error(("title",), str(printable_problem(data["title"], "the title")))
    raw = data.get("parameters")
    names = list(raw) if isinstance(raw, dict) else []
    params = check_parameters(ck, raw) if "parameters" in data else None
    random = tuple(r.name for r in params.values() if r.is_random) if params else ()
    corr = (check_correlation(ck, data["correlation"], random)
            if "correlation" in data and params else None)
    raw_c = data.get("controllers")
    out = {
        "seed": _seed(ck, data), "params": params, "corr": corr,
        "corr_ok": "correlation" not in data or corr is not None,
        "structure": check_structure(ck, data["structure"], names) if "structure" in data
        else None,
        "delay": check_delay(ck, data["delay"], names) if "delay" in data else None,
        "delay_ok": "delay" not in data,
        "controllers": check_controllers(ck, raw_c, names) if "controllers" in data else None,
        "limit_states": (check_limit_states(ck, data["limit_states"],
                                            list(raw_c) if isinstance(raw_c, dict) else [])
                         if "limit_states" in data else None),
        "backends": check_backends(ck, data.get("backends", DEFAULT_BACKENDS), registry),
    }
    out["delay_ok"] = out["delay_ok"] or out["delay"] is not None
    return out


def _loops(ck: Checker, rec: dict[str, Any], structure: Structure | None,
           space: ParameterSpace | None, delay: Delay | None
           ) -> tuple[dict[str, Controller], dict[str, ClosedLoop]]:
    controllers: dict[str, Controller] = {}
    loops: dict[str, ClosedLoop] = {}
    if structure is None or rec["controllers"] is None or not rec["delay_ok"]:
        return controllers, loops
    for name, c in rec["controllers"].items():
        built = build_controller(ck, c, structure, space, delay)
        if built is not None:
            controllers[name], loops[name] = built
    if space is not None:
        for name in list(space.random_names):
            readers = [c for c, loop in loops.items() if name not in loop.parameter_names]
            if readers:
                ck.error(("parameters", name), f"is random but the loop of controller "
                                               f"{readers[0]!r} does not read it; make it a "
                                               "fixed number or use it in the model")
    return controllers, loops


def _problems(ck: Checker, rec: dict[str, Any], space: ParameterSpace | None,
              loops: Mapping[str, ClosedLoop], title: str
              ) -> dict[tuple[str, str], ReliabilityProblem]:
    out: dict[tuple[str, str], ReliabilityProblem] = {}
    if space is None or rec["limit_states"] is None:
        return out
    for ls in rec["limit_states"].values():
        for c in ls.controllers:
            if c not in loops:
                continue
            state = build_limit_state(ck, ls, c, loops[c])
            problem = (None if state is None
                       else build_problem(ck, space, state, ls, c, f"{title}/{c}/{ls.name}"))
            if problem is not None:
                out[(c, ls.name)] = problem
    return out


def _evaluate_checks(ck: Checker, rec: dict[str, Any], space: ParameterSpace,
                     structure: Structure, delay: Delay | None) -> None:
    """The checks that evaluate the built model: fixed parameters in their domains, the mass
    matrix at the means, expressions defined wherever an analysis may evaluate them."""
    domains = dict(structure.domains)
    if delay is not None:
        domains.update({n: positive("delay") for n in delay.parameters})
    before = ck.count()
    check_fixed_values(ck, space, structure, domains)
    if ck.count() == before:
        probe_expressions(ck, expression_sites(rec["structure"]), space, domains)


def parse_problem_file(text: str, source: str = "<text>") -> ProblemFile:
    """Check and build a problem file given as text (see :func:`load_problem_file`).

    Parameters
    ----------
    text : str
        The TOML text.
    source : str
        Its name, for the messages and the title.
    """
    from robustrel.reliability.registry import get_registry

    text = text.removeprefix("\ufeff")  # a UTF-8 byte-order mark (Windows editors write one)
    data = read_toml(text, source)
    lines = KeyLines(text)
    if lines.too_deep is not None:
        raise ProblemFileError([lines.too_deep], source)
    ck = Checker(lines)
    registry = get_registry()
    rec = _records(ck, data, registry)
    title = data.get("title") if isinstance(data.get("title"), str) else FilePath(source).stem
    params = rec["params"]
    space = build_space(ck, params, rec["corr"]) if params and rec["corr_ok"] else None
    domains = {n: r.domain for n, r in (params or {}).items() if r.domain is not None}
    structure = (attempt(ck, ("structure",), build_structure, rec["structure"], domains)
                 if rec["structure"] is not None else None)
    delay = build_delay(ck, rec["delay"], structure) if rec["delay"] is not None else None
    if structure is not None and space is not None and rec["delay_ok"]:
        _evaluate_checks(ck, rec, space, structure, delay)
    controllers, loops = _loops(ck, rec, structure, space, delay)
    problems = _problems(ck, rec, space, loops, title)
    backends = build_backends(ck, rec["backends"] or [], registry)
    if ck.issues:
        issues = list(dict.fromkeys(ck.issues))
        issues.sort(key=lambda i: math.inf if i.line is None else i.line)
        raise ProblemFileError(issues, source)
    assert space is not None and structure is not None
    return ProblemFile(source=source, title=title, space=space, structure=structure,
                       delay=delay, controllers=controllers, loops=loops, problems=problems,
                       backends=backends, seed=rec["seed"],
                       limit_states=tuple(rec["limit_states"]))


def load_problem_file(path: str | FilePath) -> ProblemFile:
    """Read, check and build a problem file; nothing is analysed.

    Parameters
    ----------
    path : str or Path
        The TOML file (docs/problem-files.md describes its tables).

    Returns
    -------
    ProblemFile
        Its parameter space, structure, controllers, loops, problems and back-ends.

    Raises
    ------
    ProblemFileError
        Listing every error of the file, each with its key path and line.
    OSError
        If the file cannot be read.
    """
    p = FilePath(path)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ProblemFileError([Issue("(file)", f"is not UTF-8 text ({exc.reason} at byte "
                                      f"{exc.start})")], str(path)) from None
    return parse_problem_file(text, str(path))
