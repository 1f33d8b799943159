"""The k-unanimity plug-in: its hooks against its reference on hand-made states, its runs on both kernels
against each other and against abm's plain-Python reference run, and abm finding it as an installed
plug-in (the entry point), with its parameter validated and used."""

from __future__ import annotations

import dataclasses
import itertools
import random

import numpy as np
import pytest

from abm import strategies
from abm.config import ControllerConfig, RunConfig
from abm.engine import simulate
from abm.errors import ConfigError
from abm.kernels.layout import N_RI, R_CONSUMED, R_N_DEC
from abm.reference import ReferenceRun, compare_with_kernel
from abm.world.scenario import Scenario
from abm.strategies import opinion as O
from abm_kunanimity import kunanimity as KU

KEY = np.array([np.uint64(99)])


def _state():
    si = np.zeros((1, len(KU.STRATEGY.int_slots)), np.int64)
    si[0, O.S_MODE] = O.DISSEMINATE
    return si, np.full((1, 1), 2.0), np.zeros((1, N_RI), np.int64)


class _Robot:
    def __init__(self, decision):
        self.decision, self.consumed, self.rule = decision, 0, {"mode": "disseminate", "heard": []}


def _kernel_decision(msgs, own, k):
    """Robot 0 hears msgs (sender, opinion) while disseminating, then its dissemination ends."""
    si, sf, ri = _state()
    pi = np.array([12, k], np.int64)
    for n, (sender, op) in enumerate(msgs):
        KU.receive(0, 10 + n, sender, 9 + n, op, KEY, si, sf, pi, np.zeros(2), ri)
    assert ri[0, R_CONSUMED] == len(msgs)
    si[0, O.S_END] = 100
    decision = np.array([own])
    KU.timer(0, 100, KEY, si, sf, pi, np.array([1000.0, 1000.0]), decision, ri, np.zeros((1, 4), np.int64),
             np.zeros((1, 4), np.int8), np.zeros(1, np.int64), np.ones(1, np.int64))
    assert ri[0, R_N_DEC] == int(decision[0] != own) and si[0, KU.S_N] == 0
    return int(decision[0])


def _reference_decision(msgs, own, k):
    ref = KU.Reference(None, {"k": k})
    r = _Robot(own)
    r.rule["heard"] = [(s, 9 + n, op, 0, 0) for n, (s, op) in enumerate(msgs)]
    return ref.apply(r) if msgs else own


def test_unanimity_of_the_last_k_distinct_senders():
    assert _kernel_decision([(1, 1), (2, 1), (3, 1)], 0, 3) == 1  # three distinct senders agree
    assert _kernel_decision([(1, 1), (1, 1), (1, 1)], 0, 3) == 0  # one sender three times is not three
    assert _kernel_decision([(1, 1), (2, 1), (3, 1), (1, 0)], 0, 3) == 0  # sender 1 changed its mind
    assert _kernel_decision([(1, 0), (2, 1), (3, 1), (4, 1)], 0, 3) == 1  # the oldest sender left the memory
    assert _kernel_decision([(1, 1), (2, 1)], 0, 3) == 0  # fewer than k senders
    assert _kernel_decision([(1, 1)], 0, 1) == 1
    assert _kernel_decision([(1, 0), (2, 0), (3, 0)], 0, 3) == 0  # agreeing with its own: nothing to switch


def test_hooks_match_the_reference_on_random_message_sequences():
    rnd = random.Random(7)
    for _ in range(400):
        k = rnd.randint(1, KU.K_MAX)
        msgs = [(rnd.randint(1, 6), rnd.randint(0, 1)) for _ in range(rnd.randint(0, 14))]
        own = rnd.randint(0, 1)
        assert _kernel_decision(msgs, own, k) == _reference_decision(msgs, own, k), (k, msgs, own)


def _cfg(duration_s, **groups):
    cfg = RunConfig()
    cfg.sim.duration_s = duration_s
    for group, changes in groups.items():
        setattr(cfg, group, dataclasses.replace(getattr(cfg, group), **changes))
    return cfg


def _ctrl(k=3, **changes):
    return KU.STRATEGY.controller(ControllerConfig(tau=28), params={"k": k}, **changes)


def test_abm_finds_the_installed_plugin():
    s = strategies.get("kunanimity")
    assert s.source == "package abm-kunanimity" and s.timed and s.messages == "each"
    assert s.module == "abm_kunanimity.kunanimity"


def test_runs_are_identical_across_kernels_and_k_matters():
    sc = Scenario.from_config(_cfg(600.0, robot={"n": 8}))
    seeds = list(range(12))
    out = {}
    for k in (1, 3):
        a = simulate(sc, _ctrl(k), seeds, kernel="stepped")
        b = simulate(sc, _ctrl(k), seeds, kernel="events")
        np.testing.assert_array_equal(a.robot_int[..., :-1], b.robot_int[..., :-1])  # (R_STEPPED: how it stepped)
        np.testing.assert_array_equal(a.dec_step, b.dec_step)
        np.testing.assert_array_equal(a.fitness, b.fitness)
        out[k] = a
    assert out[1].n_decisions.sum() > out[3].n_decisions.sum()  # larger k: more conservative
    assert not np.array_equal(out[1].fitness, out[3].fitness)


@pytest.mark.parametrize("k,groups", [(2, {}), (3, {"comms": {"range_m": 0.4, "drop_prob": 0.2}})])
def test_runs_match_the_plain_python_reference(k, groups):
    # 6,000 steps: the same decisions as over 12,000 (k=2: opinions change; k=3 with drops: none do)
    sc = Scenario.from_config(_cfg(6_000 * 0.008, robot={"n": 6}, **groups))
    ref = ReferenceRun(sc, _ctrl(k), 5).run(sc.n_steps)
    res = simulate(sc, _ctrl(k), [5], msg_capacity=100_000)
    assert compare_with_kernel(ref, res) == []
    assert k == 3 or (res.n_decisions > 1).any()  # k=2 changed an opinion inside the window
    res_events = simulate(sc, _ctrl(k), [5])
    np.testing.assert_array_equal(res.dec_step, res_events.dec_step)


def test_k_out_of_bounds_is_one_line_before_anything_runs():
    for k, bad in itertools.product((0, 9), ("k",)):
        with pytest.raises(ConfigError, match=r"controller\.params\.k.*\[1, 8\]"):
            KU.STRATEGY.check(_ctrl(k))
    with pytest.raises(ConfigError, match=r"controller\.params\.kk"):
        KU.STRATEGY.check(dataclasses.replace(_ctrl(3), params={"k": 3, "kk": 1}))
