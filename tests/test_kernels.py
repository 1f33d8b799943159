"""The event mode (robots jump to their next event) equals the stepped kernel bit for bit."""

import numpy as np
import pytest

from abm.kernels import stepped as K
from abm.config import ControllerConfig
from abm.engine import simulate
from abm.world.scenario import Scenario
from conftest import EMPIRICAL, OPT_U_MINUS, OPT_U_PLUS, make_cfg

CASES = [
    ("empirical u-", EMPIRICAL, {}),
    ("optimized u-", OPT_U_MINUS, {}),
    ("optimized u+", OPT_U_PLUS, {}),
    ("tau=56 s=22575 d=5 h=0", ControllerConfig(tau=56, s=22575, d_mm=5.0, h=0), {}),
    ("tau=1411 s=56 d=145 h=128 u+", ControllerConfig(tau=1411, s=56, d_mm=145.0, h=128, feedback=True), {}),
    ("d=120 h=128", ControllerConfig(tau=100, s=3000, d_mm=120.0, h=128), {}),
    ("20 robots in 1 m", OPT_U_PLUS, {"robot": {"n": 20}}),
    ("noise-free", EMPIRICAL, {"robot": {"sensor_noise_mm": 0.0}}),
    ("range, drops, latency 3", OPT_U_PLUS, {"comms": {"range_m": 0.3, "drop_prob": 0.3, "latency_steps": 3}}),
    ("latency 7, range 0.5", OPT_U_PLUS, {"comms": {"range_m": 0.5, "latency_steps": 7}}),
    ("drops, colour flips (per-robot clocks)", OPT_U_PLUS,
     {"comms": {"drop_prob": 0.3}, "arena": {"colour_flip_prob": 0.1}}),
    ("one robot", OPT_U_MINUS, {"robot": {"n": 1}}),
    ("two robots", EMPIRICAL, {"robot": {"n": 2}}),
]
COMPARED = [c for c in range(K.N_RI) if c != K.R_STEPPED]
# seeds per case: 6, but 3 for the crowded case (20 robots in 1 m: its 3 runs of 900 s hold 0.7 million
# collision-avoidance steps, 60 decisions and 0.6 million messages, as its 6 held twice those)
SEEDS = {"20 robots in 1 m": 3}


def _assert_same(a, b):
    np.testing.assert_array_equal(a.robot_int[..., COMPARED], b.robot_int[..., COMPARED])
    np.testing.assert_array_equal(a.robot_float, b.robot_float)
    np.testing.assert_array_equal(a.dec_step, b.dec_step)
    np.testing.assert_array_equal(a.dec_val, b.dec_val)
    np.testing.assert_array_equal(a.tiles_covered, b.tiles_covered)
    np.testing.assert_array_equal(a.series_pose, b.series_pose)
    np.testing.assert_array_equal(a.series_state, b.series_state)
    np.testing.assert_array_equal(a.series_decision, b.series_decision)
    np.testing.assert_array_equal(a.series_belief, b.series_belief)
    np.testing.assert_array_equal(a.series_covered, b.series_covered)


@pytest.mark.parametrize("name,ctrl,groups", CASES, ids=[c[0] for c in CASES])
def test_event_mode_equals_stepped(name, ctrl, groups):
    """Both event engines: the asynchronous one (per-robot clocks; any radio, without a message log) and
    the synchronous one (message logs)."""
    sc = Scenario.from_config(make_cfg(duration_s=900.0, **groups))
    seeds = list(range(SEEDS.get(name, 6)))
    a = simulate(sc, ctrl, seeds, kernel="stepped", series_every_steps=250)
    b = simulate(sc, ctrl, seeds, kernel="events", series_every_steps=250)
    _assert_same(a, b)
    assert (a.robot_int[..., K.R_STEPPED] == sc.n_steps).all()
    assert (b.robot_int[..., K.R_STEPPED] <= sc.n_steps).all()
    # without series samples (no barriers) the results are the same too
    c = simulate(sc, ctrl, seeds, kernel="events")
    np.testing.assert_array_equal(a.robot_int[..., COMPARED], c.robot_int[..., COMPARED])
    np.testing.assert_array_equal(a.robot_float, c.robot_float)
    np.testing.assert_array_equal(a.dec_step, c.dec_step)
    # with a message log: the synchronous event engine, same messages in the same order
    kw = dict(series_every_steps=250, msg_capacity=60_000)
    a_log = simulate(sc, ctrl, seeds, kernel="stepped", **kw)
    b_log = simulate(sc, ctrl, seeds, kernel="events", **kw)
    _assert_same(a_log, b_log)
    np.testing.assert_array_equal(a_log.msg_log, b_log.msg_log)
    np.testing.assert_array_equal(a_log.msg_count, b_log.msg_count)
    _assert_same(a, a_log)


