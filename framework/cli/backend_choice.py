"""The back-ends of a command, every one built with its options before the first analysis.

An unknown name, an ``--option`` naming a back-end the command does not run, an option a
back-end does not have and a value it refuses all stop the command with one line and status 2,
before anything is run or written: each back-end is constructed, and so validated, up front.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from robustrel.cli.parser import UsageError
from robustrel.errors import RobustrelError

__all__ = ["COMPARE_OPTIONS", "backend_names", "create_backends"]

#: Budgets for a comparison run on the command line (a user can change them with --option).
COMPARE_OPTIONS: dict[str, dict[str, object]] = {
    "mcs": {"max_samples": 200_000, "batch_size": 50_000},
    "is": {"target_cov": 0.03, "max_samples": 50_000},
    "openturns-is": {"target_cov": 0.05, "max_samples": 40_000},
    "openturns-subset": {"block_size": 2000},  # 20,000 points per level
}


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def backend_names(text: str) -> list[str]:
    """The names of ``--backends``, each once, refused when it lists none.

    Parameters
    ----------
    text : str
        The option's value, comma-separated names.
    """
    names = list(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))
    if not names:
        raise UsageError("--backends lists no back-end; give comma-separated names, e.g. "
                         "--backends form,sorm")
    return names


def create_backends(names: Sequence[str], given: Mapping[str, Mapping[str, object]],
                    base: Mapping[str, Mapping[str, object]],
                    made: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The back-ends of a command by name, each built (its options checked) now.

    Parameters
    ----------
    names : sequence of str
        The back-ends the command runs.
    given : mapping name -> options
        The ``--option`` values, over ``base``.
    base : mapping name -> options
        The options each back-end starts from (the command's budgets, a file's options).
    made : mapping name -> Backend, optional
        Back-ends already built (a problem file's): kept as they are where no ``--option``
        names them.

    Raises
    ------
    UsageError
        If a name is not registered, ``--option`` names a back-end not in ``names``, or a
        back-end refuses its options (whatever it raises: it is the options that made it).
    """
    from robustrel.reliability.registry import get_registry

    reg = get_registry()
    for n in names:
        reg.get(n)  # an unknown name fails here, with the registered names
    stray = sorted(set(given) - set(names))
    if stray:
        raise UsageError(f"--option names back-end {', '.join(map(repr, stray))}, which is not "
                         f"in this run (back-ends in the run: {', '.join(names)}); check the "
                         "spelling or add it to --backends")
    out = {}
    for n in names:
        if made and n in made and n not in given:
            out[n] = made[n]
            continue
        options = {**base.get(n, {}), **given.get(n, {})}
        try:
            out[n] = reg.create(n, **options)
        except (RobustrelError, TypeError, ValueError, LookupError, AttributeError) as exc:
            shown = ", ".join(f"{k}={v!r}" for k, v in (given.get(n) or options).items())
            raise UsageError(f"back-end {n!r} rejects its options ({shown or 'none'}): "
                             f"{_one_line(exc)}") from None
    return out
