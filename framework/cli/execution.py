"""The executor and the checkpoint a command asked for (``--workers``, ``--scheduler``,
``--executor``, ``--checkpoint``)."""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from typing import Any

from robustrel.cli.parser import UsageError
from robustrel.errors import ModelError
from robustrel.execution.checkpoints import Checkpoint, fingerprint
from robustrel.execution.executors import Executor, make_executor

__all__ = ["chosen_checkpoint", "chosen_executor"]


def chosen_executor(args: argparse.Namespace) -> Executor:
    """The executor of ``--executor``, ``--workers`` and ``--scheduler`` (serial without them).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Raises
    ------
    UsageError
        For a combination that names no executor (``--executor serial --workers 2``) or Dask
        asked for without the extra.
    """
    kind = getattr(args, "executor", None)
    workers, scheduler = getattr(args, "workers", None), getattr(args, "scheduler", None)
    if kind == "processes" and workers is None:
        raise UsageError("--executor processes needs --workers N (the number of processes)")
    try:
        return make_executor(kind, workers=workers, scheduler=scheduler)
    except ModelError as exc:
        raise UsageError(f"--executor/--workers/--scheduler: {exc}") from exc


def chosen_checkpoint(args: argparse.Namespace, seed: int,
                      problems: Mapping[tuple[str, str], Any]) -> Checkpoint | None:
    """The checkpoint of ``--checkpoint`` for these problems and seed, or ``None``.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.
    seed : int
        The run's seed.
    problems : mapping (controller, limit state) -> ReliabilityProblem
        The run's problems (their fingerprints are the checkpoint's identity).

    Raises
    ------
    ModelError
        For a checkpoint of another run.
    """
    path = getattr(args, "checkpoint", None)
    if path is None:
        return None
    return Checkpoint(path, {"seed": seed, "problems": {
        f"{c} / {ls}": fingerprint(p) for (c, ls), p in problems.items()}})
