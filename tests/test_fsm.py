"""Each rule of the controller FSM (SPEC 4), checked on the kernel's every-step series and logs."""

import dataclasses

import numpy as np
import pytest

from abm import api
from abm.kernels import stepped as K
from conftest import EMPIRICAL, OPT_U_MINUS, OPT_U_PLUS, make_cfg

D = 50.0


def r(**kw):
    out = np.full(10, 150.0)
    for k, v in kw.items():
        out[int(k[1:])] = v
    return out


@pytest.mark.parametrize("readings,expected", [
    (r(s0=10, s1=10), K.BACKWARD),
    (r(s2=10, s3=10), K.BACKWARD),
    (r(s0=10, s6=20), K.LEFT),
    (r(s0=10, s7=20), K.LEFT),
    (r(s0=10, s8=20), K.RIGHT),
    (r(s1=10, s9=20), K.RIGHT),
    (r(s0=10, s6=20, s8=20), K.LEFT),  # LEFT rule comes first
    (r(s2=30, s3=60), K.RIGHT),  # s2 < s3: obstacle on the left -> turn right
    (r(s2=60, s3=30), K.LEFT),
    (r(s0=30, s4=60, s5=70), K.RIGHT),  # s4 < s5
    (r(s0=30, s4=70, s5=60), K.LEFT),
    (r(s0=30), K.RIGHT),  # s0 < s1 otherwise
    (r(s1=30), K.LEFT),
])
def test_collision_avoidance_rules(readings, expected):
    assert K.ca_command(readings, D) == expected


@pytest.fixture(scope="module")
def every_step():
    out = {}
    for ctrl in (EMPIRICAL, OPT_U_MINUS, OPT_U_PLUS):
        cfg = make_cfg(duration_s=400.0)
        cfg.controller = ctrl
        out[ctrl.name] = (cfg, api.simulate_config(cfg, [3, 4], series_every_s=cfg.sim.dt_s, msg_capacity=20000))
    return out


def runs_of(states, value):
    """(start, length) of maximal runs of `value` in a 1-D state sequence."""
    eq = np.concatenate([[False], states == value, [False]])
    edges = np.flatnonzero(np.diff(eq.astype(int)))
    return list(zip(edges[::2], edges[1::2] - edges[::2]))


def test_observation_cycle_pause_obs_send_pull(every_step):
    for cfg, res in every_step.values():
        tau, pause = cfg.controller.tau, cfg.controller.pause_steps
        for b in range(2):
            for i in range(cfg.robot.n):
                st = res.series_state[b, :, i]
                pauses = runs_of(st, K.PAUSE)
                assert len(pauses) > 3
                for start, length in pauses:
                    if start + length + 3 >= st.size:
                        continue
                    assert length == pause + 1  # counter pause_steps .. 0
                    assert (start - 1 + i) % tau == 0  # entered at an observation tick in RW
                    assert st[start - 1] == K.RW
                    assert list(st[start + length:start + length + 3]) == [K.OBS, K.SEND, K.PULL]
                    assert st[start + length + 3] in (K.RW, K.CHECK)
                # the number of observations equals the number of complete cycles
                assert res.robot_int[b, i, K.R_N_OBS] == sum(1 for s, l in pauses if s + l < st.size)


def test_ca_is_entered_from_rw_and_left_to_rw(every_step):
    for cfg, res in every_step.values():
        st = res.series_state
        prev, nxt = st[:, :-1], st[:, 1:]
        assert ((nxt == K.CA) & (prev != K.CA) & (prev != K.RW)).sum() == 0
        assert ((prev == K.CA) & (nxt != K.CA) & (nxt != K.RW)).sum() == 0
        assert ((prev == K.CHECK) & (nxt != K.RW)).sum() == 0
        assert ((nxt == K.CHECK) & (prev != K.PULL)).sum() == 0
        assert (prev == K.CA).sum(axis=1).tolist() == res.robot_int[..., K.R_CA_STEPS].tolist()


def test_radio_latency_and_broadcast(every_step):
    for cfg, res in every_step.values():
        n = cfg.robot.n
        for b in range(2):
            m = res.msg_log[b, :res.msg_count[b]]
            assert (m[:, K.M_DELIVER_STEP] == m[:, K.M_SEND_STEP] + cfg.comms.latency_steps).all()
            assert (m[:, K.M_SENDER] != m[:, K.M_RECEIVER]).all()
            # every broadcast reaches the n - 1 others, ordered by (delivery step, sender)
            sent = res.robot_int[b, :, K.R_SENT]
            assert res.robot_int[b, :, K.R_DELIVERED].sum() == sent.sum() * (n - 1)
            key = m[:, K.M_DELIVER_STEP] * n + m[:, K.M_SENDER]
            assert (np.diff(key) >= 0).all()
            # messages wait in the inbox until PULL: consumed <= delivered, short by at most one cycle
            cons, dlv = res.robot_int[b, :, K.R_CONSUMED], res.robot_int[b, :, K.R_DELIVERED]
            assert (cons <= dlv).all() and (dlv - cons <= 4 * (n - 1) * (cfg.controller.tau + 10)).all()


