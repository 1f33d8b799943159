"""`abm run` end to end: tables in the store, summary printed, Hydra multirun into one store."""

import os
import subprocess
import sys
from pathlib import Path

import polars as pl

from abm import store

ABM = str(Path(sys.executable).with_name("abm"))


def _abm(*args, cwd):
    env = dict(os.environ, NUMBA_NUM_THREADS="2")
    return subprocess.run([ABM, *args], capture_output=True, text=True, cwd=cwd, env=env, timeout=300)


def test_run_writes_tables_and_prints_summary(tmp_path):
    root = tmp_path / "store"
    p = _abm("run", f"store.root={root}", "n_seeds=3", "seed=10", "sim.duration_s=120",
             "record.series_every_s=2", "campaign=smoke", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "fitness median" in p.stdout and "runs/s" in p.stdout
    runs = store.scan(root, "runs").collect()
    assert runs["seed"].sort().to_list() == [10, 11, 12]
    assert (runs["campaign"] == "smoke").all()
    robots = store.scan(root, "robots").collect()
    assert robots.height == 3 * 4
    series = store.scan(root, "series").collect()
    assert series.height == 3 * 4 * (120 // 2 + 1)
    assert series["t_s"].max() == 120.0
    # run fitness is the sum of robot fitness
    joined = robots.group_by("run_id").agg(pl.col("fitness").sum().alias("f")).join(runs, on="run_id")
    assert ((joined["f"] - joined["fitness"]).abs() < 1e-9).all()


def test_multirun_sweep_lands_in_one_store(tmp_path):
    root = tmp_path / "store"
    p = _abm("run", "-m", "controller=empirical,optimized_u_minus", "arena.fill_ratio=0.48,0.52",
             f"store.root={root}", "n_seeds=2", "sim.duration_s=60", "progress=false", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    runs = pl.scan_parquet(str(root / "runs"), hive_partitioning=True).collect()
    assert runs.height == 8
    cells = runs.group_by("group", "fill_ratio").len().sort("group", "fill_ratio")
    assert cells["len"].to_list() == [2, 2, 2, 2]
    assert set(runs["group"]) == {"u-/empirical", "u-/optimized_u_minus"}
    assert runs["run_id"].n_unique() == 8
