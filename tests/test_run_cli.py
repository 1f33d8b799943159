"""`abm run` end to end: tables in the store, summary printed, Hydra multirun into one store."""

import os
import subprocess
import sys
from pathlib import Path

import polars as pl

from abm import store
from conftest import abm_here, one_line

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


def test_multirun_sweep_lands_in_one_store(tmp_path, capsys, monkeypatch):
    """Hydra's basic launcher (its jobs one after the other) in this process; the joblib launcher's real process
    with jobs in parallel: test_launchers."""
    root = tmp_path / "store"
    monkeypatch.chdir(tmp_path)
    code, _, err = abm_here(capsys, "run", "-m", "controller=empirical,optimized_u_minus", "arena.fill_ratio=0.48,0.52",
                            f"store.root={root}", "n_seeds=2", "sim.duration_s=60", "progress=false")
    assert code == 0, err
    runs = pl.scan_parquet(str(root / "runs"), hive_partitioning=True).collect()
    assert runs.height == 8
    cells = runs.group_by("group", "fill_ratio").len().sort("group", "fill_ratio")
    assert cells["len"].to_list() == [2, 2, 2, 2]
    assert set(runs["group"]) == {"u-/empirical", "u-/optimized_u_minus"}
    assert runs["run_id"].n_unique() == 8


def test_direct_path_equals_hydra_path(tmp_path, monkeypatch):
    """A plain `abm run` is composed once and its task called directly (cli.DIRECT_VERBS); a hydra.*
    override sends the same command through Hydra's runner: the same tables, the same output, and
    Hydra's job logging (INFO to stdout) in both."""
    import logging

    import abm.commands.run  # noqa: F401 - registers the schemas, as cli.main does
    from abm import cli

    assert cli.compose("run", ["-m", "seed=1,2"]) == (None, None)
    cfg, err = cli.compose("run", ["n_seeds=2"], with_hydra=True)
    assert err is None and "hydra" in cfg and "hydra" not in cli.task_config(cfg) and "hydra" in cfg
    assert cli.compose("run", ["n_seeds=x"])[1].startswith("Error merging override n_seeds=x")
    args = ["n_seeds=2", "seed=3", "sim.duration_s=30", "progress=false", "campaign=direct"]
    direct = _abm("run", f"store.root={tmp_path / 'a'}", *args, cwd=tmp_path)
    hydra = _abm("run", f"store.root={tmp_path / 'b'}", *args, "hydra.job.chdir=false", cwd=tmp_path)
    assert direct.returncode == hydra.returncode == 0, direct.stderr + hydra.stderr
    cols = ["run_id", "seed", "fitness", "n_decisions"]
    a = store.scan(tmp_path / "a", "runs").collect().select(cols).sort("run_id")
    b = store.scan(tmp_path / "b", "runs").collect().select(cols).sort("run_id")
    assert a.height == 2 and a.equals(b)

    def shape(text):  # the printed lines, without the speed and the store path
        return [ln.rsplit("|", 1)[0] if "runs/s" in ln else ln.split(":")[0] for ln in text.splitlines() if ln.strip()]

    assert shape(direct.stdout) == shape(hydra.stdout)
    # in-process: the direct path configures the root logger as Hydra's job_logging=stdout does
    monkeypatch.setattr(logging.getLogger(), "handlers", [])
    seen = {}
    module = type("M", (), {"main": type("F", (), {"__wrapped__": staticmethod(
        lambda task: seen.update(level=logging.getLogger().level, task=task))})})
    cli.run_direct(module, cfg)
    assert seen["level"] == logging.INFO and "hydra" not in seen["task"]
    assert [h.stream for h in logging.getLogger().handlers] == [sys.stdout]