def test_u_minus_sends_colour_u_plus_sends_decision(every_step):
    for name, (cfg, res) in every_step.items():
        tiles = cfg.arena.tiles
        for b in range(2):
            m = res.msg_log[b, :res.msg_count[b]]
            xy = res.series_pose[b, m[:, K.M_SEND_STEP], m[:, K.M_SENDER], :2]
            idx = (np.minimum((xy[:, 1] / res.scenario.tile_m).astype(int), tiles - 1) * tiles
                   + np.minimum((xy[:, 0] / res.scenario.tile_m).astype(int), tiles - 1))
            colour = res.white[b, idx]
            dec_at_send = res.series_decision[b, m[:, K.M_SEND_STEP], m[:, K.M_SENDER]]
            if cfg.controller.feedback:
                decided = dec_at_send != -1
                assert decided.any()
                assert (m[decided, K.M_VALUE] == dec_at_send[decided]).all()
                assert (m[~decided, K.M_VALUE] == colour[~decided]).all()
            else:
                assert (m[:, K.M_VALUE] == colour).all()


def test_decision_time_is_the_clock_after_the_check_step(every_step):
    for cfg, res in every_step.values():
        for b in range(2):
            for i in range(cfg.robot.n):
                for k in range(res.robot_int[b, i, K.R_N_DEC]):
                    step = res.dec_step[b, i, k]
                    assert res.series_state[b, step - 1, i] == K.CHECK  # decided in CHECK at step - 1
                    assert res.series_decision[b, step, i] == res.dec_val[b, i, k]


def test_hysteresis_delays_and_can_block_decisions():
    cfg = make_cfg(duration_s=600.0)
    cfg.controller = dataclasses.replace(OPT_U_MINUS, h=0)
    fast = api.simulate_config(cfg, range(6))
    cfg.controller = dataclasses.replace(OPT_U_MINUS, h=10**6)
    never = api.simulate_config(cfg, range(6))
    assert (fast.robot_int[..., K.R_N_DEC] > 0).mean() > 0.9
    assert (never.robot_int[..., K.R_N_DEC] == 0).all()
    assert (never.fitness == 4 * 4000.0).all()
    cfg.controller = dataclasses.replace(OPT_U_MINUS, h=17)
    hyst = api.simulate_config(cfg, range(6))
    first_fast = fast.robot_int[..., K.R_FIRST_STEP]
    first_h = hyst.robot_int[..., K.R_FIRST_STEP]
    both = (first_fast > 0) & (first_h > 0)
    # u-: decisions do not change motion or messages, so both runs reach the first credible CHECK at
    # the same step; with h = 17 the robot must then make 17 more own observations, >= tau steps apart
    assert (first_h[both] - first_fast[both]).min() >= 17 * OPT_U_MINUS.tau
    # ... and with the improper prior a single observation is already credible (p = 0 or 1)
    assert first_fast.min() == OPT_U_MINUS.pause_steps + 6


def test_ca_transition_equals_the_rules_on_all_ten_noisy_readings():
    """ca_transition reads sensors 4..9 lazily (only where the first applying rule needs them, noise only where
    it can change a "< d"); its command must be ca_command's on all ten noisy readings, or -1 (back to RW)."""
    from abm.kernels import rng
    from abm.kernels.controller import ca_transition
    from abm.kernels.sensing import exact_reading_mm, noisy_reading_mm, sensor_layout

    L = sensor_layout()
    size, radius, rng_mm = 1.0, 0.015, 150.0
    gen = np.random.default_rng(7)
    seen = set()
    for trial in range(6000):
        noise = (0.0, 2.0, 20.0)[trial % 3]
        d = float(gen.uniform(5.0, 145.0))
        # near a wall or a corner, sometimes with other robots around
        x, y = gen.uniform(radius, 0.2, 2)
        if gen.random() < 0.5:
            x, y = size - x, size - y
        th = gen.uniform(-np.pi, np.pi)
        c, s = np.cos(th), np.sin(th)
        m = int(gen.integers(0, 3))
        ang = gen.uniform(-np.pi, np.pi, m)
        dist = gen.uniform(2 * radius + 1e-4, 0.12, m)
        bx = np.concatenate([x + dist * np.cos(ang), np.zeros(1)])
        by = np.concatenate([y + dist * np.sin(ang), np.zeros(1)])
        key = np.uint64(rng.mix(np.uint64(trial), np.uint64(99)))
        readings = np.zeros(10)
        got = ca_transition(L, -1, x, y, c, s, bx, by, m, size, radius, rng_mm, noise, key, d, readings)
        full = np.array([exact_reading_mm(L, k, x, y, c, s, size, bx, by, m, -1, radius, rng_mm) for k in range(10)])
        if noise > 0.0:
            full = np.array([noisy_reading_mm(full[k], noise, rng.sensor_normal(key, k), rng_mm) for k in range(10)])
        want = -1 if (full[:4] > d).all() else K.ca_command(full, d)
        assert got == want, (trial, x, y, th, d, noise, full)
        seen.add(int(want))
    assert seen == {-1, K.BACKWARD, K.LEFT, K.RIGHT}
