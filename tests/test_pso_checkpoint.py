"""Checkpoints (abm.pso.checkpoint), history rows (abm.pso.history) and Figure 3 (abm.pso.figure):
round trips, resume equivalence in-process, atomic replacement, unreadable folders."""

from __future__ import annotations

import os

import numpy as np
import polars as pl
import pytest

from abm import store
from abm.errors import ConfigError
from abm.pso import checkpoint, core, figure, history
from abm.pso.config import named_bounds
from abm.pso.objectives import NoisyFunction

LB, UB = named_bounds("paper")
P_EMP = (282.0, 564.0, 50.0, 0.0)


def _params(preset: str, **kw) -> core.PSOParams:
    return core.preset(preset, LB, UB, init_particle=P_EMP, **{"n_particles": 5, "n_evals": 3, "n_iterations": 8, **kw})


def _objective():
    return NoisyFunction.on_box("rastrigin", (56.0, 178.0, 29.0, 17.0), LB, UB, noise_sd=0.3)


def _ckpt(state, params, meta=None):
    return checkpoint.Checkpoint(state, params, config_hash="abc", config={"x": 1}, meta=meta or {"optimization_id": "t"})


@pytest.mark.parametrize("preset", ["chiu2023", "noise_resistant"])
def test_resume_from_a_saved_checkpoint_reaches_the_same_final_state(tmp_path, preset):
    params, f = _params(preset), _objective()
    straight = core.run(params, f, rng_seed=11)
    for stop in (0, 1, 5):
        state = core.init(params, 11)
        for _ in range(stop):
            pos, seeds, _ = core.ask(params, state)
            state = core.tell(params, state, f(pos, seeds))
        checkpoint.save(tmp_path / f"s{stop}", _ckpt(state, params))
        loaded = checkpoint.load(tmp_path / f"s{stop}")
        assert core.states_equal(loaded.state, state)
        assert loaded.params == params and loaded.config_hash == "abc" and loaded.config == {"x": 1}
        resumed = core.run(params, f, rng_seed=999, state=loaded.state)  # the seed no longer matters
        assert core.states_equal(resumed, straight), (preset, stop)
    # control: a different optimizer seed gives a different run, so the equality above has teeth
    assert not core.states_equal(core.run(params, f, rng_seed=12), straight)


def test_checkpoint_round_trip_keeps_every_field_exactly(tmp_path):
    params, f = _params("noise_resistant"), _objective()
    state = core.run(params, f, 3)
    checkpoint.save(tmp_path, _ckpt(state, params, {"optimization_id": "t", "validated": True}))
    back = checkpoint.load(tmp_path)
    assert core.states_equal(back.state, state)
    assert back.state.rng_state == state.rng_state and back.meta["validated"] is True
    for key in core.PSOState.ARRAYS:
        assert getattr(back.state, key).dtype == getattr(state, key).dtype, key
    fresh = core.init(params, 3)  # inf / NaN fields survive JSON and npz
    checkpoint.save(tmp_path / "fresh", _ckpt(fresh, params))
    assert core.states_equal(checkpoint.load(tmp_path / "fresh").state, fresh)


def test_save_replaces_atomically_and_a_failed_save_keeps_the_old_one(tmp_path, monkeypatch):
    params = _params("chiu2023")
    s0 = core.init(params, 0)
    checkpoint.save(tmp_path, _ckpt(s0, params))
    s1 = core.tell(params, s0, np.ones((5, 3)) + [[0, 1, 2]])
    checkpoint.save(tmp_path, _ckpt(s1, params))
    assert sorted(os.listdir(tmp_path)) == [checkpoint.FILENAME]  # no temp file left behind
    assert checkpoint.load(tmp_path).state.iteration == 1
    before = checkpoint.path(tmp_path).read_bytes()

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", boom)
    with pytest.raises(OSError):
        checkpoint.save(tmp_path, _ckpt(core.tell(params, s1, np.ones((5, 3)) + [[0, 1, 2]]), params))
    assert checkpoint.path(tmp_path).read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == [checkpoint.FILENAME]


