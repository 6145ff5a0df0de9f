"""Run one back-end's analysis in a worker process with a deadline.

The worker is forked (the problem and the back-end are inherited, not pickled) and sends its
answer back over a pipe pickled, so that it arrives as it was computed: every type kept (an
infinite importance factor stays the float ``inf``, a tuple a tuple, a string a string), its
arrays read-only and its mappings read-only as the result made them.  The worker checks first
that the result can be written as JSON (:meth:`ReliabilityResult.to_json`), as every output
of the command line will write it.  A worker that hangs is killed at the deadline; one that
crashes, dies by a signal, raises or returns something that is not a result becomes an
:class:`~robustrel.errors.AnalysisError` that says which and names the back-end.  Only that
back-end's answer is lost.
"""

from __future__ import annotations

import contextlib
import io
import multiprocessing
import numbers
import os
import pickle
import signal
import sys
import time
from multiprocessing.connection import Connection
from types import MappingProxyType
from typing import Any

import numpy as np

from robustrel.errors import AnalysisError
from robustrel.reliability.results import ReliabilityResult

__all__ = ["WorkerError", "run_isolated"]

#: Seconds a worker that has sent its answer gets to exit before it is killed.
EXIT_GRACE_S = 2.0
#: Longest single wait on the worker's pipe, seconds (a longer deadline is waited in parts).
MAX_WAIT_S = 3600.0


class WorkerError(AnalysisError):
    """The worker of a back-end timed out, died, or sent no usable result.

    Parameters
    ----------
    message : str
        What happened to the worker and what to try.
    kind : str
        ``"timeout"``, ``"died"``, ``"raised"`` or ``"bad_result"``.
    error_type : str
        The type name of the exception raised in the worker (``kind="raised"``).
    result : ReliabilityResult, optional
        The partial result the worker sent with its exception.
    """

    def __init__(self, message: str, *, kind: str, error_type: str = "",
                 result: Any = None) -> None:
        super().__init__(message, result)
        self.kind = kind
        self.error_type = error_type


def _mapping_proxy(items: dict[Any, Any]) -> MappingProxyType[Any, Any]:
    """A read-only mapping again, on the parent's side of the pipe."""
    return MappingProxyType(items)


def _read_only(array: np.ndarray) -> np.ndarray:
    """A read-only array again, on the parent's side of the pipe."""
    array.setflags(write=False)
    return array


class _ResultPickler(pickle.Pickler):
    """A pickler of results: the read-only mappings (``mappingproxy``, which :mod:`pickle`
    refuses) and read-only arrays of the frozen records come back read-only."""

    def reducer_override(self, obj: Any) -> Any:
        if isinstance(obj, MappingProxyType):
            return _mapping_proxy, (dict(obj),)
        if isinstance(obj, np.ndarray) and not obj.flags.writeable:
            return _read_only, (np.array(obj),)  # the copy is writable: pickled as usual
        return NotImplemented


def _dumps_result(result: ReliabilityResult) -> bytes:
    """``result`` pickled whole, its types kept (:func:`_loads_result` reads it back).

    Parameters
    ----------
    result : ReliabilityResult
        The answer.
    """
    buffer = io.BytesIO()
    _ResultPickler(buffer, protocol=pickle.HIGHEST_PROTOCOL).dump(result)
    return buffer.getvalue()


def _loads_result(data: bytes) -> ReliabilityResult:
    """The result :func:`_dumps_result` pickled (a :class:`WorkerError` for anything else).

    Parameters
    ----------
    data : bytes
        What the worker sent.
    """
    result = pickle.loads(data)  # our own forked worker's bytes
    if not isinstance(result, ReliabilityResult):
        raise TypeError(f"got {type(result).__name__}, not a ReliabilityResult")
    return result


def _payload(backend: Any, problem: Any, seed: int | None) -> dict[str, Any]:
    """The analysis, run in the worker, as a picklable message of strings and bytes."""
    try:
        result = backend.analyze(problem, seed=seed)
        if not isinstance(result, ReliabilityResult):
            return {"kind": "bad_result",
                    "message": f"returned {type(result).__name__}, not a ReliabilityResult"}
    except Exception as exc:
        return _raised(exc)
    try:
        result.to_json()  # what every output writes: checked here, where it is made
    except Exception as exc:
        return {"kind": "bad_result", "message": "returned a result that cannot be sent back as "
                f"JSON ({type(exc).__name__}: {exc}); keep its diagnostics JSON-serialisable"}
    try:
        return {"kind": "result", "pickle": _dumps_result(result)}
    except Exception as exc:
        return {"kind": "bad_result", "message": "returned a result that cannot be sent back "
                f"from its worker ({type(exc).__name__}: {exc}); keep its diagnostics plain "
                "values"}


