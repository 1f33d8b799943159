"""The `executor` group on Dask distributed (and the local pool): a real scheduler and two workers as
separate processes on 127.0.0.1; `abm evaluate` through `executor=dask executor.address=...` gives
the same store as `executor=local` even when a worker is SIGKILLed mid-task; an unreachable
scheduler is one line and exit 2 with nothing written; `abm optimize` on a LocalCluster equals the
local pool; the scaling benchmark; local pool workers do not outlive a killed command."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import polars as pl
import psutil
import pytest

from abm import executors
from abm.bench import scaling as bench_scaling
from abm import store
from abm.config import BenchConfig
from abm.errors import ConfigError
from abm.executors import ExecutorConfig
from conftest import abm_here, evaluate_small

ABM = [sys.executable, "-c", "from abm.cli import main; main()"]
DASK = str(Path(sys.executable).with_name("dask"))
TASK_DELAY_S = 1.0  # per chunk on the test workers, so a kill lands mid-task

# 2 groups x 1 fill ratio x 6 seeds x 60 s, chunks of 2: six tasks
SMALL = ["n_seeds=6", "sim.duration_s=60", "grid.groups=[u-/empirical,u-/optimized_u_minus]",
         "grid.fill_ratios=[0.52]", "sim.batch_size=2", "campaign=c", "report=false", "progress=false"]
TABLES = ("runs", "robots", "decisions", "series")

# Loaded by each test worker (`dask worker --preload`): every chunk task logs its start and end
# with the worker's pid and sleeps TASK_DELAY_S first. Tasks are pickled by reference, so the
# worker runs this wrapper in place of abm.executors.run_batch_task.
PRELOAD = '''
import os, time
import abm.executors as ex

# dask may execute a preload file more than once in one process: wrap the original exactly once
if not hasattr(ex, "_test_original_run_batch_task"):
    ex._test_original_run_batch_task = ex.run_batch_task


def _logged(run_cfg, seeds, controllers, series_every_s, threads):
    key = f"{controllers[0].name}-{int(controllers[0].feedback)}-{run_cfg.arena.fill_ratio}-" + "_".join(map(str, seeds))
    log = os.environ["ABM_TEST_TASK_LOG"]
    with open(log, "a") as fh:
        fh.write(f"start {os.getpid()} {key} {threads}\\n")
    time.sleep(float(os.environ["ABM_TEST_TASK_DELAY_S"]))
    out = ex._test_original_run_batch_task(run_cfg, seeds, controllers, series_every_s, threads)
    with open(log, "a") as fh:
        fh.write(f"end {os.getpid()} {key} {threads}\\n")
    return out


ex.run_batch_task = _logged
'''


def _stop(procs) -> None:
    for p in reversed(procs):
        if p.poll() is None:
            p.terminate()
    for p in reversed(procs):
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=10)


@pytest.fixture
def cluster(tmp_path):
    """`dask scheduler` + two `dask worker` processes (1 thread each, NUMBA_NUM_THREADS=1)."""
    from distributed import Client

    sched_file = tmp_path / "scheduler.json"
    preload = tmp_path / "slow_tasks.py"
    preload.write_text(PRELOAD)
    log = tmp_path / "tasks.log"
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "ABM_TEST_TASK_LOG": str(log),
           "ABM_TEST_TASK_DELAY_S": str(TASK_DELAY_S)}
    procs: list[subprocess.Popen] = []
    logs = [open(tmp_path / f"proc{i}.log", "w") for i in range(3)]
    try:
        procs.append(subprocess.Popen(
            [DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--scheduler-file", str(sched_file),
             "--no-dashboard"], stdout=logs[0], stderr=subprocess.STDOUT, cwd=tmp_path, env=env))
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline and procs[0].poll() is None:
            time.sleep(0.05)
        assert sched_file.exists(), (tmp_path / "proc0.log").read_text()
        for i in (1, 2):
            procs.append(subprocess.Popen(
                [DASK, "worker", "--scheduler-file", str(sched_file), "--nthreads", "1", "--nworkers", "1",
                 "--no-nanny", "--no-dashboard", "--host", "127.0.0.1", "--preload", str(preload)],
                stdout=logs[i], stderr=subprocess.STDOUT, cwd=tmp_path, env=env))
        with Client(scheduler_file=str(sched_file), timeout=30) as client:
            client.wait_for_workers(2, timeout=90)
            address = client.scheduler.address
            pids = set(client.run(os.getpid).values())
        assert pids == {procs[1].pid, procs[2].pid}  # --no-nanny: the process is the worker
        yield {"address": address, "scheduler_file": sched_file, "workers": procs[1:], "log": log}
    finally:
        _stop(procs)
        for fh in logs:
            fh.close()


def _abm(*args, cwd, timeout=180):
    return subprocess.run([*ABM, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout)


def _tables(root, campaign="c") -> dict[str, pl.DataFrame]:
    out = {}
    for t in TABLES:
        df = store.scan(root, t, campaign).collect()
        key = [c for c in ("run_id", "robot", "t_s", "decision") if c in df.columns]
        out[t] = df.drop([c for c in ("wall_s",) if c in df.columns]).sort(key)
    return out


def _parts(root, table="runs"):
    return sorted((Path(root) / table).glob("campaign=*/part-*.parquet"))


# --- a real scheduler, two workers, one killed -----------------------------------------------------

def test_evaluate_on_dask_survives_a_killed_worker_and_equals_local(tmp_path, cluster, capsys, monkeypatch):
    """The reference campaign runs in this process (executor=inline: the local pool writes the same store,
    test_evaluate_inline_and_local_pool_write_the_same_store)."""
    from abm import cli

    local_root, dask_root = tmp_path / "local", tmp_path / "dask"
    monkeypatch.chdir(tmp_path)
    cli.main(["abm", "evaluate", *SMALL, f"store.root={local_root}", "executor=inline"])  # the reference, here
    expected = _tables(local_root)
    assert expected["runs"].height == 12

    proc = subprocess.Popen([*ABM, "evaluate", *SMALL, f"store.root={dask_root}", "executor=dask",
                             f"executor.address={cluster['address']}"],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    victim, survivor = cluster["workers"]
    deadline = time.monotonic() + 60
    while not _parts(dask_root) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert proc.poll() is None, "the campaign ended before a worker could be killed"
    os.kill(victim.pid, signal.SIGKILL)  # after the first chunk landed in the store
    victim.wait(timeout=10)
    stored_at_kill = store.scan(dask_root, "runs", "c").collect().height
    out, err = proc.communicate(timeout=90)
    assert proc.returncode == 0, err
    assert 0 < stored_at_kill < 12
    assert "executor dask (scheduler tcp://127.0.0.1:" in out and "12 runs in" in out

    # the victim died inside a task (started, never ended), and that chunk was re-run on the survivor
    events = [ln.split() for ln in cluster["log"].read_text().splitlines()]
    started = {(pid, key) for ev, pid, key, _ in events if ev == "start"}
    ended = {(pid, key) for ev, pid, key, _ in events if ev == "end"}
    lost = {key for pid, key in started - ended if pid == str(victim.pid)}
    assert lost, events
    assert all((str(survivor.pid), key) in ended for key in lost)
    assert {threads for *_, threads in events} == {"1"}  # one numba thread per task

    # no run missing, none twice, one part per chunk, identical to the local pool's store
    got = _tables(dask_root)
    assert got["runs"]["run_id"].n_unique() == got["runs"].height == 12
    assert len(_parts(dask_root)) == 6 and len(_parts(local_root)) == 6
    for t in TABLES:
        assert got[t].equals(expected[t]), t
    np.testing.assert_array_equal(got["runs"]["fitness"].to_numpy(), expected["runs"]["fitness"].to_numpy())

    # a rerun on the one remaining worker (in this process) finds everything stored and writes nothing
    code, again, err = abm_here(capsys, "evaluate", *SMALL, f"store.root={dask_root}", "executor=dask",
                                f"executor.scheduler_file={cluster['scheduler_file']}")
    assert code == 0, err
    assert "12 already stored, 0 to run" in again and len(_parts(dask_root)) == 6


# --- an unreachable scheduler ----------------------------------------------------------------------

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_scheduler_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, monkeypatch):
    """In this process (no scheduler, no worker: nothing but a connection that fails)."""
    address = f"tcp://127.0.0.1:{_free_port()}"  # nothing listens there
    # connect_timeout_s: how long the connection is retried; nothing will answer, so a short one only waits less
    dask_args = ["executor=dask", f"executor.address={address}", "executor.connect_timeout_s=0.5"]
    cases = {
        "evaluate": (["evaluate", *SMALL, f"store.root={tmp_path / 's1'}", f"out_dir={tmp_path / 'o1'}", *dask_args],
                     f"abm evaluate: error: executor.address='{address}': no Dask scheduler answered within 0.5 s"),
        "optimize": (["optimize", "pso.n_particles=2", "pso.n_evals=2", "pso.n_iterations=1", "sim.duration_s=5",
                      f"store.root={tmp_path / 's2'}", f"out_dir={tmp_path / 'o2'}", "progress=false", *dask_args],
                     f"abm optimize: error: executor.address='{address}': no Dask scheduler answered within 0.5 s"),
        "no scheduler file": (["evaluate", *SMALL, f"store.root={tmp_path / 's3'}", "executor=dask",
                               f"executor.scheduler_file={tmp_path / 'missing.json'}"],
                              "abm evaluate: error: executor.scheduler_file="),
        "address on local": (["evaluate", *SMALL, f"store.root={tmp_path / 's4'}", "executor=local",
                              f"executor.address={address}"],
                             "executor.address='tcp://127.0.0.1:"),
    }
    monkeypatch.chdir(tmp_path)
    for name, (args, wanted) in cases.items():
        t0 = time.monotonic()
        code, _, err = abm_here(capsys, *args)
        assert code == 2, (name, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and wanted in lines[0], (name, err)
        assert time.monotonic() - t0 < 30, name  # bounded by connect_timeout_s, not hanging
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no store, no run folder, nothing


def test_executor_config_is_checked_before_anything_starts():
    for kwargs, key in [({"kind": "slurm"}, "executor.kind"), ({"workers": 0}, "executor.workers"),
                        ({"kind": "dask", "retries": -1}, "executor.retries"),
                        ({"kind": "dask", "workers_timeout_s": 0}, "executor.workers_timeout_s"),
                        ({"kind": "dask", "address": "tcp://a:1", "scheduler_file": "f"}, "executor.address"),
                        ({"kind": "inline", "scheduler_file": "f"}, "executor.scheduler_file")]:
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            executors.make_executor(ExecutorConfig(**kwargs))
    assert executors.task_threads(ExecutorConfig(kind="dask"), 4) == 1
    assert executors.task_threads(ExecutorConfig(kind="local", workers=1), None) == executors.cores()
    assert executors.task_threads(ExecutorConfig(kind="local", workers=2), 3) == 3


# --- optimize on a LocalCluster ---------------------------------------------------------------------

def test_optimize_on_a_dask_localcluster_equals_the_local_pool(tmp_path, capsys, monkeypatch):
    """The local pool's optimization in this process (its workers are processes all the same); the Dask one
    through a real `abm optimize`."""
    base = ["optimize", "pso.n_particles=3", "pso.n_evals=2", "pso.n_iterations=2", "pso.n_validation_seeds=2",
            "pso.n_validate_candidates=1", "sim.duration_s=30", "progress=false", "campaign=o",
            f"store.root={tmp_path / 'store'}"]
    monkeypatch.chdir(tmp_path)
    code, out, err = abm_here(capsys, *base, "executor=local", "executor.workers=2", f"out_dir={tmp_path / 'local'}")
    assert code == 0, err
    runs = {"local": out}
    proc = _abm(*base, "executor=dask", "executor.workers=2", f"out_dir={tmp_path / 'dask'}", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    runs["dask"] = proc.stdout
    evals = store.scan(tmp_path / "store", "pso_evals", "o").collect()
    a, b = (evals.filter(pl.col("optimization_id") == k).drop("optimization_id").sort("iteration", "particle",
                                                                                         "kind", "seed")
            for k in ("local", "dask"))
    assert a.height == b.height == 2 * (3 + 3) * 2 - 3 * 2  # iteration 0 has no personal bests to re-evaluate
    assert a.equals(b)
    def results(stdout):  # the best and the validation lines (not the folder or figure paths)
        return [ln for ln in stdout.splitlines() if not ln.startswith(("abm optimize: run folder", "figure 3:"))]

    assert results(runs["local"]) == results(runs["dask"]) and "global best" in runs["dask"]


# --- the scaling benchmark --------------------------------------------------------------------------

def test_bench_scaling_times_local_and_dask_on_the_same_batch():
    cfg = BenchConfig(scaling_runs=12, scaling_duration_s=20.0, scaling_workers=2, scaling_repeat=1)
    out = bench_scaling.bench_scaling(cfg)
    assert out["runs"] == 12 and out["workers"] == 2 and out["identical"] is True
    assert out["local_s"] > 0 and out["dask_s"] > 0 and out["inline_s"] > 0
    assert out["overhead_pct"] == pytest.approx(100.0 * (out["dask_s"] / out["local_s"] - 1.0))
    table = bench_scaling.format_table(out)
    assert "local" in table and "dask" in table and "overhead" in table
    json.dumps(out)  # goes into the bench JSON
    with pytest.raises(ConfigError, match="scaling_runs"):
        bench_scaling.check(BenchConfig(scaling_runs=0))


# --- local pool workers die with a killed command ---------------------------------------------------

def test_local_pool_workers_exit_when_the_command_is_killed(tmp_path):
    root = tmp_path / "store"
    args = ["evaluate", "n_seeds=40", "sim.duration_s=3600", "grid.fill_ratios=[0.48]", "sim.batch_size=4",
            f"store.root={root}", "report=false", "progress=false", "executor=local", "executor.workers=2"]
    proc = subprocess.Popen([*ABM, *args], cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.monotonic() + 120
    while not _parts(root) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert proc.poll() is None, "the campaign ended before it could be killed"
    children = [c for c in psutil.Process(proc.pid).children(recursive=True) if "resource_tracker" not in
                " ".join(c.cmdline())]
    assert len(children) >= 2
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    _, alive = psutil.wait_procs(children, timeout=20)
    assert not alive, [c.pid for c in alive]


def test_evaluate_inline_and_local_pool_write_the_same_store(tmp_path):
    roots = {kind: evaluate_small(tmp_path / kind, kind, 2 if kind == "local" else 1) for kind in ("inline", "local")}
    a, b = _tables(roots["inline"]), _tables(roots["local"])
    assert a["runs"].height == 4 * 2 * 3 and a["runs"]["run_id"].n_unique() == 24
    for t in TABLES:
        assert a[t].equals(b[t]), t
    # 12 runs per fill ratio in chunks of at most 4: three parts per fill ratio, whichever executor
    assert len(_parts(roots["inline"])) == len(_parts(roots["local"])) == 6
