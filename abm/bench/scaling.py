"""`abm bench` scaling section: one PSO iteration's batch (15 particles x 10 seeds of 3600 s by
default) evaluated through `executor=local` (a process pool) and `executor=dask` (a LocalCluster),
each with `scaling_workers` single-threaded workers, plus the same batch in this process on as many
numba threads for reference. Pools and clusters are started and warmed before the clock starts; the
figure of merit is Dask's overhead over the local pool (target <= 10 %). The three fitness arrays
must be bit-identical.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from abm.config import BenchConfig, RunConfig
from abm.errors import ConfigError
from abm.executors import ExecutorConfig, InlineExecutor, evaluate_batched, make_executor, warm_numba

SEEDS_PER_PARTICLE = 10


def check(cfg: BenchConfig) -> None:
    from abm import validate

    validate._num("scaling_runs", cfg.scaling_runs, 1, integer=True)
    validate._num("scaling_duration_s", cfg.scaling_duration_s, 0, lo_open=True)
    validate._num("scaling_workers", cfg.scaling_workers, 1, integer=True)
    validate._num("scaling_repeat", cfg.scaling_repeat, 1, integer=True)
    if not isinstance(cfg.scaling, bool):
        raise ConfigError("scaling", cfg.scaling, "must be true or false")


def batch(n_runs: int) -> tuple[np.ndarray, np.ndarray]:
    """positions [n, 4], seeds [n, 1]: run i is particle i // 10 on seed i % 10; particle 0 is the
    paper's empirical p, the others fixed draws from the paper's bounds (15 x 10 for 150 runs)."""
    from abm.pso.config import EMPIRICAL_PARTICLE, named_bounds

    lower, upper = named_bounds("paper")
    n_particles = math.ceil(n_runs / SEEDS_PER_PARTICLE)
    particles = np.random.default_rng(0).uniform(lower, upper, size=(n_particles, 4))
    particles[0] = EMPIRICAL_PARTICLE
    i = np.arange(n_runs)
    return particles[i // SEEDS_PER_PARTICLE], (i % SEEDS_PER_PARTICLE).reshape(-1, 1).astype(np.int64)


def _best(fn, repeat: int) -> tuple[float, np.ndarray]:
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _sleep_then_warm(seconds: float) -> float:
    time.sleep(seconds)  # keeps one worker busy so the next warm-up task goes to another
    return warm_numba()


def bench_scaling(cfg: BenchConfig, progress=None) -> dict:
    """Seconds for the batch on each executor (best of scaling_repeat), Dask's overhead in %."""
    from abm.pso.objectives import SwarmObjective

    check(cfg)
    say = progress or (lambda _msg: None)
    run_cfg = RunConfig(arena=cfg.arena, robot=cfg.robot, comms=cfg.comms,
                        sim=dataclasses.replace(cfg.sim, duration_s=float(cfg.scaling_duration_s)),
                        fitness=cfg.fitness, progress=False)
    workers, repeat = int(cfg.scaling_workers), int(cfg.scaling_repeat)
    positions, seeds = batch(int(cfg.scaling_runs))
    one_thread = SwarmObjective(run_cfg, threads=1)
    warm_numba()
    out = {"runs": int(cfg.scaling_runs), "duration_s": float(cfg.scaling_duration_s), "workers": workers,
           "chunks": workers, "repeat": repeat}

    say(f"bench: scaling, inline ({workers} numba threads) ...")
    inline = SwarmObjective(run_cfg, threads=workers)
    out["inline_s"], f_inline = _best(lambda: evaluate_batched(InlineExecutor(), 1, inline, positions, seeds), 1)

    say(f"bench: scaling, executor=local and executor=dask ({workers} workers x 1 thread each) ...")
    t0 = time.perf_counter()
    with make_executor(ExecutorConfig(kind="local", workers=workers), threads=1) as local:
        for f in [local.submit(_sleep_then_warm, 0.5) for _ in range(workers)]:  # start and warm every process
            f.result()
        out["local_startup_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        with make_executor(ExecutorConfig(kind="dask", workers=workers), threads=1) as dask:  # warms its workers
            out["dask_startup_s"] = time.perf_counter() - t0
            times: dict[str, list[float]] = {"local": [], "dask": []}
            fitness = {}
            for _ in range(repeat):  # alternate, so a load change on a shared machine hits both alike
                for kind, ex in (("local", local), ("dask", dask)):
                    t0 = time.perf_counter()
                    fitness[kind] = evaluate_batched(ex, workers, one_thread, positions, seeds)
                    times[kind].append(time.perf_counter() - t0)
    out["local_s"], out["dask_s"] = min(times["local"]), min(times["dask"])
    out["local_times_s"], out["dask_times_s"] = times["local"], times["dask"]
    out["overhead_pct"] = 100.0 * (out["dask_s"] / out["local_s"] - 1.0)
    out["identical"] = bool(np.array_equal(fitness["local"], fitness["dask"])
                            and np.array_equal(fitness["local"], f_inline))
    out["s_per_run_local"] = out["local_s"] / out["runs"]
    return out


def format_table(r: dict) -> str:
    head = f"{'executor':<34} {'seconds':>8} {'s/run':>8} {'vs local':>9}"
    lines = [f"scaling: {r['runs']} runs of {r['duration_s']:g} s (one PSO iteration: particles x seeds), "
             f"{r['workers']} workers x 1 thread, {r['chunks']} chunks; local and dask best of {r['repeat']}",
             head, "-" * len(head)]
    rows = [(f"inline ({r['workers']} threads, 1 process)", r["inline_s"]),
            (f"local (process pool, {r['workers']} workers)", r["local_s"]),
            (f"dask (LocalCluster, {r['workers']} workers)", r["dask_s"])]
    for name, sec in rows:
        lines.append(f"{name:<34} {sec:>8.2f} {sec / r['runs']:>8.4f} {100.0 * (sec / r['local_s'] - 1.0):>+8.1f}%")
    verdict = "within" if r["overhead_pct"] <= 10.0 else "OVER"
    lines.append(f"runs alternated local/dask: local {', '.join(f'{t:.2f}' for t in r['local_times_s'])} s; "
                 f"dask {', '.join(f'{t:.2f}' for t in r['dask_times_s'])} s")
    lines.append(f"dask overhead vs local: {r['overhead_pct']:+.1f} % ({verdict} the 10 % target); start-up "
                 f"local {r['local_startup_s']:.1f} s, dask {r['dask_startup_s']:.1f} s (not timed); "
                 f"fitness identical: {r['identical']}")
    return "\n".join(lines)