@pytest.mark.parametrize("every", [1, 3, 7])
@pytest.mark.parametrize("groups", [{}, {"robot": {"n": 20}}], ids=["4 robots", "20 robots in 1 m"])
def test_series_samples_per_robot_equal_stepped(every, groups):
    """kernel=events takes each robot's series sample as its own clock reaches the sample step (no robot
    waits for the others) and counts covered tiles from their first observations; with readings every robot
    waits at the sample step. Sampling every step (a robot pressed into a cluster is sampled as the cluster
    skips ahead), every 3 steps (a sample at the last step: 7500 = 3 x 2500) and every 7 (none there)."""
    sc = Scenario.from_config(make_cfg(duration_s=60.0, **groups))
    seeds = [0, 1, 2]
    a = simulate(sc, OPT_U_PLUS, seeds, kernel="stepped", series_every_steps=every)
    b = simulate(sc, OPT_U_PLUS, seeds, kernel="events", series_every_steps=every)
    _assert_same(a, b)
    assert b.series_covered[:, -1].tolist() == b.tiles_covered.tolist() or sc.n_steps % every != 0
    assert (np.diff(b.series_covered, axis=1) >= 0).all() and b.series_covered[:, -1].min() > 0
    if every == 7:
        a = simulate(sc, OPT_U_PLUS, seeds, kernel="stepped", series_every_steps=every, record_readings=True)
        b = simulate(sc, OPT_U_PLUS, seeds, kernel="events", series_every_steps=every, record_readings=True)
        _assert_same(a, b)
        np.testing.assert_array_equal(a.series_readings, b.series_readings)


def test_event_mode_skips_steps():
    sc = Scenario.from_config(make_cfg(duration_s=900.0))
    b = simulate(sc, EMPIRICAL, list(range(4)), kernel="events")
    assert b.robot_int[..., K.R_STEPPED].sum() < 0.7 * b.robot_int[..., K.R_STEPPED].size * sc.n_steps


RADIOS = {"paper": {}, "local, drops, latency 2": {"comms": {"range_m": 0.1, "drop_prob": 0.2, "latency_steps": 2}}}


@pytest.mark.parametrize("n,kernel,radio", [(40, "stepped", "paper"), (40, "events", "paper"),
                                            (120, "stepped", "paper"), (300, "events", "paper"),
                                            (300, "events", "local, drops, latency 2")])
def test_cell_list_changes_nothing(n, kernel, radio):
    """Large swarms find neighbours through a cell list; results equal the all-pairs loops bit for bit
    (crowded: the paper's density and a denser arena, so robots sense and block each other). With
    kernel=events the cell list holds the robots' current positions and the clocks are a heap. 300 robots run
    30 s (the all-pairs reference is the cost: 300^2 pairs a step), the others 60 s: every robot of the 300 has
    decided by then, with some 28,000 collision-avoidance steps and 38,000 messages sent in each case."""
    from abm.bench.swarm import swarm_scenario

    cfg = make_cfg(**RADIOS[radio])
    duration_s = 30.0 if n >= 300 else 60.0
    for sc in (swarm_scenario(cfg, n, duration_s),
               Scenario.from_config(make_cfg(duration_s=duration_s, robot={"n": n}, **RADIOS[radio]))):
        if sc.arena.size_m == 1.0 and n > 60:
            continue  # cannot place 120 bodies in 1 m at random
        seeds = [0, 1]  # (up to 300 robots each: the cell list's every neighbour query, two batches' worth)
        ref = simulate(sc, OPT_U_PLUS, seeds, kernel="stepped", cell_min_robots=10**9, series_every_steps=500)
        got = simulate(sc, OPT_U_PLUS, seeds, kernel=kernel, cell_min_robots=8, series_every_steps=500)
        _assert_same(ref, got)
        # the run exercised what the cell list answers: collision avoidance near other robots, messages to the
        # robots in range, and decisions
        assert ref.robot_int[..., K.R_CA_STEPS].sum() > 0
        assert ref.robot_int[..., K.R_DELIVERED].sum() > 0 and ref.n_decisions.sum() > 0


