"""Runs of a batch dealt to threads: plain Python around a compiled, GIL-free run function.

A batch kernel that is itself compiled (a numba `prange` over runs) makes LLVM inline the whole run loop into
the batch function and optimise it a second time: 21 of the event kernel's 74 s of cold compile (measured
2026-12-18). Calling the compiled run from Python threads instead costs one dispatch per run (tens of
microseconds against the milliseconds of a run) and compiles the run loop once. The chunks run on their own
threads and take the batch's runs one at a time, in order, each the next one not yet taken: a thread that
finishes a short run takes the next, so the threads end within about one run of each other. (Until issue 30's
last pass run b went to chunk b % n_chunks: a thread of a 64-run batch of the default `abm run`, whose run times
vary by 40 %, waited for the other about 2 % of the time on a quiet machine and 9 % where another process took a
core for a while; now under 1 %: docs/benchmarks.md.) Each run's result depends on its inputs
only, never on which chunk or thread ran it (tests/test_kernels.py): a chunk's scratch arrays are overwritten
before they are read.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor


def deal(n_runs: int, n_chunks: int, run_chunk: Callable[[int, Iterator[int]], None]) -> None:
    """Call run_chunk(c, runs) for each chunk c, on its own thread when there are several (the calling thread
    takes chunk 0); `runs` yields the batch's runs, each to the first chunk that asks for it, every run once. An
    exception in any chunk is raised here, after every chunk has ended (the others take no new run once one
    has failed)."""
    n_chunks = max(1, min(int(n_chunks), int(n_runs)))
    if n_runs <= 0:
        return
    if n_chunks == 1:
        run_chunk(0, iter(range(n_runs)))
        return
    queue = _RunQueue(n_runs)
    with ThreadPoolExecutor(max_workers=n_chunks - 1, thread_name_prefix="abm-kernel") as pool:
        futures = [pool.submit(_guarded, run_chunk, c, queue) for c in range(1, n_chunks)]
        error = None
        try:
            _guarded(run_chunk, 0, queue)
        except BaseException as exc:  # noqa: BLE001 - re-raised below, once the other chunks have ended
            error = exc
        for f in futures:
            try:
                f.result()
            except BaseException as exc:  # noqa: BLE001
                error = error or exc
        if error is not None:
            raise error


class _RunQueue:
    """The runs of a batch, handed out one at a time in order (a lock: a free-threaded Python has no GIL to make
    a shared counter safe; taking it costs well under a microsecond against a run's milliseconds)."""

    def __init__(self, n_runs: int):
        self._n = n_runs
        self._next = 0
        self._lock = threading.Lock()
        self.failed = False

    def runs(self) -> Iterator[int]:
        while True:
            with self._lock:
                b = self._next
                if b >= self._n or self.failed:
                    return
                self._next = b + 1
            yield b


def _guarded(run_chunk: Callable[[int, Iterator[int]], None], c: int, queue: _RunQueue) -> None:
    try:
        run_chunk(c, queue.runs())
    except BaseException:
        queue.failed = True
        raise
