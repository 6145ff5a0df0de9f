"""Sampling in seeded chunks: the same estimate on one worker or a hundred, resumable.

A sampler splits its budget into chunks of a fixed size.  Chunk ``i`` draws its points from its
own generator, seeded with the ``i``-th child of the analysis' seed sequence (what
``numpy.random.SeedSequence.spawn`` gives), so what a chunk draws depends on the seed and on
``i`` only: not on the worker that draws it, nor on what ran before.  :func:`run_chunks` sends
the chunks to the current executor and folds their values into the sampler's :class:`Tally` in
the chunks' order, stopping at the first chunk after which the tally is done.  The estimate is
therefore that of the same chunks in the same order whatever the number of workers and whatever
order they finish in.  Chunks that workers finished past that point are discarded, and counted
as evaluations since they were made (so the count, unlike the estimate, can depend on the
executor); those still running when the run stops are cancelled, or their values dropped, and
are not counted.

With a checkpoint (:mod:`robustrel.execution.checkpoints`) every chunk is written as it
finishes, and a run that resumes takes the chunks written instead of computing them again.

With a time budget (``clock``) the chunks are sized to the clock, one after the other in this
process (their sizes depend on the clock, so they are neither sent to workers nor written to a
checkpoint).
"""

from __future__ import annotations

import contextlib
import contextvars
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from robustrel.errors import ModelError
from robustrel.execution.checkpoints import Checkpoint
from robustrel.execution.executors import current_executor

__all__ = ["Chunk", "ChunkRun", "Tally", "chunk_root", "chunk_seed", "chunk_sizes", "recording",
           "run_chunks"]


def chunk_seed(root: np.random.SeedSequence, index: int) -> np.random.SeedSequence:
    """The seed of chunk ``index``: the ``index``-th child ``root.spawn`` makes of a root that
    has spawned none (made here from the root's entropy and key, so any chunk can be seeded
    alone, in any process, in any order).

    Parameters
    ----------
    root : numpy.random.SeedSequence
        The analysis' seed sequence.
    index : int
        The chunk's position.
    """
    return np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, int(index)),
                                  pool_size=root.pool_size)


def chunk_root(rng: np.random.Generator) -> np.random.SeedSequence:
    """A new seed sequence for the chunks of one sampling run, spawned from the seed sequence
    of the analysis' generator (so two runs of one analysis have roots of their own).

    Parameters
    ----------
    rng : numpy.random.Generator
        The generator :meth:`Backend.analyze` seeded.
    """
    return rng.bit_generator.seed_seq.spawn(1)[0]


def chunk_sizes(total: int, size: int) -> list[int]:
    """``total`` points in chunks of ``size``, the last one the rest.

    Parameters
    ----------
    total, size : int
        Points in all, and per chunk.
    """
    total, size = int(total), int(size)
    if total < 1 or size < 1:
        raise ModelError(f"a sampling budget of {total} points in chunks of {size} is empty; "
                         "both must be >= 1")
    full, rest = divmod(total, size)
    return [size] * full + ([rest] if rest else [])


@dataclass(frozen=True)
class Chunk:
    """One chunk of a sampling run.

    Parameters
    ----------
    index : int
        Its position among the run's chunks.
    size : int
        Its points.
    seed : numpy.random.SeedSequence
        Its seed (:func:`chunk_seed`).
    """

    index: int
    size: int
    seed: np.random.SeedSequence

    def generator(self) -> np.random.Generator:
        """The chunk's own random generator."""
        return np.random.default_rng(self.seed)


class Tally(ABC):
    """What a sampler folds its chunks' values into, in the chunks' order."""

    @abstractmethod
    def add(self, value: Any) -> None:
        """Fold the value of the next chunk in.

        Parameters
        ----------
        value : object
            What the chunk's task returned (JSON values).
        """

    @abstractmethod
    def done(self) -> bool:
        """Whether the chunks folded so far answer the question (the run stops)."""

    def summary(self) -> str:
        """The estimate so far, for a progress bar (empty by default)."""
        return ""


@dataclass(frozen=True)
class ChunkRun:
    """How a chunked run went.

    Attributes
    ----------
    used : int
        Chunks folded into the estimate.
    points : int
        Their points.
    computed : int
        Chunks computed by this run (past the stop ones included).
    restored : int
        Chunks taken from a checkpoint.
    discarded : int
        Chunks finished past the stop, not folded.
    """

    used: int
    points: int
    computed: int
    restored: int
    discarded: int


#: The checkpoint the chunks of the running analysis are written to, and that analysis' name
#: in it (set by :func:`recording`).
_RECORDING: contextvars.ContextVar[tuple[Checkpoint, str] | None] = contextvars.ContextVar(
    "robustrel_checkpoint", default=None)


