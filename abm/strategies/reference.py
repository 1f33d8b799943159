"""The plain-Python side of a strategy: `RuleReference`, what tests/reference.py (the literal, unskipped
model of SPEC 2-7) calls at a robot's observation cycle, hook by hook as the kernels call the numba hooks
(abm.strategies.interface). A rule's reference is written next to its hooks, in its own module, as
obviously as possible: Python lists and dicts, no slots, no skipping.

The run object a reference sees: `run.c` (the controller config), `run.sc` (the Scenario), `run.t` (the
step), `run.robots`, `run.stream_key(r)` (robot r's PURPOSE_STRATEGY key), `run.broadcast(r, value)`,
`run.decide(r, value)` (a new decision at step t + 1) and `self.params` (the declared parameters by name).
Per-robot state lives in `r.rule` (a dict the reference fills in `init`). The world's own robot fields a
rule may use: r.decision, r.alpha, r.beta, r.p, r.inbox (values delivered since the last PULL: rules with
messages="counts"), r.consumed, r.o_i.
"""

from __future__ import annotations

import math

from abm.kernels import rng


class RuleReference:
    def __init__(self, run, params: dict):
        self.run = run
        self.params = params

    def init(self) -> None:
        for r in self.run.robots:
            r.rule = {}

    def observe(self, r, colour: int) -> None:
        pass

    def message(self, r):
        """SEND: the value to broadcast, or None."""
        return None

    def receive(self, r, sender: int, send_step: int, value: int) -> None:
        pass

    def pull(self, r) -> str:
        """PULL: the next state, "CHECK" or "RW"."""
        r.o_i = 0
        return "RW"

    def timer(self, r):
        """Called at every step of a timed rule (before the FSM transition): the value to broadcast, or None."""
        return None

    # helpers
    def uniform(self, r, counter: int) -> float:
        return rng.py_uniform01(rng.py_mix(self.run.stream_key(r), counter))

    def exp_steps(self, r, draw: int, mean_s: float) -> int:
        u = rng.py_uniform01_open0(rng.py_mix(self.run.stream_key(r), draw))
        return max(1, int(round(-(mean_s / self.run.sc.sim.dt_s) * math.log(u))))
