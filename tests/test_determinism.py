"""A run's result depends only on its config and seed (SPEC 7)."""

import subprocess
import sys

import numpy as np
import polars as pl

from abm import api
from conftest import OPT_U_PLUS, make_cfg


def _tables(cfg, seeds, **kw):
    t = api.run_batch(cfg, seeds, **kw)
    return {k: v.drop("wall_s") if "wall_s" in v.columns else v for k, v in t.items()}


def test_same_seed_twice_gives_identical_tables():
    cfg = make_cfg(duration_s=300.0)
    a = _tables(cfg, [1, 2, 3], series_every_s=5.0)
    b = _tables(cfg, [1, 2, 3], series_every_s=5.0)
    for k in a:
        assert a[k].equals(b[k]), k


def test_batch_of_one_equals_batch_of_sixteen_at_any_position():
    cfg = make_cfg(duration_s=300.0)
    cfg.controller = OPT_U_PLUS
    big = api.simulate_config(cfg, list(range(100, 116)))
    for pos in (0, 7, 15):
        one = api.simulate_config(cfg, [100 + pos])
        np.testing.assert_array_equal(one.robot_int[0], big.robot_int[pos])
        np.testing.assert_array_equal(one.robot_float[0], big.robot_float[pos])
        assert one.fitness[0] == big.fitness[pos]
    # shuffled order gives the same per-seed results
    order = np.random.default_rng(0).permutation(16)
    shuf = api.simulate_config(cfg, list(100 + order))
    np.testing.assert_array_equal(shuf.robot_int, big.robot_int[order])
    assert len(set(big.fitness.tolist())) > 3  # runs really differ


def test_one_versus_two_threads():
    cfg = make_cfg(duration_s=300.0)
    a = api.simulate_config(cfg, list(range(8)), threads=1)
    b = api.simulate_config(cfg, list(range(8)), threads=2)
    np.testing.assert_array_equal(a.robot_int, b.robot_int)
    np.testing.assert_array_equal(a.robot_float, b.robot_float)


def test_separate_process_gives_the_same_fitness():
    cfg = make_cfg(duration_s=200.0)
    here = api.simulate_config(cfg, [5, 6]).fitness.tolist()
    code = ("import sys; sys.path.insert(0, 'tests'); from conftest import make_cfg; from abm import api; "
            "print(api.simulate_config(make_cfg(duration_s=200.0), [5, 6], threads=1).fitness.tolist())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"NUMBA_NUM_THREADS": "1", "PATH": ""}).stdout.strip()
    assert out == str(here)


def test_run_ids_are_stable_and_distinct():
    cfg = make_cfg()
    a = api.run_id(cfg, cfg.controller, 3)
    assert a == api.run_id(make_cfg(), make_cfg().controller, 3)
    assert a != api.run_id(cfg, cfg.controller, 4)
    assert a != api.run_id(make_cfg(arena={"fill_ratio": 0.48}), cfg.controller, 3)
    # labels and capacities do not change the outcome, so not the id
    assert a == api.run_id(make_cfg(sim={"batch_size": 7, "threads": 1}), cfg.controller, 3)
    t = pl.DataFrame(api.run_batch(cfg, [3])["runs"])
    assert t["run_id"][0] == a


def test_inputs_made_beforehand_give_the_same_runs():
    """A batch's inputs made ahead (api.batch_inputs; abm run makes them while the batch before runs), with start
    poses kept from the placement check, give the runs simulate_config makes on its own; inputs of other seeds are
    refused."""
    import pytest

    cfg = make_cfg(duration_s=200.0)
    seeds = [3, 4, 5]
    alone = api.simulate_config(cfg, seeds)
    poses = api.check_placements(cfg, seeds, keep_bytes=1 << 20)
    assert poses.shape == (3, 3, cfg.robot.n)
    started = []
    for kept in (None, poses):
        res = api.simulate_config(cfg, seeds, inputs=api.batch_inputs(cfg, seeds, poses=kept),
                                  on_start=lambda: started.append(1))
        for name in ("white", "init_pose", "robot_int", "robot_float", "dec_step", "dec_val", "robot_fitness"):
            np.testing.assert_array_equal(getattr(res, name), getattr(alone, name), err_msg=name)
    assert started == [1, 1]
    assert api.check_placements(cfg, seeds).shape == (0, 3, cfg.robot.n)  # none kept by default
    with pytest.raises(ValueError, match="inputs were made for another"):
        api.simulate_config(cfg, [3, 4, 6], inputs=api.batch_inputs(cfg, seeds))
