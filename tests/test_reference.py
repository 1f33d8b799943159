"""The numba kernel equals the plain-Python reference exactly over 10,000 steps (80 s) per case: every case
decides within them, one flips, messages flow and robots avoid collisions (the same branches as 20,000 steps
exercised, at half the plain-Python cost)."""

import dataclasses

import pytest

from abm.config import ControllerConfig
from abm.engine import simulate
from abm.world.scenario import Scenario
from conftest import EMPIRICAL, OPT_U_MINUS, OPT_U_PLUS, make_cfg
from reference import ReferenceRun, compare_with_kernel

STEPS = 10_000
CASES = [
    ("empirical u- h=0", EMPIRICAL, {}, 0),
    ("optimized u- h=17", OPT_U_MINUS, {}, 1),
    ("optimized u+ h=10", OPT_U_PLUS, {}, 2),
    ("empirical u+ h=0", dataclasses.replace(EMPIRICAL, feedback=True), {}, 3),
    ("corner of the search space", ControllerConfig(tau=56, s=22575, d_mm=145.0, h=128), {}, 4),
    ("short d, many robots", ControllerConfig(tau=60, s=60, d_mm=5.0, h=3), {"robot": {"n": 8}}, 5),
    ("noise-free sensors", EMPIRICAL, {"robot": {"sensor_noise_mm": 0.0}}, 6),
    ("radio range, drops, colour noise, latency 3",
     dataclasses.replace(OPT_U_PLUS, alpha0=1.0, beta0=2.0),
     {"comms": {"range_m": 0.4, "drop_prob": 0.2, "latency_steps": 3}, "arena": {"colour_flip_prob": 0.1}}, 7),
]


@pytest.mark.parametrize("name,ctrl,groups,seed", CASES, ids=[c[0] for c in CASES])
def test_kernel_matches_reference(name, ctrl, groups, seed):
    cfg = make_cfg(duration_s=STEPS * 0.008, **groups)
    sc = Scenario.from_config(cfg)
    assert sc.n_steps == STEPS
    ref = ReferenceRun(sc, ctrl, seed).run(STEPS, sample_every=97)
    res = simulate(sc, ctrl, [seed], series_every_steps=97, msg_capacity=100_000)
    assert compare_with_kernel(ref, res) == []
    # the run did something worth comparing: messages flowed and robots avoided collisions
    assert sum(r.consumed for r in ref.robots) > 0
    assert sum(r.ca_steps for r in ref.robots) > 0
    assert sum(len(r.decisions) for r in ref.robots) >= 1  # and some robot decided inside the window
    # sampled trajectories, beliefs, states and coverage agree at every sample
    for k, (t, rows, covered) in enumerate(ref.samples):
        assert t == k * 97
        assert res.series_covered[0, k] == covered
        for i, (x, y, th, p, state, dec) in enumerate(rows):
            assert tuple(res.series_pose[0, k, i]) == (x, y, th)
            assert res.series_state[0, k, i] == state and res.series_decision[0, k, i] == dec
            assert res.series_belief[0, k, i] == pytest.approx(p, abs=1e-10)


def test_reference_cases_decide_and_flip():
    # guard against a vacuous equivalence: over the cases above (the kernel equals the reference on
    # each), robots do decide, more than once, and some decision flips
    n_dec = 0
    flips = 0
    for _, ctrl, groups, seed in CASES:
        sc = Scenario.from_config(make_cfg(duration_s=STEPS * 0.008, **groups))
        res = simulate(sc, ctrl, [seed])
        n_dec += int(res.n_decisions.sum())
        flips += int((res.n_decisions - 1).clip(min=0).sum())
    assert n_dec >= 8
    assert flips >= 1
