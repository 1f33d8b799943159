"""Large swarms (issue 18): placement that scales, an event ring that grows, the event kernel's cell list
and heap of clocks at 2,000 and 10,000 robots, the swarm presets and their radio."""

from __future__ import annotations

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from abm import hydra_conf
from abm.world import scenario
from abm.kernels import stepped as K
from abm.engine import simulate
from abm.kernels.radio import grown_queue
from abm.world.scenario import SPAWN_POSES, Scenario, seed_sequence
from conftest import OPT_U_PLUS, make_cfg


def _all_pairs_placement(gen, n, lo, hi, min_d, max_draws):
    """The placement before the cell grid: every draw tested against every robot placed so far."""
    xy = np.empty((n, 2))
    for i in range(n):
        for _ in range(max_draws):
            p = gen.uniform(lo, hi, size=2)
            if i == 0 or (((xy[:i] - p) ** 2).sum(-1) >= min_d * min_d).all():
                xy[i] = p
                break
        else:
            return None
    return xy


def test_cell_grid_placement_draws_the_same_poses_as_all_pairs():
    for n, size in ((20, 2.25), (100, 5.0), (400, 0.9), (1000, 15.8125)):  # 400 in 0.9 m: crowded, many redraws
        for seed in range(3):
            a = _all_pairs_placement(np.random.default_rng(seed_sequence(seed, SPAWN_POSES)), n, 0.05, size - 0.05,
                                     0.03, 10_000)
            b = scenario._place_sequential(np.random.default_rng(seed_sequence(seed, SPAWN_POSES)), n, 0.05,
                                           size - 0.05, 0.03, 10_000)
            assert (a is None and b is None) or np.array_equal(a, b), (n, seed)
    assert scenario._place_sequential(np.random.default_rng(0), 50, 0.0, 0.1, 0.03, 50) is None  # cannot fit


def test_grown_queue_keeps_the_events_in_order():
    cap = 8
    q = [np.arange(cap, dtype=np.int64) * 10 + c for c in range(5)]
    head, length = 5, 6  # wraps: slots 5, 6, 7, 0, 1, 2
    out = grown_queue(*q, head, length, 20)
    assert all(len(a) >= 27 for a in out)
    order = [(head + k) % cap for k in range(length)]
    for c in range(5):
        assert out[c][:length].tolist() == [10 * s + c for s in order]


def test_a_small_event_ring_that_grows_changes_nothing():
    sc = Scenario.from_config(make_cfg(duration_s=300.0, robot={"n": 12},
                                       comms={"latency_steps": 7, "drop_prob": 0.1}))
    a = simulate(sc, OPT_U_PLUS, list(range(6)), msg_capacity=50_000)
    b = simulate(sc, OPT_U_PLUS, list(range(6)), msg_capacity=50_000, queue_start=4)
    for x, y in ((a.robot_int, b.robot_int), (a.robot_float, b.robot_float), (a.dec_step, b.dec_step),
                 (a.msg_log, b.msg_log), (a.msg_count, b.msg_count)):
        np.testing.assert_array_equal(x, y)
    assert a.robot_int[..., K.R_DELIVERED].sum() > 1000


def test_n10000_preset_uses_local_radio():
    hydra_conf.register()
    with initialize_config_dir(config_dir=hydra_conf.CONF_DIR, version_base=None):
        cfg = OmegaConf.to_object(compose("run", overrides=["swarm=n10000"]))
        assert (cfg.robot.n, cfg.arena.size_m, cfg.arena.tiles) == (10_000, 50.0, 800)
        assert cfg.comms.range_m == 0.1 and cfg.robot.placement == "sequential"
        assert cfg.robot.n / cfg.arena.size_m ** 2 == 4.0
        local = OmegaConf.to_object(compose("run", overrides=["comms=local"]))
        assert local.comms.range_m == 0.1 and local.robot.n == 4


