"""Physics invariants over long runs, every step recorded."""

import numpy as np
import pytest

from abm import api
from abm.kernels import stepped as K
from conftest import EMPIRICAL, OPT_U_MINUS, make_cfg

DT = 0.008


@pytest.fixture(scope="module")
def traces():
    out = []
    for ctrl, n in ((EMPIRICAL, 4), (OPT_U_MINUS, 4), (EMPIRICAL, 12)):
        cfg = make_cfg(duration_s=600.0, robot={"n": n})
        cfg.controller = ctrl
        res = api.simulate_config(cfg, [11, 12], series_every_s=DT)
        out.append((cfg, res))
    return out


def test_no_body_leaves_the_arena_or_overlaps(traces):
    for cfg, res in traces:
        r = cfg.robot.radius_m
        xy = res.series_pose[..., :2]
        assert xy.min() >= r - 1e-12 and xy.max() <= cfg.arena.size_m - r + 1e-12
        d = np.linalg.norm(xy[:, :, :, None, :] - xy[:, :, None, :, :], axis=-1)
        n = d.shape[-1]
        d[..., np.arange(n), np.arange(n)] = np.inf
        assert d.min() >= 2 * r - 1e-12


def test_forward_speed_is_v_and_spin_rate_is_omega(traces):
    for cfg, res in traces:
        v, w = cfg.robot.speed_mps, 2 * cfg.robot.speed_mps / cfg.robot.track_m
        pose = res.series_pose
        step = np.linalg.norm(np.diff(pose[..., :2], axis=1), axis=-1)
        turn = np.abs(np.diff(pose[..., 2], axis=1))
        moving = step > 1e-12
        spinning = turn > 1e-12
        np.testing.assert_allclose(step[moving], v * DT, rtol=1e-9)
        np.testing.assert_allclose(turn[spinning], w * DT, rtol=1e-9)
        assert not (moving & spinning).any()  # translation and spin never in the same step
        assert moving.mean() > 0.3 and spinning.mean() > 0.01  # the robots really explore


def test_robots_only_move_in_rw_or_ca(traces):
    for _, res in traces:
        st = res.series_state[:, :-1]
        moved = (np.linalg.norm(np.diff(res.series_pose[..., :2], axis=1), axis=-1) > 0) | (
            np.abs(np.diff(res.series_pose[..., 2], axis=1)) > 0)
        # a robot that paused, observed, sent, pulled or checked is standing still that step
        # (its command was set to stop on entering PAUSE and stays so until RW walks again)
        paused = (st == K.PAUSE) | (st == K.OBS) | (st == K.SEND) | (st == K.PULL) | (st == K.CHECK)
        assert not (moved & paused).any()
