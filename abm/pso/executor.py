"""Where an iteration's evaluations run: moved to `abm.executors` (shared with `abm evaluate`);
re-exported here. `evaluate_batched` splits the m x k (row, seed) pairs of an ask into one
contiguous chunk per worker, submits each as one batched objective call and reassembles them in
order. A result depends only on (position, seed), never on the number of workers."""

from __future__ import annotations

from abm.executors import (DaskExecutor, ExecutorConfig, InlineExecutor, LocalExecutor, check_executor,
                           evaluate_batched, make_executor, n_workers, slots, task_threads)

__all__ = ["DaskExecutor", "ExecutorConfig", "InlineExecutor", "LocalExecutor", "check_executor",
           "evaluate_batched", "make_executor", "n_workers", "slots", "task_threads"]
