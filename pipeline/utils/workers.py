"""Run picklable tasks on spawned worker processes and notice when one dies.

``multiprocessing.Pool`` replaces a worker that exits abruptly (killed, out of memory, a crash inside a C
library) and waits for ever for the result the dead worker held: a full disk during RobotCar extraction
hung that way. ``concurrent.futures.ProcessPoolExecutor`` marks the pool broken instead, and
``map_unordered`` turns that into :class:`WorkerDied`, a one-line error. Imports nothing of ours.

Workers are *spawned*, never forked: forking a process whose OpenCV or BLAS thread pools already run can
deadlock the children.
"""

from __future__ import annotations

import multiprocessing as mp
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable, Iterable, Iterator, Sequence, TypeVar

T = TypeVar("T")
R = TypeVar("R")


class WorkerDied(RuntimeError):
    """A worker process exited without returning its task's result or raising an error."""


def _run_chunk(fn: Callable[[T], R], chunk: Sequence[T]) -> list[R]:
    return [fn(item) for item in chunk]


def _chunks(items: Sequence[T], size: int) -> Iterator[Sequence[T]]:
    for start in range(0, len(items), size):
        yield items[start:start + size]


def map_unordered(fn: Callable[[T], R], items: Iterable[T], workers: int, *, what: str,
                  initializer: Callable[..., Any] | None = None, initargs: tuple = (),
                  chunksize: int = 1) -> Iterator[R]:
    """``fn(item)`` for every item on ``workers`` spawned processes, yielded in completion order.

    At most ``2 * workers`` chunks are in flight, so results stream back as they are made. An exception
    raised by ``fn`` (or ``initializer``) in a worker is re-raised here, unchanged, after the pending chunks
    are cancelled; a worker that dies without one raises :class:`WorkerDied` naming ``what``. Leaving the
    generator early (an error in the consumer, ``close()``) also cancels what has not started.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if chunksize < 1:
        raise ValueError(f"chunksize must be >= 1, got {chunksize}")
    pending_chunks = _chunks(list(items), chunksize)
    executor = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                   initializer=initializer, initargs=initargs)
    in_flight: set[Future] = set()
    try:
        def submit_next() -> bool:
            chunk = next(pending_chunks, None)
            if chunk is None:
                return False
            in_flight.add(executor.submit(_run_chunk, fn, chunk))
            return True

        try:
            while len(in_flight) < 2 * workers and submit_next():
                pass
            while in_flight:
                done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
                for future in done:
                    in_flight.discard(future)
                    results = future.result()
                    yield from results
                    submit_next()  # raises BrokenProcessPool too, once a worker has died
        except BrokenProcessPool as exc:
            raise WorkerDied(
                f"a worker process of {what} died without reporting an error (killed, out of memory, or a crash "
                "in a library); rerun with one worker (--workers 1) to see the error in this process"
            ) from exc
    finally:
        for future in in_flight:
            future.cancel()
        executor.shutdown(wait=True, cancel_futures=True)