def test_cell_list_query_finds_every_robot_in_range_as_robots_move():
    from abm.kernels import cells

    gen = np.random.default_rng(3)
    n = 60
    xs, ys = gen.uniform(0, 2, n), gen.uniform(0, 2, n)
    n_cells, cell_w, head, nxt, prv, cell_of = cells.allocate(n, 2.0, 0.3)
    cells.build(xs, ys, n, cell_w, n_cells, head, nxt, prv, cell_of)
    out = np.zeros(n, np.int64)
    for _ in range(2000):
        i = gen.integers(n)
        xs[i], ys[i] = np.clip([xs[i] + gen.normal(0, 0.1), ys[i] + gen.normal(0, 0.1)], 0, 2)
        cells.move(i, xs[i], ys[i], cell_w, n_cells, head, nxt, prv, cell_of)
        x, y, r = gen.uniform(0, 2), gen.uniform(0, 2), gen.uniform(0, 0.8)
        m = cells.query(x, y, r, i, xs, ys, cell_w, n_cells, head, nxt, out)
        want = [k for k in np.flatnonzero((xs - x) ** 2 + (ys - y) ** 2 <= r * r) if k != i]
        assert sorted(out[:m]) == want


def test_clock_heap_root_is_the_lowest_clock_lowest_index_first():
    from abm.kernels import schedule

    gen = np.random.default_rng(5)
    n = 37
    clock = np.zeros(n, np.int64)
    heap, pos = np.zeros(n, np.int64), np.zeros(n, np.int64)
    schedule.heap_init(n, heap, pos)
    for _ in range(3000):
        root = heap[0]
        assert root == np.lexsort((np.arange(n), clock))[0]
        rest = np.delete(clock, root)
        assert schedule.second_min(n, 10**9, clock, heap) == rest.min()
        for i in {root, int(gen.integers(n))}:  # the root, and sometimes another robot, move on
            clock[i] += int(gen.integers(0, 4))
            schedule.sink(i, n, clock, heap, pos)


@pytest.mark.parametrize("n,range_m,duration_s", [(10_000, 0.1, 1.5), (2_000, None, 4.0), (1_000, 0.34, 6.0)],
                         ids=["n10000 local", "n2000 paper radio", "n1000 range of a cell"])
def test_event_kernel_runs_large_swarms_exactly(n, range_m, duration_s):
    """The event kernel's heap of clocks and cell list of current positions at swarm sizes the unit
    tests elsewhere do not reach: bit-identical to the stepped kernel (its own cell list)."""
    from abm.bench.swarm import swarm_scenario
    from test_kernels import _assert_same

    sc = swarm_scenario(make_cfg(), n, duration_s, range_m)
    a = simulate(sc, OPT_U_PLUS, [4], kernel="stepped", series_every_steps=60)
    b = simulate(sc, OPT_U_PLUS, [4], kernel="events", series_every_steps=60)
    _assert_same(a, b)
    assert a.robot_int[..., K.R_CA_STEPS].sum() > 0 and a.robot_int[..., K.R_SENT].sum() > n


def test_swarm_presets_radio():
    hydra_conf.register()
    with initialize_config_dir(config_dir=hydra_conf.CONF_DIR, version_base=None):
        for preset, n, range_m in (("n20", 20, None), ("n100", 100, 0.1), ("n1000", 1000, 0.1)):
            cfg = OmegaConf.to_object(compose("run", overrides=[f"swarm={preset}"]))
            assert cfg.robot.n == n and cfg.comms.range_m == range_m
            assert abs(cfg.robot.n / cfg.arena.size_m ** 2 - 4.0) < 0.05


def test_bench_swarm_sizes_rows(monkeypatch):
    from abm.bench import swarm as bench_swarm
    from abm.config import ControllerConfig

    monkeypatch.setattr(bench_swarm, "SWARM_MIN_ROBOT_STEPS", 1000)
    monkeypatch.setattr(bench_swarm, "STEPPED_UNLIMITED_MAX", 10)
    rows = bench_swarm.bench_swarm_sizes(make_cfg(), [4, 40], 2.0, ControllerConfig(), memory=False,
                                         progress=lambda _: None)
    assert [r["robots"] for r in rows] == [4, 40] and abs(40 / rows[1]["arena_m"] ** 2 - 4.0) < 0.2
    assert rows[0]["events_unlimited_vs_first"] == 1.0
    assert rows[1]["stepped_unlimited_ns_per_robot_step"] is None and rows[1]["events_unlimited_vs_stepped"] is None
    for r in rows:
        assert r["events_local_vs_stepped"] == r["events_local_ns_per_robot_step"] / r["stepped_local_ns_per_robot_step"]
    table = bench_swarm.format_swarm_table(rows)
    assert table.splitlines()[3].split()[9] == "n/a" != table.splitlines()[2].split()[9]  # stepped, unlimited
