"""`abm run`: n_seeds simulations of one config, batched, into the results store, with a summary."""

from __future__ import annotations

import sys
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor

import hydra
import numpy as np
import polars as pl
from tqdm import tqdm

from abm import api, budget, hydra_conf
from abm import store
from abm.config import RunConfig
from abm.studies.summary import RunningSummary, format_summary

hydra_conf.register()

RUN_TABLES = ("runs", "robots", "decisions", "series")


# start poses drawn by `prepare` kept for the runs (the first seeds' up to this many bytes; later seeds' are drawn
# again with their batch): each seed's drawn once, 64 MiB keeps 699,050 seeds of 4 robots
KEEP_POSES_BYTES = 64 << 20


def prepare(cfg: RunConfig, placements: int | None = None) -> tuple[range, np.ndarray]:
    """Validate everything (config, seeds, memory, placements, store) before anything runs or is written.
    placements: draw only the first this many seeds' poses (None: every seed's). Returns the seeds and the start
    poses of the first of them (api.check_placements: [k, 3, N], none when placements is set)."""
    from abm import validate

    validate.check_seeds(cfg.seed, cfg.n_seeds)
    store.check_campaign(cfg.campaign)
    seeds = range(int(cfg.seed), int(cfg.seed) + int(cfg.n_seeds))  # not a list: n_seeds may be millions
    api.check(cfg, [cfg.controller])
    budget.check_memory(cfg, budget.batch_runs(cfg, len(seeds)), cfg.record.series_every_s)
    poses = api.check_placements(cfg, seeds if placements is None else seeds[:placements],
                                 keep_bytes=KEEP_POSES_BYTES if placements is None else 0)
    for table in RUN_TABLES:
        if store.table_dir(cfg.store.root, table).exists():
            store.check_schema(cfg.store.root, table)
    return seeds, poses


def check_job(cfg: RunConfig) -> None:
    """A sweep's job checked before the sweep's first job runs (abm.cli.check_sweep): `prepare` with the
    first 1,000 seeds' placements (the job itself still draws every seed's before it runs)."""
    prepare(cfg, placements=1000)


def run(cfg: RunConfig) -> dict:
    seeds, poses = prepare(cfg)
    store.check_writable(cfg.store.root)
    bs = int(cfg.sim.batch_size)

    def inputs_of(i: int):
        """The inputs of the batch from seeds[i] (api.batch_inputs: its surfaces, keys, ...), made on the inputs
        thread while the kernel runs the batch before; its start poses those `prepare` drew (drawn again past the
        ones it kept)."""
        chunk = seeds[i:i + bs]
        return api.batch_inputs(cfg, chunk, poses=poses[i:i + bs] if i + len(chunk) <= len(poses) else None)

    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="abm-run-inputs") as inputs:
        api.warm(cfg, cfg.record.series_every_s)  # the kernel compiled or loaded first: runs/s counts simulation
        # (the first batch's inputs after it: loading the kernel holds the GIL, the two would only take turns)
        nxt = inputs.submit(inputs_of, 0) if len(seeds) else None
        summary, wall, again = _batches(cfg, seeds, bs, inputs, inputs_of, nxt)
    print(format_summary(summary, wall))
    print(f"store: {cfg.store.root} (campaign={cfg.campaign})"
          + (f"; {again} of these runs were stored before and were not written again" if again else ""))
    if cfg.record.rrd:
        from abm import replay

        for path in replay.record_runs(cfg, seeds[: cfg.record.rrd_max_runs]):
            print(f"replay: {path}")
    summary["wall_s"] = wall
    return summary


def _batches(cfg: RunConfig, seeds: range, bs: int, inputs: ThreadPoolExecutor, inputs_of, nxt):
    """The batches run one after another, each one's inputs made (`inputs_of`, on `inputs`) while the one before
    runs and its tables made and written on the writer thread while the next runs. Returns (summary, seconds,
    runs stored before)."""
    t0 = time.perf_counter()
    again = 0
    running = RunningSummary()  # the summary's aggregates, not every run's rows: memory stays flat (writer thread)
    label = f"{cfg.controller.name} {'u+' if cfg.controller.feedback else 'u-'} f={cfg.arena.fill_ratio:g}"

    gathered: list[dict] = []  # batches' tables not yet written (touched by the writer thread only)
    write_runs = int(cfg.store.write_runs)

    def store_batch(res, wall_s: float, last: bool):
        """In the writer thread, while the next batch runs (the kernel releases the GIL): tables, and a write
        once store.write_runs runs are gathered (or at the end): each write checks the campaign's parts, so
        fewer, larger parts keep a long campaign's writes cheap."""
        tables = api.batch_tables(cfg, res, wall_s=wall_s)
        gathered.append(tables)
        skipped = 0
        if last or sum(t["runs"].height for t in gathered) >= write_runs:
            merged = {name: pl.concat([t[name] for t in gathered if name in t], how="vertical_relaxed")
                      for name in gathered[0]}
            skipped = store.write_tables(cfg.store.root, cfg.campaign, merged).skipped_runs
            gathered.clear()
        running.add(tables["runs"], tables["robots"])
        return skipped

    def collect(fut) -> None:
        nonlocal again
        again += fut.result()

    pending: deque = deque()  # at most one batch written while the next one runs
    with tqdm(total=len(seeds), unit="run", desc=label, disable=not cfg.progress, file=sys.stderr) as bar, \
            ThreadPoolExecutor(max_workers=1, thread_name_prefix="abm-run-writer") as writer:
        done = None  # (result, seconds) of the batch before, for the writer

        def hand_over(i: int) -> None:
            """Just before batch i's kernel call: the batch before to the writer, the next one's inputs to be made
            (their Python runs while the kernel has released the GIL; nothing but this between two kernel calls)."""
            nonlocal nxt
            nxt = inputs.submit(inputs_of, i + bs) if i + bs < len(seeds) else None
            if done is not None:
                pending.append(writer.submit(store_batch, *done, False))
            elif i == 0:
                writer.submit(store.load_writer)

        for i in range(0, len(seeds), bs):
            chunk = seeds[i:i + bs]
            batch = nxt.result()
            t1 = time.perf_counter()
            res = api.simulate_config(cfg, chunk, series_every_s=cfg.record.series_every_s, inputs=batch,
                                      on_start=lambda i=i: hand_over(i))
            done = (res, time.perf_counter() - t1)
            while pending:
                collect(pending.popleft())
            bar.update(len(chunk))
        if done is not None:
            pending.append(writer.submit(store_batch, *done, True))
        while pending:
            collect(pending.popleft())
    return running.result(), time.perf_counter() - t0, again


@hydra.main(version_base=None, config_path=hydra_conf.CONF_DIR, config_name="run")
def main(cfg) -> None:
    with hydra_conf.bad_input_exits("run"):
        run(hydra_conf.to_object(cfg))
