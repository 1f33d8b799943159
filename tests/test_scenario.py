import math

import numpy as np
import pytest

from abm.errors import ConfigError
from abm.scenario import Scenario, initial_poses, tile_pattern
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
