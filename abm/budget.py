"""What a config will allocate, checked against the memory there is before anything is allocated.

`check_memory` counts only what a batch certainly holds: the engine's arrays for its runs (abm.engine.simulate:
outputs, decision logs, series), one kernel thread's series buffer and tile flags, and the rows of the
store tables made from it (abm.store.results: at least this many bytes a row) - twice the batch's arrays where a
command simulates one batch while the previous one is written. It is a lower bound of the real peak, so a
config it refuses could not have run; one it lets through may still not fit where other programs compete.
The key named is the one whose part of the total is largest.
"""

from __future__ import annotations

import os

from abm.errors import ConfigError

ROBOT_ROW_BYTES = 100  # a `robots` row: run_id view 16, 16 numbers of 1-8 bytes
SERIES_ROW_BYTES = 66  # a `series` row: run_id view 16, t_s 8, robot 4, x y theta 24, belief 8, state, decision, tiles 4
SERIES_ENGINE_BYTES = 34  # pose 24, belief 8, state 1, decision 1 per robot and record (abm.engine.simulate)


def available_bytes() -> int:
    """Memory this process can still take: MemAvailable (Linux), else the free pages; the cgroup's limit
    less its usage when that is lower."""
    avail = None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError):
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            return 1 << 62  # unknown: no bound
    for limit, usage in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),):
        try:
            with open(limit) as fh:
                text = fh.read().strip()
            if text != "max":
                with open(usage) as fh:
                    avail = min(avail, int(text) - int(fh.read().strip()))
        except (OSError, ValueError):
            pass
    return max(0, avail)


def batch_bytes(cfg, runs: int, series_every_s, threads: int, batches: int = 2) -> dict[str, int]:
    """Bytes a command holds at once for batches of `runs` runs (`batches` of them alive: one simulated while
    the previous one is written), split by the key that drives each part: robot.n, arena.tiles,
    record.series_every_s."""
    from abm.kernels import stepped as K

    n = int(cfg.robot.n)
    tiles2 = int(cfg.arena.tiles) ** 2
    steps = int(round(cfg.sim.duration_s / cfg.sim.dt_s))
    every = 0 if series_every_s is None else max(1, int(round(series_every_s / cfg.sim.dt_s)))
    records = steps // every + 1 if every else 0
    cap = int(cfg.sim.decisions_capacity)
    per_robot = (K.N_RI + K.N_RF) * 8 + cap * 9 + 3 * 8  # outputs, decision log (int64 + int8), initial pose
    threads = max(1, min(int(threads), runs))
    return {
        "robot.n": runs * n * (batches * per_robot + ROBOT_ROW_BYTES),
        "arena.tiles": runs * tiles2 * batches + threads * tiles2,  # each run's white flags; the kernel's sampled
        "record.series_every_s": runs * records * n * (batches * SERIES_ENGINE_BYTES + SERIES_ROW_BYTES)
        + threads * records * n * 8,  # the event kernel's per-thread pair buffer
    }


def _gb(b: float) -> str:
    return f"{b / 1e9:.3g} GB"


def check_memory(cfg, runs: int, series_every_s=None, threads: int = 1, batches: int = 2,
                 available: int | None = None) -> None:
    """ConfigError naming the largest part's key if batches of `runs` runs cannot fit in the memory there is
    (threads: kernel threads counted, at least one runs)."""
    parts = batch_bytes(cfg, runs, series_every_s, threads, batches)
    need = sum(parts.values())
    have = available_bytes() if available is None else available
    if need <= have:
        return
    key = max(parts, key=parts.get)
    value = {"robot.n": cfg.robot.n, "arena.tiles": cfg.arena.tiles, "record.series_every_s": series_every_s}[key]
    steps = int(round(cfg.sim.duration_s / cfg.sim.dt_s))
    what = {
        "robot.n": f"{runs} runs x {cfg.robot.n} robots",
        "arena.tiles": f"{runs} runs x {cfg.arena.tiles}^2 tiles",
        "record.series_every_s": (f"{runs} runs x {cfg.robot.n} robots x "
                                  f"{steps // max(1, int(round((series_every_s or 1) / cfg.sim.dt_s))) + 1} "
                                  f"records of sim.duration_s={cfg.sim.duration_s:g}"),
    }[key]
    fix = {"robot.n": "fewer robots", "arena.tiles": "fewer tiles",
           "record.series_every_s": "a larger record.series_every_s, a shorter sim.duration_s"}[key]
    raise ConfigError(key, value, f"must leave a batch within memory: {what} need at least {_gb(need)}, "
                                  f"{_gb(have)} available; use {fix} or a smaller sim.batch_size")


def batch_runs(cfg, n_runs: int) -> int:
    """Runs in the largest batch of a command of n_runs runs."""
    return max(1, min(int(cfg.sim.batch_size), int(n_runs)))

