"""Where an iteration's evaluations run: moved to `abm.executors` (shared with `abm evaluate`);
re-exported here. `evaluate_batched` deals the m x k (row, seed) pairs of an ask round-robin into
one chunk per worker (so every chunk holds a share of every particle), submits each as one batched
objective call and puts the results back in order. A result depends only on (position, seed), never
on the number of workers."""

from __future__ import annotations

from abm.executors import (DaskExecutor, ExecutorConfig, InlineExecutor, LocalExecutor, check_executor,
                           evaluate_batched, make_executor, n_workers, slots, task_threads)

__all__ = ["DaskExecutor", "ExecutorConfig", "InlineExecutor", "LocalExecutor", "check_executor",
           "evaluate_batched", "make_executor", "n_workers", "slots", "task_threads"]