@contextlib.contextmanager
def recording(checkpoint: Checkpoint | None, section: str) -> Iterator[None]:
    """Write the chunks of the runs in the block to ``checkpoint`` under ``section``.

    Parameters
    ----------
    checkpoint : Checkpoint or None
        ``None`` writes nothing.
    section : str
        The analysis' name in the checkpoint (its runs add their labels to it).
    """
    token = _RECORDING.set(None if checkpoint is None else (checkpoint, section))
    try:
        yield
    finally:
        _RECORDING.reset(token)


def _run_chunk(shared: tuple[Any, Any, Callable[..., Any]], chunk: Chunk
               ) -> tuple[Any, int, int]:
    """A chunk's value and the evaluations and calls it took (on a worker's own counter)."""
    problem, extra, task = shared
    n0, c0 = problem.counter.n, problem.counter.calls
    value = task(problem, extra, chunk)
    return value, problem.counter.n - n0, problem.counter.calls - c0


def run_chunks(task: Callable[[Any, Any, Chunk], Any], problem: Any, extra: Any, *,
               sizes: list[int], root: np.random.SeedSequence, tally: Tally, label: str,
               bar: Any = None, clock: Any = None) -> ChunkRun:
    """Compute chunks with ``task(problem, extra, chunk)`` and fold them into ``tally``.

    Parameters
    ----------
    task : callable
        A module-level function: the value of one chunk (a worker imports it by name).  It
        evaluates ``problem``, whose counter counts what it evaluates.
    problem : ReliabilityProblem
        The analysis' problem; the evaluations made on workers are added to its counter.
    extra : object
        What else every chunk reads (a sampling density); sent to each worker once.
    sizes : list of int
        The chunks' sizes (with ``clock``: the largest, and the budget is their sum).
    root : numpy.random.SeedSequence
        The seed sequence the chunks' seeds are spawned from.
    tally : Tally
        Folds the values, in order, and says when to stop.
    label : str
        The run's name within the analysis (its section of a checkpoint).
    bar : Progress, optional
        A progress bar advanced by each chunk's points, its text the tally's summary.
    clock : TimeBudget, optional
        A time budget: the chunks are sized to it and run here, one after the other.
    """
    shared = (problem, extra, task)
    if clock is not None:
        return _run_timed(shared, sum(sizes), root, tally, bar, clock)
    recorder = _RECORDING.get()
    stored: dict[int, Any] = {}
    section = ""
    if recorder is not None:
        checkpoint, name = recorder
        section = f"{name}/{label}"
        stored = checkpoint.chunks(section, sizes)
    executor = current_executor()
    sent = [i for i in range(len(sizes)) if i not in stored]  # what the executor is given
    todo = (Chunk(i, sizes[i], chunk_seed(root, i)) for i in sent)
    finished: dict[int, tuple[Any, int, int]] = {}
    computed = used = points = 0
    results = executor.map_unordered(_run_chunk, shared, todo)
    try:
        for i, m in enumerate(sizes):
            if i in stored:
                value, n_eval, n_calls = stored[i]
                problem.counter.n += n_eval
                problem.counter.calls += n_calls
            else:
                while i not in finished:
                    position, done = next(results)
                    chunk_index = sent[position]
                    finished[chunk_index] = done
                    computed += 1
                    if not executor.in_process:  # counted on a worker's copy: count it here
                        problem.counter.n += done[1]
                        problem.counter.calls += done[2]
                    if recorder is not None:
                        recorder[0].write(section, chunk_index, sizes[chunk_index], done)
                value = finished.pop(i)[0]
            used += 1
            points += m
            if _fold(tally, value, m, bar, f"{label}: {used}/{len(sizes)} chunks"):
                break
    finally:
        results.close()
    return ChunkRun(used=used, points=points, computed=computed, restored=len(stored),
                    discarded=len(finished))


def _fold(tally: Tally, value: Any, points: int, bar: Any, done_text: str) -> bool:
    """Fold one chunk's value into ``tally``, advance the bar; whether the tally is done."""
    tally.add(value)
    if bar is not None:
        bar.update(points)
        bar.describe(f"{done_text}, {tally.summary()}")
    return tally.done()


def _run_timed(shared: tuple[Any, Any, Callable[..., Any]], budget: int,
               root: np.random.SeedSequence, tally: Tally, bar: Any, clock: Any) -> ChunkRun:
    """Chunks sized to the clock, here, until the tally is done or the time is out."""
    used = points = 0
    while points < budget:  # at least one chunk, also when the time is out
        m = clock.next_batch(budget - points)
        with clock.batch(m):
            value = _run_chunk(shared, Chunk(used, m, chunk_seed(root, used)))[0]
        used += 1
        points += m
        if _fold(tally, value, m, bar, f"{used} chunks") or clock.out():
            break
    return ChunkRun(used=used, points=points, computed=used, restored=0, discarded=0)
