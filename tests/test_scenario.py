import dataclasses
import math

import numpy as np
import pytest

from abm.errors import ConfigError
from abm.world.scenario import Scenario, initial_poses, tile_pattern
from conftest import make_cfg


@pytest.mark.parametrize("f,n_white", [(0.52, 134), (0.48, 123), (0.40, 103), (0.60, 154), (0.0, 0), (1.0, 256), (0.5, 128)])
def test_exact_white_tile_count(f, n_white):
    sc = Scenario.from_config(make_cfg(arena={"fill_ratio": f}))
    assert sc.n_white == n_white == math.ceil(f * 256 - 1e-9)
    for seed in range(5):
        assert tile_pattern(sc, seed).sum() == n_white
    assert sc.fill_ratio_true == pytest.approx(n_white / 256)


def test_tile_zero_is_not_always_black():
    # the original kept tile (0, 0) black; ours is white in about f of the seeds
    sc = Scenario.from_config(make_cfg(arena={"fill_ratio": 0.52}))
    share = np.mean([tile_pattern(sc, s)[0] for s in range(400)])
    assert 0.42 < share < 0.62


def test_poses_do_not_overlap_and_headings_are_cardinal():
    sc = Scenario.from_config(make_cfg(robot={"n": 20}))
    for seed in range(20):
        x, y, th = initial_poses(sc, seed)
        assert ((0.05 <= x) & (x <= 0.95) & (0.05 <= y) & (y <= 0.95)).all()
        d = np.hypot(x[:, None] - x[None], y[:, None] - y[None]) + np.eye(20)
        assert d.min() >= 0.03
        assert set(np.round(th / (np.pi / 2)).astype(int)) <= {0, 1, 2, 3}
        np.testing.assert_allclose(th, np.round(th / (np.pi / 2)) * np.pi / 2)


def test_uniform_heading_option():
    sc = Scenario.from_config(make_cfg(robot={"heading": "uniform"}))
    th = np.concatenate([initial_poses(sc, s)[2] for s in range(50)])
    assert len(np.unique(th)) == th.size and 0 <= th.min() and th.max() < 2 * np.pi


def test_impossible_swarm_is_a_config_error():
    sc = Scenario.from_config(make_cfg(robot={"n": 2000, "max_placement_draws": 5}))
    with pytest.raises(ConfigError, match="robot.n"):
        initial_poses(sc, 0)


def test_seed_fixes_pattern_and_poses():
    sc = Scenario.from_config(make_cfg())
    assert (tile_pattern(sc, 3) == tile_pattern(sc, 3)).all()
    assert not (tile_pattern(sc, 3) == tile_pattern(sc, 4)).all()
    np.testing.assert_array_equal(initial_poses(sc, 7)[0], initial_poses(sc, 7)[0])


def test_sequential_placement_for_large_swarms():
    from abm.bench.swarm import swarm_scenario

    sc = swarm_scenario(make_cfg(), 1000, 10.0)
    assert sc.arena.tiles == 253 and sc.arena.size_m == 253 * 0.0625  # conf/swarm/n1000.yaml
    x, y, _ = initial_poses(sc, 0)
    pts = np.stack([x, y], 1)
    d2 = ((pts[:, None] - pts[None]) ** 2).sum(-1) + np.eye(1000)
    assert d2.min() >= 0.03**2
    assert x.min() >= 0.05 and x.max() <= sc.arena.size_m - 0.05
    # the whole-set redraw of SPEC 2 cannot place this swarm at all
    whole = Scenario(sc.arena, dataclasses.replace(sc.robot, placement="redraw_all", max_placement_draws=50),
                     sc.comms, sc.sim, sc.fitness)
    with pytest.raises(ConfigError, match="robot.n=1000"):
        initial_poses(whole, 0)


def test_swarm_presets_compose_for_every_verb():
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from abm import hydra_conf
    from abm.cli import conf_dir

    hydra_conf.register()
    import abm.commands.evaluate  # noqa: F401  (registers its schemas)
    import abm.commands.optimize  # noqa: F401

    with initialize_config_dir(config_dir=str(conf_dir()), version_base=None):
        for verb in ("run", "evaluate", "optimize", "replay"):
            cfg = OmegaConf.to_object(compose(config_name=verb, overrides=["swarm=n100"]))
            assert (cfg.robot.n, cfg.arena.size_m, cfg.arena.tiles, cfg.robot.placement) == (100, 5.0, 80, "sequential")
            assert cfg.arena.size_m / cfg.arena.tiles == 0.0625
        assert OmegaConf.to_object(compose(config_name="run")).robot.n == 4
