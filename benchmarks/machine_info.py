"""The machine and software a benchmark ran on, recorded in each script's JSON."""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

#: Environment variables that change how many threads the numbers were measured on.
THREAD_VARIABLES = ("OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                    "MKL_NUM_THREADS", "ROBUSTREL_THREADS")


def machine() -> dict[str, Any]:
    """The machine and software the numbers were measured on.

    Returns
    -------
    dict
        CPU model, logical CPUs, Python, NumPy, SciPy and OpenTURNS versions (None when not
        installed), the robustrel commit and the threading variables that were set.
    """
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import scipy

    try:
        import openturns

        ot_version = openturns.__version__
    except ImportError:
        ot_version = None
    try:
        here = Path(__file__).resolve().parent
        commit = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=here,
                                capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        commit = ""
    env = {k: os.environ[k] for k in THREAD_VARIABLES if k in os.environ}
    return {"cpu": cpu, "nproc": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__, "scipy": scipy.__version__, "openturns": ot_version,
            "robustrel_commit": commit or None, "environment": env}
