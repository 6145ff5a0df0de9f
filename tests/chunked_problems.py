"""Problems for the executor and checkpoint tests, importable by worker processes by name."""

from __future__ import annotations

import os
import time
from functools import partial
from pathlib import Path

import numpy as np

import robustrel
from robustrel.plugin import ReliabilityProblem


def linear_g(x: np.ndarray, y: np.ndarray, *, pause_s: float = 0.0, log: str = "",
             kill_marker: str = "") -> np.ndarray:
    """``2.5 - x`` (p = Phi(-2.5)); each call can pause, log its first point, or kill its
    process the first time it runs (when ``kill_marker`` does not yet exist)."""
    if kill_marker and not os.path.exists(kill_marker):
        Path(kill_marker).write_text(str(os.getpid()))
        os._exit(3)  # the worker dies mid-chunk
    if log:
        with open(log, "a") as fh:
            fh.write(f"{len(x)} {float(x[0])!r}\n")
    if pause_s:
        time.sleep(pause_s)
    return 2.5 - x + 0.0 * y


def linear_problem(**kw: object) -> ReliabilityProblem:
    """The problem of :func:`linear_g` (``kw``: its keywords)."""
    space = robustrel.ParameterSpace({"x": robustrel.normal(0.0, 1.0),
                                      "y": robustrel.normal(0.0, 1.0)})
    return ReliabilityProblem(space, robustrel.FunctionLimitState(partial(linear_g, **kw),
                                                                  ["x", "y"]), name="linear")