def test_closed_stdout_gives_one_line_and_status_141(tmp_path):
    """`abm run ... | head -0`: the reader is gone before the summary is printed."""
    env = dict(os.environ, NUMBA_NUM_THREADS="2")
    p = subprocess.Popen([ABM, "run", f"store.root={tmp_path / 'store'}", "n_seeds=2", "sim.duration_s=20",
                          "progress=false"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                         env=env)
    p.stdout.close()  # before the child's first line (its imports alone take most of a second)
    err = p.stderr.read()
    assert p.wait(timeout=300) == 141
    assert err.strip().splitlines() == ["abm: stdout was closed by its reader (broken pipe): stopped"]


def test_console_freezes_the_import_time_objects_before_the_verb(tmp_path):
    """The console script runs a verb with the objects of its imports out of the collector's view (gc.freeze);
    main() as a library call (tests, notebooks) leaves the collector as it is."""
    code = ("import gc, sys\n"
            "from abm import cli\n"
            "seen = []\n"
            "cli.run_direct = lambda module, cfg: seen.append(gc.get_freeze_count())\n"
            "cli.main(['abm', 'store', 'info', f'store.root={sys.argv[1]}'], freeze_gc=sys.argv[2] == '1')\n"
            "print(seen[0])\n")
    frozen = [int(subprocess.run([sys.executable, "-c", code, str(tmp_path / "store"), flag], capture_output=True,
                                 text=True, check=True, timeout=300).stdout.split()[-1]) for flag in ("1", "0")]
    assert frozen[0] > 10_000  # numba, hydra, polars: far more than a few objects
    assert frozen[1] == 0


def test_console_collects_no_garbage_before_the_verb_and_turns_the_collector_on_for_it(tmp_path):
    """The console script imports and composes with the collector off (no collection walks the import-time objects),
    then freezes them and runs the verb with the collector on."""
    code = ("import gc, sys\n"
            "from abm import cli\n"
            "def collections():\n"
            "    return sum(g['collections'] for g in gc.get_stats())\n"
            "before = collections()  # (Python's own start-up runs some)\n"
            "def probe(module, cfg):\n"
            "    print(gc.isenabled(), collections() - before, gc.get_freeze_count(), flush=True)\n"
            "cli.run_direct = probe\n"
            "sys.argv = ['abm', 'store', 'info', 'store.root=' + sys.argv[1]]\n"
            "cli.console()\n")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "store")], capture_output=True, text=True,
                         check=True, timeout=300).stdout.split()
    assert out[0] == "True"  # on for the verb
    assert int(out[1]) == 0  # (with it on, the imports alone run collections of every generation)
    assert int(out[2]) > 10_000


