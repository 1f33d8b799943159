"""Where batched simulations run, for `abm evaluate` and `abm optimize` alike: the `executor` config
group and the `concurrent.futures.Executor` it makes.

- `inline`: every task in the calling process (debugging, tiny objectives).
- `threads`: a pool of `workers` threads in this process (default: one per core), numba threads per
  task = cores // workers unless `sim.threads` says otherwise. The kernel's parallel region releases
  the GIL, so the tasks' kernels run side by side while this process's other threads write the store:
  no process to start, nothing pickled, and no barrier between them (one engine call on all cores
  waits at the end of its batch for its slowest thread). Needs a thread-safe numba threading layer
  (omp or tbb, numba's default choice where installed); under `workqueue` the tasks run one at a time.
- `local`: a `ProcessPoolExecutor` of `workers` processes on this machine (default: one per core),
  numba threads per process = cores // workers unless `sim.threads` says otherwise.
- `dask`: `distributed.Client(...).get_executor()` on an existing scheduler (`address=tcp://HOST:PORT`
  or `scheduler_file=`) or, with neither, on a `distributed.LocalCluster` of `workers` single-threaded
  worker processes. Every task runs with one numba thread (NUMBA_NUM_THREADS=1 on LocalCluster
  workers; `threads=1` in each task elsewhere). A worker that dies takes its tasks with it and the
  scheduler re-runs them elsewhere; results come back to the calling process, which alone writes
  the store, so a lost worker never leaves a partial file or a duplicate.

Work is always submitted in coarse chunks (many runs per task, one batched engine call each), and
`warm_numba` runs a tiny simulation first (in this process, then on every Dask worker) so the numba
cache is compiled once and loaded everywhere before the fan-out. A result depends only on
(config, seed), never on the executor, the number of workers or the chunking.

This module imports neither numba nor dask at import time (spawned pool workers must be able to
pin NUMBA_NUM_THREADS before numba loads).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import sys
import threading
import time
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from dataclasses import dataclass
from typing import Optional

from abm.errors import ConfigError

EXECUTORS = ("local", "inline", "dask", "threads")
MP_CONTEXTS = ("spawn", "forkserver")


@dataclass
class ExecutorConfig:
    """The `executor` group (conf/executor/{local,inline,dask,threads}.yaml): where batched runs execute."""

    kind: str = "local"  # local: process pool on this machine | inline: this process | dask | threads: this process
    workers: Optional[int] = None  # local: processes; threads: threads; dask LocalCluster: worker processes; None: os.cpu_count()
    mp_context: str = "spawn"  # local: spawn | forkserver (fork is unsafe with numba's threads)
    address: Optional[str] = None  # dask: tcp://HOST:PORT of a running scheduler; None: a LocalCluster
    scheduler_file: Optional[str] = None  # dask: the JSON file of `dask scheduler --scheduler-file F`
    connect_timeout_s: float = 10.0  # dask: give up reaching the scheduler after this long
    workers_timeout_s: float = 60.0  # dask: give up when no worker has joined after this long
    retries: int = 1  # dask: re-runs of a task that raised (a lost worker's tasks are re-run anyway)
    warmup: bool = True  # compile/load the numba cache (here, then on every Dask worker) before fan-out


class ExecutorError(ConfigError):
    """An executor that cannot be used (scheduler unreachable, no workers): one line, exit 2."""

    def __init__(self, key: str, value, message: str):
        self.key, self.value, self.allowed = key, value, message
        ValueError.__init__(self, f"{key}={value!r}: {message}")


def _positive(key: str, value, integer: bool = False) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0
    if ok and integer:
        ok = float(value).is_integer()
    if not ok:
        raise ConfigError(key, value, f"must be {'an integer' if integer else 'a number'} > 0")


def check_executor(cfg: ExecutorConfig) -> None:
    """Validate the group; raises ConfigError naming the bad key (connects to nothing)."""
    if cfg.kind not in EXECUTORS:
        raise ConfigError("executor.kind", cfg.kind, f"one of {list(EXECUTORS)}")
    if cfg.workers is not None:
        if isinstance(cfg.workers, bool) or not isinstance(cfg.workers, int) or cfg.workers < 1:
            raise ConfigError("executor.workers", cfg.workers, "must be >= 1 or null (all cores)")
    if cfg.mp_context not in MP_CONTEXTS:
        raise ConfigError("executor.mp_context", cfg.mp_context, f"one of {list(MP_CONTEXTS)}")
    _positive("executor.connect_timeout_s", cfg.connect_timeout_s)
    _positive("executor.workers_timeout_s", cfg.workers_timeout_s)
    if isinstance(cfg.retries, bool) or not isinstance(cfg.retries, int) or cfg.retries < 0:
        raise ConfigError("executor.retries", cfg.retries, "must be an integer >= 0")
    for key in ("address", "scheduler_file"):
        value = getattr(cfg, key)
        if value is None:
            continue
        if cfg.kind != "dask":
            raise ConfigError(f"executor.{key}", value, "is only used with executor=dask")
        if not isinstance(value, str) or not value:
            raise ConfigError(f"executor.{key}", value, "must be a non-empty string")
    if cfg.address is not None and cfg.scheduler_file is not None:
        raise ConfigError("executor.address", cfg.address, "give either executor.address or executor.scheduler_file")


def cores() -> int:
    return os.cpu_count() or 1


def n_workers(cfg: ExecutorConfig) -> int:
    """Planned parallel tasks before anything starts (an existing Dask cluster is asked later)."""
    if cfg.kind == "inline":
        return 1
    return int(cfg.workers) if cfg.workers else cores()


def task_threads(cfg: ExecutorConfig, sim_threads: Optional[int] = None) -> Optional[int]:
    """numba threads per task: 1 on Dask, cores // workers in a local or threads pool, sim.threads if set."""
    if cfg.kind == "dask":
        return 1
    if sim_threads is not None:
        return int(sim_threads)
    if cfg.kind in ("local", "threads"):
        return max(1, cores() // n_workers(cfg))
    return None  # inline: all cores


# --- tasks (module level, so a process pool or a Dask worker imports them by name) ---------------

def warm_numba() -> float:
    """A 1 s one-run simulation on one thread: compiles the kernel into the numba cache, or loads it.
    Returns the seconds it took."""
    t0 = time.perf_counter()
    from abm import api
    from abm.config import RunConfig

    cfg = RunConfig(progress=False)
    cfg.sim.duration_s = 1.0
    api.simulate_config(cfg, [0], threads=1, series_every_s=0.5)
    return time.perf_counter() - t0


def run_batch_task(run_cfg, seeds, controllers, series_every_s, threads):
    """One chunk of `abm evaluate`: the store tables of one batched engine call (abm.api.run_batch)."""
    from abm import api

    return api.run_batch(run_cfg, seeds, controllers, series_every_s=series_every_s, threads=threads)


# --- executors ------------------------------------------------------------------------------------

class InlineExecutor(Executor):
    """Runs each submitted call at once in this process (debugging, tests, tiny objectives)."""

    slots = 1

    def submit(self, fn, /, *args, **kwargs) -> Future:
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - handed to the caller through the future
            future.set_exception(exc)
        return future


THREADSAFE_LAYERS = ("omp", "tbb")


class ThreadsExecutor(Executor):
    """`workers` threads of this process (a ThreadPoolExecutor). `warm` loads the numba cache here
    first (the threads then share the loaded kernel) and checks numba's threading layer: under one
    that is not thread-safe (workqueue) the tasks take turns (`serial`)."""

    def __init__(self, workers: int, warm: bool = True):
        from concurrent.futures import ThreadPoolExecutor

        self.slots = int(workers)
        self.serial = False
        if warm:
            warm_numba()
            import numba

            self.serial = numba.threading_layer() not in THREADSAFE_LAYERS
        self._lock = threading.Lock()
        self._pool = ThreadPoolExecutor(max_workers=self.slots, thread_name_prefix="abm-task")

    def _call(self, fn, args, kwargs):
        if not self.serial:
            return fn(*args, **kwargs)
        with self._lock:
            return fn(*args, **kwargs)

    def submit(self, fn, /, *args, **kwargs) -> Future:
        return self._pool.submit(self._call, fn, args, kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._pool.shutdown(wait=wait, cancel_futures=cancel_futures)


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(0.5)
        if os.getppid() != parent:  # the calling process died (e.g. SIGKILL): do not linger
            os._exit(1)


def _pool_worker_init(numba_threads: Optional[int], parent: int) -> None:
    if numba_threads is not None and "numba" not in sys.modules:
        os.environ["NUMBA_NUM_THREADS"] = str(max(1, int(numba_threads)))
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True, name="abm-parent-watch").start()


class LocalExecutor(ProcessPoolExecutor):
    """A spawn/forkserver process pool whose workers pin numba's thread count and exit when the
    calling process dies."""

    def __init__(self, workers: int, mp_context: str = "spawn", numba_threads: Optional[int] = None):
        super().__init__(max_workers=workers, mp_context=multiprocessing.get_context(mp_context),
                         initializer=_pool_worker_init, initargs=(numba_threads, os.getpid()))
        self.slots = workers


def quiet(level: int = logging.WARNING) -> None:
    """Keep distributed's INFO chatter (connections, workers coming and going) out of a command's
    output, whatever the root logger's level; warnings (e.g. a lost worker) still show."""
    for name in ("distributed", "bokeh", "tornado"):
        log = logging.getLogger(name)
        if log.getEffectiveLevel() < level:
            log.setLevel(level)


class DaskExecutor(Executor):
    """`client.get_executor()` of a `distributed.Client`, owning the client (and the LocalCluster it
    started, if any); `shutdown` closes them."""

    def __init__(self, cfg: ExecutorConfig, warmup: bool = True):
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover - a dependency of the package
            raise ExecutorError("executor.kind", "dask", f"needs dask[distributed] installed ({exc})") from None
        self.cluster = None
        quiet(logging.WARNING)
        timeout = float(cfg.connect_timeout_s)
        if cfg.address is None and cfg.scheduler_file is None:
            self.cluster = LocalCluster(
                n_workers=n_workers(cfg), threads_per_worker=1, processes=True, host="127.0.0.1",
                dashboard_address=None, scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
                silence_logs=logging.ERROR,
                env={"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"})
            self.client = Client(self.cluster, timeout=timeout)
            where = "LocalCluster"
        else:
            key, value = (("executor.address", cfg.address) if cfg.address is not None
                          else ("executor.scheduler_file", cfg.scheduler_file))
            if cfg.scheduler_file is not None and not os.path.isfile(cfg.scheduler_file):
                raise ExecutorError(key, value, "no such file (written by `dask scheduler --scheduler-file F`)")
            try:
                if cfg.address is not None:
                    self.client = Client(cfg.address, timeout=timeout)
                else:
                    self.client = Client(scheduler_file=cfg.scheduler_file, timeout=timeout)
            except (OSError, TimeoutError) as exc:
                detail = "" if "timed out" in str(exc).lower() else f": {exc}"
                raise ExecutorError(key, value, f"no Dask scheduler answered within {timeout:g} s "
                                    f"(executor.connect_timeout_s){detail}") from None
            except ValueError as exc:
                raise ExecutorError(key, value, f"not a scheduler address ({exc}); use tcp://HOST:PORT") from None
            where = self.client.scheduler.address
        try:
            self.client.wait_for_workers(1, timeout=float(cfg.workers_timeout_s))
        except (OSError, TimeoutError):
            self.shutdown()
            raise ExecutorError("executor.workers_timeout_s", cfg.workers_timeout_s,
                                f"no Dask worker joined the scheduler at {where} in time") from None
        if warmup:
            warm_numba()  # compile here first, so workers sharing this cache only load it
            try:
                self.client.run(warm_numba)
            except Exception as exc:  # e.g. abm not importable there: say so in one line
                self.shutdown()
                first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
                raise ExecutorError("executor.kind", "dask", f"the workers at {where} cannot run a simulation: "
                                    f"{type(exc).__name__}: {first}") from None
        self._executor = self.client.get_executor(pure=False, retries=int(cfg.retries))

    @property
    def slots(self) -> int:
        """Tasks the cluster runs at once (its worker threads now)."""
        return max(1, sum(self.client.nthreads().values()))

    def submit(self, fn, /, *args, **kwargs) -> Future:
        return self._executor.submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        ex = getattr(self, "_executor", None)
        if ex is not None:
            ex.shutdown(wait=wait and not cancel_futures)
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def make_executor(cfg: ExecutorConfig, threads: Optional[int] = None, warm: bool = True) -> Executor:
    """The executor of the `executor` group (a context manager; `.slots` tells its parallelism).

    `threads` pins numba's thread count in each local pool worker (default cores // workers);
    `warm=False` skips the numba warm-up (objectives that never simulate). Errors reaching a Dask
    scheduler are ExecutorError (one line), raised before anything runs."""
    check_executor(cfg)
    if cfg.kind == "inline":
        return InlineExecutor()
    if cfg.kind == "local":
        return LocalExecutor(n_workers(cfg), cfg.mp_context, task_threads(cfg, threads))
    if cfg.kind == "threads":
        return ThreadsExecutor(n_workers(cfg), warm=bool(warm and cfg.warmup))
    return DaskExecutor(cfg, warmup=bool(warm and cfg.warmup))


def slots(executor: Executor) -> int:
    """How many tasks an executor runs at once (1 if it does not say)."""
    return max(1, int(getattr(executor, "slots", getattr(executor, "_max_workers", 1)) or 1))


def describe(executor: Executor) -> str:
    """One line on where tasks run (for logs)."""
    if isinstance(executor, InlineExecutor):
        return "inline (this process)"
    if isinstance(executor, LocalExecutor):
        return f"local ({executor.slots} processes)"
    if isinstance(executor, ThreadsExecutor):
        return f"threads ({executor.slots} threads in this process" + (
            ", one task at a time: numba's threading layer is not thread-safe)" if executor.serial else ")")
    if isinstance(executor, DaskExecutor):
        where = "LocalCluster" if executor.cluster is not None else "scheduler"
        return f"dask ({where} {executor.client.scheduler.address}, {executor.slots} worker threads)"
    return type(executor).__name__


def evaluate_batched(executor: Executor, n_chunks: int, objective, positions, seeds):
    """fitness [m, k] of objective over every (row, seed) pair, in n_chunks batched calls.

    Chunk c takes the pairs c, c + n_chunks, c + 2 n_chunks, ... of the row-major list, so every chunk
    holds a share of every row: rows (particles) differ several-fold in cost, and contiguous chunks
    left one worker idle for most of a PSO iteration. A run's result does not depend on its chunk."""
    import numpy as np

    positions = np.asarray(positions, dtype=np.float64)
    seeds = np.asarray(seeds, dtype=np.int64)
    m, k = seeds.shape
    flat_x = np.repeat(positions, k, axis=0)
    flat_s = seeds.reshape(m * k, 1)
    n = max(1, min(n_chunks, m * k))
    index = [np.arange(c, m * k, n) for c in range(n)]
    futures = [executor.submit(objective, flat_x[ix], flat_s[ix]) for ix in index]
    out = np.empty(m * k)
    for ix, f in zip(index, futures):
        part = np.asarray(f.result(), dtype=np.float64).reshape(-1)
        if part.shape != ix.shape:
            raise ValueError(f"objective returned {part.size} values for {ix.size} evaluations")
        out[ix] = part
    return out.reshape(m, k)