def _raised(exc: BaseException) -> dict[str, Any]:
    """The message of an exception raised in the worker, with its partial result if any."""
    try:
        partial = getattr(exc, "result", None)
        if isinstance(partial, ReliabilityResult):
            partial.to_json()  # a partial result is written as JSON as well
            sent = _dumps_result(partial)
        else:
            sent = None
    except Exception:
        sent = None
    return {"kind": "raised", "type": type(exc).__name__, "message": str(exc),
            "partial": sent}


def _worker(conn: Connection, backend: Any, problem: Any, seed: int | None) -> None:
    """Body of the forked worker: never returns into the parent's code (``os._exit``)."""
    code = 0
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides; it kills us
        try:
            message = _payload(backend, problem, seed)
        except BaseException as exc:  # e.g. SystemExit from the back-end
            message = _raised(exc)
        conn.send(message)
        conn.close()
    except BaseException:
        code = 1
    finally:
        for stream in (sys.stdout, sys.stderr):  # what the back-end printed, before _exit
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(code)


def _death(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = "unknown"
        return f"worker died with signal {-exitcode} ({name})"
    return f"worker exited with code {exitcode} before sending a result"


def _stop(proc: Any) -> None:
    """Kill the worker if it is still running and reap it."""
    if proc.pid is None:  # never started
        return
    if proc.is_alive():
        proc.kill()
    proc.join()


def _wait(recv: Connection, timeout_s: float) -> bool:
    """Whether the worker's message (or its end) arrived within ``timeout_s`` seconds, in waits
    of at most :data:`MAX_WAIT_S` each: ``Connection.poll`` overflows on an infinite or huge
    timeout, and an infinite one means no deadline."""
    deadline = time.monotonic() + timeout_s
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return recv.poll(0)
        if recv.poll(min(left, MAX_WAIT_S)):
            return True


def _receive(recv: Connection, proc: Any, name: str, timeout_s: float) -> dict[str, Any]:
    """Wait for the worker's message until the deadline; a hang or a death is a WorkerError."""
    if not _wait(recv, timeout_s):
        _stop(proc)
        raise WorkerError(
            f"back-end {name!r} timed out after {timeout_s:g} s; its worker was killed (give "
            "it more time, e.g. --timeout, or a smaller budget)", kind="timeout")
    try:
        message = recv.recv()
    except (EOFError, OSError):
        proc.join(EXIT_GRACE_S)
        exitcode = proc.exitcode
        _stop(proc)
        raise WorkerError(f"back-end {name!r}: {_death(exitcode)}", kind="died") from None
    proc.join(EXIT_GRACE_S)
    return message


def run_isolated(backend: Any, problem: Any, *, seed: int | None, timeout_s: float,
                 name: str | None = None) -> ReliabilityResult:
    """``backend.analyze(problem, seed=seed)`` in a forked worker, killed after ``timeout_s``.

    Parameters
    ----------
    backend : Backend
        The back-end instance.
    problem : ReliabilityProblem
        The problem.
    seed : int or None
        The seed of the analysis.
    timeout_s : float
        The deadline in seconds (wall time of the worker); ``math.inf`` for none.
    name : str, optional
        The back-end's name in messages (``backend.name`` by default).

    Raises
    ------
    WorkerError
        If the worker timed out, died, raised or sent something that is not a result.
    """
    name = name or str(getattr(backend, "name", type(backend).__name__))
    if (isinstance(timeout_s, bool) or not isinstance(timeout_s, numbers.Real)
            or not timeout_s > 0):
        raise AnalysisError(f"timeout for back-end {name!r} must be a positive number of "
                            f"seconds (math.inf for no deadline), got {timeout_s!r}")
    if "fork" not in multiprocessing.get_all_start_methods():
        raise AnalysisError(f"running back-end {name!r} in a worker process needs the 'fork' "
                            "start method (Linux, macOS); run it in-process (no timeout)")
    ctx = multiprocessing.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_worker, args=(send, backend, problem, seed), daemon=True,
                       name=f"robustrel-{name}")
    try:
        proc.start()
        send.close()
        message = _receive(recv, proc, name, timeout_s)
    finally:  # KeyboardInterrupt included: the worker never outlives us
        _stop(proc)
        for conn in (send, recv):
            with contextlib.suppress(OSError):
                conn.close()
    return _decode(message, name)


def _decode(message: dict[str, Any], name: str) -> ReliabilityResult:
    kind = message.get("kind")
    if kind == "result":
        try:
            return _loads_result(message["pickle"])
        except Exception as exc:
            raise WorkerError(f"back-end {name!r} returned an invalid result: "
                              f"{type(exc).__name__}: {exc}", kind="bad_result") from None
    if kind == "raised":
        partial = message.get("partial")
        result = None
        if partial is not None:
            with contextlib.suppress(Exception):
                result = _loads_result(partial)
        raise WorkerError(message.get("message", ""), kind="raised",
                          error_type=message.get("type", "Exception"), result=result)
    raise WorkerError(f"back-end {name!r} {message.get('message', 'sent no result')}",
                      kind="bad_result")