def test_console_checks_a_sweeps_jobs_with_the_collector_on(tmp_path):
    """A sweep's jobs are each composed and checked before the first runs (cli.check_sweep): their garbage is
    collected as it comes, not held until the verb."""
    code = ("import gc, sys\n"
            "from abm import cli\n"
            "def check(verb, module, args):\n"
            "    print(gc.isenabled(), flush=True)\n"
            "    return 'stop here'\n"
            "cli.check_sweep = check\n"
            "sys.argv = ['abm', 'run', '-m', 'n_seeds=1,2', 'store.root=' + sys.argv[1]]\n"
            "cli.console()\n")
    p = subprocess.run([sys.executable, "-c", code, str(tmp_path / "store")], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 2 and "stop here" in p.stderr
    assert p.stdout.split() == ["True"]


def _blas_after_console(env_value):
    """(OPENBLAS_NUM_THREADS, the process's unnamed threads: the main one and OpenBLAS's) once the console script
    has imported numpy and scipy.linalg (`abm store info` of an empty store), with OPENBLAS_NUM_THREADS unset or
    set to env_value."""
    code = ("import os, sys\n"
            "from abm import cli\n"
            "def probe(module, cfg):\n"
            "    import numpy, scipy.linalg  # (each loads its OpenBLAS)\n"
            "    comm = lambda task: open(f'/proc/self/task/{task}/comm').read()  # (polars' threads have names)\n"
            "    threads = sum(comm(task) == comm(os.getpid()) for task in os.listdir('/proc/self/task'))\n"
            "    print(os.environ.get('OPENBLAS_NUM_THREADS'), threads, flush=True)\n"
            "cli.run_direct = probe\n"
            "sys.argv = ['abm', 'store', 'info', 'store.root=' + sys.argv[1]]\n"
            "cli.console()\n")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if env_value is not None:
        env["OPENBLAS_NUM_THREADS"] = env_value
    out = subprocess.run([sys.executable, "-c", code, "missing-store"], capture_output=True, text=True, check=True,
                         timeout=300, env=env).stdout.split()
    return out[0], int(out[1])


def test_console_loads_blas_without_its_thread_pool_unless_the_user_asks():
    """OpenBLAS's idle threads poll for work (0.2 CPU-s a process on 2 cores) and abm calls no BLAS: the console
    script starts numpy with one BLAS thread; a user's own OPENBLAS_NUM_THREADS is kept."""
    value, threads = _blas_after_console(None)
    assert value == "1" and threads == 1  # the main thread alone
    value, threads = _blas_after_console("2")
    assert value == "2" and threads >= 2  # (numpy's and scipy's OpenBLAS: one more thread each)


def test_run_gathers_batches_into_fewer_larger_stored_batches(tmp_path, capsys, monkeypatch):
    """store.write_runs: kernel batches of 2 runs gathered into stored batches of 4 (the last holds the rest);
    every run stored once, each stored batch whole in every table; a bad value is one line, nothing written."""
    root = tmp_path / "store"
    monkeypatch.chdir(tmp_path)  # in this process: what it stores (the console script's run: the tests above)
    code, _, err = abm_here(capsys, "run", f"store.root={root}", "n_seeds=10", "sim.batch_size=2", "store.write_runs=4",
                            "sim.duration_s=5", "progress=false")
    assert code == 0, err
    for table in ("runs", "robots", "decisions"):
        parts = store.part_files(root, table, "default")
        assert len(parts) == 3, (table, parts)
    runs = store.scan(root, "runs").collect()
    assert sorted(runs["seed"].to_list()) == list(range(10))
    assert sorted(pl.read_parquet(f).height for f in store.part_files(root, "runs", "default")) == [2, 4, 4]
    code, _, err = abm_here(capsys, "run", f"store.root={tmp_path / 'other'}", "store.write_runs=0")
    line = one_line(err)
    assert code == 2 and "store.write_runs" in line and "0" in line
    assert not (tmp_path / "other").exists()


def _count_calls(monkeypatch, module, name: str, seen: list) -> None:
    fn = getattr(module, name)

    def counted(*args, **kw):
        seen.append(args)
        return fn(*args, **kw)

    monkeypatch.setattr(module, name, counted)


def _stored(root) -> dict:
    return {t: store.scan(root, t).collect().drop("wall_s", strict=False).sort("run_id", maintain_order=True)
            for t in ("runs", "robots", "decisions")}


def test_run_draws_each_seeds_start_poses_once(tmp_path, capsys, monkeypatch):
    """`abm run` checks every seed's placement before anything runs and its batches reuse the poses it drew (only
    the warm-up's two-step run draws the first seed's again); a batch past the poses it keeps (run.KEEP_POSES_BYTES)
    draws its own, with the same results."""
    from collections import Counter

    from abm import engine
    from abm.commands import run as run_verb
    from abm.world import scenario

    monkeypatch.chdir(tmp_path)
    drawn: list = []
    for module in (scenario, engine):  # check_placements imports it from scenario, the engine holds its own name
        _count_calls(monkeypatch, module, "initial_poses", drawn)
    args = ["n_seeds=7", "seed=20", "sim.batch_size=2", "sim.duration_s=20", "progress=false"]
    code, _, err = abm_here(capsys, "run", f"store.root={tmp_path / 'a'}", *args)
    assert code == 0, err
    assert Counter(int(a[1]) for a in drawn) == Counter(range(20, 27)) + Counter([20])
    drawn.clear()
    monkeypatch.setattr(run_verb, "KEEP_POSES_BYTES", 3 * (3 * 8 * 4))  # the first 3 seeds' poses (4 robots)
    code, _, err = abm_here(capsys, "run", f"store.root={tmp_path / 'b'}", *args)
    assert code == 0, err
    # the batch of seeds 22 and 23 holds a kept pose and one not kept: it draws both
    assert Counter(int(a[1]) for a in drawn) == Counter(range(20, 27)) + Counter([20]) + Counter(range(22, 27))
    a, b = _stored(tmp_path / "a"), _stored(tmp_path / "b")
    for t in a:
        assert a[t].height > 0 and a[t].equals(b[t]), t


def test_run_of_a_later_unplaceable_seed_fails_before_anything_runs(tmp_path, capsys, monkeypatch):
    """20 robots with one placement draw each: seeds 3 and 4 place, seed 5 does not. In batches of one run the
    third batch's seed still fails the command before any kernel call: one line naming it, nothing written."""
    from abm.kernels import events, stepped

    monkeypatch.chdir(tmp_path)
    calls: list = []
    for module in (events, stepped):
        _count_calls(monkeypatch, module, "simulate_batch", calls)
    root = tmp_path / "store"
    code, _, err = abm_here(capsys, "run", f"store.root={root}", "seed=3", "n_seeds=3", "sim.batch_size=1",
                            "robot.n=20", "robot.max_placement_draws=1", "sim.duration_s=10", "progress=false")
    line = one_line(err)
    assert code == 2 and line.startswith("abm run: error: robot.n=20") and "(seed 5)" in line, err
    assert calls == [] and not root.exists()
