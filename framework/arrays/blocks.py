"""Work on stacks of samples in blocks: the thread pool of the batched kernels, and batches of
parameter vectors as arrays."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from robustrel.errors import ModelError

__all__ = ["map_chunks", "stack_columns", "threads"]

def threads() -> int:
    """Worker threads of the batched kernels: ``ROBUSTREL_THREADS`` if set, else the CPUs.

    LAPACK and NumPy's loops release the GIL, so blocks of a stack run in parallel; results
    do not depend on the number (each sample is computed the same way in any block).
    """
    env = os.environ.get("ROBUSTREL_THREADS", "").strip()
    if not env:
        return max(1, os.cpu_count() or 1)
    try:
        n = int(env)
    except ValueError:
        n = 0
    if n < 1:
        raise ModelError(f"ROBUSTREL_THREADS={env!r} is not a whole number of threads >= 1; set "
                         "it to one (ROBUSTREL_THREADS=1 for one thread) or unset it to use "
                         "every CPU")
    return n


#: (workers, process id, pool): a forked child gets a pool of its own (its copy of the parent's
#: has no threads behind it).
_POOL: tuple[int, int, ThreadPoolExecutor] | None = None
_POOL_LOCK = threading.Lock()


def _pool(workers: int) -> ThreadPoolExecutor:
    """The shared pool of ``workers`` threads of this process."""
    global _POOL
    with _POOL_LOCK:
        if _POOL is None or _POOL[0] != workers or _POOL[1] != os.getpid():
            _POOL = (workers, os.getpid(),
                     ThreadPoolExecutor(max_workers=workers, thread_name_prefix="robustrel"))
        return _POOL[2]


def map_chunks(fn: Callable[..., np.ndarray], *arrays: np.ndarray,
               chunk: int = 1024) -> np.ndarray:
    """``fn(*blocks)`` over blocks of ``chunk`` samples of the stacked ``arrays`` (same first
    axis), on :func:`threads` threads, concatenated in order.  Blocks keep temporaries in
    cache; small stacks run in the calling thread.

    Parameters
    ----------
    fn : callable
        Maps blocks of the arrays (same number of rows each) to one array of as many rows.
    *arrays : ndarray
        Stacks with the same first axis.
    chunk : int
        Samples per block.

    Returns
    -------
    ndarray
        ``fn`` of the whole stacks, block by block.
    """
    workers = threads()  # (read on every call, so that a bad setting is refused at once)
    n = len(arrays[0])
    if n <= chunk:
        return fn(*arrays)
    starts = range(0, n, chunk)
    if workers == 1:
        parts = [fn(*(a[i:i + chunk] for a in arrays)) for i in starts]
    else:
        parts = list(_pool(workers).map(lambda i: fn(*(a[i:i + chunk] for a in arrays)), starts))
    return np.concatenate(parts)


def stack_columns(p: Mapping[str, Any], keys: Sequence[str]) -> np.ndarray:
    """The values ``p[k]`` of ``keys`` ((N,) arrays, or scalars and (1,) arrays, which
    broadcast) as the columns of one (N, len(keys)) float array: how a batch of parameter
    vectors is held for stacked arithmetic.

    Parameters
    ----------
    p : mapping name -> float or (N,) array
        The batch.
    keys : sequence of str
        The names, in the order of the columns.

    Returns
    -------
    ndarray, shape (N, len(keys))
    """
    cols = [np.asarray(p[k], dtype=float) for k in keys]
    out = np.empty((max(c.size for c in cols), len(cols)))
    for i, c in enumerate(cols):
        out[:, i] = c
    return out
