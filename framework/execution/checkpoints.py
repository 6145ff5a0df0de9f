"""Checkpoints: the chunks a sampling run has finished, on disk, so that a killed run resumes.

A checkpoint is a file of JSON lines.  The first says what it belongs to (its *identity*: the
robustrel version, the seed, and a fingerprint of each problem); each later line is one
finished chunk of one analysis, appended and flushed to disk as the chunk finishes, so that a
kill loses at most the line being written (a torn last line is dropped when the file is read).
Floats are written as JSON writes them, which reads back to the same bits.

Opening a checkpoint whose identity differs from the run's is refused, with a message naming
each difference: chunks of another problem, seed or version would give another answer.  A
problem's fingerprint is what it computes: its parameters as described, its limit state's name,
and its series-system values at a few fixed points (not counted), so two problems that differ
in any number that matters have different fingerprints.
"""

from __future__ import annotations

import hashlib
import json
import os
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from robustrel.errors import ModelError

__all__ = ["Checkpoint", "fingerprint", "options_digest", "package_version"]

#: The format of the first line.
FORMAT = "robustrel checkpoint 1"
#: Points at which a problem's fingerprint evaluates it (per random parameter, in units of u).
PROBES = (0.0, 0.5, -1.25)


def package_version() -> str:
    """The installed robustrel's version."""
    try:
        return metadata.version("robustrel")
    except metadata.PackageNotFoundError:  # pragma: no cover - run from a source tree
        return "unknown"


def fingerprint(problem: Any) -> str:
    """A digest of what ``problem`` computes (its description and values at fixed points).

    Parameters
    ----------
    problem : ReliabilityProblem
    """
    q = problem.n_random
    u = np.array([[c * (1 + (j % 3)) / 2 for j in range(q)] for c in PROBES], dtype=float)
    values = problem.fresh().system_g_u(u)  # its own counter: nothing of the run's is counted
    text = json.dumps({"name": problem.name, "limit_state": problem.limit_state.name,
                       "space": problem.space.describe(),
                       "values": [float(v).hex() for v in values]},
                      sort_keys=True, default=repr)
    return hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:16]


def options_digest(options: dict[str, Any]) -> str:
    """A short digest of a back-end's options (JSON values; others by their ``repr``).

    Parameters
    ----------
    options : dict
        The options.
    """
    text = json.dumps(options, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:12]


class Checkpoint:
    """A checkpoint file, opened (made, or read and checked) for a run of known identity.

    Parameters
    ----------
    path : str or Path
        The file; made if it does not exist.
    identity : mapping
        What the run is (JSON values): ``version`` is added.  A file with another identity is
        refused.

    Raises
    ------
    ModelError
        The file belongs to another run, or is not a checkpoint.
    """

    def __init__(self, path: str | os.PathLike[str], identity: dict[str, Any]) -> None:
        self.path = Path(path)
        self.identity = json.loads(json.dumps({"version": package_version(), **identity},
                                              sort_keys=True))
        self._chunks: dict[str, dict[int, tuple[int, tuple[Any, int, int]]]] = {}
        if self.path.exists():
            self._read()
        else:
            self._create()

    # ------------------------------------------------------------------ reading
    def _read(self) -> None:
        lines = self.path.read_text(encoding="utf-8").split("\n")
        if lines and lines[-1] == "":
            lines.pop()
        try:
            head = json.loads(lines[0]) if lines else None
        except json.JSONDecodeError:
            head = None
        if not isinstance(head, dict) or head.get("format") != FORMAT:
            raise ModelError(f"{self.path} is not a robustrel checkpoint; give --checkpoint a "
                             "new file or one a robustrel run wrote")
        theirs = head.get("identity", {})
        differences = [f"{k}: the file's {theirs.get(k)!r}, this run's {self.identity.get(k)!r}"
                       for k in sorted(set(theirs) | set(self.identity))
                       if theirs.get(k) != self.identity.get(k)]
        if differences:
            raise ModelError(f"the checkpoint {self.path} belongs to another run ("
                             + "; ".join(differences) + "): its chunks would give another "
                             "answer; remove it, or give --checkpoint another file")
        for n, line in enumerate(lines[1:], start=2):
            try:
                rec = json.loads(line)
                entry = (int(rec["size"]), (rec["value"], int(rec["evaluations"]),
                                            int(rec["calls"])))
                self._chunks.setdefault(str(rec["section"]), {})[int(rec["index"])] = entry
            except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
                if n == len(lines):  # the line being written when the run was killed
                    break
                raise ModelError(f"{self.path}, line {n}, is not a chunk ({exc}); the file is "
                                 "damaged: remove it to start again") from exc

    def chunks(self, section: str, sizes: list[int]) -> dict[int, tuple[Any, int, int]]:
        """The finished chunks of ``section``: index -> (value, evaluations, calls).

        Parameters
        ----------
        section : str
            The run's name (analysis and sampling stage).
        sizes : list of int
            The run's chunk sizes, which the chunks written must have.
        """
        found = self._chunks.get(section, {})
        for i, (m, _) in found.items():
            if i >= len(sizes) or sizes[i] != m:
                raise ModelError(
                    f"the checkpoint {self.path} holds chunk {i} of {section!r} with {m} "
                    f"points, which this run does not have (its chunks: {len(sizes)} of at most "
                    f"{max(sizes)} points): another budget or batch size; remove the file or "
                    "give --checkpoint another one")
        return {i: entry for i, (_, entry) in found.items()}

    # ------------------------------------------------------------------ writing
    def _create(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(json.dumps({"format": FORMAT, "identity": self.identity},
                                sort_keys=True) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.path)  # the file appears whole, or not at all

    def write(self, section: str, index: int, size: int, done: tuple[Any, int, int]) -> None:
        """Append one finished chunk and flush it to disk.

        Parameters
        ----------
        section : str
            The run's name.
        index, size : int
            The chunk's position and points.
        done : tuple
            Its value (JSON values), evaluations and calls.
        """
        value, n_eval, n_calls = done
        line = json.dumps({"section": section, "index": int(index), "size": int(size),
                           "value": value, "evaluations": int(n_eval), "calls": int(n_calls)})
        with open(self.path, "a", encoding="utf-8") as fh:
            fh.write(line + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        self._chunks.setdefault(section, {})[int(index)] = (int(size), done)
