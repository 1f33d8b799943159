"""`abm evaluate`: the grid plan, skip-on-rerun, resume after SIGKILL without loss or duplicates,
and one-line errors on bad input with nothing overwritten."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from abm import api
from abm.studies import analysis
from abm import store
from abm.commands import evaluate as ev
from abm.config import ControllerConfig, SimConfig, StoreConfig
from abm.errors import ConfigError
from abm.executors import ExecutorConfig
from conftest import abm_here

ABM = [sys.executable, "-c", "from abm.cli import main; main()"]
GROUPS = ["u-/empirical", "u-/optimized_u_minus", "u+/empirical", "u+/optimized_u_plus"]


def abm(*args, cwd, check=True, **kw):
    proc = subprocess.run([*ABM, *args], cwd=cwd, capture_output=True, text=True, timeout=120, **kw)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def tiny(tmp_path, **kw) -> ev.EvaluateConfig:
    cfg = ev.EvaluateConfig(n_seeds=2, campaign="t", out_dir=str(tmp_path / "out"), report=False,
                            progress=False, store=StoreConfig(root=str(tmp_path / "store")),
                            sim=SimConfig(duration_s=30.0))
    cfg.grid.fill_ratios = [0.52]
    return dataclasses.replace(cfg, **kw)


def parts(root, table="runs"):
    return sorted((Path(root) / table).glob("campaign=*/part-*.parquet"))


# --- the plan ------------------------------------------------------------------------------------

def test_plan_groups_are_presets_with_the_feedback_of_their_mode(tmp_path):
    cfg = tiny(tmp_path, controller=ControllerConfig(p_c=0.9))
    jobs = ev.plan(cfg)
    assert len(jobs) == 4 * 1 * 2 and [j.group for j in jobs[::2]] == GROUPS
    by = {j.group: j.controller for j in jobs}
    assert (by["u+/empirical"].tau, by["u+/empirical"].s, by["u+/empirical"].feedback) == (282, 564, True)
    assert (by["u-/empirical"].feedback, by["u-/optimized_u_minus"].h) == (False, 17)
    assert (by["u+/optimized_u_plus"].tau, by["u+/optimized_u_plus"].s) == (57, 912)
    assert all(c.p_c == 0.9 for c in by.values())  # controller.* keys the presets do not set
    for j in jobs:
        assert j.run_id == api.run_id(ev.run_config(cfg, j.fill_ratio), j.controller, j.seed)
    assert len({j.run_id for j in jobs}) == len(jobs)


def test_run_ids_are_stable_and_depend_on_the_effective_config(tmp_path):
    a = [j.run_id for j in ev.plan(tiny(tmp_path))]
    assert a == [j.run_id for j in ev.plan(tiny(tmp_path, campaign="other", out_dir="x"))]
    assert set(a).isdisjoint(j.run_id for j in ev.plan(tiny(tmp_path, sim=SimConfig(duration_s=31.0))))


def test_chunks_split_each_fill_ratio_evenly(tmp_path):
    cfg = tiny(tmp_path, n_seeds=25)
    cfg.grid.fill_ratios = [0.40, 0.60]
    got = ev.chunks(ev.plan(cfg), 64)
    assert [len(c) for c in got] == [50, 50, 50, 50]
    assert all(len({j.fill_ratio for j in c}) == 1 for c in got)
    assert sum(map(len, ev.chunks(ev.plan(cfg), 7))) == 200


def test_split_tail_shrinks_the_last_chunks_and_keeps_every_job_in_order(tmp_path):
    cfg = tiny(tmp_path, n_seeds=25)
    cfg.grid.fill_ratios = [0.40, 0.60]
    whole = ev.chunks(ev.plan(cfg), 64)  # 4 chunks of 50: a fill ratio's 100 runs (4 groups x 25 seeds) in two
    got = ev.split_tail(whole, 2)
    assert [j.run_id for c in got for j in c] == [j.run_id for c in whole for j in c]
    assert [len(c) for c in got] == [25, 25, 25, 25, 25, 25, 13, 12, 13, 12]  # halves, then the last two halved
    assert all(len({j.fill_ratio for j in c}) == 1 for c in got)  # each still one engine call's scenario
    assert ev.split_tail(whole, 1) == whole  # one slot: nothing to balance
    small = ev.split_tail(ev.chunks(ev.plan(cfg), 20), 2, min_runs=10)
    assert min(map(len, small)) >= 10 and len(small) > len(ev.chunks(ev.plan(cfg), 20))


@pytest.mark.parametrize("groups, fill_ratios, match", [
    (["u-/empirical", "u*/empirical"], [0.52], r"grid.groups='u\*/empirical' is invalid"),
    (["u-/no_such_preset"], [0.52], "grid.groups='u-/no_such_preset'"),
    (["empirical"], [0.52], "grid.groups='empirical'"),
    ([], [0.52], "grid.groups=\\[\\] is invalid"),
    (["u-/empirical"], [], "grid.fill_ratios=\\[\\] is invalid"),
    (["u-/empirical"], [1.5], "grid.fill_ratios=1.5"),
    (["u-/empirical", "u-/empirical"], [0.52], "must not repeat"),
])
def test_plan_rejects_bad_grids(tmp_path, groups, fill_ratios, match):
    cfg = tiny(tmp_path)
    cfg.grid.groups, cfg.grid.fill_ratios = groups, fill_ratios
    with pytest.raises(ConfigError, match=match):
        ev.plan(cfg)
    with pytest.raises(ConfigError, match="n_seeds=0"):
        ev.plan(tiny(tmp_path, n_seeds=0))


# --- the command -----------------------------------------------------------------------------------

def test_cli_small_grid_then_rerun_skips_everything(tmp_path, capsys, monkeypatch):
    """`abm evaluate` and its rerun in this process: what they print and write (the console script's own exit
    path: the real processes of test_resume_after_sigkill_loses_nothing_and_duplicates_nothing)."""
    root, out = tmp_path / "store", tmp_path / "out"
    args = ["evaluate", "n_seeds=3", "sim.duration_s=30", "grid.fill_ratios=[0.52]", f"store.root={root}",
            f"out_dir={out}", "campaign=small", "n_boot=200"]
    monkeypatch.chdir(tmp_path)
    code, stdout, stderr = abm_here(capsys, *args)
    assert code == 0, stderr
    assert "12 to run" in stdout
    assert "12/12" in stderr and "run/s" in stderr  # the progress bar
    runs = store.scan(root, "runs", "small").collect()
    assert runs.height == 12 and runs["run_id"].n_unique() == 12
    assert sorted(runs["group"].unique()) == sorted(GROUPS)
    assert runs.filter(pl.col("group").str.starts_with("u+"))["feedback"].all()
    assert set(runs["duration_s"]) == {30.0} and set(runs["fill_ratio"]) == {0.52}
    series = store.scan(root, "series", "small").collect()
    assert sorted(series["t_s"].unique()) == [float(t) for t in range(31)]  # every 1 s, 0 .. 30
    assert series.height == 12 * 31 * 4
    folder = out / "small"
    assert sorted(p.name for p in folder.iterdir()) == [
        "figure4_fitness.png", "figure5_belief.png", "figure6_histograms.png", "summary.md", "summary.parquet"]
    summary = pl.read_parquet(folder / "summary.parquet")
    assert summary.height == 4 and summary["n_runs"].to_list() == [3, 3, 3, 3]
    assert "| u+/optimized_u_plus | 0.52 | 3 |" in stdout
    assert (folder / "summary.md").read_text().count("| u-/") == 2
    n_parts = {t: len(parts(root, t)) for t in ("runs", "robots", "decisions", "series")}
    code, stdout, _ = abm_here(capsys, *args)
    assert code == 0 and "12 already stored, 0 to run" in stdout
    assert {t: len(parts(root, t)) for t in n_parts} == n_parts
    assert pl.read_parquet(folder / "summary.parquet").equals(summary)  # reproducible bootstrap


def test_resume_after_sigkill_loses_nothing_and_duplicates_nothing(tmp_path, capsys, monkeypatch):
    """The killed campaigns are real processes; the resume that completes it runs in this process."""
    root = tmp_path / "store"
    n_runs = 4 * 16
    args = ["evaluate", "n_seeds=16", "sim.duration_s=600", "grid.fill_ratios=[0.48]", "sim.batch_size=1",
            f"store.root={root}", f"out_dir={tmp_path / 'out'}", "campaign=k", "progress=false",
            "report=false"]  # (the report is test_cli_small_grid_then_rerun_skips_everything's)
    kills = 0
    for target in (3, 20):  # kill after a few chunks, then again further on
        proc = subprocess.Popen([*ABM, *args], cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                start_new_session=True)
        deadline = time.monotonic() + 90
        while len(parts(root)) < target and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.005)
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            kills += 1
        proc.wait()
        # every part on disk is complete and readable; leftovers are only hidden .tmp files
        for table in ("runs", "robots", "decisions", "series"):
            for part in parts(root, table):
                pq.read_table(part)
        stored = store.scan(root, "runs", "k").collect()
        assert stored["run_id"].n_unique() == stored.height < n_runs
    assert kills == 2, "the campaign finished before it could be killed: make it longer"
    monkeypatch.chdir(tmp_path)
    code, done, err = abm_here(capsys, *args)
    assert code == 0 and f"{n_runs} runs in the grid" in done, err
    runs = store.scan(root, "runs", "k").collect()
    assert runs.height == n_runs and runs["run_id"].n_unique() == n_runs
    # the interrupted campaign equals an uninterrupted one, run by run
    ref = tiny(tmp_path, n_seeds=16, campaign="ref", sim=SimConfig(duration_s=600.0, batch_size=64),
               executor=ExecutorConfig(kind="inline"))  # (in this process, as `abm evaluate`'s default threads)
    ref.grid.fill_ratios = [0.48]
    ev.evaluate(ref)
    a = runs.select("run_id", "group", "fitness", "n_flips").sort("run_id")
    b = store.scan(root, "runs", "ref").collect().select("run_id", "group", "fitness", "n_flips").sort("run_id")
    assert a.equals(b)
    assert analysis.robots(root, "k").collect().height == n_runs * 4
    s_k = analysis.summarize(root, "k", n_boot=100).drop("duration_s")
    s_ref = analysis.summarize(root, "ref", n_boot=100).drop("duration_s")
    assert s_k.equals(s_ref)


# --- bad input -------------------------------------------------------------------------------------

def _snapshot(folder: Path) -> dict:
    return {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_bad_input_gives_one_line_errors_and_writes_nothing(tmp_path, capsys, monkeypatch):
    """In this process (the console script's exit path: the real `abm evaluate` processes above)."""
    root = tmp_path / "store"
    foreign = root / "runs" / "campaign=paper" / "part-foreign.parquet"
    foreign.parent.mkdir(parents=True)
    pq.write_table(pa.table({"run_id": ["a"], "score": [1.0]}), foreign)
    (tmp_path / "file").write_text("not a folder")
    before = _snapshot(tmp_path)
    base = ["evaluate", "n_seeds=1", "sim.duration_s=5", f"out_dir={tmp_path / 'out'}"]
    cases = {
        "unknown group": ([*base, f"store.root={tmp_path / 'ok'}", "grid.groups=[u-/empirical,u-/bogus]"],
                          "grid.groups='u-/bogus' is invalid"),
        "empty grid": ([*base, f"store.root={tmp_path / 'ok'}", "grid.fill_ratios=[]"],
                       "grid.fill_ratios=[] is invalid"),
        "not writable": ([*base, f"store.root={tmp_path / 'file' / 'store'}"], "is not writable"),
        "foreign schema": ([*base, f"store.root={root}"], "has column 'score' unknown to table 'runs'"),
        "unknown grid preset": ([*base, "grid=nope"], "grid='nope' is not a preset"),
    }
    monkeypatch.chdir(tmp_path)
    for name, (args, _) in cases.items():
        code, out, err = abm_here(capsys, *args)
        assert code == 2, (name, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("abm evaluate: error: "), (name, err)
        assert cases[name][1] in lines[0], (name, lines[0])
    assert _snapshot(tmp_path) == before
    assert not (tmp_path / "out").exists() and not (tmp_path / "ok").exists()
