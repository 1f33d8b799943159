"""`abm optimize` end to end: the executor (1 vs 2 workers), history/figure/validation in the store,
SIGKILL + resume equivalence (subprocess), bad input (one line on stderr, exit 2, checkpoint
untouched), and a tiny run on the real simulator."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from abm import store
from abm.pso import checkpoint, core
from abm.pso.config import ExecutorConfig, named_bounds
from abm.pso.executor import InlineExecutor, evaluate_batched, make_executor
from abm.pso.objectives import NoisyFunction
from conftest import optimize_here

REPO = Path(__file__).resolve().parent.parent
CHEAP = ["objective.name=sphere", "objective.noise_sd=0.2", "executor=inline", "progress=false",
         "pso.n_validation_seeds=6", "pso.n_validate_candidates=2"]


_abm = optimize_here  # `abm optimize` in this process (conftest)


@pytest.fixture
def no_figure3():
    """Figure 3 not drawn (over a second of matplotlib per run; drawn and checked by
    test_optimize_writes_history_validation_and_figure): the folders of the runs that reached it."""
    from abm.pso import figure

    reached = []
    with pytest.MonkeyPatch.context() as mp:  # its own: a test's monkeypatch.undo() leaves it in place
        mp.setattr(figure, "figure3", lambda root, campaign, opt_id, out, **kw: reached.append(Path(out).parent) or Path(out))
        yield reached


def _paths(tmp_path, name="run"):
    return tmp_path / name, tmp_path / "store"


def test_results_do_not_depend_on_the_number_of_workers():
    lb, ub = named_bounds("paper")
    f = NoisyFunction.on_box("rastrigin", (56.0, 178.0, 29.0, 17.0), lb, ub, noise_sd=0.5)
    rng = np.random.default_rng(0)
    pos = rng.uniform(lb, ub, size=(7, 4))
    seeds = rng.integers(0, 10_000, size=(7, 5))
    expected = f(pos, seeds)
    for kind, workers in (("local", 1), ("local", 2), ("inline", 1)):
        with make_executor(ExecutorConfig(kind=kind, workers=workers)) as ex:
            got = evaluate_batched(ex, workers, f, pos, seeds)
        np.testing.assert_array_equal(got, expected)
    # chunking alone (more chunks than rows, uneven chunks) changes nothing either
    for chunks in (1, 3, 35, 100):
        np.testing.assert_array_equal(evaluate_batched(InlineExecutor(), chunks, f, pos, seeds), expected)


def test_optimize_writes_history_validation_and_figure(tmp_path, capsys):
    run, root = _paths(tmp_path)
    code, out, err = _abm(capsys, *CHEAP, "pso.n_particles=4", "pso.n_evals=3", "pso.n_iterations=5",
                          f"out_dir={run}", f"store.root={root}", "campaign=t")
    assert code == 0, err
    assert f"run folder {run}" in out.splitlines()[0]
    assert "reduction of the median" in out and "empirical" in out
    ck = checkpoint.load(run)
    assert ck.state.iteration == 5 and ck.meta["validated"] is True
    pso = store.scan(root, "pso", "t").collect()
    evals = store.scan(root, "pso_evals", "t").collect()
    val = store.scan(root, "validation", "t").collect()
    assert pso.height == 5 * 4 and pso.unique(["iteration", "particle"]).height == 20
    assert evals.height == (4 + 4 * 8) * 3
    names = set(val["candidate"])
    assert val.height == 3 * 6 and len(names) == 3 and {"gbest", "empirical"} < names
    assert [n for n in names if n not in ("gbest", "empirical")][0].startswith("pbest-")
    # held-out seeds: never a training seed
    assert val["seed"].min() >= 1_000_000 and evals["seed"].max() < 1_000_000
    assert set(val["seed"]).isdisjoint(set(evals["seed"]))
    emp = val.filter(pl.col("candidate") == "empirical")
    assert emp.select("tau", "s", "d_mm", "h").unique().rows() == [(282.0, 564.0, 50.0, 0.0)]
    best = val.filter(pl.col("candidate") == "gbest")
    np.testing.assert_array_equal(best.select("tau", "s", "d_mm", "h").unique().to_numpy()[0], ck.state.gbest_position)
    assert (run / "figure3.png").stat().st_size > 10_000
    # running the finished folder again validates nothing twice
    code, out2, err = _abm(capsys, *CHEAP, "pso.n_particles=4", "pso.n_evals=3", "pso.n_iterations=5",
                           f"resume={run}", f"store.root={root}", "campaign=t")
    assert code == 0, err
    assert store.scan(root, "validation", "t").collect().height == val.height
    assert store.scan(root, "pso", "t").collect().height == pso.height


def test_chiu2023_preset_uses_common_seeds(tmp_path, capsys):
    run, root = _paths(tmp_path)
    code, out, err = _abm(capsys, *CHEAP, "pso=chiu2023", "pso.n_particles=3", "pso.n_iterations=3",
                          f"out_dir={run}", f"store.root={root}")
    assert code == 0, err
    evals = store.scan(root, "pso_evals").collect()
    assert evals.height == 3 * 3 * 10 and set(evals["kind"]) == {"particle"}
    assert sorted(evals["seed"].unique()) == list(range(10))
    params = checkpoint.load(run).params
    assert (params.w, params.w_p, params.w_n, params.gbest_margin) == (-0.1832, 0.5287, 3.1913, 0.01)
    assert params.topology == "global" and not params.reevaluate_pbest


def _cli_args(run, root, iters):
    return [sys.executable, "-m", "abm.cli", "optimize", *CHEAP, "objective.delay_s=0.04", "pso.n_particles=4",
            "pso.n_evals=3", f"pso.n_iterations={iters}", "seed=5", f"store.root={root}", "campaign=k"], run


def test_sigkill_then_resume_reaches_the_uninterrupted_final_state(tmp_path, capsys, monkeypatch, no_figure3):
    """The killed optimization is a real process; the uninterrupted reference and the resume run in this
    process (what they store and print)."""
    iters = 25
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    root = tmp_path / "store"
    args, ref = _cli_args(tmp_path / "ref", root, iters)
    here = args[args.index("optimize") + 1:]
    monkeypatch.chdir(tmp_path)
    code, _, err = _abm(capsys, *here, f"out_dir={ref}")
    assert code == 0, err

    killed = tmp_path / "killed"
    proc = subprocess.Popen([*args, f"out_dir={killed}"], cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    deadline = time.time() + 60
    reached = -1
    while time.time() < deadline:
        if checkpoint.exists(killed):
            reached = checkpoint.load(killed).state.iteration
            if reached >= 3:
                time.sleep(0.02)  # into the next iteration's evaluation (each takes >= 0.04 s)
                break
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    at_kill = checkpoint.load(killed).state.iteration
    assert 3 <= at_kill < iters, at_kill  # really interrupted mid-run

    code, out, err = _abm(capsys, *here, f"resume={killed}")
    assert code == 0, err
    assert f"resumed at iteration {at_kill}" in out
    a, b = checkpoint.load(ref), checkpoint.load(killed)
    assert core.states_equal(a.state, b.state)
    assert a.config_hash == b.config_hash and b.state.iteration == iters
    assert no_figure3 == [ref, killed]

    # the store holds every iteration exactly once, equal to the uninterrupted run's rows
    def rows(opt_id, table):
        df = store.scan(root, table, "k").filter(pl.col("optimization_id") == opt_id).collect()
        return df.drop("optimization_id", "campaign").sort(df.drop("optimization_id", "campaign").columns)

    for table in ("pso", "pso_evals", "validation"):
        ra, rb = rows("ref", table), rows("killed", table)
        assert ra.height > 0 and ra.equals(rb), table
    assert rows("killed", "pso").height == iters * 4


class Crash(Exception):
    pass


@pytest.mark.parametrize("point", ["after_checkpoint", "after_history"])
def test_a_crash_at_either_point_resumes_without_gaps_or_duplicates(tmp_path, capsys, monkeypatch, point, no_figure3):
    import abm.commands.optimize as opt

    root = tmp_path / "store"
    base = [*CHEAP, "pso.n_particles=3", "pso.n_evals=2", "pso.n_iterations=5", f"store.root={root}"]
    assert _abm(capsys, *base, f"out_dir={tmp_path / 'ref'}")[0] == 0
    crashed = []
    if point == "after_checkpoint":  # iteration 2 checkpointed, its rows not yet written
        real = opt._write_history

        def fake(root_, campaign, oid, state, only_missing, **kw):
            if not only_missing and state.iteration == 3:
                crashed.append(state.iteration)
                raise Crash
            return real(root_, campaign, oid, state, only_missing, **kw)

        monkeypatch.setattr(opt, "_write_history", fake)
    else:  # iteration 2 checkpointed and written, iteration 3 being evaluated
        real_eval = opt.evaluate_batched

        def fake(*args):
            if checkpoint.load(tmp_path / "run").state.iteration == 3:
                crashed.append(3)
                raise Crash
            return real_eval(*args)

        monkeypatch.setattr(opt, "evaluate_batched", fake)
    code, _, _ = _abm(capsys, *base, f"out_dir={tmp_path / 'run'}")
    assert code != 0 and crashed == [3]
    monkeypatch.undo()
    code, out, err = _abm(capsys, *base, f"resume={tmp_path / 'run'}")
    assert code == 0 and "resumed at iteration 3" in out, err
    assert no_figure3 == [tmp_path / "ref", tmp_path / "run"]  # not the crashed run
    for table in ("pso", "pso_evals", "validation"):
        df = store.scan(root, table).collect().drop("campaign")
        ref, run = (df.filter(pl.col("optimization_id") == i).drop("optimization_id") for i in ("ref", "run"))
        assert run.height == ref.height > 0, table
        assert run.sort(run.columns).equals(ref.sort(ref.columns)), table


def _one_line_error(code, out, err):
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("abm optimize: error: "), err
    return lines[0]


@pytest.mark.parametrize("override, key", [
    (["pso.lower=[300,56,5,0]", "pso.upper=[100,22578,145,128]"], "pso.bounds[0]"),
    (["pso.lower=[56,56,5,0]", "pso.upper=[1411,22578,5,128]"], "pso.bounds[2]"),
    (["pso.lower=[]"], "pso.lower/upper"),
    (["pso.n_particles=0"], "pso.n_particles"),
    (["pso.n_iterations=0"], "pso.n_iterations"),
    (["pso.n_evals=0"], "pso.n_evals"),
    (["pso.bounds=wide"], "pso.bounds"),
    (["executor.workers=0"], "executor.workers"),
    (["objective.name=ackley"], "objective.name"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, override, key):
    run, root = _paths(tmp_path)
    line = _one_line_error(*_abm(capsys, *CHEAP, *override, f"out_dir={run}", f"store.root={root}"))
    assert f"{key}=" in line
    assert not run.exists() and not root.exists()  # nothing written


def test_bad_resume_folders_leave_the_checkpoint_untouched(tmp_path, capsys, no_figure3):
    run, root = _paths(tmp_path)
    base = [*CHEAP, "pso.n_particles=3", "pso.n_evals=2", "pso.n_iterations=2", f"store.root={root}"]
    assert _abm(capsys, *base, f"out_dir={run}")[0] == 0
    saved = checkpoint.path(run).read_bytes()
    mtime = checkpoint.path(run).stat().st_mtime_ns

    empty = tmp_path / "empty"
    empty.mkdir()
    assert "holds no checkpoint.npz" in _one_line_error(*_abm(capsys, *base, f"resume={empty}"))
    assert "is not a folder" in _one_line_error(*_abm(capsys, *base, f"resume={tmp_path / 'nope'}"))
    line = _one_line_error(*_abm(capsys, *base, "pso.n_particles=4", f"resume={run}"))
    assert "another config" in line and "pso.n_particles=4" in line
    line = _one_line_error(*_abm(capsys, *base, "seed=1", f"resume={run}"))
    assert "another config" in line
    line = _one_line_error(*_abm(capsys, *base, "pso.n_iterations=0", f"resume={run}"))
    assert "pso.n_iterations=" in line
    line = _one_line_error(*_abm(capsys, *base, f"out_dir={run}"))  # a fresh start over a checkpoint
    assert "already holds a checkpoint" in line
    assert checkpoint.path(run).read_bytes() == saved
    assert checkpoint.path(run).stat().st_mtime_ns == mtime
    assert no_figure3 == [run]  # only the first run got that far


def test_bare_resume_adopts_the_checkpoint_config(tmp_path, capsys, no_figure3):
    run, root = _paths(tmp_path)
    ref = tmp_path / "ref"
    base = [*CHEAP, "pso.n_particles=3", "pso.n_evals=2", "pso.n_iterations=4", "seed=3", f"store.root={root}"]
    assert _abm(capsys, *base, f"out_dir={ref}")[0] == 0
    # a folder stopped after iteration 2, continued with nothing but resume= (and the executor)
    params = checkpoint.load(ref).params
    ck = checkpoint.load(ref)
    objective = NoisyFunction.on_box("sphere", (56.0, 178.0, 29.0, 17.0), params.lower, params.upper, 0.2)
    state = core.init(params, 3)
    for _ in range(2):
        pos, seeds, _ = core.ask(params, state)
        state = core.tell(params, state, objective(pos, seeds))
    checkpoint.save(run, checkpoint.Checkpoint(state, params, ck.config_hash, ck.config,
                                               {"optimization_id": "run", "validated": False}))
    code, out, err = _abm(capsys, f"resume={run}", "executor=inline", "progress=false")
    assert code == 0, err
    assert "resumed at iteration 2" in out
    assert core.states_equal(checkpoint.load(run).state, checkpoint.load(ref).state)
    assert no_figure3 == [ref, run]


def test_tiny_optimization_on_the_simulator(tmp_path, capsys, no_figure3):
    run, root = _paths(tmp_path)
    code, out, err = _abm(capsys, "pso.n_particles=3", "pso.n_evals=2", "pso.n_iterations=2", "sim.duration_s=60",
                          "pso.n_validation_seeds=2", "pso.n_validate_candidates=1", "executor.workers=2",
                          "progress=false", f"out_dir={run}", f"store.root={root}", "controller.feedback=true")
    assert code == 0, err
    evals = store.scan(root, "pso_evals").collect()
    assert evals.height == (3 + 6) * 2
    fit = evals["fitness"].to_numpy()
    assert np.all((fit >= 0) & (fit <= 16000))  # 4 robots x penalty 4000 at worst
    assert "reduction of the median" in out and no_figure3 == [run]
    # one (particle, seed) scored again in this process, from the checkpoint's config, matches the
    # value the 2-worker pool stored
    from omegaconf import OmegaConf

    from abm import api
    from abm.commands.optimize import run_config
    from abm.pso.config import OptimizeConfig

    ck = checkpoint.load(run)
    ocfg = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(OptimizeConfig), ck.config))
    first = evals.filter((pl.col("iteration") == 0) & (pl.col("particle") == 1)).sort("seed")
    pos = store.scan(root, "pso").filter((pl.col("iteration") == 0) & (pl.col("particle") == 1)).collect()
    again = api.evaluate_fitness(run_config(ocfg), pos.select("tau", "s", "d_mm", "h").to_numpy(),
                                 first["seed"].to_numpy(), feedback=True)
    np.testing.assert_array_equal(again[0], first["fitness"].to_numpy())


def test_a_surface_family_trains_and_validates_on_it(tmp_path, capsys):
    """Issue 17: `abm optimize arena.pattern=blocks` scores training and held-out validation runs on blocks
    surfaces (the pattern is part of the run config both use)."""
    import dataclasses

    from omegaconf import OmegaConf

    from abm import api
    from abm.commands.optimize import effective_config, run_config
    from abm.pso.config import OptimizeConfig

    run, root = _paths(tmp_path)
    code, out, err = _abm(capsys, "pso.n_particles=2", "pso.n_evals=3", "pso.n_iterations=1", "sim.duration_s=60",
                          "pso.n_validation_seeds=3", "pso.n_validate_candidates=1", "executor=inline",
                          "progress=false", "arena.pattern=blocks", "arena.block_side_tiles=8",
                          f"out_dir={run}", f"store.root={root}")
    assert code == 0, err
    ocfg = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(OptimizeConfig), checkpoint.load(run).config))
    rc = run_config(ocfg)
    assert (rc.arena.pattern, rc.arena.block_side_tiles) == ("blocks", 8)
    on_random = dataclasses.replace(rc, arena=dataclasses.replace(rc.arena, pattern="random"))
    pso = store.scan(root, "pso").collect().sort("iteration", "particle")
    evals = store.scan(root, "pso_evals").filter(pl.col("kind") == "particle").collect()
    assert evals.height == 2 * 3
    differs = 0
    for (it, part), rows in evals.group_by(["iteration", "particle"], maintain_order=True):
        pos = pso.filter((pl.col("iteration") == it) & (pl.col("particle") == part)).select("tau", "s", "d_mm", "h")
        rows = rows.sort("seed")
        again = api.evaluate_fitness(rc, pos.to_numpy(), rows["seed"].to_numpy(), feedback=False)
        np.testing.assert_array_equal(again[0], rows["fitness"].to_numpy())
        differs += int((api.evaluate_fitness(on_random, pos.to_numpy(), rows["seed"].to_numpy(),
                                             feedback=False)[0] != again[0]).any())
    val = store.scan(root, "validation").collect().sort("candidate", "seed")
    assert val["seed"].min() >= 1_000_000
    for _, rows in val.group_by("candidate", maintain_order=True):
        pos = rows.select("tau", "s", "d_mm", "h").to_numpy()[:1]
        again = api.evaluate_fitness(rc, pos, rows["seed"].to_numpy(), feedback=False)
        np.testing.assert_array_equal(again[0], rows["fitness"].to_numpy())
        differs += int((api.evaluate_fitness(on_random, pos, rows["seed"].to_numpy(), feedback=False)[0]
                        != again[0]).any())
    assert differs > 0  # and random surfaces would have scored them otherwise
    # the checkpoint hash leaves out added fields at their legacy values (checkpoints of older code resume)
    d = effective_config(OptimizeConfig())
    assert "block_side_tiles" not in d["arena"] and "image_path" not in d["arena"]
    assert effective_config(ocfg)["arena"]["block_side_tiles"] == 8
