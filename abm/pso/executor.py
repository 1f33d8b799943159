"""Where an iteration's evaluations run: a `concurrent.futures.Executor` made from the `executor`
config group, and `evaluate_batched`, which splits the m x k (row, seed) pairs of an ask into one
contiguous chunk per worker, submits each as one batched objective call and reassembles them in
order. A result depends only on (position, seed), never on the number of workers."""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import Executor, Future, ProcessPoolExecutor

import numpy as np

from abm.pso.config import ExecutorConfig, check_executor


class InlineExecutor(Executor):
    """Runs each submitted call at once in this process (debugging, tests, tiny objectives)."""

    def submit(self, fn, /, *args, **kwargs) -> Future:
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - handed to the caller through the future
            future.set_exception(exc)
        return future


def n_workers(cfg: ExecutorConfig) -> int:
    if cfg.kind == "inline":
        return 1
    return int(cfg.workers) if cfg.workers else (os.cpu_count() or 1)


def make_executor(cfg: ExecutorConfig) -> Executor:
    check_executor(cfg)
    if cfg.kind == "inline":
        return InlineExecutor()
    return ProcessPoolExecutor(max_workers=n_workers(cfg), mp_context=multiprocessing.get_context(cfg.mp_context))


def evaluate_batched(executor: Executor, n_chunks: int, objective, positions: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """fitness [m, k] of objective over every (row, seed) pair, in n_chunks batched calls."""
    positions = np.asarray(positions, dtype=np.float64)
    seeds = np.asarray(seeds, dtype=np.int64)
    m, k = seeds.shape
    flat_x = np.repeat(positions, k, axis=0)
    flat_s = seeds.reshape(m * k, 1)
    edges = np.linspace(0, m * k, max(1, min(n_chunks, m * k)) + 1).round().astype(np.int64)
    futures = [executor.submit(objective, flat_x[a:b], flat_s[a:b]) for a, b in zip(edges[:-1], edges[1:]) if b > a]
    parts = [np.asarray(f.result(), dtype=np.float64).reshape(-1) for f in futures]
    out = np.concatenate(parts) if parts else np.empty(0)
    if out.shape != (m * k,):
        raise ValueError(f"objective returned {out.size} values for {m * k} evaluations")
    return out.reshape(m, k)