@pytest.mark.parametrize("feedback", [False, True], ids=["u-", "u+"])
def test_event_mode_equals_stepped_over_the_search_space(feedback):
    """24 particles drawn uniformly from the paper's bounds (Table I), 2 seeds each, one batch."""
    from abm.pso.config import named_bounds

    lower, upper = (np.asarray(b) for b in named_bounds("paper"))
    rng = np.random.default_rng(7 + feedback)
    pos = rng.uniform(lower, upper, size=(24, 4))
    ctrls = [ControllerConfig(tau=int(p[0]), s=int(p[1]), d_mm=float(p[2]), h=int(p[3]), feedback=feedback)
             for p in pos for _ in range(2)]
    seeds = [k for _ in range(24) for k in (11, 12)]
    sc = Scenario.from_config(make_cfg(duration_s=300.0))
    a = simulate(sc, ctrls, seeds, kernel="stepped", series_every_steps=400)
    b = simulate(sc, ctrls, seeds, kernel="events", series_every_steps=400)
    _assert_same(a, b)
    assert (b.robot_int[..., K.R_STEPPED] < a.robot_int[..., K.R_STEPPED]).mean() > 0.9


def test_whole_steps_never_overflows():
    # a heading of exactly 90 degrees leaves cos = 6e-17: distance / rate exceeds 2^63, and a plain int()
    # wrapped to a negative step count (found by a PSO particle, seed 5 below)
    assert K.whole_steps(0.3 / 1.7e-20) == 2**40
    assert K.whole_steps(float("inf")) == 2**40
    assert K.whole_steps(float("nan")) == 0
    assert K.whole_steps(3.9) == 3
    vx = 0.0276816 * 0.008 * np.cos(np.pi / 2)
    assert K._centre_limit(10**6, 0.5, 0.5, vx, 0.0002214528, 1.0, 0.015, 1e-9) == int((0.485 - 1e-9) / 0.0002214528)


def test_spin_heading_is_the_start_direction_rotated():
    """Spin headings (SPEC 2, from the segment start) come from the start direction rotated by m * dtheta with a
    per-run table; past the table the same values come from libm. Both agree with cos/sin of the heading angle
    to rounding, for either turn direction, and a spin of 2 pi / dtheta steps comes back to the start."""
    dtheta = 2.0 * 0.0276816 / 0.027 * 0.008
    tab = K.spin_table(dtheta, K.SPIN_TABLE_STEPS)
    th0 = 0.7
    c0, s0 = np.cos(th0), np.sin(th0)
    for m in (0, 1, 17, K.SPIN_TABLE_STEPS - 1, K.SPIN_TABLE_STEPS, 5000):
        for left in (True, False):
            c, s = K.spin_cos_sin(c0, s0, m, left, tab, dtheta)
            th = th0 + m * dtheta if left else th0 - m * dtheta
            assert abs(c - np.cos(th)) < 1e-13 and abs(s - np.sin(th)) < 1e-13, (m, left)
    # the table and the libm path give the same rotation (a 1-entry table forces libm for every m >= 1)
    short = K.spin_table(dtheta, 1)
    for m in (1, 100, 255):
        assert K.spin_cos_sin(c0, s0, m, True, tab, dtheta) == K.spin_cos_sin(c0, s0, m, True, short, dtheta)
    full_turn = 2.0 * np.pi / dtheta
    c, s = K.spin_cos_sin(c0, s0, int(round(full_turn)), True, tab, dtheta)
    assert abs(np.arctan2(s, c) - th0) < dtheta


def test_event_mode_equals_stepped_heading_90_degrees_particle():
    """The PSO particle (149, 1004, 62.16, 8) on seed 5 (a robot starts at exactly 90 degrees) took a
    wrapped, negative step count into the event kernel's CA fast path; a full 3600 s run now agrees."""
    sc = Scenario.from_config(make_cfg(duration_s=3600.0))
    ctrl = ControllerConfig(tau=149, s=1004, d_mm=62.15541726, h=8)
    a = simulate(sc, ctrl, [5], kernel="stepped")
    b = simulate(sc, ctrl, [5], kernel="events")
    np.testing.assert_array_equal(a.robot_int[..., COMPARED], b.robot_int[..., COMPARED])
    np.testing.assert_array_equal(a.robot_float, b.robot_float)
    np.testing.assert_array_equal(a.dec_step, b.dec_step)
