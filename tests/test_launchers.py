"""Hydra launchers: a joblib sweep of `abm run` lands every job's runs in one store; the SLURM
(submitit) launcher config composes with the project's settings and takes overrides."""

from __future__ import annotations

import subprocess
import sys

import polars as pl
from hydra import compose, initialize_config_dir

from abm import cli
from abm import store
from abm.commands import run as _run  # noqa: F401 - registers the run schemas

ABM = [sys.executable, "-c", "from abm.cli import main; main()"]


def test_joblib_sweep_runs_jobs_in_parallel_into_one_store(tmp_path):
    root = tmp_path / "store"
    proc = subprocess.run(
        [*ABM, "run", "-m", "controller=empirical,optimized_u_minus", "hydra/launcher=joblib",
         "hydra.launcher.n_jobs=2", "n_seeds=2", "sim.duration_s=30", f"store.root={root}", "progress=false"],
        cwd=tmp_path, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr
    assert "Joblib.Parallel(n_jobs=2" in proc.stdout + proc.stderr  # the joblib launcher ran the sweep
    runs = store.scan(root, "runs", "default").collect()
    assert runs.height == 4 and runs["run_id"].n_unique() == 4
    assert sorted(runs["group"].unique()) == ["u-/empirical", "u-/optimized_u_minus"]
    assert runs.group_by("group").agg(pl.col("seed").sort()).sort("group")["seed"].to_list() == [[0, 1], [0, 1]]
    assert len(list((root / "runs" / "campaign=default").glob("part-*.parquet"))) == 2  # one part per job
    assert proc.stdout.count("store: ") == 2


def _hydra_cfg(*overrides):
    with initialize_config_dir(config_dir=str(cli.conf_dir()), version_base=None):
        return compose(config_name="run", overrides=list(overrides), return_hydra_config=True)


def test_slurm_launcher_config_composes_with_its_defaults_and_overrides():
    cfg = _hydra_cfg("hydra/launcher=slurm", "hydra.launcher.partition=compute", "hydra.launcher.timeout_min=30")
    launcher = cfg.hydra.launcher
    assert launcher._target_ == "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher"
    assert (launcher.partition, launcher.timeout_min) == ("compute", 30)
    assert (launcher.cpus_per_task, launcher.mem_gb, launcher.max_num_timeout, launcher.name) == (16, 16, 0, "abm")
    assert launcher.submitit_folder.startswith("outputs/multirun/") and launcher.submitit_folder.endswith("/.submitit/%j")
    assert cfg.n_seeds == 10 and cfg.controller.name == "empirical"  # the app's config is untouched
    plain = _hydra_cfg("hydra/launcher=submitit_slurm").hydra.launcher
    assert plain._target_ == launcher._target_ and plain.timeout_min == 60  # the plugin's own defaults


def test_cli_prints_the_slurm_launcher_config(tmp_path):
    proc = subprocess.run([*ABM, "evaluate", "hydra/launcher=slurm", "hydra.launcher.account=proj", "--cfg",
                           "hydra", "-p", "hydra.launcher"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "SlurmLauncher" in proc.stdout and "account: proj" in proc.stdout and "timeout_min: 120" in proc.stdout
    assert list(tmp_path.iterdir()) == []