def test_load_errors_are_config_errors_on_resume(tmp_path):
    with pytest.raises(ConfigError, match="not a folder") as e1:
        checkpoint.load(tmp_path / "missing")
    with pytest.raises(ConfigError, match="holds no checkpoint.npz") as e2:
        checkpoint.load(tmp_path)
    checkpoint.path(tmp_path).write_bytes(b"not a zip file")
    with pytest.raises(ConfigError, match="unreadable") as e3:
        checkpoint.load(tmp_path)
    for e in (e1, e2, e3):
        assert e.value.key == "resume" and "\n" not in str(e.value)


def test_config_hash_is_stable_and_sensitive():
    a = {"pso": {"n": 3, "w": 0.5}, "seed": 1}
    assert checkpoint.config_hash(a) == checkpoint.config_hash({"seed": 1, "pso": {"w": 0.5, "n": 3}})
    assert checkpoint.config_hash(a) != checkpoint.config_hash({"pso": {"n": 3, "w": 0.6}, "seed": 1})


def test_history_rows_fit_the_store_and_draw_figure3(tmp_path):
    params, f = _params("noise_resistant", n_iterations=4), _objective()
    root = tmp_path / "store"
    state = core.init(params, 0)
    while not core.done(params, state):
        pos, seeds, tags = core.ask(params, state)
        state = core.tell(params, state, f(pos, seeds))
        tables = history.iteration_tables("opt", state)
        for table, df in tables.items():
            store.write(root, table, "c", df)
    pso = store.scan(root, "pso", "c").collect().sort(["iteration", "particle"])
    evals = store.scan(root, "pso_evals", "c").collect()
    assert pso.height == 4 * 5
    assert evals.height == (5 + 3 * 10) * 3  # iteration 0: particles only; then particles + pbests
    last = pso.filter(pl.col("iteration") == 3).sort("particle")
    np.testing.assert_array_equal(last["fitness"].to_numpy(), state.fitness)
    np.testing.assert_array_equal(last["pbest_fitness"].to_numpy(), state.pbest_fitness)
    assert (last["gbest_fitness"] == state.gbest_fitness).all()
    np.testing.assert_array_equal(last.select("tau", "s", "d_mm", "h").to_numpy(), state.last_positions[:5])
    # a particle row's fitness is the aggregate of its own pso_evals rows
    one = evals.filter((pl.col("iteration") == 2) & (pl.col("particle") == 1) & (pl.col("kind") == "particle"))
    row = pso.filter((pl.col("iteration") == 2) & (pl.col("particle") == 1))
    assert row["fitness"][0] == pytest.approx(core.aggregate(one["fitness"].to_numpy(), 1.1))
    assert set(evals["kind"].unique()) == {"particle", "pbest"}
    assert evals["seed"].n_unique() == evals.height  # fresh seeds

    out = figure.figure3(root, "c", "opt", tmp_path / "fig" / "figure3.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    rows, summary = figure.progression(root, "c", "opt")
    assert summary.height == 4 and summary["gbest"][-1] == state.gbest_fitness
    with pytest.raises(ValueError, match="no pso rows"):
        figure.figure3(root, "c", "other", tmp_path / "x.png")


def test_validation_table_and_summary():
    pos = np.array([[56.0, 178.0, 29.0, 17.0], list(P_EMP)])
    seeds = np.arange(1_000_000, 1_000_004)
    fit = np.array([[1.0, 2.0, 3.0, 10.0], [5.0, 6.0, 7.0, 8.0]])
    df = history.validation_table("opt", ["gbest", "empirical"], pos, seeds, fit)
    assert df.height == 8 and df["seed"].to_list() == list(seeds) * 2
    s = history.validation_summary(df, 1.1)
    assert s["candidate"].to_list() == ["gbest", "empirical"]
    assert s["median"].to_list() == [2.5, 6.5] and s["mean"].to_list() == [4.0, 6.5]
    assert s["aggregate"][0] == pytest.approx(4.0 + 1.1 * np.std([1, 2, 3, 10], ddof=1))
